#!/usr/bin/env python3
"""The reference scene of docs/performance.md, rendered by vkvol and by the peers installed here.

    python tools/peers.py                       # vkvol and every peer that runs, alternately
    python tools/peers.py --frames 10 --only vkvol,vtk-cpu --save /tmp/peers
    python tools/peers.py --scaling 128,256,384,512   # vkvol time vs volume size (uint16)

``reference_scene`` is the scene every timing in docs/performance.md uses (the bench can import
it). A frame is timed from the render call to the pixels in host memory, and each frame turns the
camera AZIMUTH_STEP degrees further. Peers are optional (``pip install vtk pygfx rendercanvas``):
a peer that cannot run says why and is left out. Frames of all peers are interleaved, so a busy
machine slows them alike; the ratios compare medians.
"""

from __future__ import annotations

import argparse
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import vkvol  # noqa: E402
from vkvol import Camera, Iso, Light, Shading, TransferFunction  # noqa: E402

SIZE = 256
IMAGE = (512, 512)
DISTANCE = 900.0
AZIMUTH0 = -60.0
ELEVATION = 25.0
AZIMUTH_STEP = 2.0
FOV = 30.0
STEP = 0.5
WINDOW = (0.0, 1.0)  # the ML field's value range; the TF's u is the value itself


@dataclass
class Scene:
    """The reference scene: volume, TF, shading, and the camera of timed frame ``k``."""

    volume: vkvol.Volume
    tf: TransferFunction
    window: tuple = WINDOW
    image: tuple = IMAGE
    step: float = STEP
    shading: Shading = field(default_factory=lambda: Shading(ka=0.1, kd=0.7, ks=0.2, shininess=32.0))
    background: tuple = (0.0, 0.0, 0.0)

    @property
    def center(self) -> np.ndarray:
        return 0.5 * (self.volume.world_min + self.volume.world_max)

    def eye(self, k: int = 0) -> np.ndarray:
        """Camera position of frame ``k``: the azimuth turns by AZIMUTH_STEP degrees a frame.
        The distance scales with the volume so that other sizes fill the image alike."""
        az, el = np.radians(AZIMUTH0 + AZIMUTH_STEP * k), np.radians(ELEVATION)
        d = np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
        extent = float(np.max(self.volume.world_max - self.volume.world_min))
        return self.center + DISTANCE * extent / (SIZE - 1) * d

    def camera(self, k: int = 0) -> Camera:
        return Camera(position=tuple(self.eye(k)), target=tuple(self.center), up=(0.0, 0.0, 1.0), fov=FOV)

    @property
    def render_kwargs(self) -> dict:
        """Keyword arguments of ``Renderer.render`` other than the volume and the camera."""
        return dict(tf=self.tf, size=self.image, mode="dvr", step=self.step, gradient="central",
                    shading=self.shading, lights=[Light.headlight()], value_range=self.window, jitter=False,
                    background=self.background)


def reference_scene(size: int = SIZE, dtype=np.float32) -> Scene:
    """Marschner-Lobb ``size``^3 (spacing 1, origin 0), TF preset ``iso-like``, 512x512.

    ``dtype`` other than float32 casts the field to that integer type over its full range
    (the scaling tests of docs/performance.md use uint16); the window then spans that range.
    """
    vol = vkvol.phantom("marschner-lobb", size)
    tf = TransferFunction.preset("iso-like")
    if np.dtype(dtype) == np.float32:
        return Scene(volume=vol, tf=tf)
    hi = np.iinfo(dtype).max
    data = np.clip(np.rint(vol.data * hi), 0, hi).astype(dtype)
    vol = vkvol.Volume(data, name=f"marschner-lobb-{np.dtype(dtype).name}")
    return Scene(volume=vol, tf=tf, window=(0.0, float(hi)))


# --------------------------------------------------------------------------------------------
# Peers: each renders the scene's frame k and returns the frame as (h, w, >=3) uint8 or float.
# --------------------------------------------------------------------------------------------


class Unavailable(Exception):
    """The peer cannot run here; the message says why."""


class VkvolPeer:
    """vkvol itself: the reference DVR scene, or (``iso``) its iso surface at 0.5 like pygfx's."""

    def __init__(self, scene: Scene, iso: bool = False, skip_empty: bool = True, **renderer_kwargs):
        self.name = "vkvol-iso" if iso else "vkvol"
        self.scene = scene
        self.renderer = vkvol.Renderer(**renderer_kwargs)
        r = self.renderer
        self.what = (("vkvol iso 0.5, first hit, 5 bisections + interpolation" if iso
                      else "vkvol DVR, Blinn-Phong, ERT 0.99")
                     + f", central gradients, workgroup {r.workgroup[0]}x{r.workgroup[1]}, precision {r.precision}"
                     + ("" if skip_empty else ", no empty-space skipping") + f", {r.ctx.device_name}")
        self.kwargs = dict(scene.render_kwargs)
        if not skip_empty:  # an older vkvol has no such argument; leave it out when on
            self.kwargs["skip_empty"] = False
        if iso:
            self.kwargs.update(mode="iso", iso=[Iso(0.5 * (scene.window[0] + scene.window[1]))])

    def frame(self, k: int) -> np.ndarray:
        return self.renderer.render(self.scene.volume, camera=self.scene.camera(k), **self.kwargs).rgba

    def close(self) -> None:
        self.renderer.close()


def _vtk():
    try:
        import vtk
        from vtk.util import numpy_support
    except ImportError as exc:
        raise Unavailable(f"VTK is not installed ({exc}); pip install vtk") from None
    return vtk, numpy_support


class VtkPeer:
    """VTK's CPU ray caster (vtkFixedPointVolumeRayCastMapper) or its OpenGL GPU ray caster
    (vtkOpenGLGPUVolumeRayCastMapper, on Mesa llvmpipe through EGL here), offscreen."""

    def __init__(self, scene: Scene, gpu: bool):
        vtk, nps = _vtk()
        self.name = "vtk-gpu" if gpu else "vtk-cpu"
        self.scene = scene
        self.vtk = vtk
        vol = scene.volume
        image = vtk.vtkImageData()
        image.SetDimensions(*vol.dims)
        image.SetSpacing(*vol.spacing)
        image.SetOrigin(*vol.origin)
        image.GetPointData().SetScalars(nps.numpy_to_vtk(np.ascontiguousarray(vol.data).ravel(), deep=True))
        lo, hi = scene.window
        color = vtk.vtkColorTransferFunction()
        for x, r, g, b in scene.tf.color_points:
            color.AddRGBPoint(lo + x * (hi - lo), r, g, b)
        opacity = vtk.vtkPiecewiseFunction()
        for x, a, mid, sharp in scene.tf.opacity_points:
            opacity.AddPoint(lo + x * (hi - lo), a, mid, sharp)
        prop = vtk.vtkVolumeProperty()
        prop.SetColor(color)
        prop.SetScalarOpacity(opacity)
        prop.SetInterpolationTypeToLinear()
        prop.ShadeOn()
        sh = scene.shading
        prop.SetAmbient(sh.ka)
        prop.SetDiffuse(sh.kd)
        prop.SetSpecular(sh.ks)
        prop.SetSpecularPower(sh.shininess)
        mapper = vtk.vtkOpenGLGPUVolumeRayCastMapper() if gpu else vtk.vtkFixedPointVolumeRayCastMapper()
        mapper.SetInputData(image)
        mapper.AutoAdjustSampleDistancesOff()
        mapper.SetSampleDistance(scene.step * min(vol.spacing))
        if not gpu:
            mapper.SetImageSampleDistance(1.0)
        volume = vtk.vtkVolume()
        volume.SetMapper(mapper)
        volume.SetProperty(prop)
        self.ren = vtk.vtkRenderer()
        self.ren.SetBackground(*scene.background)
        self.ren.AddVolume(volume)  # no lights added: VTK makes a headlight
        self.win = vtk.vtkRenderWindow()
        self.win.SetOffScreenRendering(1)
        self.win.SetSize(*scene.image)
        self.win.AddRenderer(self.ren)
        self.grab = vtk.vtkWindowToImageFilter()
        self.grab.SetInput(self.win)
        self.grab.SetInputBufferTypeToRGBA()
        self.grab.ReadFrontBufferOff()
        self.nps = nps
        self.win.Render()
        gl = self.win.ReportCapabilities()
        renderer = next((line.split(":", 1)[1].strip() for line in gl.splitlines()
                         if "OpenGL renderer string" in line), "unknown OpenGL")
        self.what = (f"VTK {vtk.vtkVersion.GetVTKVersion()} " +
                     (f"vtkOpenGLGPUVolumeRayCastMapper on {renderer} ({type(self.win).__name__})" if gpu else
                      f"vtkFixedPointVolumeRayCastMapper, {mapper.GetNumberOfThreads()} threads"))

    def frame(self, k: int) -> np.ndarray:
        cam = self.ren.GetActiveCamera()
        c = self.scene.camera(k)
        cam.SetPosition(*c.position)
        cam.SetFocalPoint(*c.target)
        cam.SetViewUp(*c.up)
        cam.SetViewAngle(c.fov)
        self.ren.ResetCameraClippingRange()
        self.win.Render()
        self.grab.Modified()
        self.grab.Update()
        out = self.grab.GetOutput()
        w, h, _ = out.GetDimensions()
        rgba = self.nps.vtk_to_numpy(out.GetPointData().GetScalars()).reshape(h, w, -1)
        return rgba[::-1]  # VTK's row 0 is the bottom

    def close(self) -> None:
        self.win.Finalize()


class PygfxPeer:
    """pygfx's iso-surface ray caster (VolumeIsoMaterial: first hit at 0.5-voxel steps, substep
    refinement, central-difference normal, Phong), offscreen through wgpu."""

    def __init__(self, scene: Scene):
        try:
            import pygfx as gfx
            from rendercanvas.offscreen import RenderCanvas
        except ImportError as exc:
            raise Unavailable(f"pygfx is not installed ({exc}); pip install pygfx rendercanvas") from None
        self.name = "pygfx-iso"
        self.scene = scene
        vol = scene.volume
        self.canvas = RenderCanvas(size=scene.image, pixel_ratio=1)
        # One ray per output pixel like the others: pygfx's default renders at twice the size
        # (pixel_ratio >= 2) and filters down, and adds a post-process anti-aliasing pass.
        self.renderer = gfx.renderers.WgpuRenderer(self.canvas, pixel_ratio=1, ppaa="none")
        self.gfx_scene = gfx.Scene()
        self.gfx_scene.add(gfx.Background.from_color(scene.background))
        lo, hi = scene.window
        data = vol.data.astype(np.float32)
        # pygfx's base step is clamp(sqrt(max dim) / 20, 0.1, 0.8) voxels; step_size scales it.
        base = float(np.clip(np.sqrt(max(vol.dims)) / 20.0, 0.1, 0.8))
        material = gfx.VolumeIsoMaterial(clim=(lo, hi), threshold=0.5 * (lo + hi), step_size=scene.step / base,
                                         shininess=scene.shading.shininess)
        self.gfx_scene.add(gfx.Volume(gfx.Geometry(grid=gfx.Texture(data, dim=3)), material))
        self.camera = gfx.PerspectiveCamera(FOV, scene.image[0] / scene.image[1])
        self.camera.world.reference_up = (0.0, 0.0, 1.0)
        self.gfx_scene.add(self.camera)
        self.camera.add(gfx.DirectionalLight())  # a headlight
        self.gfx_scene.add(gfx.AmbientLight())
        self.canvas.request_draw(lambda: self.renderer.render(self.gfx_scene, self.camera))
        info = self.renderer.device.adapter.info
        self.what = f"pygfx {gfx.__version__} VolumeIsoMaterial on {info['device']} ({info['backend_type']})"

    def frame(self, k: int) -> np.ndarray:
        c = self.scene.camera(k)
        self.camera.local.position = c.position
        self.camera.look_at(c.target)
        return np.asarray(self.canvas.draw())

    def close(self) -> None:
        self.canvas.close()


PEERS = {
    "vkvol": lambda scene, **vk: VkvolPeer(scene, **vk),
    "vtk-cpu": lambda scene, **vk: VtkPeer(scene, gpu=False),
    "vtk-gpu": lambda scene, **vk: VtkPeer(scene, gpu=True),
    "vkvol-iso": lambda scene, **vk: VkvolPeer(scene, iso=True, **vk),
    "pygfx-iso": lambda scene, **vk: PygfxPeer(scene),
}
# Each peer is compared with the vkvol variant that renders the same thing. (vkvol's iso mode
# draws crossings only, so it leaves out the faces where the box cuts the surface that pygfx's
# first-sample-above test draws.)
BASELINE = {"vtk-cpu": "vkvol", "vtk-gpu": "vkvol", "pygfx-iso": "vkvol-iso"}


def compare(scene: Scene, names, frames: int, warmup: int = 2, save: Path | None = None, **vkvol_kwargs) -> dict:
    """Render ``frames`` timed frames (after ``warmup``) of every peer in ``names``, interleaved.
    ``vkvol_kwargs`` (workgroup, precision, skip_empty) go to the vkvol peers. Returns
    {name: {"what", "seconds": [...]}} and prints a table with the ratios."""
    peers = {}
    for name in names:
        try:
            peers[name] = PEERS[name](scene, **vkvol_kwargs)
        except Unavailable as exc:
            print(f"{name}: not run: {exc}")
        except Exception as exc:  # a peer's own failure to start must not stop the others
            print(f"{name}: not run: {type(exc).__name__}: {exc}")
    results = {name: {"what": p.what, "seconds": []} for name, p in peers.items()}
    try:
        for k in range(warmup + frames):
            for name, peer in peers.items():
                t0 = time.perf_counter()
                image = peer.frame(k)
                dt = time.perf_counter() - t0
                if k >= warmup:
                    results[name]["seconds"].append(dt)
                if save is not None and k == warmup:
                    _save(save / f"{name}.png", image)
    finally:
        for peer in peers.values():
            peer.close()
    print(f"\n{scene.volume.name} {'x'.join(map(str, scene.volume.dims))}, {scene.image[0]}x{scene.image[1]}, "
          f"step {scene.step}, {frames} frames each (median / min seconds)")
    for name, r in results.items():
        med, best = float(np.median(r["seconds"])), float(np.min(r["seconds"]))
        base = BASELINE.get(name)
        ratio = ""
        if base in results:
            ratio = f"  {med / float(np.median(results[base]['seconds'])):5.2f}x {base}'s time"
        print(f"  {name:10s} {med:7.3f} / {best:7.3f}{ratio}   {r['what']}")
    return results


def _save(path: Path, image: np.ndarray) -> None:
    """Write a frame as PNG: vkvol's linear float RGBA as vkvol saves it, a peer's 8-bit display
    values unchanged (decoded from sRGB here, encoded again by the writer)."""
    from vkvol.imageio import write_image
    img = np.asarray(image)
    if img.dtype == np.uint8:
        c = img[..., :3].astype(np.float64) / 255.0
        lin = np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)
        img = np.concatenate([lin, np.ones(lin.shape[:2] + (1,))], axis=-1)
    path.parent.mkdir(parents=True, exist_ok=True)
    write_image(str(path), img.astype(np.float32))


def scaling(sizes, frames: int) -> None:
    """vkvol's frame time of the reference scene cast to uint16, for each volume size."""
    import resource
    print("size^3 uint16   first frame   frame median / min   samples      volume MiB   brick pass ms")
    with vkvol.Renderer() as r:
        for n in sizes:
            scene = reference_scene(n, np.uint16)
            t0 = time.perf_counter()
            r.render(scene.volume, camera=scene.camera(0), **scene.render_kwargs)
            first = time.perf_counter() - t0
            times = []
            for k in range(1, frames + 1):
                t0 = time.perf_counter()
                r.render(scene.volume, camera=scene.camera(k), **scene.render_kwargs)
                times.append(time.perf_counter() - t0)
            counters = r.render(scene.volume, camera=scene.camera(0), count=True, **scene.render_kwargs).counters
            mib = r.memory_bytes(scene.volume)["value"] / 2**20
            print(f"{n:6d}          {first:7.3f} s     {np.median(times):6.3f} / {min(times):6.3f} s   "
                  f"{counters['samples']:10d}   {mib:8.0f}     {r.precompute_ms(scene.volume).get('bricks', 0):8.0f}",
                  flush=True)
            r.release(scene.volume)
        rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
        print(f"peak resident memory of this process: {rss:.0f} MiB")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=8, help="timed frames per peer (default 8)")
    ap.add_argument("--only", default=",".join(PEERS), help=f"comma-separated subset of {','.join(PEERS)}")
    ap.add_argument("--save", type=Path, help="write each peer's first timed frame as PNG into this folder")
    ap.add_argument("--scaling", help="instead: vkvol alone over these volume sizes, e.g. 128,256,512")
    ap.add_argument("--workgroup", default=None, help="vkvol's workgroup WxH (default: the renderer's)")
    ap.add_argument("--precision", default=None, choices=("auto", "half"), help="vkvol's volume precision")
    ap.add_argument("--no-skip", action="store_true", help="vkvol without empty-space skipping")
    args = ap.parse_args(argv)
    vk = {}
    if args.workgroup:
        vk["workgroup"] = tuple(int(v) for v in args.workgroup.lower().split("x"))
    if args.precision:
        vk["precision"] = args.precision
    if args.no_skip:
        vk["skip_empty"] = False
    if args.scaling:
        scaling([int(s) for s in args.scaling.split(",")], args.frames)
        return 0
    names = [n.strip() for n in args.only.split(",") if n.strip()]
    unknown = [n for n in names if n not in PEERS]
    if unknown:
        ap.error(f"unknown peer(s) {', '.join(unknown)}; choose from {', '.join(PEERS)}")
    compare(reference_scene(), names, args.frames, save=args.save, **vk)
    return 0


if __name__ == "__main__":
    sys.exit(main())
