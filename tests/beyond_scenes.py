"""Small scenes for the effects beyond the paper (rendering model §13), shared by tests/test_beyond_host.py
(the reference's own checks) and tests/test_beyond_render.py (vr.render against the reference).

One smooth blob (10^3 nodes) seen obliquely, lit by an ambient, a directional, a point and a spot light;
each effect is switched on by one argument, so a test can take any combination.
"""

import numpy as np

import vrwarp as vr

NODES = 10
WIDTH, HEIGHT = 12, 10
PLANES = 24

CLIP_PLANE = (0.8, 0.3, 0.0, 0.15)  # camera space: cuts the left part of the view
CROP_BOX = ((-0.9, -1.0, -0.7), (1.0, 0.75, 1.0))  # grid-local: trims three faces
GRADIENT_OPACITY = ([0.0, 0.6, 1.5], [0.1, 1.0, 0.5])  # |grad v| knots of the blob (|grad| up to about 1.2)


def axes(grid_kind: str):
    xs = np.linspace(-1.0, 1.0, NODES)
    if grid_kind == "rectilinear":
        xs = np.sign(xs) * np.abs(xs) ** 1.25
        return xs, 0.9 * xs, 1.1 * xs
    return xs, xs, xs


def grid(grid_kind: str):
    if grid_kind == "rectilinear":
        return vr.RectilinearGrid(*axes(grid_kind))
    return vr.UniformGrid(origin=(-1.0, -1.0, -1.0), spacing=(2.0 / (NODES - 1),) * 3)


def blob(grid_kind: str = "uniform") -> vr.Volume:
    x, y, z = np.meshgrid(*axes(grid_kind), indexing="ij")
    return vr.Volume(np.exp(-1.5 * (x * x + 1.3 * y * y + 0.8 * z * z)) + 0.15 * x, grid(grid_kind))


def colour_field(grid_kind: str = "uniform") -> vr.Volume:
    x, y, z = np.meshgrid(*axes(grid_kind), indexing="ij")
    return vr.Volume(0.5 + 0.4 * np.sin(2.0 * y + z), grid(grid_kind))


def transfer(gradient_opacity: bool = False) -> vr.TransferFunction:
    gp, g = GRADIENT_OPACITY if gradient_opacity else (None, None)
    return vr.TransferFunction([0.0, 0.5, 1.2], [(0.2, 0.3, 0.9), (0.9, 0.8, 0.2), (0.9, 0.2, 0.1)],
                               [0.0, 0.3, 1.2], [0.0, 0.25, 0.6],
                               gradient_opacity_positions=gp, gradient_opacities=g)


def camera(projection: str = "perspective", clipping_planes=()) -> vr.Camera:
    kw = dict(horizontal_aperture=32.0, vertical_aperture=32.0) if projection == "orthographic" else {}
    return vr.Camera.look_at((2.4, 1.5, 3.3), (0.0, 0.0, 0.0), projection=projection,
                             clipping_planes=clipping_planes, **kw)


def lights(shadows: bool = False):
    return [vr.AmbientLight(intensity=0.4),
            vr.DirectionalLight((-1.0, -0.6, -0.8), intensity=1.3, shadows=shadows),
            vr.PointLight((1.6, 1.9, 1.2), intensity=4.0, shadows=shadows),
            vr.SpotLight((0.2, 2.6, 0.3), axis=(0, -1, 0), cone_angle=40, softness=0.5, intensity=6.0,
                         shadows=shadows)]


def scene(grid_kind="uniform", projection="perspective", *, shadows=False, gradient_opacity=False, clip=False,
          color_field=False) -> vr.Scene:
    """The blob with the effects asked for (clip: a camera-space plane and a crop box)."""
    return vr.Scene(volume=blob(grid_kind), transfer=transfer(gradient_opacity),
                    camera=camera(projection, [CLIP_PLANE] if clip else ()), lights=lights(shadows),
                    material=vr.Material(ka=0.3, kd=0.7, ks=0.3, shininess=20),
                    crop_box=CROP_BOX if clip else None,
                    color_volume=colour_field(grid_kind) if color_field else None)


def settings(precision: str = "float64", **kw) -> vr.RenderSettings:
    base = dict(width=WIDTH, height=HEIGHT, samples_per_ray=PLANES, precision=precision)
    base.update(kw)
    return vr.RenderSettings(**base)
