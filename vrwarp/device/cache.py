"""The device arguments a Renderer keeps between frames, each keyed on what it is built from.

Scenes are frozen values, so a volume's device copy, a transfer function's struct and a set of
lights' struct are built once and reused; a volume whose data changed says so with
``Volume.updated()`` (its version). Volumes and transfer functions are held weakly: dropping the
scene object frees its device memory.
"""

from __future__ import annotations

import threading
import weakref

import warp as wp

from ..scene import TransferFunction, Volume
from . import args as A
from .bricks import build_bricks
from .precision import Precision
from .sparse import build_sparse_bricks, build_sparse_device_volume, build_tile_visibility, sparse_g_eps
from .volume import (DeviceVolume, add_node_gradients, build_device_volume, build_shadows, build_visibility,
                     visibility_key)

LIGHTS_ARGS_MAX = 32  # light sets kept (an animation moving its lights builds one a frame)


class DeviceCache:
    """Device volumes, visibility grids, TF and light structs and small placeholders, for one Renderer."""

    def __init__(self):
        self._lock = threading.RLock()
        self._volumes: weakref.WeakKeyDictionary[Volume, dict] = weakref.WeakKeyDictionary()
        self._transfers: weakref.WeakKeyDictionary[TransferFunction, dict] = weakref.WeakKeyDictionary()
        self._lights: dict = {}  # (kinds and lights, precision, device) -> LightsArg; lights are frozen values
        self._placeholders: dict = {}
        self._checked: weakref.WeakKeyDictionary[Volume, int] = weakref.WeakKeyDictionary()
        # per cell-visibility array (so keyed as the visibility is): its brick visibility
        self._bricks: weakref.WeakKeyDictionary[wp.array, wp.array] = weakref.WeakKeyDictionary()
        self._brick_share: weakref.WeakKeyDictionary[wp.array, float] = weakref.WeakKeyDictionary()

    def clear(self) -> None:
        """Drop everything (device memory is freed when no frame in flight holds it)."""
        with self._lock:
            self._volumes.clear()
            self._transfers.clear()
            self._lights.clear()
            self._placeholders.clear()
            self._checked.clear()
            self._bricks.clear()
            self._brick_share.clear()

    def values_checked(self, volume: Volume) -> bool:
        """True when this volume's values at its current version passed the float32 scan."""
        with self._lock:
            return self._checked.get(volume) == volume.version

    def mark_values_checked(self, volume: Volume) -> None:
        with self._lock:
            self._checked[volume] = volume.version

    def volume(self, volume: Volume, p: Precision, device, need_gradients: bool,
               gradient_storage: str = "exact", keep_integers: bool = True) -> DeviceVolume:
        """Values (and node gradients when asked, stored as ``gradient_storage`` says) of ``volume`` on
        ``device``, per object and version; integer values keep their type unless ``keep_integers`` is False
        (a colour field: the kernels read it in the precision)."""
        key = (p.name, str(device), keep_integers)
        with self._lock:
            per_volume = self._volumes.setdefault(volume, {})
            dv = per_volume.get(key)
            if dv is None or dv.version != volume.version:
                dv = per_volume[key] = (build_sparse_device_volume(volume, p, device) if volume.sparse
                                        else build_device_volume(volume, p, device, keep_integers))
            if volume.sparse:  # no node-gradient volume: the kernels find them from lookups; only g_eps here
                if need_gradients and dv.g_eps == 0.0:
                    dv.g_eps = sparse_g_eps(dv.values, dv.sparse, volume, p, device)
                return dv
            stored = dv.nodes_half if gradient_storage == "float16" else dv.gradients
            if need_gradients and stored is None:
                add_node_gradients(dv, volume, p, device, gradient_storage)
            return dv

    def visibility(self, dv: DeviceVolume, tf: TransferFunction, tf_arg, p: Precision, device) -> tuple:
        """(per cell, per bucket box) visibility of ``dv`` under ``tf``; rebuilt when the opacity knots change."""
        key = visibility_key(tf)
        with self._lock:
            if dv.visible_key != key:
                if dv.sparse is not None:  # per tile of the domain's tile grid
                    dv.visible, dv.visible_boxes = build_tile_visibility(dv.sparse, tf_arg, p, device), None
                else:
                    dv.visible, dv.visible_boxes = build_visibility(dv, tf_arg, p, device)
                dv.visible_key = key
            return dv.visible, dv.visible_boxes

    def bricks(self, cell_visible: wp.array, device, dv: DeviceVolume | None = None) -> wp.array:
        """The brick visibility (device/bricks.py) of a cell visibility array from ``visibility``: built once
        per such array, so rebuilt exactly when the cell visibility is (new opacity knots, new data). ``dv`` of
        a wp.Volume: ``cell_visible`` is its tile visibility."""
        with self._lock:
            bricks = self._bricks.get(cell_visible)
            if bricks is None and dv is not None and dv.sparse is not None:
                cells = tuple(a.shape[0] - 1 for a in dv.axes)
                bricks = self._bricks[cell_visible] = build_sparse_bricks(cell_visible, dv.sparse, cells, device)
            elif bricks is None:
                bricks = self._bricks[cell_visible] = build_bricks(cell_visible, device)
            return bricks

    def visible_share(self, bricks: wp.array) -> float:
        """The share of ``bricks`` (from ``bricks``) that is visible, found once per array."""
        with self._lock:
            share = self._brick_share.get(bricks)
            if share is None:
                share = self._brick_share[bricks] = float(bricks.numpy().mean())
            return share

    def shadows(self, dv: DeviceVolume, volume: Volume, grid_arg, tf: TransferFunction, tf_arg, lights: list,
                ref_length_world: float, step: float, multiple: int, p: Precision, device, method: str = "march"):
        """The shadow volume of ``lights`` (rendering model §13), rebuilt only when the opacity knots, the
        shadowed lights, L_ref or how it is filled (``method``: RenderSettings.shadow_method) change: a
        camera orbit pays for it once."""
        key = (visibility_key(tf), tuple(lights), float(ref_length_world), float(step), int(multiple), method)
        with self._lock:
            if dv.shadow_key != key:
                visible = self.visibility(dv, tf, tf_arg, p, device)[0] if min(dv.cell_min.shape) > 0 else None
                dv.shadow = build_shadows(dv, volume, grid_arg, tf_arg, lights, ref_length_world, step, multiple, p,
                                          device, directional=method, visible=visible)
                dv.shadow_key = key
            return dv.shadow

    def no_shadow(self, p: Precision, device) -> wp.array:
        """A 1-layer, 1-node shadow volume for variants without shadows (never read)."""
        return self._placeholder(("shadow", p.name, str(device)),
                                 lambda: wp.ones((1, 1, 1, 1), dtype=p.T.dtype, device=device))

    def transfer(self, tf: TransferFunction, p: Precision, device, table_entries: int | None = None):
        """The TF's struct, built once per TransferFunction object, precision, device and baked table size."""
        with self._lock:
            per_tf = self._transfers.setdefault(tf, {})
            key = (p.name, str(device), table_entries)
            if key not in per_tf:
                per_tf[key] = A.transfer_arg(tf, p, device, table_entries)
            return per_tf[key]

    def lights(self, active: dict, p: Precision, device):
        """The lights' struct, built once per set of light values (lights are frozen dataclasses)."""
        key = (tuple((kind, tuple(ls)) for kind, ls in sorted(active.items())), p.name, str(device))
        try:
            hash(key)
        except TypeError:  # a light built around an unhashable value: no caching
            return A.lights_arg(active, p, device)
        with self._lock:
            arg = self._lights.get(key)
            if arg is None:
                if len(self._lights) >= LIGHTS_ARGS_MAX:
                    self._lights.pop(next(iter(self._lights)))
                arg = self._lights[key] = A.lights_arg(active, p, device)
            return arg

    def no_nodes(self, p: Precision, device, storage: str = "exact") -> wp.array:
        """A 1-node (gradient, value) volume for variants that never read it (of the storage's type)."""
        dtype = wp.vec4h if storage == "float16" else p.T.vec4
        return self._placeholder(("nodes", p.name, str(device), storage),
                                 lambda: wp.zeros((1, 1, 1), dtype=dtype, device=device))

    def no_values(self, p: Precision, device) -> wp.array:
        """A 1-node value volume for variants that never read it (no colour field)."""
        return self._placeholder(("values", p.name, str(device)),
                                 lambda: wp.zeros((1, 1, 1), dtype=p.T.dtype, device=device))

    def no_visibility(self, device) -> wp.array:
        """A 1-cell visibility grid for variants that do not skip empty space (never read)."""
        return self._placeholder(("visibility", str(device)), lambda: wp.ones((1, 1, 1), dtype=wp.uint8, device=device))

    def grid(self, volume: Volume, dv: DeviceVolume, p: Precision, device):
        """A new GridArg for one frame (the frame may set its own bucket-box visibility)."""
        return A.grid_arg(volume, dv, p, self.no_visibility(device))

    def _placeholder(self, key, build):
        with self._lock:
            if key not in self._placeholders:
                self._placeholders[key] = build()
            return self._placeholders[key]
