#!/usr/bin/env python3
"""VTK's own shadow test scene (Rendering/Volume/Testing/Cxx/TestGPURayCastMapperShadows.cxx, as
issue 14 describes it) rendered by VTK's GPU ray caster with shadows and by vkvol, side by side.

    .venv/bin/python tools/vtk_shadows.py [--size 600] [--json vtk_shadows.json]

Writes docs/images/vtk-shadows-vtk.png, docs/images/vtk-shadows-vkvol.png (light volume) and
vtk-shadows-vkvol-rays.png (shadow rays) and their times (one warm-up frame, then the median of
--frames frames; VTK's renders are counted, one per frame).

The scene: a 200^3 float grid, origin 0, spacing 0.005, zero but for a "wall" box
[0.05, 0.1] x [0.05, 0.95] x [0.05, 0.95] of value 1 and a box [0.6, 0.9] x [0.35, 0.65] x
[0.35, 0.65] of value 2; opacity 0 -> 0, 2 -> 0.8 per 0.0005 of length; white up to 1, red from
1.8; ambient, diffuse, specular 1, power 100; sample distance 0.0025 with jitter; shadows with
GlobalIlluminationReach 0.82 and VolumetricScatteringBlending 2; a positional light at
(1.3, 0.5, 1.0) aimed at (0, 0.5, 0.2) with a 60-degree cone; camera at (1.85, -1.27, 0.97) toward
(0.498, 0.498, 0.498), up +z; background 0.2 grey.

Both sample the scene at the nearest voxel, as VTK's test does (`--interpolation linear` renders
both trilinearly). Where vkvol differs: its point lights have no cone (the cone is wide enough to light the whole
scene); VTK's GPU mapper with VolumetricScatteringBlending > 0 shades by its own phase function and
shadow rays, vkvol by --scattering-blend 2 --shadows rays (the same formula, see docs/shadows.md).
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

import vkvol  # noqa: E402
from vkvol import Camera, Light, Shading, TransferFunction, Volume  # noqa: E402

N = 200
SPACING = 0.005
UNIT_DISTANCE = 0.0005
EYE, TARGET, UP = (1.85, -1.27, 0.97), (0.498, 0.498, 0.498), (0.0, 0.0, 1.0)
LIGHT_POS = (1.3, 0.5, 1.0)
BACKGROUND = (0.2, 0.2, 0.2)


def scene_volume() -> np.ndarray:
    x = np.arange(N) * SPACING
    inside = lambda lo, hi: (x >= lo) & (x <= hi)  # noqa: E731
    d = np.zeros((N, N, N), np.float32)  # [z, y, x]
    wx, wy, wz = inside(0.05, 0.1), inside(0.05, 0.95), inside(0.05, 0.95)
    d[np.ix_(wz, wy, wx)] = 1.0
    bx, by, bz = inside(0.6, 0.9), inside(0.35, 0.65), inside(0.35, 0.65)
    d[np.ix_(bz, by, bx)] = 2.0
    return d


def vkvol_tf() -> TransferFunction:
    # VTK's opacity is per UNIT_DISTANCE of length; vkvol's per voxel (SPACING): a -> 1 - (1 - a)^k.
    k = SPACING / UNIT_DISTANCE
    values = np.linspace(0, 2, 41)
    per_voxel = 1 - (1 - 0.4 * values) ** k
    opacity = np.c_[values, per_voxel]
    color = [[0, 1, 1, 1], [1, 1, 1, 1], [1.8, 1, 0, 0], [2, 1, 0, 0]]
    return TransferFunction(color, opacity, domain=(0, 2))


def render_vkvol(size: int, frames: int, shadows: str = "volume", interpolation: str = "nearest"):
    volume = Volume(scene_volume(), spacing=(SPACING,) * 3)
    camera = Camera(position=EYE, target=TARGET, up=UP, fov=30.0)
    kw = dict(size=(size, size), tf=vkvol_tf(), value_range=(0, 2), step=0.5, jitter=True,
              # VTK multiplies ambient by each light's ambient colour, black by default
              shading=Shading(ka=1.0, kd=1.0, ks=1.0, shininess=100.0, ambient_color=(0.0, 0.0, 0.0)),
              lights=[Light("point", vector=LIGHT_POS)], shadows=shadows, shadow_reach=0.82,
              shadow_step=2.5,  # VTK: VolumeShadowSamplingDistFactor 5 x the sample distance 0.0025
              scattering_blend=2.0, background=BACKGROUND, interpolation=interpolation)
    with vkvol.Renderer() as r:
        r.render(volume, camera, **kw)
        times, result = [], None
        for _ in range(frames):
            t0 = time.perf_counter()
            result = r.render(volume, camera, **kw)
            times.append(time.perf_counter() - t0)
        return result, statistics.median(times), r.ctx.device_name


def render_vtk(size: int, frames: int, interpolation: str = "nearest"):
    import vtk
    from vtk.util import numpy_support as nps
    image = vtk.vtkImageData()
    image.SetDimensions(N, N, N)
    image.SetSpacing(SPACING, SPACING, SPACING)
    image.SetOrigin(0, 0, 0)
    image.GetPointData().SetScalars(nps.numpy_to_vtk(scene_volume().ravel(), deep=True))
    mapper = vtk.vtkOpenGLGPUVolumeRayCastMapper()
    mapper.SetInputData(image)
    mapper.AutoAdjustSampleDistancesOff()
    mapper.SetSampleDistance(0.0025)
    mapper.UseJitteringOn()
    mapper.SetGlobalIlluminationReach(0.82)
    mapper.SetVolumetricScatteringBlending(2.0)
    color = vtk.vtkColorTransferFunction()
    color.AddRGBPoint(0, 1, 1, 1)
    color.AddRGBPoint(1, 1, 1, 1)
    color.AddRGBPoint(1.8, 1, 0, 0)
    color.AddRGBPoint(2, 1, 0, 0)
    opacity = vtk.vtkPiecewiseFunction()
    opacity.AddPoint(0, 0)
    opacity.AddPoint(2, 0.8)
    prop = vtk.vtkVolumeProperty()
    prop.SetColor(color)
    prop.SetScalarOpacity(opacity)
    prop.SetScalarOpacityUnitDistance(UNIT_DISTANCE)
    if interpolation == "nearest":
        prop.SetInterpolationTypeToNearest()
    else:
        prop.SetInterpolationTypeToLinear()
    prop.ShadeOn()
    prop.SetAmbient(1.0)
    prop.SetDiffuse(1.0)
    prop.SetSpecular(1.0)
    prop.SetSpecularPower(100.0)
    actor = vtk.vtkVolume()
    actor.SetMapper(mapper)
    actor.SetProperty(prop)
    ren = vtk.vtkRenderer()
    ren.SetBackground(*BACKGROUND)
    ren.AddVolume(actor)
    light = vtk.vtkLight()
    light.SetLightTypeToSceneLight()
    light.SetPositional(True)
    light.SetPosition(*LIGHT_POS)
    light.SetFocalPoint(0, 0.5, 0.2)
    light.SetConeAngle(60)
    ren.AddLight(light)
    cam = ren.GetActiveCamera()
    cam.SetPosition(*EYE)
    cam.SetFocalPoint(*TARGET)
    cam.SetViewUp(*UP)
    ren.ResetCameraClippingRange()
    win = vtk.vtkRenderWindow()
    win.SetOffScreenRendering(1)
    win.SetSize(size, size)
    win.AddRenderer(ren)
    renders = [0]
    win.AddObserver("StartEvent", lambda *a: renders.__setitem__(0, renders[0] + 1))
    win.Render()
    times = []
    before = renders[0]
    for _ in range(frames):
        t0 = time.perf_counter()
        win.Render()
        times.append(time.perf_counter() - t0)
    assert renders[0] - before == frames, "VTK rendered more than once per frame"
    pixels = vtk.vtkUnsignedCharArray()
    win.GetRGBACharPixelData(0, 0, size - 1, size - 1, 0, pixels)
    rgba = nps.vtk_to_numpy(pixels).reshape(size, size, 4)[::-1]
    gl = win.ReportCapabilities()
    renderer = next((line.split(":", 1)[1].strip() for line in gl.splitlines() if "OpenGL renderer string" in line), "?")
    win.Finalize()
    return rgba, statistics.median(times), f"VTK {vtk.vtkVersion.GetVTKVersion()} on {renderer}"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--size", type=int, default=600)
    ap.add_argument("--frames", type=int, default=2)
    ap.add_argument("--json", default=None)
    ap.add_argument("--out", default=str(ROOT / "docs" / "images"))
    ap.add_argument("--interpolation", choices=("nearest", "linear"), default="nearest",
                    help="how both sample the scene (VTK's test: nearest)")
    args = ap.parse_args()
    out = Path(args.out)
    res, t_vkvol, dev = render_vkvol(args.size, args.frames, "volume", args.interpolation)
    vkvol.save(out / "vtk-shadows-vkvol.png", res)
    res_rays, t_rays, _ = render_vkvol(args.size, args.frames, "rays", args.interpolation)
    vkvol.save(out / "vtk-shadows-vkvol-rays.png", res_rays)
    # the two shadow methods, pixel by pixel (the light volume against the shadow rays)
    diff = np.abs(res.rgba[..., :3] - res_rays.rgba[..., :3])
    rgba, t_vtk, what = render_vtk(args.size, args.frames, args.interpolation)
    from vkvol.util.imageio import write_image
    write_image(out / "vtk-shadows-vtk.png", rgba.astype(np.float32) / 255.0)
    report = {"size": args.size, "frames": args.frames, "interpolation": args.interpolation, "vkvol_volume_s": t_vkvol, "vkvol_rays_s": t_rays,
              "vkvol_device": dev, "vtk_s": t_vtk, "vtk": what, "ratio_volume": t_vtk / t_vkvol,
              "ratio_rays": t_vtk / t_rays, "volume_vs_rays_mean_abs": float(diff.mean()),
              "volume_vs_rays_p95_abs": float(np.percentile(diff, 95))}
    print(json.dumps(report, indent=2))
    if args.json:
        Path(args.json).write_text(json.dumps(report, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
