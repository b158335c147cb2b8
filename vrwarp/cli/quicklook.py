"""``vrwarp render DATAFILE`` / ``vrwarp info DATAFILE``: a first picture of any file the readers take
(``.npy``, ``.npz``, raw + JSON, ``.cube``, the CHGCAR family, legacy ``.vtk``, NetCDF, Zarr, NIfTI),
with no knobs.

The scene is :func:`vrwarp.default_scene`: a colormap over the data's robust range, a camera that
frames the whole volume, an ambient and a key light. Flags change one choice at a time.
"""

from __future__ import annotations

import os
import time
from pathlib import Path

from .. import jobs
from ..errors import InputError
from .args import _nonnegative_int

USD_SUFFIXES = (".usd", ".usda", ".usdc", ".usdz")
VIEWS = {"iso": (1.0, 0.7, 0.4), "x": (1.0, 0.0, 0.0), "-x": (-1.0, 0.0, 0.0), "y": (0.0, 1.0, 0.0),
         "-y": (0.0, -1.0, 0.0), "z": (0.0, 0.0, 1.0), "-z": (0.0, 0.0, -1.0)}
QUICK_SIZE = 512  # pixels on the longer side of a quick look
# --var: the reader argument that names a variable, per format; --time: the formats with a time axis
VAR_ARGS = {"netcdf": "var", "zarr": "var", "vtk": "array", "cube": "field", "chgcar": "field", "npz": "key"}
TIME_FORMATS = ("netcdf", "zarr", "nifti")
IN_PLACE_FORMATS = ("netcdf", "zarr", "nifti")  # --save-usd reads these in place instead of an .npy copy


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
                   help="also write the scene used as USD (and its data as .npy beside it, except NetCDF, Zarr "
                        "and NIfTI files, which it reads in place), to edit and animate")
    g.add_argument("--var", default=None, metavar="NAME",
                   help="the variable to show: of a NetCDF/Zarr file (default: its only 3-D one), a VTK array, "
                        "a cube/CHGCAR field, an .npz member")
    g.add_argument("--time", default=None, type=_nonnegative_int, metavar="INDEX",
                   help="the time step of a NetCDF/Zarr variable (its time/t/Time dimension) or the volume of "
                        "a 4-D NIfTI image (0-based)")


def data_format(path) -> str | None:
    """The reader token of a data file (``npy``/``npz`` for NumPy files), or None."""
    from ..io.readers import format_for

    suffix = Path(path).suffix.lower()
    return suffix.lstrip(".") if suffix in (".npy", ".npz") else format_for(path)


def reader_args(path, var=None, time=None) -> dict:
    """The keyword arguments --var and --time become for this file's reader; an error for a format
    that has no variables or no time axis."""
    fmt = data_format(path)
    kw = {}
    if var is not None:
        if fmt not in VAR_ARGS:
            raise InputError(f"--var {var}: {path} is a {fmt or 'NumPy'} file, which has no named variables "
                             f"(--var is for NetCDF/Zarr variables, VTK arrays, cube/CHGCAR fields, .npz members)",
                             field="--var")
        kw[VAR_ARGS[fmt]] = var
    if time is not None:
        if fmt not in TIME_FORMATS:
            raise InputError(f"--time {time}: {path} is a {fmt or 'NumPy'} file, which has no time axis (--time "
                             f"is for NetCDF/Zarr variables and 4-D NIfTI images)", field="--time")
        kw["time"] = time
    return kw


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
    volume = read_volume(path, **reader_args(path, getattr(args, "var", None), getattr(args, "time", None)))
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

        saved = write_scene(args.save_usd, scene, settings, source=_in_place(args, scene.volume))
        if not args.quiet:
            print(f"vrwarp: the scene is in {saved} (render it, edit it, animate it: vrwarp render {saved})")
    if not args.quiet:
        print(f"vrwarp: {out} ({settings.width}x{settings.height}, {rendered.stats.get('planes', 0)} planes, "
              f"{rendered.samples_taken:,} samples) in {time.perf_counter() - t0:.2f} s; "
              f"colours {args.colormap or 'viridis'} over {_fmt_range(scene.transfer)}")
    return 0


def _in_place(args, volume):
    """For --save-usd: the NetCDF / Zarr / NIfTI file the field asset reads in place, else None (.npy)."""
    from ..usd.write import FieldFile

    fmt = data_format(args.scene)
    if fmt not in IN_PLACE_FORMATS:
        return None
    variable = dict(volume.attrs).get("variable", "") if fmt in VAR_ARGS else ""  # the one the reader picked
    time = getattr(args, "time", None)
    return FieldFile(Path(args.scene), fmt, variable, -1 if time is None else time)


def _fmt_range(tf) -> str:
    lo, hi = float(tf.color_positions[0]), float(tf.color_positions[-1])
    return f"{lo:.4g}..{hi:.4g}" + (" (log10)" if tf.scale == "log10" else "")


def describe_data(path, var=None, time=None) -> str:
    """The text of ``vrwarp info DATAFILE``: a NetCDF / Zarr file lists its variables first, and shows
    the only 3-D one (its first time step unless ``time`` says) or asks for ``--var``."""
    import numpy as np

    from ..defaults import default_scene
    from ..io.readers import read_volume
    from ..settings import RenderSettings

    head = []
    if data_format(path) in ("netcdf", "zarr"):
        head, var, time = _labelled_choice(path, var, time)
        if var is None:
            return "\n".join([f"file        {path}"] + head)
    volume = read_volume(path, **reader_args(path, var, time))
    kind, (v_min, v_max, v_mean) = _value_stats(volume)
    lo, hi = volume.bounds()
    scene = default_scene(volume)
    settings = RenderSettings()
    g = volume.grid
    grid = (f"uniform: origin {tuple(g.origin)}, spacing {tuple(g.spacing)}" if g.kind.value == "uniform"
            else f"rectilinear, smallest spacing {volume.smallest_spacing():.4g}")
    lines = [
        f"file        {path}", *head,
        f"values      {kind} -> (nx, ny, nz) = {volume.shape}; {v_min:.6g} .. {v_max:.6g} (mean {v_mean:.6g})",
        f"grid        {grid}; box {tuple(round(float(x), 6) for x in lo)} .. {tuple(round(float(x), 6) for x in hi)}",
        f"default     colours viridis over {_fmt_range(scene.transfer)} (the 0.5th-99.5th percentiles), "
        f"camera framing the box from {VIEWS['iso']}",
        f"sampling    {sampling_line(scene, settings)} (the default sampling distance)",
        f"render it   vrwarp render {path}   (options: --colormap, --opacity, --range, --view, --projection, "
        f"--unshaded, --width, --samples-per-ray, --var, --time)",
    ]
    if volume.attrs:
        lines.insert(len(head) + 3, "attributes  " + "; ".join(f"{k} = {val}" for k, val in volume.attrs))
    return "\n".join(lines)


def _labelled_choice(path, var, time):
    """(lines listing the variables, the variable to show or None, its time step) of a NetCDF / Zarr file."""
    from ..io.readers.labelled import time_dim, variables

    found = variables(path)
    lines = ["variables   " + "; ".join(f"{v.name}({', '.join(f'{d}: {n}' for d, n in v.dims)}) {v.dtype}"
                                         + (f" [{v.units}]" if v.units else "") for v in found)]
    if var is None:
        volumes = [v.name for v in found if len(v.dims) >= 3]
        if len(volumes) != 1:
            which = f"one of {', '.join(volumes)}" if volumes else "none has 3 dimensions"
            return lines + [f"pick one    vrwarp render {path} --var NAME ({which})"], None, None
        var = volumes[0]
    chosen = next((v for v in found if v.name == var), None)
    steps = dict(chosen.dims) if chosen is not None else {}
    t = time_dim(steps)
    if time is None and t is not None and steps[t] > 1:
        time = 0
        lines.append(f"shown       {var} at step 0 of {steps[t]} along {t} (--time picks another)")
    return lines, var, time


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


def _value_stats(volume) -> tuple[str, tuple[float, float, float]]:
    """(what the values are, (min, max, mean) of the finite node values); a wp.Volume's from its value sample,
    the background counted once a node it covers."""
    import numpy as np

    if volume.sparse:
        from ..scene import sparse_node_values

        stored, bg, rest = sparse_node_values(volume)
        v = np.append(stored, bg) if rest else stored
        mean = (float(stored.sum()) + bg * rest) / max(stored.size + rest, 1)
        active = stored.size / max(int(np.prod(volume.shape)), 1)
        return (f"NanoVDB float grid (in place; {stored.size:,} stored voxels, {100 * active:.3g} % of the domain, "
                f"background {bg:g})", (float(v.min()), float(v.max()), mean))
    v = np.asarray(volume.host_values(), dtype=np.float64)
    finite = v[np.isfinite(v)]
    return str(volume.values.dtype), (float(finite.min()), float(finite.max()), float(finite.mean()))
