"""``vrwarp accuracy``: the accuracy-time study from the command line (docs/accuracy.md)."""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

from ..errors import InputError, VrwarpError
from ..settings import RenderSettings
from ..studies.accuracy import (BUILTINS, DEFAULT_OUT, DEFAULT_SAMPLES, QUICK_SAMPLES, REFERENCE_FACTOR, _fmt_psnr,
                                default_variants, describe_settings, fastest_reaching, marschner_lobb_reference,
                                run_study, summary_lines, write_csv, write_markdown, write_plot)
from ..studies.scenes import (ML_ALPHA, ML_FM, marschner_lobb_scene, marschner_lobb_settings, silicon_scene,
                              steep_band_scene)
from .args import _finite_float, _positive_int


def _int_list(text: str) -> tuple[int, ...]:
    try:
        vals = tuple(int(v) for v in text.replace(" ", "").split(",") if v)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated integers such as 18,36,72, got {text!r}") from None
    if not vals or min(vals) < 1:
        raise argparse.ArgumentTypeError(f"expected positive integers, got {text!r}")
    return vals


def add_arguments(p: argparse.ArgumentParser) -> argparse.ArgumentParser:
    p.add_argument("scene", nargs="?", metavar="SCENE.usda", help="USD scene to study (or --builtin)")
    p.add_argument("--builtin", choices=BUILTINS,
                   help="a builtin scene: marschner-lobb (analytic reference) or silicon (vrwarp.studies.scenes)")
    p.add_argument("--frame", type=int, default=None, help="frame of the USD scene (default: the stage's first)")
    p.add_argument("--width", type=_positive_int, default=None, help="image width (default 160; --quick: 32)")
    p.add_argument("--height", type=_positive_int, default=None, help="image height (default 160; --quick: 32)")
    p.add_argument("--frames", type=_positive_int, default=None,
                   help="warm frames timed per setting, median reported (default 5; --quick: 1)")
    p.add_argument("--samples", type=_int_list, default=None, metavar="N,N,...",
                   help=f"samples-per-ray ladder (default {','.join(map(str, DEFAULT_SAMPLES))}; "
                        f"--quick: {','.join(map(str, QUICK_SAMPLES))})")
    p.add_argument("--reference-factor", type=_positive_int, default=REFERENCE_FACTOR, metavar="K",
                   help=f"reference samples per ray = K x the largest of the ladder (default {REFERENCE_FACTOR})")
    p.add_argument("--variants", default=None, metavar="NAME,...",
                   help="only these variants (names as in the table, e.g. baseline,float64,nearest)")
    p.add_argument("--threads", type=_positive_int, default=None, help="render threads (default: all cores)")
    p.add_argument("--device", default=None, help="cpu or cuda[:N] (default: the scene's, cpu)")
    p.add_argument("--out", type=Path, default=DEFAULT_OUT, metavar="DIR",
                   help=f"output folder for NAME.csv, NAME.md, NAME.png (default {DEFAULT_OUT}/)")
    p.add_argument("--name", default=None, help="output file stem (default: the scene file's stem or builtin name)")
    p.add_argument("--target-psnr", type=_finite_float, default=None, metavar="DB",
                   help="print the fastest setting of the study that reaches DB dB")
    p.add_argument("--no-plot", action="store_true", help="skip the PNG plot")
    p.add_argument("--quick", action="store_true",
                   help="tiny, fast study for tests and CI: 32x32 pixels, 1 frame, ladder 8,16")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress lines")
    return p


CLI_DESCRIPTION = (
    "Render a scene at a set of settings (the scene's own, then one knob at a time: early termination, "
    "precision, interpolation, gradient mode, compositing; each over a samples-per-ray ladder) and measure "
    "each one's time (median of warm frames) and error (RMSE, max abs, PSNR on linear RGBA) against a "
    "high-accuracy reference. Writes NAME.csv, NAME.md and NAME.png (error vs time, Pareto front) to --out. "
    "See docs/accuracy.md.")


def register(subparsers) -> argparse.ArgumentParser:
    """Add the ``accuracy`` subcommand to an argparse subparsers object (``vrwarp accuracy ...``)."""
    p = subparsers.add_parser("accuracy", help="accuracy-time study: error vs time over rendering settings",
                              description=CLI_DESCRIPTION)
    add_arguments(p)
    p.set_defaults(func=_cli_entry)
    return p


def _cli_entry(args, console=None) -> int:
    return run(args)


def _load(args):
    """(scene, baseline settings, name, description, analytic reference or None)."""
    if (args.scene is None) == (args.builtin is None):
        raise InputError("accuracy: give either SCENE.usda or --builtin NAME (one of them)")
    analytic = None
    if args.builtin == "marschner-lobb":
        scene, settings = marschner_lobb_scene(), marschner_lobb_settings()
        name = "marschner-lobb"
        description = (f"Marschner-Lobb signal (f_M = {ML_FM:g}, alpha = {ML_ALPHA:g}) on 41^3 nodes in [-1, 1]^3, "
                       "band TF around rho = 0.5, ambient + directional light, perspective")
        analytic = marschner_lobb_reference
    elif args.builtin == "silicon":
    
        scene, settings = silicon_scene(), RenderSettings(samples_per_ray=72)
        name, description = "silicon-bench", "silicon 48^3 (vrwarp.studies.scenes.silicon_scene), orthographic"
    elif args.builtin == "steep-band":
        scene, settings = steep_band_scene(), RenderSettings(samples_per_ray=72)
        name = "steep-band"
        description = ("silicon 48^3 with a narrow opacity band (0.05 +- 0.003 e/bohr^3, peak 0.9; "
                       "vrwarp.studies.scenes.steep_band_scene), orthographic")
    else:
        from ..usd import load_usd

        path = Path(args.scene)
        scene, settings = load_usd(path, args.frame)
        name = path.stem
        description = f"{path.name}, frame {args.frame if args.frame is not None else 'start'}"
    return scene, settings, name, description, analytic


def run(args) -> int:
    """Run the study described by parsed arguments (see :func:`add_arguments`); returns the exit status."""
    quick = getattr(args, "quick", False)
    scene, settings, name, description, analytic = _load(args)
    side = 32 if quick else 160
    width, height = args.width or side, args.height or side
    if args.width and not args.height:  # one of them alone keeps the scene's aspect
        height = max(1, round(args.width * settings.height / settings.width))
    elif args.height and not args.width:
        width = max(1, round(args.height * settings.width / settings.height))
    changes = {"width": width, "height": height, "threads": args.threads}
    if args.device:
        changes["device"] = args.device
    baseline = dataclasses.replace(settings, **changes)
    samples = args.samples or (QUICK_SAMPLES if quick else DEFAULT_SAMPLES)
    frames = args.frames or (1 if quick else 5)
    variants = default_variants(baseline)
    if args.variants:
        wanted = [v.strip() for v in args.variants.split(",") if v.strip()]
        known = {v.name: v for v in variants}
        missing = [w for w in wanted if w not in known]
        if missing:
            raise InputError(f"accuracy: unknown variant(s) {', '.join(missing)}; known: {', '.join(known)}")
        variants = [known[w] for w in wanted]
    stem = args.name or name
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise InputError(f"--out {out}: is a file; give a folder for NAME.csv, NAME.md and NAME.png", field="--out")
    from ..jobs import check_output_folders

    check_output_folders([out / f"{stem}.csv"], "--out")
    say = (lambda text: None) if args.quiet else (lambda text: print(text, file=sys.stderr, flush=True))
    say(f"accuracy study: {description}; {width}x{height}, {len(variants)} variants x {len(samples)} "
        f"samples-per-ray values, {frames} timed frame(s) each")
    study = run_study(scene, baseline, name=stem, description=description, samples=samples, variants=variants,
                      frames=frames, reference_factor=args.reference_factor, analytic=analytic, progress=say)
    csv_path = write_csv(study, out / f"{stem}.csv")
    png = None if args.no_plot else write_plot(study, out / f"{stem}.png", args.target_psnr)
    md_path = write_markdown(study, out / f"{stem}.md", png.name if png else None)
    print(f"wrote {csv_path}, {md_path}" + (f", {png}" if png else ""))
    for line in summary_lines(study):
        print(line.replace("**", ""))
    if args.target_psnr is not None:
        best = fastest_reaching(study.rows, args.target_psnr)
        if best is None:
            top = max(study.rows, key=lambda r: r["psnr"])
            print(f"target {args.target_psnr:g} dB: no setting of the study reaches it; the best is "
                  f"{_fmt_psnr(top['psnr'])} dB ({top['variant']}, {describe_settings(top)}); "
                  f"try a longer --samples ladder")
            return 1
        print(f"target {args.target_psnr:g} dB: fastest is {best['variant']}: {describe_settings(best)} "
              f"-> {_fmt_psnr(best['psnr'])} dB in {best['median_ms']:.1f} ms")
    return 0


def main(argv=None) -> int:
    p = add_arguments(argparse.ArgumentParser(prog="vrwarp accuracy", description=CLI_DESCRIPTION))
    p.add_argument("--traceback", action="store_true", help="show the Python traceback of a failure")
    try:
        args = p.parse_args(argv)
    except SystemExit as exc:
        return int(exc.code or 0)
    try:
        return run(args)
    except VrwarpError as exc:
        if args.traceback:
            raise
        print(f"vrwarp accuracy: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    raise SystemExit(main())
