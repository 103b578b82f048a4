"""The passes of a frame that light the volume: light volumes (one per shadowed light, and
environment occlusion's stack), environment cube maps and the path tracer's sampling table,
and the path tracer's majorants per brick."""

from __future__ import annotations

import weakref

import numpy as np

from ..contract import layout
from ..frame.facts import Pass
from ..lighting.envmap import reflection_mips
from ..lighting.envsample import sampling_table
from ..lighting.irradiance import irradiance_cube
from ..lighting.majorants import brick_majorants
from ..scene.settings import Environment


class LightExecutors:
    """The lighting passes on one :class:`~vkvol.rendering.device.Device`, and what they keep while
    their inputs hold. ``tf_images`` is the part whose ``tf_image`` the light sweeps read
    (:class:`~vkvol.rendering.executors.Executors`)."""

    def __init__(self, device, programs, tf_images):
        gpu, ctx = device.gpu, device.ctx
        self.device, self.programs, self.tf_images = device, programs, tf_images
        self._envs: dict[tuple, tuple] = {}    # (id(cube), irradiance) -> (cube ref, irradiance img, reflection img)
        # The path tracer's environment sampling table (vkvol/lighting/envsample.py): (cube ref, buffer).
        self._env_cdf: tuple | None = None
        # Light volumes by slot (one per shadowed light): (key, image), remade only when the
        # volume, the light's direction, the TF, the iso set or the resolution change.
        self._light_volumes: dict[int, tuple] = {}
        self.light_volume_sweeps = 0  # light volumes swept so far (tests check the caching)
        self._env_light_volumes: tuple | None = None  # (key, image): environment occlusion's stacked light volumes
        # The path tracer's majorant per brick (bound at BRICKS), remade when the volume, TF or window change.
        self.majorants = gpu.Buffer(ctx, 16, gpu.buffer_usage("storage"), location="device")
        self._majorants_key = None

    def executors(self) -> dict:
        return {"env": self.run_env, "light_volume": self.run_light_volume,
                "env_light_volumes": self.run_env_light_volumes, "majorants": self.run_majorants}

    def run_light_volume(self, p: Pass, gv) -> dict:
        """Sweep light volume ``slot`` for one directional light (kept while its inputs hold)."""
        d = self.device
        a, gpu = p.args, d.gpu
        name = f"light_volume{a['slot']}"
        key = (gv.image.uid, a["key"])
        held = self._light_volumes.get(a["slot"])
        if held is not None and held[0] == key:
            return {name: held[1]}
        if held is not None:
            self._light_volumes.pop(a["slot"])
            if tuple(held[1].extent) != a["grid"]:
                held[1].destroy()
                held = None
        img = held[1] if held is not None else gpu.Image(d.ctx, a["grid"], "r32f", gpu.STORAGE_SAMPLED, view="3d")
        program = self.programs.helper_program("light_volume", layout.LIGHT_SWEEP, "light_volume.spv",
                                               dispatch_base=True)
        try:
            gpu.run_once(d.submitter, program, a["constants"], {
                "LS_PARAMS": a["params"], "LS_VOLUME": (gv.image, d.sampler),
                "LS_TF": (self.tf_images.tf_image, d.sampler),
                "LS_OUT": (img,)}, a["groups"], target=img, slices=a["slices"], timestamps=d.timestamps)
        except Exception:
            img.destroy()
            raise
        t = d.timestamps.read_ns()
        self.last_light_volume_ms = (t[1] - t[0]) / 1e6
        self.light_volume_sweeps += 1
        self._light_volumes[a["slot"]] = (key, img)
        return {name: img}

    def run_majorants(self, p: Pass, gv) -> dict:
        """Fill the path tracer's majorant-per-brick buffer (vkvol/lighting/majorants.py)."""
        gpu = self.device.gpu
        a = p.args
        key = (gv.image.uid, a["u_scale"], a["u_offset"], a["alpha"].tobytes(), a["max_opacity"])
        if key == self._majorants_key:
            return {"majorants": self.majorants}
        values = brick_majorants(gv.brick_ranges, a["u_scale"], a["u_offset"], a["alpha"], a["max_opacity"])
        self._majorants_key = None  # until the buffer holds this key's values
        if self.majorants.size < values.nbytes:  # the new buffer first: never a destroyed one bound
            buf = gpu.Buffer(self.device.ctx, values.nbytes, gpu.buffer_usage("storage"), location="device")
            self.majorants.destroy()
            self.majorants = buf
        self.majorants.upload(self.device.submitter, values.tobytes())
        self._majorants_key = key
        return {"majorants": self.majorants}

    def run_env_light_volumes(self, p: Pass, gv) -> dict:
        """Sweep environment occlusion's light volumes, one per direction, into one image stacked
        along z (kept while the volume, the TF, the iso set, the directions and the grid hold)."""
        d = self.device
        a, gpu = p.args, d.gpu
        key = (gv.image.uid, a["key"])
        held = self._env_light_volumes
        if held is not None and held[0] == key:
            return {"env_light_volumes": held[1]}
        self._env_light_volumes = None
        img = held[1] if held is not None and tuple(held[1].extent) == a["grid"] else None
        if held is not None and img is None:
            held[1].destroy()
        if img is None:
            img = gpu.Image(d.ctx, a["grid"], "r32f", gpu.STORAGE_SAMPLED, view="3d")
        program = self.programs.helper_program("light_volume", layout.LIGHT_SWEEP, "light_volume.spv",
                                               dispatch_base=True)
        total = 0.0
        try:
            for w in a["sweeps"]:
                gpu.run_once(d.submitter, program, w["constants"], {
                    "LS_PARAMS": w["params"], "LS_VOLUME": (gv.image, d.sampler),
                    "LS_TF": (self.tf_images.tf_image, d.sampler), "LS_OUT": (img,)},
                    w["groups"], target=img, slices=w["slices"], timestamps=d.timestamps)
                t = d.timestamps.read_ns()
                total += (t[1] - t[0]) / 1e6
        except Exception:
            img.destroy()
            raise
        self.last_env_light_volumes_ms = total
        self.light_volume_sweeps += len(a["sweeps"])
        self._env_light_volumes = (key, img)
        return {"env_light_volumes": img}

    def run_env(self, p: Pass, gv) -> dict:
        out = {"env": self._env_images(p.args["env"])}
        if p.args.get("sampling"):
            out["env_cdf"] = self._env_table(p.args["env"])
        return out

    def _env_table(self, env: Environment):
        """The ENV_CDF buffer of ``env``'s cube (made once per cube): the same texels the
        reflection cube's level 0 holds."""
        cur = self._env_cdf
        if cur is not None and cur[0]() is env.cube:
            return cur[1]
        gpu = self.device.gpu
        table = sampling_table(env.cube)
        buf = gpu.Buffer(self.device.ctx, table.nbytes, gpu.buffer_usage("storage"), location="device")
        try:
            buf.upload(self.device.submitter, table.tobytes())
        except BaseException:
            buf.destroy()
            raise
        self._env_cdf = None
        if cur is not None:
            cur[1].destroy()
        self._env_cdf = (weakref.ref(env.cube), buf)
        return buf

    def _env_images(self, env: Environment):
        key = (id(env.cube), env.irradiance)
        cur = self._envs.get(key)
        if cur is not None and cur[0]() is env.cube:
            return cur[1:]
        gpu, ctx, submitter = self.device.gpu, self.device.ctx, self.device.submitter
        for old in self._envs.values():
            old[1].destroy()
            old[2].destroy()
        self._envs.clear()
        irr = irradiance_cube(env.cube, size=32, method=env.irradiance)
        mips = reflection_mips(env.cube)
        n = env.cube.faces.shape[1]

        def rgba(faces):
            return np.concatenate([faces, np.ones(faces.shape[:-1] + (1,), faces.dtype)], axis=-1)

        irr_img = gpu.Image(ctx, (32, 32, 1), "rgba32f", gpu.SAMPLED, view="cube")
        refl_img = None
        try:
            irr_img.upload(submitter, [rgba(irr.faces)])
            refl_img = gpu.Image(ctx, (n, n, 1), "rgba32f", gpu.SAMPLED, view="cube", mips=len(mips))
            refl_img.upload(submitter, [rgba(m.faces) for m in mips])
        except BaseException:
            irr_img.destroy()
            if refl_img is not None:
                refl_img.destroy()
            raise
        self._envs[key] = (weakref.ref(env.cube), irr_img, refl_img)
        return irr_img, refl_img
