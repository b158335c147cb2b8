"""Scenes the studies, benchmarks, examples and tests share, built with the public API only.

- :func:`silicon_scene`: the paper's picture, the real silicon valence density (Quantum ESPRESSO,
  GPL-2; the data and its licence ship in ``vrwarp/data/``).
- :func:`effect_scenes`: that scene with growing sets of lights (what specialization buys).
- The Marschner–Lobb signal (the standard reconstruction benchmark) and its scene.
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path

import numpy as np

from .. import scene as vs
from ..errors import InputError
from ..settings import RenderSettings

SILICON = "si_qe_density_cubic48.npy"  # in vrwarp/data/, e/bohr^3 on a 48^3 cubic cell


def silicon_scene(view_dir=(1.0, 0.7, 0.4), data_path: Path | None = None) -> vs.Scene:
    """The paper's picture: silicon valence density (Quantum ESPRESSO, GPL-2), ambient + one directional light.

    Grid-node units centred on the origin (1 = one node spacing = 0.2125 bohr),
    orthographic view along ``-view_dir``.
    """
    if data_path is not None:
        density = np.load(Path(data_path), allow_pickle=False)
    else:
        with (resources.files("vrwarp") / "data" / SILICON).open("rb") as f:
            density = np.load(f, allow_pickle=False)  # e/bohr^3, arr[i, j, k] at (x_i, y_j, z_k)
    n = density.shape[0]
    grid = vs.UniformGrid(origin=(-(n - 1) / 2,) * 3, spacing=(1.0, 1.0, 1.0))
    transfer = vs.TransferFunction(
        color_positions=[0.0, 0.03, 0.06, 0.087],
        colors=[[0.05, 0.1, 0.6], [0.1, 0.7, 0.9], [0.95, 0.8, 0.2], [0.9, 0.2, 0.1]],
        opacity_positions=[0.0, 0.04, 0.06, 0.087],
        opacities=[0.0, 0.0, 0.1, 0.8],
        unit_distance=1.0,
    )
    eye = 200.0 * np.asarray(view_dir, dtype=float) / np.linalg.norm(view_dir)
    camera = vs.Camera.look_at(eye, (0.0, 0.0, 0.0), projection="orthographic",
                               horizontal_aperture=850.0, vertical_aperture=850.0)
    lights = (vs.AmbientLight(intensity=1.0), vs.DirectionalLight(direction=(-1.0, -1.0, -0.6), intensity=1.2))
    return vs.Scene(volume=vs.Volume(density, grid), transfer=transfer, camera=camera,
                    material=vs.Material(ka=0.3, kd=0.7, ks=0.3, shininess=20.0), lights=lights)


STEEP_BAND = (0.05, 0.003)  # e/bohr^3: the band's centre and half width (7 % of the data's range)


def steep_band_scene(view_dir=(1.0, 0.7, 0.4)) -> vs.Scene:
    """The silicon scene with a narrow opacity band (a thin shell around the atoms): where point
    sampling needs the most samples and shows rings, and pre-integration gains the most."""
    centre, half = STEEP_BAND
    base = silicon_scene(view_dir)
    transfer = vs.TransferFunction(
        color_positions=[0.0, 0.03, 0.06, 0.087],
        colors=[[0.05, 0.1, 0.6], [0.1, 0.7, 0.9], [0.95, 0.8, 0.2], [0.9, 0.2, 0.1]],
        opacity_positions=[0.0, centre - half, centre, centre + half, 0.087],
        opacities=[0.0, 0.0, 0.9, 0.0, 0.0],
        unit_distance=1.0,
    )
    return base.replace(transfer=transfer)


def effect_scenes() -> dict:
    """The silicon scene with growing effect sets (issue: simulate only what a scene calls for)."""
    base = silicon_scene()
    amb = vs.AmbientLight(intensity=1.0)
    key = vs.DirectionalLight(direction=(-1.0, -1.0, -0.6), intensity=1.2)
    point = vs.PointLight(position=(40.0, 50.0, 60.0), intensity=4000.0)
    spot = vs.SpotLight(position=(0.0, 60.0, 0.0), axis=(0.0, -1.0, 0.0), cone_angle=25.0, softness=0.3,
                        intensity=5000.0)
    return {
        "unshaded": base.replace(material=vs.Material(shading=False), lights=()),
        "ambient only": base.replace(lights=(amb,)),
        "+ directional": base.replace(lights=(amb, key)),
        "+ point": base.replace(lights=(amb, point)),
        "+ spot": base.replace(lights=(amb, spot)),
        "all four": base.replace(lights=(amb, key, point, spot)),
    }



# ----------------------------------------------------------------------------- the Marschner–Lobb signal


ML_FM = 6.0
ML_ALPHA = 0.25


def marschner_lobb(x, y, z, fm: float = ML_FM, alpha: float = ML_ALPHA) -> np.ndarray:
    """Marschner & Lobb (1994): ``(1 - sin(pi z/2) + alpha (1 + rho_r(r))) / (2 (1 + alpha))``,
    ``rho_r(r) = cos(2 pi fm cos(pi r / 2))``, ``r = sqrt(x^2 + y^2)``, on [-1, 1]^3; values in [0, 1]."""
    x, y, z = (np.asarray(c, dtype=np.float64) for c in (x, y, z))
    r = np.sqrt(x * x + y * y)
    rho_r = np.cos(2.0 * np.pi * fm * np.cos(0.5 * np.pi * r))
    return (1.0 - np.sin(0.5 * np.pi * z) + alpha * (1.0 + rho_r)) / (2.0 * (1.0 + alpha))


def marschner_lobb_gradient(x, y, z, fm: float = ML_FM, alpha: float = ML_ALPHA) -> np.ndarray:
    """The analytic gradient of :func:`marschner_lobb`, shape ``x.shape + (3,)``."""
    x, y, z = (np.asarray(c, dtype=np.float64) for c in (x, y, z))
    x, y, z = np.broadcast_arrays(x, y, z)
    r = np.sqrt(x * x + y * y)
    half_pi_r = 0.5 * np.pi * r
    # d rho_r / dr = pi^2 fm sin(2 pi fm cos(pi r/2)) sin(pi r/2); times x/r, y/r (sin(pi r/2)/r -> pi/2 at 0)
    sin_over_r = np.where(r > 0, np.sin(half_pi_r) / np.where(r > 0, r, 1.0), 0.5 * np.pi)
    radial = alpha * np.pi ** 2 * fm * np.sin(2.0 * np.pi * fm * np.cos(half_pi_r)) * sin_over_r
    scale = 1.0 / (2.0 * (1.0 + alpha))
    gz = -0.5 * np.pi * np.cos(0.5 * np.pi * z)
    return scale * np.stack([radial * x, radial * y, gz], axis=-1)


def marschner_lobb_scene(n: int = 41, *, fm: float = ML_FM, alpha: float = ML_ALPHA,
                         shading: bool = True) -> vs.Scene:
    """The Marschner–Lobb signal sampled at ``n^3`` nodes on [-1, 1]^3 (world = grid-local units).

    The transfer function shows a band around rho = 0.5 (the classic isosurface), with
    ``unit_distance`` fixed at 0.05 (one node spacing at the standard n = 41), so the image
    converges to the same picture for every n. Perspective camera looking down on the
    rippled surface (+z up), ambient + one directional light, Phong with a highlight.
    """
    n = int(n)
    if n < 2:
        raise InputError(f"marschner_lobb_scene: n must be >= 2, got {n}")
    h = 2.0 / (n - 1)
    c = -1.0 + h * np.arange(n, dtype=np.float64)
    values = marschner_lobb(c[:, None, None], c[None, :, None], c[None, None, :], fm, alpha)
    grid = vs.UniformGrid(origin=(-1.0, -1.0, -1.0), spacing=(h, h, h))
    transfer = vs.TransferFunction(
        color_positions=[0.0, 0.35, 0.5, 0.65, 1.0],
        colors=[[0.1, 0.2, 0.8], [0.2, 0.6, 0.9], [0.95, 0.85, 0.6], [0.9, 0.45, 0.2], [0.7, 0.1, 0.1]],
        opacity_positions=[0.0, 0.4, 0.5, 0.6, 1.0],
        opacities=[0.0, 0.0, 0.9, 0.0, 0.0],
        unit_distance=0.05,
    )
    view = np.array([0.45, -0.6, 1.0])
    eye = 5.2 * view / np.linalg.norm(view)
    camera = vs.Camera.look_at(eye, (0.0, 0.0, -0.1), up=(0.0, 0.0, 1.0), projection="perspective",
                               focal_length=35.0, horizontal_aperture=20.955, vertical_aperture=20.955)
    lights = (vs.AmbientLight(intensity=1.0),
              vs.DirectionalLight(direction=(-0.4, 0.5, -0.75), intensity=1.0))
    material = vs.Material(ka=0.25, kd=0.75, ks=0.35, shininess=24.0, shading=shading)
    return vs.Scene(volume=vs.Volume(values, grid), transfer=transfer, camera=camera, material=material,
                    lights=lights)


def marschner_lobb_settings(width: int = 160, height: int = 160) -> RenderSettings:
    """The baseline settings of the builtin study: 72 samples per ray (about one per node spacing)."""
    return RenderSettings(width=width, height=height, samples_per_ray=72)
