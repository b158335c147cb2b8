"""NanoVDB files (``.nvdb``): a float grid loaded with ``warp.Volume.load_from_nvdb`` and rendered in place.

OpenVDB's ``.vdb`` is not read here (Warp reads NanoVDB only): convert it first with OpenVDB's
``nanovdb_convert in.vdb out.nvdb`` (or ``nanovdb.tools.createNanoGrid`` from Python).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ...errors import InputError
from ...scene import Volume

VDB_HINT = ("an OpenVDB .vdb file; vrwarp reads NanoVDB: convert it with OpenVDB's `nanovdb_convert in.vdb out.nvdb` "
            "(or nanovdb.tools.createNanoGrid in Python) and give the .nvdb")


def stored_values(volume, index_bbox) -> tuple[np.ndarray, float]:
    """(the voxel values of a wp.Volume's allocated tiles inside ``index_bbox``, its background): what
    Volume.value_sample holds (memory: 5 bytes per allocated voxel, for a moment)."""
    import warp as wp

    from ...kernels import sparse as K

    device = volume.device
    background = wp.zeros(1, dtype=wp.float32, device=device)
    wp.launch(K.background_kernel, dim=1, inputs=[volume.id], outputs=[background], device=device)
    count = int(volume.get_tile_count())
    if count == 0:
        return np.zeros(0, dtype=np.float32), float(background.numpy()[0])
    tiles = wp.empty(count, dtype=wp.vec3i, device=device)
    volume.get_tiles(out=tiles)
    values = wp.empty((count, K.TILE ** 3), dtype=wp.float32, device=device)
    inside = wp.empty((count, K.TILE ** 3), dtype=wp.uint8, device=device)
    lo, hi = index_bbox
    wp.launch(K.stored_values_kernel, dim=values.shape, inputs=[volume.id, tiles, wp.vec3i(*lo), wp.vec3i(*hi)],
              outputs=[values, inside], device=device)
    return values.numpy()[inside.numpy() != 0], float(background.numpy()[0])


def nanovdb_volume(volume, index_bbox=None, world_from_grid=None, attrs=()) -> Volume:
    """A Volume of a wp.Volume (read in place), with its stored values sampled for the default transfer
    function's robust range (``Volume.value_sample``)."""
    v = Volume(volume, world_from_grid=np.eye(4) if world_from_grid is None else world_from_grid,
               index_bbox=index_bbox, attrs=attrs)
    return Volume(volume, world_from_grid=np.eye(4) if world_from_grid is None else world_from_grid,
                  index_bbox=v.index_bbox, attrs=attrs, value_sample=stored_values(volume, v.index_bbox))


def read_nvdb(path, device: str = "cpu", grid: str = "", index_bbox=None) -> Volume:
    """A ``.nvdb`` file's float grid (the first, or the one named ``grid``) on ``device``, as a Volume read in
    place (docs/formats.md, "NanoVDB"); a ``.vdb`` is refused, naming the conversion."""
    p = Path(path)
    if p.suffix.lower() == ".vdb":
        raise InputError(f"{p}: {VDB_HINT}")
    if not p.is_file():
        raise InputError(f"{p}: no such file")
    import warp as wp

    try:
        with open(p, "rb") as f:
            volume = wp.Volume.load_from_nvdb(f, device=device)
        while grid and volume is not None and volume.get_grid_info().name != grid:
            volume = volume.load_next_grid()
    except (RuntimeError, ValueError) as exc:
        raise InputError(f"{p}: not a NanoVDB file Warp can read ({exc})") from None
    if volume is None:
        raise InputError(f"{p}: no grid named {grid!r}")
    info = volume.get_grid_info()
    try:
        return nanovdb_volume(volume, index_bbox=index_bbox,
                              attrs=((("grid", info.name),) if info.name else ()) + (("nanovdb.type", info.type_str),))
    except InputError as exc:
        raise InputError(f"{p}: {exc}", field=exc.field) from None
