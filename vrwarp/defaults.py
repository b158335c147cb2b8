"""A first picture from any volume, with no knobs (SPEC 11.1; rendering model §11.1).

:func:`default_scene` puts together a colormap transfer function over the volume's robust range
(:meth:`TransferFunction.from_colormap`), a framed camera (:meth:`Camera.frame`), an ambient and a
key light and a default material. :func:`check_transfer_covers` says when a transfer function
leaves the whole value range of its volume transparent (the renderer turns it into an
:class:`EmptyTransferWarning`). NumPy and the scene layer only.
"""

from __future__ import annotations

import numpy as np

from .errors import InputError
from .scene import AmbientLight, Camera, DirectionalLight, Material, Scene, TransferFunction, Volume

# the default lights: with Material's ka = 0.1, kd = 0.7, ks = 0.2, an opaque surface facing the key
# light reaches about 0.3 c + 1.05 c + 0.3 (c the TF colour); through semi-transparent layers the
# picture comes out about as bright as unshaded, rarely clipped
DEFAULT_AMBIENT_INTENSITY = 3.0
DEFAULT_KEY_INTENSITY = 1.5
# where the key light sits: from the eye's side, up and to the right ("over the shoulder")
KEY_OFFSET_UP = 0.6
KEY_OFFSET_RIGHT = 0.4


class EmptyTransferWarning(UserWarning):
    """A transfer function's opacity is 0 over the whole value range of the volume it renders."""


def key_light_direction(camera: Camera) -> tuple[float, float, float]:
    """The travel direction of a key light from over the camera's shoulder (up and to the right)."""
    _, right, up, fwd = camera.basis()
    toward_light = -fwd + KEY_OFFSET_UP * up + KEY_OFFSET_RIGHT * right
    return tuple(float(c) for c in -toward_light / np.linalg.norm(toward_light))


def default_scene(volume: Volume, *, colormap: str = "viridis", opacity="ramp", value_range=None,
                  direction=(1.0, 0.7, 0.4), projection: str = "perspective", shaded: bool = True,
                  aspect: float = 1.0) -> Scene:
    """A scene that shows ``volume`` with no further choices.

    The transfer function is ``TransferFunction.from_colormap(colormap, value_range, opacity,
    volume)`` (None: the robust range, the 0.5th to 99.5th percentile of the finite values); the
    camera is ``Camera.frame(volume, direction, projection=projection, aspect=aspect)`` (render at
    ``width / height == aspect`` for the framing to hold exactly; another aspect only widens the
    view). ``shaded=True``: an :class:`AmbientLight` and a key :class:`DirectionalLight` from over
    the camera's shoulder with the default :class:`Material`; ``shaded=False``:
    ``Material(shading=False)`` and no lights (emission and absorption only).
    """
    if not isinstance(volume, Volume):
        raise InputError(f"default_scene volume: expected vrwarp.Volume, got {type(volume).__name__}",
                         field="default_scene.volume")
    if not isinstance(shaded, (bool, np.bool_)):
        raise InputError(f"default_scene shaded: expected True or False, got {shaded!r}",
                         field="default_scene.shaded")
    transfer = TransferFunction.from_colormap(colormap, value_range=value_range, opacity=opacity, volume=volume)
    camera = Camera.frame(volume, direction=direction, projection=projection, aspect=aspect)
    if not shaded:
        return Scene(volume, transfer, camera, Material(shading=False), ())
    lights = (AmbientLight(intensity=DEFAULT_AMBIENT_INTENSITY),
              DirectionalLight(direction=key_light_direction(camera), intensity=DEFAULT_KEY_INTENSITY))
    return Scene(volume, transfer, camera, Material(), lights)


def _value_range(volume: Volume) -> tuple[float, float] | None:
    if volume.sparse:  # a wp.Volume: its stored values and background, when sampled
        if volume.value_sample is None:
            return None
        stored, bg = volume.value_sample
        v = np.append(np.asarray(stored, dtype=np.float64).reshape(-1), float(bg))
        return float(v.min()), float(v.max())
    v = np.asarray(volume.host_values(), dtype=np.float64)
    v = v[np.isfinite(v)]
    return (float(v.min()), float(v.max())) if v.size else None


def check_transfer_covers(volume: Volume, transfer: TransferFunction) -> str | None:
    """The text of an :class:`EmptyTransferWarning` when ``transfer``'s opacity is 0 over the whole
    value range ``[min, max]`` of ``volume`` (the image would be empty), else None.

    Exact for piecewise-linear and constant opacity: the opacity over ``[min, max]`` is positive
    somewhere iff it is at one of the ends or at a knot inside (for ``scale="log10"``, in
    decades; values <= 0 take the first knot).
    """
    vr = _value_range(volume)
    if vr is None:
        return None
    lo, hi = vr
    pos = transfer.opacity_positions
    x_lo, x_hi = (float(x) for x in transfer.lookup_position(np.array([lo, hi])))
    probes = np.array([x_lo, x_hi, *pos[(pos > x_lo) & (pos < x_hi)].tolist()], dtype=np.float64)
    if np.any(transfer.opacity_at_position(probes) > 0):
        return None
    nz = pos[transfer.opacities > 0]
    unit = " (log10 of the value)" if transfer.scale == "log10" else ""
    where = (f"its non-zero opacity knots lie in{unit} [{float(nz.min())!r}, {float(nz.max())!r}]" if nz.size
             else "all its opacities are 0")
    return (f"the transfer function's opacity is 0 over the volume's whole value range "
            f"[{lo!r}, {hi!r}]: the image will be empty ({where}); use TransferFunction.from_colormap(..., volume=volume) for the volume's robust range")
