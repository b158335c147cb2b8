"""The VTK peer: ``vtkFixedPointVolumeRayCastMapper`` set up for the same work as a vrwarp scene.

Same volume (point scalars on the same uniform grid), same transfer-function knots,
same opacity unit distance, same sample distance (vrwarp's plane spacing dt), same
orthographic camera (``SetParallelScale`` = half the window height in world units,
i.e. ``0.1 * vertical_aperture / 2``), same image size, one ray per pixel, shading on,
rendered offscreen (VTK falls back to its EGL window without a display; set
``VTK_DEFAULT_OPENGL_WINDOW=vtkOSOpenGLRenderWindow`` for OSMesa).

Lights follow VTK's conventions, matched roughly (see ``_add_lights``):
  * VTK adds ``ka * intensity * light.AmbientColor`` per light; the scene's ambient
    strength goes into the first light's ambient colour (intensity 1, colours carry
    the strength), the other lights get ambient colour 0;
  * VTK's fixed-point mapper shades from a table indexed by quantized normal
    direction, so every light is directional: point and spot lights become a
    directional light from the light's position towards the volume centre, with the
    strength they have at the centre (1/r^2, cone and focus factors there);
  * VTK's specular is Blinn-Phong, ``(N.H)^p``; vrwarp's is Phong, ``(R.V)^n``;
    ``p = 4 n`` is the usual equivalent exponent.
It is not bit-identical (15-bit fixed point, quantized normals, samples along each
ray from its own box entry point instead of shared planes), a visual match.
"""

from __future__ import annotations

import math
import time

import numpy as np


def _vtk():
    """The VTK classes used here, from their modules only (``import vtk`` would load every VTK module)."""
    import types

    import vtkmodules.vtkRenderingOpenGL2  # noqa: F401  (registers the OpenGL render window / renderer)
    import vtkmodules.vtkRenderingVolumeOpenGL2  # noqa: F401
    from vtkmodules.vtkCommonCore import VTK_FLOAT, vtkVersion
    from vtkmodules.vtkCommonDataModel import vtkImageData, vtkPiecewiseFunction
    from vtkmodules.vtkRenderingCore import (vtkColorTransferFunction, vtkLight, vtkRenderer, vtkRenderWindow,
                                             vtkVolume, vtkVolumeProperty, vtkWindowToImageFilter)
    from vtkmodules.vtkRenderingVolume import vtkFixedPointVolumeRayCastMapper

    return types.SimpleNamespace(**{k: v for k, v in locals().items() if k != "types"})


def vtk_version() -> str:
    return _vtk().vtkVersion.GetVTKVersion()


class VtkPeer:
    def __init__(self, scene, settings, threads: int = 2, sample_distance: float | None = None):
        from vtkmodules.util import numpy_support

        from vrwarp.driver.plan import plan_slabs
        from vrwarp.scene import UniformGrid

        vtk = _vtk()
        vol = scene.volume
        if not np.allclose(vol.world_from_grid, np.eye(4)) or not isinstance(vol.grid, UniformGrid):
            raise NotImplementedError("peers_vtk handles uniform grids with identity transforms")
        self.scene, self.settings = scene, settings
        W, H = settings.width, settings.height
        plan = plan_slabs(scene, settings)
        self.sample_distance = float(sample_distance if sample_distance is not None else plan.dt)
        self.unit_distance = float(plan.ref_length_world)

        values = np.asarray(vol.host_values(), dtype=np.float32)
        img = vtk.vtkImageData()
        img.SetDimensions(*values.shape)
        img.SetSpacing(*vol.grid.spacing)
        img.SetOrigin(*vol.grid.origin)
        self._flat = np.ascontiguousarray(values.ravel(order="F"))  # x fastest
        scalars = numpy_support.numpy_to_vtk(self._flat, deep=True, array_type=vtk.VTK_FLOAT)
        scalars.SetName("density")
        img.GetPointData().SetScalars(scalars)
        self._image = img

        mapper = vtk.vtkFixedPointVolumeRayCastMapper()
        mapper.SetInputData(img)
        mapper.SetBlendModeToComposite()
        mapper.SetAutoAdjustSampleDistances(False)
        mapper.SetSampleDistance(self.sample_distance)
        mapper.SetImageSampleDistance(1.0)
        mapper.SetMinimumImageSampleDistance(1.0)
        mapper.SetMaximumImageSampleDistance(1.0)
        mapper.SetNumberOfThreads(int(threads))
        self.mapper = mapper

        tf, mat = scene.transfer, scene.material
        if tf.scale != "linear" or tf.interpolation != "linear":
            raise NotImplementedError("peers_vtk: linear transfer functions only")
        ctf = vtk.vtkColorTransferFunction()
        for x, c in zip(tf.color_positions, tf.colors):
            ctf.AddRGBPoint(float(x), *(float(v) for v in c))
        otf = vtk.vtkPiecewiseFunction()
        for x, a in zip(tf.opacity_positions, tf.opacities):
            otf.AddPoint(float(x), float(a))
        prop = vtk.vtkVolumeProperty()
        prop.SetColor(ctf)
        prop.SetScalarOpacity(otf)
        prop.SetScalarOpacityUnitDistance(self.unit_distance)
        prop.SetInterpolationTypeToLinear()
        if mat.shading:
            prop.ShadeOn()
            prop.SetAmbient(mat.ka)
            prop.SetDiffuse(mat.kd)
            prop.SetSpecular(mat.ks)
            prop.SetSpecularPower(4.0 * mat.shininess)
        else:
            prop.ShadeOff()
        volume = vtk.vtkVolume()
        volume.SetMapper(mapper)
        volume.SetProperty(prop)

        ren = vtk.vtkRenderer()
        ren.SetBackground(*settings.background)
        ren.AddVolume(volume)
        ren.AutomaticLightCreationOff()
        ren.RemoveAllLights()
        self._add_lights(vtk, ren)

        cam = scene.camera
        eye, right, up, fwd = cam.basis()
        if cam.projection != "orthographic":
            raise NotImplementedError("peers_vtk: orthographic cameras only")
        _, vap = cam.conformed_apertures(W, H)
        vc = ren.GetActiveCamera()
        vc.ParallelProjectionOn()
        vc.SetPosition(*eye)
        dist = float((np.mean(vol.corners_world(), axis=0) - eye) @ fwd)
        vc.SetFocalPoint(*(eye + dist * fwd))
        vc.SetViewUp(*up)
        vc.SetParallelScale(0.1 * vap / 2)
        ren.ResetCameraClippingRange()

        rw = vtk.vtkRenderWindow()
        rw.SetOffScreenRendering(1)
        rw.SetSize(W, H)
        rw.SetAlphaBitPlanes(1)
        rw.SetMultiSamples(0)
        rw.AddRenderer(ren)
        self.ren, self.window, self.camera = ren, rw, vc

    def _add_lights(self, vtk, ren) -> None:
        from vrwarp.scene import AmbientLight, DirectionalLight, SpotLight

        scene = self.scene
        centre = np.mean(scene.volume.corners_world(), axis=0)
        ambient = np.zeros(3)
        directional = []  # (unit L towards the light, strength, diffuse mult, specular mult)
        for light in scene.lights:
            E = np.asarray(light.strength, dtype=float)
            if isinstance(light, AmbientLight):
                ambient += E
                continue
            if isinstance(light, DirectionalLight):
                directional.append((-np.asarray(light.direction), E, light.diffuse, light.specular))
                continue
            Lv = np.asarray(light.position) - centre
            r = float(np.linalg.norm(Lv))
            L = Lv / r if r > 0 else np.array([0.0, 0.0, 1.0])
            factor = 1.0 / max(r, light.radius, 1e-6) ** 2
            if light.radius > 0:
                factor *= math.pi * light.radius ** 2
            if isinstance(light, SpotLight):
                cos_t = float(np.clip(-(L @ np.asarray(light.axis)), -1, 1))
                theta = math.degrees(math.acos(cos_t))
                tc, s = light.cone_angle, light.softness
                if theta > tc:
                    cone = 0.0
                elif s == 0:
                    cone = 1.0
                else:
                    t = min(max((theta - tc * (1 - s)) / (tc * s), 0.0), 1.0)
                    cone = 1.0 - t * t * (3 - 2 * t)
                ft = np.asarray(light.focus_tint)
                factor = factor * cone * (ft + (1 - ft) * max(cos_t, 0.0) ** light.focus)
            directional.append((L, E * factor, light.diffuse, light.specular))
        if not directional:
            directional.append((np.array([0.0, 0.0, 1.0]), np.zeros(3), 0.0, 0.0))
        for i, (L, E, kd_l, ks_l) in enumerate(directional):
            vl = vtk.vtkLight()
            vl.SetLightTypeToSceneLight()
            vl.SetPositional(False)
            vl.SetFocalPoint(*centre)
            vl.SetPosition(*(centre + 100.0 * np.asarray(L)))
            vl.SetIntensity(1.0)
            vl.SetAmbientColor(*(ambient if i == 0 else np.zeros(3)))
            vl.SetDiffuseColor(*(np.asarray(E) * kd_l))
            vl.SetSpecularColor(*(np.asarray(E) * ks_l))
            ren.AddLight(vl)

    def frame(self) -> float:
        """One full recast; returns seconds."""
        t0 = time.perf_counter()
        self.camera.Modified()
        self.window.Render()
        self.window.WaitForCompletion()
        return time.perf_counter() - t0

    def image(self) -> np.ndarray:
        """The last frame as float32 (H, W, 4) in [0, 1], row 0 at the top."""
        from vtkmodules.util import numpy_support

        vtk = _vtk()
        self.frame()
        grab = vtk.vtkWindowToImageFilter()
        grab.SetInput(self.window)
        grab.SetInputBufferTypeToRGBA()
        grab.ReadFrontBufferOff()
        grab.Update()
        out = grab.GetOutput()
        w, h, _ = out.GetDimensions()
        arr = numpy_support.vtk_to_numpy(out.GetPointData().GetScalars()).reshape(h, w, -1)
        return (arr[::-1].astype(np.float32) / 255.0).copy()
