"""``vrwarp render DATAFILE`` / ``vrwarp info DATAFILE``: a first picture of any file the readers take
(``.npy``, ``.npz``, raw + JSON, ``.cube``, the CHGCAR family, legacy ``.vtk``), with no knobs.

The scene is :func:`vrwarp.default_scene`: a colormap over the data's robust range, a camera that
frames the whole volume, an ambient and a key light. Flags change one choice at a time.
"""

from __future__ import annotations

import os
import time
from pathlib import Path

from .. import jobs
from ..errors import InputError

USD_SUFFIXES = (".usd", ".usda", ".usdc", ".usdz")
VIEWS = {"iso": (1.0, 0.7, 0.4), "x": (1.0, 0.0, 0.0), "-x": (-1.0, 0.0, 0.0), "y": (0.0, 1.0, 0.0),
         "-y": (0.0, -1.0, 0.0), "z": (0.0, 0.0, 1.0), "-z": (0.0, 0.0, -1.0)}
QUICK_SIZE = 512  # pixels on the longer side of a quick look


def is_usd(path) -> bool:
    return Path(path).suffix.lower() in USD_SUFFIXES


def add_arguments(r) -> None:
    """The quick-look flags of ``vrwarp render`` (used only for data files, not USD scenes)."""
    g = r.add_argument_group("a data file instead of a USD scene (a quick look with defaults)")
    g.add_argument("--colormap", default=None, metavar="NAME", help="any colormap the cmap package knows "
                                                                   "(default viridis)")
    g.add_argument("--opacity", default=None, metavar="PRESET",
                   help="ramp (default), sigmoid, flat, or comma-separated opacities spread over the range")
    g.add_argument("--range", default=None, metavar="LO,HI", help="data values the colormap spans "
                                                                  "(default: the 0.5th-99.5th percentiles)")
    g.add_argument("--view", default=None, choices=sorted(VIEWS), help="look along (from) this axis (default iso)")
    g.add_argument("--projection", default=None, choices=("perspective", "orthographic"))
    g.add_argument("--unshaded", action="store_true", help="emission and absorption only, no lights")
    g.add_argument("--save-usd", default=None, metavar="SCENE.usda",
                   help="also write the scene used as USD (and its data as .npy beside it), to edit and animate")


def _opacity(text):
    if text is None:
        return "ramp"
    if "," in text:
        try:
            return [float(v) for v in text.split(",")]
        except ValueError:
            raise InputError(f"--opacity {text!r}: expected a preset name or comma-separated numbers",
                             field="--opacity") from None
    return text


def _range(text):
    if text is None:
        return None
    try:
        lo, hi = (float(v) for v in text.split(","))
    except ValueError:
        raise InputError(f"--range {text!r}: expected LO,HI (two numbers)", field="--range") from None
    return (lo, hi)


def quick_scene(args):
    """(Scene, RenderSettings, the Volume's file) of a data file and the command's flags."""
    from ..defaults import default_scene
    from ..io.readers import read_volume
    from ..settings import RenderSettings

    path = Path(args.scene)
    volume = read_volume(path)
    width = args.width or args.height or QUICK_SIZE  # one side alone: a square frame
    height = args.height or width
    scene = default_scene(volume, colormap=args.colormap or "viridis", opacity=_opacity(args.opacity),
                             value_range=_range(args.range), direction=VIEWS[args.view or "iso"],
                             projection=args.projection or "perspective", shaded=not args.unshaded,
                             aspect=width / height)
    settings = RenderSettings(width=width, height=height)
    settings = jobs.apply_overrides(settings, {k: getattr(args, k, None) for k in jobs.OVERRIDE_KEYS
                                               if k not in ("width", "height")})
    return scene, settings


def cmd_render_data(args, console) -> int:
    """One still of a data file, a PNG by default (``-o`` names another file or format)."""
    from ..io.names import FORMATS

    if args.frames or args.movie or args.workers is not None or args.scheduler is not None:
        raise InputError(f"{args.scene}: --frames, --movie, --workers and --scheduler need a USD scene; a data "
                         f"file renders one still")
    t0 = time.perf_counter()
    scene, settings = quick_scene(args)
    out = Path(args.output) if args.output else Path(Path(args.scene).name.split(".")[0] + ".png")
    if args.output and (args.output.endswith(("/", os.sep)) or out.is_dir()):
        out = out / (Path(args.scene).name.split(".")[0] + ".png")
    if out.suffix.lower().lstrip(".") not in FORMATS:
        raise InputError(f"-o {out}: cannot tell the image format from the extension; use .png, .exr, .jpg or "
                         f".tif", field="-o")
    jobs.check_output_folders([out], "-o")
    rendered = jobs.render_frame(scene, settings, 1)
    meta = jobs.frame_metadata(1, rendered, settings, {"scene": str(Path(args.scene).resolve())})
    jobs.write_rendered(out, rendered, meta, settings, opaque=True if args.opaque else None)
    if args.save_usd:
        from ..usd.write import write_scene

        saved = write_scene(args.save_usd, scene, settings)
        if not args.quiet:
            print(f"vrwarp: the scene is in {saved} (render it, edit it, animate it: vrwarp render {saved})")
    if not args.quiet:
        print(f"vrwarp: {out} ({settings.width}x{settings.height}, {rendered.stats.get('planes', 0)} planes, "
              f"{rendered.samples_taken:,} samples) in {time.perf_counter() - t0:.2f} s; "
              f"colours {args.colormap or 'viridis'} over {_fmt_range(scene.transfer)}")
    return 0


def _fmt_range(tf) -> str:
    lo, hi = float(tf.color_positions[0]), float(tf.color_positions[-1])
    return f"{lo:.4g}..{hi:.4g}" + (" (log10)" if tf.scale == "log10" else "")


def describe_data(path) -> str:
    """The text of ``vrwarp info DATAFILE``."""
    import numpy as np

    from ..defaults import default_scene
    from ..io.readers import read_volume
    from ..settings import RenderSettings

    volume = read_volume(path)
    v = np.asarray(volume.host_values(), dtype=np.float64)
    finite = v[np.isfinite(v)]
    lo, hi = volume.bounds()
    scene = default_scene(volume)
    settings = RenderSettings()
    g = volume.grid
    grid = (f"uniform: origin {tuple(g.origin)}, spacing {tuple(g.spacing)}" if g.kind.value == "uniform"
            else f"rectilinear, smallest spacing {volume.smallest_spacing():.4g}")
    lines = [
        f"file        {path}",
        f"values      {volume.values.dtype} -> (nx, ny, nz) = {volume.shape}; {finite.min():.6g} .. {finite.max():.6g} "
        f"(mean {finite.mean():.6g})",
        f"grid        {grid}; box {tuple(round(float(x), 6) for x in lo)} .. {tuple(round(float(x), 6) for x in hi)}",
        f"default     colours viridis over {_fmt_range(scene.transfer)} (the 0.5th-99.5th percentiles), "
        f"camera framing the box from {VIEWS['iso']}",
        f"sampling    {sampling_line(scene, settings)} (the default sampling distance)",
        f"render it   vrwarp render {path}   (options: --colormap, --opacity, --range, --view, --projection, "
        f"--unshaded, --width, --samples-per-ray)",
    ]
    return "\n".join(lines)


def sampling_line(scene, settings) -> str:
    """Planes over the volume's depth and how many samples a ray takes per voxel spacing (rings and
    seams show below about one; docs/accuracy.md measures what more buys)."""
    from ..driver.plan import plan_slabs

    plan = plan_slabs(scene, settings)
    if plan is None:
        return "the volume is not in the camera's view"
    per_voxel = plan.world_scale * scene.volume.smallest_spacing() / plan.dt
    hint = "; below 1, expect rings: raise --samples-per-ray" if per_voxel < 1.0 else ""
    return f"{plan.plane_count} planes, {per_voxel:.3g} samples per voxel spacing along a ray{hint}"
