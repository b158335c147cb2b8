"""``vrwarp info SCENE``: what a scene contains and which effects it calls for."""

from __future__ import annotations

from pathlib import Path

from ..driver.plan import bytes_per_node
from ..effects import effect_set
from ..scene import AmbientLight, DirectionalLight, SpotLight


def cmd_info(args, console) -> int:
    from .quicklook import describe_data, is_usd

    if not is_usd(args.scene) and Path(args.scene).exists():
        print(describe_data(args.scene, getattr(args, "var", None), getattr(args, "time", None)))
        return 0
    from ..usd import UsdScene

    usd = UsdScene(args.scene)
    frame = args.frame if args.frame is not None else usd.frames[0]
    scene, settings = usd.frame(frame)
    print(describe(usd, scene, settings, frame))
    return 0


def _fmt(v, digits=4) -> str:
    try:
        seq = list(v)
    except TypeError:
        return f"{float(v):.{digits}g}"
    return "(" + ", ".join(f"{float(x):.{digits}g}" for x in seq) + ")"


def describe(usd, scene, settings, frame) -> str:
    """The text of ``vrwarp info``."""
    import numpy as np

    from ..io.names import expand_pattern

    lines = []
    add = lines.append
    fr = usd.frames
    if usd.has_time_range:
        add(f"frames      {fr[0]}-{fr[-1]} ({len(fr)} frames at {usd.fps:g} per second); shown: frame {frame}")
    else:
        add(f"frames      no time range authored: one frame ({fr[0]}); shown: frame {frame}")
    product = usd.product_name(frame)
    add(f"output      {product} -> {expand_pattern(product, fr[0])} ...")
    spr = settings.samples_per_ray
    sampling = f"{spr} samples per ray" if spr else (
        f"sampling distance {settings.sampling_distance:g} (local units)" if settings.sampling_distance
        else "sampling distance = opacity unit distance")
    add(f"settings    {usd.settings_path or '(no RenderSettings prim: defaults)'}: {settings.width}x{settings.height}, "
        f"{sampling}, compositing {settings.compositing}, precision {settings.precision}, "
        f"early termination {settings.early_termination:g}, background {_fmt(settings.background)}"
        f"{'' if settings.blend == 'composite' else f', blend {settings.blend} (unshaded)'}")
    add(f"            approximations: {', '.join(settings.approximations) or 'none (exact)'}")
    from .quicklook import sampling_line

    add(f"sampling    {sampling_line(scene, settings)}")
    cam = scene.camera
    eye, _, _, fwd = cam.basis()
    hap, vap = cam.conformed_apertures(settings.width, settings.height)
    add(f"camera      {usd.camera_path}: {cam.projection}, focal length {cam.focal_length:g}, aperture "
        f"{cam.horizontal_aperture:g} x {cam.vertical_aperture:g} (conformed {hap:.4g} x {vap:.4g}), "
        f"clipping {cam.clipping_range[0]:g}..{cam.clipping_range[1]:g}, exposure x{cam.exposure_scale:g}")
    add(f"            eye {_fmt(eye)}, looking along {_fmt(fwd)}")
    for plane in cam.clipping_planes:
        add(f"            clipping plane {_fmt(plane)} (camera space; cut where a x + b y + c z + d < 0)")
    vol = scene.volume
    vals = vol.values
    lo, hi = vol.bounds()
    add(f"volume      {usd.volume_path} (field {usd.field_path})")
    add(f"  data      {usd.data_file(frame)}")
    if vol.sparse:
        from .quicklook import _value_stats

        kind, (v_min, v_max, v_mean) = _value_stats(vol)
        add(f"            {kind}, (nx, ny, nz) = {vol.shape} (index {vol.index_bbox[0]} .. {vol.index_bbox[1]}), "
            f"values {v_min:.6g} .. {v_max:.6g} (mean {v_mean:.6g})")
    else:
        add(f"            {vals.dtype}, (nx, ny, nz) = {vol.shape}, values {float(np.min(vals)):.6g} .. "
            f"{float(np.max(vals)):.6g} (mean {float(np.mean(vals)):.6g})")
    g = vol.grid
    if g.kind.value == "uniform":
        add(f"  grid      uniform: origin {_fmt(g.origin)}, spacing {_fmt(g.spacing)}")
    else:
        add(f"  grid      rectilinear: x {lo[0]:.4g}..{hi[0]:.4g}, y {lo[1]:.4g}..{hi[1]:.4g}, "
            f"z {lo[2]:.4g}..{hi[2]:.4g}; smallest spacing {vol.smallest_spacing():.4g}")
    add(f"            box {_fmt(lo)} .. {_fmt(hi)} (local); world scale {vol.world_scale():.4g}")
    if vol.attrs:
        add("  attrs     " + "; ".join(f"{k} = {v}" for k, v in vol.attrs))
    if scene.crop_box is not None:
        add(f"  crop box  {_fmt(scene.crop_box[0])} .. {_fmt(scene.crop_box[1])} (local)")
    if scene.color_volume is not None:
        cv = scene.color_volume.host_values()
        add(f"  colour    field {usd.color_field_path or usd.field_path}: values {float(np.min(cv)):.6g} .. "
            f"{float(np.max(cv)):.6g} (the transfer function's colour; opacity from {usd.field_path})")
    tf = scene.transfer
    scale = "; knots in log10(value)" if tf.scale == "log10" else ""
    add(f"transfer    interpolation {tf.interpolation}{scale}; opacity unit distance "
        f"{tf.unit_distance if tf.unit_distance is not None else f'{scene.unit_distance():g} (smallest spacing)'}")
    add("  colours   " + ", ".join(f"{p:.4g}:{_fmt(c, 3)}" for p, c in zip(tf.color_positions, tf.colors)))
    add("  opacities " + ", ".join(f"{p:.4g}:{o:.3g}" for p, o in zip(tf.opacity_positions, tf.opacities)))
    if tf.has_gradient_opacity:
        add("  gradient  opacity x " + ", ".join(f"{p:.4g}:{g:.3g}" for p, g in
                                                zip(tf.gradient_opacity_positions, tf.gradient_opacities))
            + " over |grad v| (value per local unit)")
    m = scene.material
    add(f"material    shading {'on' if m.shading else 'off (emission-absorption)'}, ka {m.ka:.4g}, kd {m.kd:.4g}, "
        f"ks {m.ks:.4g}, shininess {m.shininess:.4g}")
    add(f"lights      {len(scene.lights)} lighting the volume at frame {frame}")

    for info, status, light in usd.light_report(frame):
        if status == "skipped":
            add(f"  {info.path}: skipped ({info.usd_type} lights are not supported)")
            continue
        if status == "unlinked":
            add(f"  {info.path}: {info.kind}, not linked to the volume (collection:lightLink)")
            continue
        if status == "invisible":
            add(f"  {info.path}: {info.kind}, invisible at frame {frame}")
            continue
        e = _fmt(np.asarray(light.color) * light.intensity)
        shadows = ", casts shadows" if getattr(light, "shadows", False) else ""
        if isinstance(light, AmbientLight):
            add(f"  {info.path}: ambient, E {e}")
        elif isinstance(light, DirectionalLight):
            add(f"  {info.path}: directional along {_fmt(light.direction)}, E {e}, diffuse {light.diffuse:g}, "
                f"specular {light.specular:g}{shadows}")
        elif isinstance(light, SpotLight):
            add(f"  {info.path}: spot at {_fmt(light.position)} along {_fmt(light.axis)}, cone {light.cone_angle:g} "
                f"deg, softness {light.softness:g}, focus {light.focus:g}, E {e}/r^2, radius {light.radius:g}, "
                f"diffuse {light.diffuse:g}, specular {light.specular:g}{shadows}")
        else:
            add(f"  {info.path}: point at {_fmt(light.position)}, E {e}/r^2, radius {light.radius:g}, "
                f"diffuse {light.diffuse:g}, specular {light.specular:g}{shadows}")
    animated = usd.animated_attributes()
    add("animated    " + (", ".join(animated) if animated else "nothing (a still)"))
    effects = effect_set(scene, settings)
    add(f"effects     {effects.describe()}")
    shadowed = sum(1 for l in scene.lights if getattr(l, "shadows", False)) if effects.shadows else 0
    per_node = bytes_per_node(settings.precision, effects.node_gradients, effects.color_field, shadowed,
                              settings.shadow_resolution, effects.gradient_storage, effects.value_type)
    if scene.volume.sparse:
        add(f"memory      {_sparse_memory(scene.volume)}")
    else:
        add(f"memory      {per_node} bytes a node on the device ({per_node * int(np.prod(scene.volume.shape)) / 1e6:.3g} "
            f"MB for {' x '.join(str(n) for n in scene.volume.shape)} nodes; docs/scale.md)")
    return "\n".join(lines)


def _sparse_memory(volume) -> str:
    """A wp.Volume's footprint: the NanoVDB grid (read in place) and vrwarp's per-tile arrays, per stored voxel."""
    import numpy as np

    from ..driver.plan import sparse_bytes

    grid, ours, voxels = sparse_bytes(volume)
    nodes = int(np.prod(volume.shape))
    return (f"NanoVDB grid {grid / 1e6:.3g} MB read in place + {ours / 1e6:.3g} MB of per-tile arrays = "
            f"{(grid + ours) / max(voxels, 1):.3g} bytes a stored voxel ({voxels:,}), {(grid + ours) / nodes:.3g} "
            f"bytes a domain node (dense: 13+ bytes a node; docs/scale.md)")
