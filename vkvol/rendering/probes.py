"""Measurements of the device and of the ray caster's estimators: the gradient oracle (the
ray caster's gradient at world points) and the trilinear-fetch throughput probe."""

from __future__ import annotations

import numpy as np

from ..classify.classification import Classification
from ..contract import layout, modes
from ..errors import VkvolError
from ..frame.facts import Pass
from ..frame.pack import fill_volume
from .resident import BrickSet

# Formats the fetch probe measures: every format a volume or a precomputed gradient is stored in.
PROBE_FORMATS = ("r8", "r16", "r16f", "r32f", "rgba8", "rgba16f")


class Probes:
    """The oracle and the probe on one :class:`~vkvol.rendering.device.Device`, through the
    renderer's resident volumes, classification passes and dummies."""

    def __init__(self, device, programs, resident, executors, outputs):
        self.device, self.programs, self.resident = device, programs, resident
        self.executors, self.outputs = executors, outputs

    def sample_gradients(self, volume, points, gradient: str = "central", *, h: float = 1.0,
                         value_range=None, tf=None, gradient_of: str = "value") -> tuple[np.ndarray, np.ndarray]:
        """:meth:`vkvol.Renderer.sample_gradients` (the caller holds the renderer's lock)."""
        d, ex = self.device, self.executors
        g = modes.gradient(gradient)
        if g.enum == layout.GradientMode.NONE:
            raise VkvolError("gradient mode none estimates no gradient")
        if str(gradient_of) not in modes.GRADIENT_OF:
            raise VkvolError(f"gradient-of must be value or opacity, got {gradient_of!r}")
        cls = Classification(tf=tf, value_range=value_range)
        pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        gv = self.resident.upload(volume)
        if isinstance(gv, BrickSet):
            raise VkvolError("the gradient oracle samples volumes of one 3D image; this one is bricked")
        lo, hi = cls.window(gv.facts.value_range)
        a = 1.0 / (hi - lo)
        rows = np.zeros((layout.TF_ROWS, layout.TF_WIDTH, 4), np.float32)
        rows[0], rows[1, :, 0] = cls.tf_table(layout.TF_WIDTH), 1.0
        ex.run_tf(Pass("tf", args={"rows": rows}), gv)
        p = layout.ORACLE_PARAMS.zeros()
        fill_volume(p["volume"], gv.facts, lo, a)
        p["gradient"]["h"] = h
        p["gradient"]["stored_to_u"] = p["volume"]["stored_scale"]
        p["count"] = len(pts)
        idx = np.zeros((len(pts), 4), np.float32)
        idx[:, :3] = (pts - np.asarray(gv.facts.origin)) / np.asarray(gv.facts.spacing)
        grad_img = (ex.gradient_image(gv, g.precomputed_format) if g.precomputed_format
                    else self.outputs.dummy3d)
        program = self.programs.helper_program("oracle", layout.GRADIENT_ORACLE, "gradient_probe.spv")
        constants = {layout.spec_id("GRADIENT_MODE"): int(g.enum),
                     layout.spec_id("GRADIENT_OF"): int(modes.GRADIENT_OF[str(gradient_of)])}
        got = d.gpu.run_once(d.submitter, program, constants, {
            "GO_PARAMS": p.tobytes(), "GO_VOLUME": (gv.image, d.sampler), "GO_GRADIENT": (grad_img, d.sampler),
            "GO_TF": (ex.tf_image, d.sampler), "GO_POINTS": idx, "GO_RESULTS": np.zeros_like(idx)},
            ((len(pts) + 63) // 64, 1, 1), read=["GO_RESULTS"])
        out = got["GO_RESULTS"].astype(np.float64)
        grad = out[:, :3]
        if not (g.precomputed_format and not g.magnitude) and gradient_of == "value":  # unit directions stay
            grad = grad / (min(gv.facts.spacing) * a)  # u per min-spacing length -> data value per world unit
        return grad, out[:, 3]

    def fetch_probe(self, fmt: str = "r32f", size: int = 128, grid: tuple[int, int] = (256, 256),
                    fetches: int = 256, repeat: int = 3) -> dict:
        """:meth:`vkvol.Renderer.fetch_probe` (the caller holds the renderer's lock)."""
        d = self.device
        gpu = d.gpu
        if fmt not in PROBE_FORMATS:
            raise VkvolError(f"probe format must be one of {', '.join(PROBE_FORMATS)}, got {fmt!r}")
        program = self.programs.helper_program("probe", layout.PROBE, "fetch_probe.spv")
        img = gpu.Image(d.ctx, (size, size, size), fmt, gpu.SAMPLED, view="3d")
        try:
            dtype = img.channel_dtype
            rng = np.random.default_rng(1)
            data = rng.random((size, size, size) + ((img.channels,) if img.channels > 1 else ()))
            data = (data * np.iinfo(dtype).max).astype(dtype) if dtype in (np.uint8, np.uint16) else data.astype(dtype)
            img.upload(d.submitter, [data])
            params = layout.PROBE_PARAMS.zeros()
            params["dims"][:] = (size, size, size, fetches)
            params["frame"][:2] = grid
            constants = {layout.spec_id("LOCAL_SIZE_X"): d.workgroup[0],
                         layout.spec_id("LOCAL_SIZE_Y"): d.workgroup[1]}
            groups = (-(-grid[0] // d.workgroup[0]), -(-grid[1] // d.workgroup[1]), 1)
            bindings = {"PR_PARAMS": params.tobytes(), "PR_VOLUME": (img, d.sampler),
                        "PR_OUT": np.zeros(grid[0] * grid[1], np.float32)}
            times = []
            for _ in range(repeat + 1):  # the first run includes the driver's shader compilation
                gpu.run_once(d.submitter, program, constants, bindings, groups, timestamps=d.timestamps)
                t = d.timestamps.read_ns()
                times.append((t[1] - t[0]) / 1e9)
        finally:
            img.destroy()
        best = min(times[1:])
        total = grid[0] * grid[1] * fetches
        return {"format": fmt, "volume_size": size, "fetches": total, "seconds": best,
                "fetches_per_second": total / best if best > 0 else float("nan")}
