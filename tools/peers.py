#!/usr/bin/env python3
"""The reference scene of docs/performance.md, rendered by vkvol and by the peers installed here.

    python tools/peers.py                       # vkvol and every peer that runs, alternately
    python tools/peers.py --frames 10 --only vkvol,vtk-cpu --save /tmp/peers
    python tools/peers.py --frames 2 --size 64 --image 64 --json /tmp/peers.json   # a quick check
    python tools/peers.py --scaling 128,256,384,512   # vkvol time vs volume size (uint16)

``reference_scene`` is the scene every timing in docs/performance.md uses (the bench can import
it). A frame is timed from the render call to the pixels in host memory, and each frame turns the
camera AZIMUTH_STEP degrees further. Peers are optional (``pip install 'vkvol[peers]'``): a peer
that cannot run says why and is left out. Frames of all peers are interleaved, so a busy machine
slows them alike; the ratios compare medians.

A ratio is printed only for a peer shown to have done the same work once per frame: each peer
counts its renders (VTK: the render window's StartEvent; pygfx and vkvol: calls of the
renderer's ``render``) and every timed frame must hold exactly one, and each peer's frames must
resemble vkvol's frames of the same cameras (SSIM >= SSIM_MIN and RMSE <= RMSE_MAX of the grey
images). Otherwise the peer is reported invalid, with the reason. The exit status is 1 when a
peer is invalid.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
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
# A peer's frames pass as "the same scene" as its baseline's when their grey images have
# SSIM >= SSIM_MIN and RMSE <= RMSE_MAX in every timed frame. Measured on the reference scene,
# 64^3 at 64x64 up to 256^3 at 512x512: VTK's mappers give SSIM 0.86-0.96 and RMSE 0.03-0.07
# against vkvol's DVR, pygfx iso 0.76-0.86 and 0.09-0.14 against vkvol's iso (its Phong light is
# its own); a black frame gives SSIM 0.56-0.68 and RMSE 0.27-0.30, a frame upside down (VTK's rows
# left unflipped) SSIM <= 0.56 and RMSE >= 0.28. A camera 10 degrees off still passes: the check
# is for a wrong or missing scene, not a few degrees of azimuth.
SSIM_MIN = 0.70
RMSE_MAX = 0.20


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
    extent: float | None = None  # the camera distance's measure; None: the volume's own extent

    @property
    def center(self) -> np.ndarray:
        return 0.5 * (self.volume.world_min + self.volume.world_max)

    @property
    def camera_extent(self) -> float:
        if self.extent is not None:
            return self.extent
        return float(np.max(self.volume.world_max - self.volume.world_min))

    def eye(self, k: int = 0) -> np.ndarray:
        """Camera position of frame ``k``: the azimuth turns by AZIMUTH_STEP degrees a frame.
        The distance scales with the volume so that other sizes fill the image alike."""
        az, el = np.radians(AZIMUTH0 + AZIMUTH_STEP * k), np.radians(ELEVATION)
        d = np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
        return self.center + DISTANCE * self.camera_extent / (SIZE - 1) * d

    def closed(self) -> "Scene":
        """The scene with a one-voxel shell at the window's low end around the field, cameras
        unchanged: the iso peers' scene. pygfx's iso test (first sample above the threshold) also
        draws the faces where the box cuts the surface and vkvol's (a crossing) does not, so on the
        open field their frames differ by those faces (SSIM below a black frame's); inside the
        shell every surface is a crossing and both draw the same one."""
        v = self.volume
        data = np.pad(v.data, 1, constant_values=self.window[0])
        origin = tuple(np.asarray(v.origin) - np.asarray(v.spacing))
        vol = vkvol.Volume(data, spacing=v.spacing, origin=origin, name=f"{v.name} in a 1-voxel shell")
        return dataclasses.replace(self, volume=vol, extent=self.camera_extent)

    def camera(self, k: int = 0) -> Camera:
        return Camera(position=tuple(self.eye(k)), target=tuple(self.center), up=(0.0, 0.0, 1.0), fov=FOV)

    @property
    def render_kwargs(self) -> dict:
        """Keyword arguments of ``Renderer.render`` other than the volume and the camera."""
        return dict(tf=self.tf, size=self.image, mode="dvr", step=self.step, gradient="central",
                    shading=self.shading, lights=[Light.headlight()], value_range=self.window, jitter=False,
                    background=self.background)


def reference_scene(size: int = SIZE, dtype=np.float32, image: tuple = IMAGE) -> Scene:
    """Marschner-Lobb ``size``^3 (spacing 1, origin 0), TF preset ``iso-like``, 512x512.

    ``dtype`` other than float32 casts the field to that integer type over its full range
    (the scaling tests of docs/performance.md use uint16); the window then spans that range.
    ``image`` is (width, height).
    """
    vol = vkvol.phantom("marschner-lobb", size)
    tf = TransferFunction.preset("iso-like")
    if np.dtype(dtype) == np.float32:
        return Scene(volume=vol, tf=tf, image=tuple(image))
    hi = np.iinfo(dtype).max
    data = np.clip(np.rint(vol.data * hi), 0, hi).astype(dtype)
    vol = vkvol.Volume(data, name=f"marschner-lobb-{np.dtype(dtype).name}")
    return Scene(volume=vol, tf=tf, window=(0.0, float(hi)), image=tuple(image))


# --------------------------------------------------------------------------------------------
# Peers: each renders the scene's frame k and returns the frame as (h, w, >=3) uint8 or float,
# row 0 at the top, and counts in ``renders`` every render its renderer starts.
# --------------------------------------------------------------------------------------------


class Unavailable(Exception):
    """The peer cannot run here; the message says why."""


class RenderCount:
    """Renders started since the last ``take``; ``hit`` is the hook a peer's renderer calls."""

    def __init__(self):
        self.n = 0

    def hit(self, *_args) -> None:
        self.n += 1

    def take(self) -> int:
        n, self.n = self.n, 0
        return n


def count_calls(obj, method: str, count: RenderCount) -> None:
    """Make every call of ``obj.method`` (this instance only) hit ``count`` first."""
    original = getattr(obj, method)

    def counted(*args, **kwargs):
        count.hit()
        return original(*args, **kwargs)

    setattr(obj, method, counted)


class VkvolPeer:
    """vkvol itself: the reference DVR scene, or (``iso``) its iso surface at 0.5 like pygfx's."""

    def __init__(self, scene: Scene, iso: bool = False, skip_empty: bool = True, **renderer_kwargs):
        self.name = "vkvol-iso" if iso else "vkvol"
        self.scene = scene
        self.renderer = vkvol.Renderer(**renderer_kwargs)
        self.renders = RenderCount()
        count_calls(self.renderer, "render", self.renders)
        r = self.renderer
        self.what = (("vkvol iso 0.5, first hit, 5 bisections + interpolation" if iso
                      else "vkvol DVR, Blinn-Phong, ERT 0.99")
                     + f", central gradients, workgroup {r.workgroup[0]}x{r.workgroup[1]}, precision {r.precision}"
                     + ("" if skip_empty else ", no empty-space skipping")
                     + f", {r.ctx.device_name}, {r.ctx.driver_info or 'driver unknown'}"
                     + (", field in a 1-voxel shell" if scene.extent is not None else ""))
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
        self.vtk, self.nps = vtk, nps
        mapper = vtk.vtkOpenGLGPUVolumeRayCastMapper() if gpu else vtk.vtkFixedPointVolumeRayCastMapper()
        mapper.SetInputData(_vtk_image(vtk, nps, scene.volume))
        mapper.AutoAdjustSampleDistancesOff()
        mapper.SetSampleDistance(scene.step * min(scene.volume.spacing))
        if not gpu:
            mapper.SetImageSampleDistance(1.0)
        volume = vtk.vtkVolume()
        volume.SetMapper(mapper)
        volume.SetProperty(_vtk_property(vtk, scene))
        self.ren = vtk.vtkRenderer()
        self.ren.SetBackground(*scene.background)
        self.ren.AddVolume(volume)  # no lights added: VTK makes a headlight
        self.win = vtk.vtkRenderWindow()
        self.win.SetOffScreenRendering(1)
        self.win.SetSize(*scene.image)
        self.win.AddRenderer(self.ren)
        self.pixels = vtk.vtkUnsignedCharArray()
        self.win.Render()
        gl = self.win.ReportCapabilities()
        renderer = next((line.split(":", 1)[1].strip() for line in gl.splitlines()
                         if "OpenGL renderer string" in line), None)
        if renderer is None:  # VTK logs its failed EGL/OSMesa tries and goes on without a context
            raise Unavailable("VTK got no OpenGL context (offscreen EGL needs Debian's libegl1 "
                              "libegl-mesa0 libgl1-mesa-dri)")
        # Every window render fires StartEvent once; a second render inside a frame (such as
        # vtkWindowToImageFilter's re-render) shows as a count of 2.
        self.renders = RenderCount()
        self.win.AddObserver("StartEvent", self.renders.hit)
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
        # The pixels straight from the window: vtkWindowToImageFilter would render it again
        # on Update() unless ShouldRerenderOff(). Offscreen, VTK draws into its own framebuffer,
        # whose back buffer still holds the frame after Render() swapped.
        w, h = self.win.GetSize()
        self.win.GetRGBACharPixelData(0, 0, w - 1, h - 1, 0, self.pixels)
        rgba = self.nps.vtk_to_numpy(self.pixels).reshape(h, w, 4)
        return rgba[::-1]  # VTK's row 0 is the bottom

    def close(self) -> None:
        self.win.Finalize()


def _vtk_image(vtk, nps, vol: vkvol.Volume):
    """The volume as vtkImageData (VTK's x-fastest order is the C order of data[z, y, x])."""
    image = vtk.vtkImageData()
    image.SetDimensions(*vol.dims)
    image.SetSpacing(*vol.spacing)
    image.SetOrigin(*vol.origin)
    image.GetPointData().SetScalars(nps.numpy_to_vtk(np.ascontiguousarray(vol.data).ravel(), deep=True))
    return image


def _vtk_property(vtk, scene: Scene):
    """The scene's TF (mapped onto its window) and Blinn-Phong shading as a vtkVolumeProperty."""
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
    return prop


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
        # Counted at the renderer, so a draw from any path (the canvas's callback, a scheduler)
        # shows; canvas.draw() below calls the callback once.
        self.renders = RenderCount()
        count_calls(self.renderer, "render", self.renders)
        self.canvas.request_draw(lambda: self.renderer.render(self.gfx_scene, self.camera))
        info = self.renderer.device.adapter.info
        self.what = (f"pygfx {gfx.__version__} VolumeIsoMaterial on {info['device']} ({info['backend_type']})"
                     + (", field in a 1-voxel shell" if scene.extent is not None else ""))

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
# The iso pair renders Scene.closed(): the field inside a shell, where both draw the same surfaces.
ISO_PEERS = ("vkvol-iso", "pygfx-iso")
# Each peer is timed and its frames compared against the vkvol variant that renders the same thing.
BASELINE = {"vtk-cpu": "vkvol", "vtk-gpu": "vkvol", "pygfx-iso": "vkvol-iso"}


def start_peers(scene: Scene, names, **vkvol_kwargs) -> dict:
    """The peers of ``names`` that start here, by name; each one that cannot says why."""
    iso_scene = scene.closed() if any(n in ISO_PEERS for n in names) else None
    peers = {}
    for name in names:
        try:
            peers[name] = PEERS[name](iso_scene if name in ISO_PEERS else scene, **vkvol_kwargs)
        except Unavailable as exc:
            print(f"{name}: not run: {exc}")
        except Exception as exc:  # a peer's own failure to start must not stop the others
            print(f"{name}: not run: {type(exc).__name__}: {exc}")
    return peers


def run_frames(peers: dict, frames: int, warmup: int = 2, save: Path | None = None) -> dict:
    """Time ``frames`` frames (after ``warmup``) of every peer, interleaved. Returns per peer
    {"what", "seconds", "renders" (renders counted in each timed frame), "grey" (its frames)}."""
    results = {name: {"what": p.what, "seconds": [], "renders": [], "grey": []} for name, p in peers.items()}
    for k in range(warmup + frames):
        for name, peer in peers.items():
            peer.renders.take()  # drop what set-up or the frame before rendered
            t0 = time.perf_counter()
            image = peer.frame(k)
            dt = time.perf_counter() - t0
            renders = peer.renders.take()
            if k >= warmup:
                r = results[name]
                r["seconds"].append(dt)
                r["renders"].append(renders)
                r["grey"].append(grey(image))
            if save is not None and k == warmup:
                _save(save / f"{name}.png", image)
    return results


def grey(image) -> np.ndarray:
    """Rec. 709 luma of a frame's RGB as the renderer stored it, in [0, 1]: 8-bit values / 255
    (VTK stores its colours unencoded, pygfx sRGB-encoded), vkvol's linear floats clipped. No
    decoding: pygfx's encoding and its own Phong light then count as unlikeness, within SSIM_MIN."""
    img = np.asarray(image)
    rgb = img[..., :3].astype(np.float64)
    if img.dtype == np.uint8:
        rgb /= 255.0
    return np.clip(rgb, 0.0, 1.0) @ np.array([0.2126, 0.7152, 0.0722])


def _box_mean(x: np.ndarray, r: int) -> np.ndarray:
    """Mean over the (2r+1)^2 window around each pixel, edges replicated (summed-area table)."""
    k = 2 * r + 1
    c = np.pad(np.pad(x, r, mode="edge"), ((1, 0), (1, 0))).cumsum(0).cumsum(1)
    return (c[k:, k:] - c[:-k, k:] - c[k:, :-k] + c[:-k, :-k]) / (k * k)


def ssim(a: np.ndarray, b: np.ndarray, r: int = 3) -> float:
    """Mean SSIM (Wang et al. 2004) of two grey images in [0, 1] over 7x7 uniform windows, the
    constants K1 = 0.01, K2 = 0.03 (scikit-image's structural_similarity with gaussian off)."""
    c1, c2 = 0.01 ** 2, 0.03 ** 2
    ma, mb = _box_mean(a, r), _box_mean(b, r)
    va, vb = _box_mean(a * a, r) - ma * ma, _box_mean(b * b, r) - mb * mb
    cov = _box_mean(a * b, r) - ma * mb
    s = (2 * ma * mb + c1) * (2 * cov + c2) / ((ma * ma + mb * mb + c1) * (va + vb + c2))
    return float(s.mean())


def rmse(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.sqrt(np.mean((a - b) ** 2)))


def judge(results: dict) -> None:
    """Add to each peer's result its status (``valid``, ``invalid`` or ``unchecked``), the
    problems found, its worst frame's SSIM and RMSE against its baseline, and its ratio (median
    time over the baseline's), which is None unless both it and its baseline are valid."""
    for name, r in results.items():
        r["problems"] = []
        if any(n != 1 for n in r["renders"]):
            r["problems"].append(f"renders per timed frame {r['renders']}, not 1 each")
        base = BASELINE.get(name)
        r["baseline"], r["ssim"], r["rmse"] = base, None, None
        if base in results:
            pairs = list(zip(r["grey"], results[base]["grey"]))
            r["ssim"] = min(ssim(a, b) for a, b in pairs)
            r["rmse"] = max(rmse(a, b) for a, b in pairs)
            if r["ssim"] < SSIM_MIN or r["rmse"] > RMSE_MAX:
                r["problems"].append(f"frames unlike {base}'s (SSIM {r['ssim']:.3f}, RMSE {r['rmse']:.3f}; "
                                     f"same scene needs SSIM >= {SSIM_MIN}, RMSE <= {RMSE_MAX})")
        r["status"] = "invalid" if r["problems"] else "valid"
        if base is not None and base not in results and not r["problems"]:
            r["status"] = "unchecked"
            r["problems"].append(f"frames not compared: {base} was not run")
    for name, r in results.items():
        base = results.get(r["baseline"])
        r["ratio"] = None
        if r["status"] == "valid" and base is not None and base["status"] == "valid":
            r["ratio"] = float(np.median(r["seconds"])) / float(np.median(base["seconds"]))


def print_table(scene: Scene, results: dict, frames: int) -> None:
    print(f"\n{scene.volume.name} {'x'.join(map(str, scene.volume.dims))}, {scene.image[0]}x{scene.image[1]}, "
          f"step {scene.step}, {frames} frames each; renders counted per timed frame; SSIM (min) and RMSE "
          f"(max) of the grey frames against the baseline's, same scene at SSIM >= {SSIM_MIN}, RMSE <= {RMSE_MAX}")
    print(f"  {'peer':10s} {'median':>7s} / {'min s':>7s}  renders  {'SSIM':>5s}  {'RMSE':>5s}  ratio")
    for name, r in results.items():
        med, best = float(np.median(r["seconds"])), float(np.min(r["seconds"]))
        counts = ",".join(map(str, sorted(set(r["renders"]))))
        sim = (f"{r['ssim']:5.3f}  {r['rmse']:5.3f}" if r["ssim"] is not None else f"{'-':>5s}  {'-':>5s}")
        if r["ratio"] is not None:
            verdict = f"{r['ratio']:5.2f}x {r['baseline']}'s time"
        elif r["status"] != "valid":
            verdict = f"{r['status'].upper()}: {'; '.join(r['problems'])}"
        else:
            verdict = "-" if r["baseline"] is None else f"no ratio: {r['baseline']} is not valid"
        print(f"  {name:10s} {med:7.3f} / {best:7.3f}  {counts:>7s}  {sim}  {verdict}")
    for name, r in results.items():
        print(f"  {name:10s} {r['what']}")


def report(scene: Scene, results: dict, frames: int, warmup: int) -> dict:
    """The run as JSON-ready data: scene, thresholds and each peer's numbers (frames left out)."""
    keep = ("what", "status", "problems", "seconds", "renders", "baseline", "ssim", "rmse", "ratio")
    return {"scene": {"volume": scene.volume.name, "dims": list(scene.volume.dims), "image": list(scene.image),
                      "step": scene.step, "frames": frames, "warmup": warmup},
            "same_scene": {"ssim_min": SSIM_MIN, "rmse_max": RMSE_MAX},
            "peers": {name: {k: r[k] for k in keep} for name, r in results.items()}}


def compare(scene: Scene, names, frames: int, warmup: int = 2, save: Path | None = None,
            json_path: Path | None = None, **vkvol_kwargs) -> dict:
    """Render ``frames`` timed frames (after ``warmup``) of every peer in ``names``, interleaved,
    check that each rendered once a frame and drew the scene its baseline drew, and print a
    table (the ratios only for valid peers). ``vkvol_kwargs`` (workgroup, precision, skip_empty)
    go to the vkvol peers. Returns the peers' results (see ``run_frames`` and ``judge``)."""
    peers = start_peers(scene, names, **vkvol_kwargs)
    try:
        results = run_frames(peers, frames, warmup, save)
    finally:
        for peer in peers.values():
            peer.close()
    judge(results)
    print_table(scene, results, frames)
    if json_path is not None:
        from vkvol.util.atomic import write_text
        write_text(json_path, json.dumps(report(scene, results, frames, warmup), indent=1) + "\n", "peer report")
    return results


def _save(path: Path, image: np.ndarray) -> None:
    """Write a frame as PNG: vkvol's linear float RGBA as vkvol saves it, a peer's 8-bit display
    values unchanged (decoded from sRGB here, encoded again by the writer)."""
    from vkvol.util.imageio import write_image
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


def _ints(text: str, sep: str, what: str, form: str, ap, counts=None) -> tuple:
    """``text`` split at ``sep`` as positive ints (as many as one of ``counts``, if given), or
    one argparse error line: ``what`` must be ``form``."""
    try:
        values = tuple(int(v) for v in text.lower().split(sep))
    except ValueError:
        values = ()
    if not values or min(values) < 1 or (counts is not None and len(values) not in counts):
        ap.error(f"{what} must be {form} with positive integers, got {text!r}")
    return values


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=8, help="timed frames per peer (default 8)")
    ap.add_argument("--warmup", type=int, default=2, help="untimed frames per peer first (default 2)")
    ap.add_argument("--only", default=",".join(PEERS), help=f"comma-separated subset of {','.join(PEERS)}")
    ap.add_argument("--size", type=int, default=SIZE, help=f"the field's edge in voxels (default {SIZE})")
    ap.add_argument("--image", default="x".join(map(str, IMAGE)),
                    help=f"image WxH, or N for NxN (default {IMAGE[0]}x{IMAGE[1]})")
    ap.add_argument("--save", type=Path, help="write each peer's first timed frame as PNG into this folder")
    ap.add_argument("--json", type=Path, help="also write the results (times, render counts, SSIM, RMSE) here")
    ap.add_argument("--scaling", help="instead: vkvol alone over these volume sizes, e.g. 128,256,512")
    ap.add_argument("--workgroup", default=None, help="vkvol's workgroup WxH (default: the renderer's)")
    ap.add_argument("--precision", default=None, choices=("auto", "half"), help="vkvol's volume precision")
    ap.add_argument("--no-skip", action="store_true", help="vkvol without empty-space skipping")
    args = ap.parse_args(argv)
    if args.frames < 1 or args.warmup < 0:
        ap.error(f"--frames must be >= 1 and --warmup >= 0, got {args.frames} and {args.warmup}")
    if args.size < 8:
        ap.error(f"--size must be at least 8 voxels, got {args.size}")
    image = _ints(args.image, "x", "--image", "WxH or N", ap, counts=(1, 2))
    vk = {}
    if args.workgroup:
        vk["workgroup"] = _ints(args.workgroup, "x", "--workgroup", "WxH", ap, counts=(2,))
    if args.precision:
        vk["precision"] = args.precision
    if args.no_skip:
        vk["skip_empty"] = False
    if args.scaling:
        scaling(_ints(args.scaling, ",", "--scaling", "sizes like 128,256", ap), args.frames)
        return 0
    names = [n.strip() for n in args.only.split(",") if n.strip()]
    unknown = [n for n in names if n not in PEERS]
    if unknown or not names:
        ap.error(f"unknown peer(s) {', '.join(unknown) or '(none given)'}; choose from {', '.join(PEERS)}")
    scene = reference_scene(args.size, image=(image[0], image[-1]))
    results = compare(scene, names, args.frames, warmup=args.warmup, save=args.save, json_path=args.json, **vk)
    # An invalid peer means the run proves nothing about it: a script must not read it as a pass.
    return 1 if any(r["status"] == "invalid" for r in results.values()) else 0


if __name__ == "__main__":
    sys.exit(main())
