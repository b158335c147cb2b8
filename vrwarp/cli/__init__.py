"""The ``vrwarp`` command: ``vrwarp render SCENE.usda``, ``vrwarp info SCENE.usda``, ``vrwarp accuracy``.

Exit status: 0 on success, 2 for a bad scene or bad arguments (one line on stderr naming the
prim and attribute, no traceback), 1 when the render itself fails. argparse and printing only:
the work is done by :mod:`vrwarp.jobs` and the layers below; nothing imports this package.
Importing it is cheap: pxr, Warp and OpenImageIO load only when a command needs them.
"""

from __future__ import annotations

import argparse
import sys
import warnings

from ..errors import RenderError, VrwarpError
from .accuracy import register as register_accuracy
from .datasets import register as register_datasets
from .args import SuggestingParser, _bytes, _nonnegative_int, _positive_float, _positive_int, _tile_size
from .info import cmd_info
from .quicklook import add_arguments as add_quicklook_arguments
from .render import FORMAT_CHOICES, PROG, cmd_render

__all__ = ["main"]


class _Console:
    """stderr messages that do not tear the progress bar; warnings deduplicated per run."""

    def __init__(self):
        self.bar = None
        self._seen: set[str] = set()

    def write(self, text: str) -> None:
        if self.bar is not None:
            self.bar.write(text, file=sys.stderr)
        else:
            print(text, file=sys.stderr, flush=True)

    def showwarning(self, message, category, filename, lineno, file=None, line=None) -> None:
        text = str(message)
        if text not in self._seen:
            self._seen.add(text)
            self.write(f"{PROG}: warning: {text}")



def _parser() -> argparse.ArgumentParser:
    from .._version import __version__

    p = SuggestingParser(prog=PROG, description="Takei's slab-sweep volume renderer on NVIDIA Warp, "
                                                       "driven by USD scenes.")
    p.add_argument("--version", action="version", version=f"{PROG} {__version__}")
    p.add_argument("--traceback", action="store_true", help="show the Python traceback of a failure")
    sub = p.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True

    r = sub.add_parser("render", help="render frames of a USD scene to image files",
                       description="Render frames of a USD scene to image files (EXR by default).")
    r.add_argument("scene", metavar="SCENE.usda|DATAFILE")
    r.add_argument("--frames", metavar="LIST", help="frames to render: 1-48, 5, 1,3,7-9 or 1-48x4 "
                                                    "(default: the stage's start..end time codes)")
    r.add_argument("-o", "--output", metavar="PATTERN",
                   help="output file pattern; #### or %%04d is the frame number (default: the RenderProduct's "
                        "productName with .NNNN before the extension; a folder ending in / keeps that name)")
    r.add_argument("--format", choices=FORMAT_CHOICES, help="image format (default: from the file extension; EXR)")
    r.add_argument("--width", type=_positive_int, help="image width (alone: height keeps the scene's aspect)")
    r.add_argument("--height", type=_positive_int, help="image height (alone: width keeps the scene's aspect)")
    r.add_argument("--samples-per-ray", type=_nonnegative_int, metavar="N",
                   help="exactly N planes over the volume's depth (0: use the sampling distance)")
    r.add_argument("--sampling-distance", type=_positive_float, metavar="D",
                   help="plane spacing in the volume's local units")
    r.add_argument("--precision", choices=("float32", "float64"))
    r.add_argument("--compositing", metavar="MODE",
                   help="physical, preintegrated (segments integrated exactly: no rings from narrow opacity bands) "
                        "or paper (default: the scene's, physical)")
    r.add_argument("--preintegration", choices=("ends", "faces"),
                   help="with --compositing preintegrated: faces also splits each segment at the cell faces it "
                        "crosses and lights each piece (far more accurate at few samples per ray, a cost per face; "
                        "default: the scene's, ends)")
    r.add_argument("--jitter", action="store_const", const=True, default=None,
                   help="shift each pixel's planes by a fixed hash offset: rings of coarse sampling become fine noise")
    r.add_argument("--blend", metavar="MODE",
                   help="composite, or one value per ray shown unshaded: mip (maximum), minip (minimum) or "
                        "average (default: the scene's, composite)")
    ag = r.add_argument_group("opt-in approximations (float32 only; their PSNR cost: docs/accuracy.md)")
    ag.add_argument("--shading", choices=("exact", "table"),
                    help="table: shade directional lights from a per-frame table of normal directions (default: "
                         "the scene's, exact)")
    ag.add_argument("--transfer-table", type=_nonnegative_int, metavar="N",
                    help="look colour and corrected opacity up in a table of N entries (0: search the knots, "
                         "the default)")
    ag.add_argument("--gradient-storage", choices=("exact", "float16"),
                    help="float16: node gradients rounded to float16, half the bytes a node (default: exact)")
    r.add_argument("--device", help="cpu or cuda[:N] (default: the scene's, cpu)")
    r.add_argument("--resume", action="store_true", help="skip frames whose files are already complete")
    r.add_argument("--opaque", action="store_true",
                   help="PNG/TIFF without transparency (the image over black, or over the scene's background; "
                        "with a background set they are opaque anyway)")
    r.add_argument("--movie", metavar="OUT.mp4", help="also encode the frames into a movie (needs PyAV)")
    r.add_argument("-q", "--quiet", action="store_true", help="no progress bar and no summary")
    eg = r.add_argument_group("error estimate (docs/accuracy.md, the per-frame estimate)")
    eg.add_argument("--error-estimate", action="store_true",
                    help="estimate each frame's PSNR against its converged image (three small renders, about "
                         "a quarter of a frame's time); printed per frame and stored in the frame's metadata")
    eg.add_argument("--target-psnr", type=_positive_float, metavar="DB",
                    help="pick the samples per ray whose estimated PSNR reaches DB (on the first frame; "
                         "not with --samples-per-ray or --sampling-distance)")
    sg = r.add_argument_group("screen split (the image is bit-identical for every choice)")
    sg.add_argument("--threads", type=_positive_int, metavar="N",
                    help="threads rendering a frame's tiles (default: all cores; with --workers/--scheduler: "
                         "a machine's cores divided by its Dask worker threads)")
    sg.add_argument("--tile-size", type=_tile_size, metavar="WxH",
                    help="split the screen into tiles of W x H pixels (or N for N x N)")
    sg.add_argument("--max-memory", type=_bytes, metavar="BYTES",
                    help="per-tile state budget, e.g. 256MB, 1GiB or plain bytes: tiles are sized to fit it")
    fg = r.add_argument_group("frames on a Dask cluster (needs pip install 'vrwarp[distributed]'; see docs/scale.md)")
    fx = fg.add_mutually_exclusive_group()
    fx.add_argument("--workers", type=_positive_int, metavar="N",
                    help="render frames on a Dask LocalCluster of N worker processes on this machine")
    fx.add_argument("--scheduler", metavar="tcp://HOST:PORT",
                    help="render frames on an existing Dask cluster; scene, data and output folder must be "
                         "at the same paths on every worker")
    fg.add_argument("--timeout", type=_positive_float, default=30.0, metavar="SECONDS",
                    help="give up connecting to --scheduler after this long (default 30)")
    add_quicklook_arguments(r)
    r.set_defaults(func=cmd_render)

    i = sub.add_parser("info", help="print what a scene contains and which effects it calls for")
    i.add_argument("scene", metavar="SCENE.usda|DATAFILE")
    i.add_argument("--frame", type=int, help="frame to describe (default: the first)")
    i.add_argument("--var", default=None, metavar="NAME", help="a data file's variable (NetCDF, Zarr, VTK, ...)")
    i.add_argument("--time", type=_nonnegative_int, default=None, metavar="INDEX",
                   help="a data file's time step (NetCDF, Zarr, NIfTI)")
    i.set_defaults(func=cmd_info)

    register_accuracy(sub)
    register_datasets(sub)

    return p



def main(argv=None) -> int:
    """Entry point of the ``vrwarp`` command; returns the exit status."""
    parser = _parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # argparse: --help, --version (0) or a usage error (2)
        return int(exc.code or 0)
    console = _Console()
    with warnings.catch_warnings():
        warnings.simplefilter("default")
        warnings.showwarning = console.showwarning
        try:
            return args.func(args, console)
        except RenderError as exc:
            if args.traceback:
                raise
            console.write(f"{PROG}: render failed: {exc}")
            return 1
        except VrwarpError as exc:
            if args.traceback:
                raise
            console.write(f"{PROG}: error: {exc}")
            return 2
        except KeyboardInterrupt:
            console.write(f"{PROG}: interrupted")
            return 130
        except Exception as exc:  # noqa: BLE001 - anything else is our failure, not the user's
            if args.traceback:
                raise
            console.write(f"{PROG}: render failed: {type(exc).__name__}: {exc} (run with --traceback for details)")
            return 1
