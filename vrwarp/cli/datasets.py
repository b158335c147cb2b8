"""``vrwarp datasets``: list the gallery's data sets and fetch them (:mod:`vrwarp.datasets`)."""

from __future__ import annotations

import argparse

from .. import datasets


def register(subparsers) -> argparse.ArgumentParser:
    """Add ``datasets list`` and ``datasets fetch NAME|all`` to an argparse subparsers object."""
    p = subparsers.add_parser(
        "datasets", help="list or fetch the gallery's data sets",
        description="List or fetch the gallery's data sets. Files are checked against their SHA-256 and go to "
                    f"${datasets.DATA_DIR_ENV} (default: the user cache); ${datasets.DATA_URL_ENV} is the base "
                    "URL of a mirror of the files.")
    sub = p.add_subparsers(dest="datasets_command", metavar="ACTION")
    sub.required = True
    lp = sub.add_parser("list", help="each data set: present or not, size, licence")
    lp.set_defaults(func=cmd_list)
    fp = sub.add_parser("fetch", help="download and check a data set (or all of them)")
    fp.add_argument("name", metavar="NAME|all", help="a data set name (see 'vrwarp datasets list') or all")
    fp.set_defaults(func=cmd_fetch)
    return p


def _size(n: int) -> str:
    return f"{n / 1e6:.1f} MB" if n >= 100_000 else f"{n / 1e3:.1f} kB"


def cmd_list(args, console=None) -> int:
    print(f"data folder: {datasets.data_dir()} (${datasets.DATA_DIR_ENV})")
    url = datasets.base_url()
    print(f"mirror: {url if url else 'none (set $' + datasets.DATA_URL_ENV + ' to fetch)'}")
    rows = []
    for name in datasets.names():
        i = datasets.info(name)
        state = "packaged" if i["packaged"] else ("present" if datasets.path(name) else "missing")
        rows.append((name, state, _size(sum(i["bytes"].values())), i["licence"].split(" (")[0]))
    width = max(len(r[0]) for r in rows)
    for name, state, size, licence in rows:
        print(f"{name:<{width}}  {state:<8}  {size:>8}  {licence}")
    return 0


def cmd_fetch(args, console=None) -> int:
    targets = datasets.names() if args.name == "all" else [args.name]
    if args.name != "all":
        datasets.info(args.name)  # an unknown name fails before anything is fetched
    for name in targets:
        for f in datasets.fetch_files(name):
            print(f"{name}: {f}")
    return 0
