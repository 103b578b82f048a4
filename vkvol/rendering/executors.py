"""The passes of a frame (:mod:`vkvol.frame.pack`) that classify and prepare the volume: TF rows,
the 2D TF, label tables and masks, overlays, channel TFs, precomputed gradients, brick ranges
and the BRICKS buffer; and :class:`Passes`, the table that runs any pass by its name."""

from __future__ import annotations

import time

import numpy as np

from ..classify.channels import brick_ranges, skip_bricks
from ..classify.labels import label_brick_values, overlay_brick_values
from ..classify.skipping import brick_values, decode_ordered, ordered_init
from ..contract import layout
from ..errors import VkvolError
from ..frame.facts import Pass


class Passes:
    """One executor per pass name, gathered from the parts' ``executors()``; each returns what it
    wrote, by the names in the pass's ``writes``, and the raycast pass binds those."""

    def __init__(self, *parts):
        self.by_name: dict = {}
        for part in parts:
            self.by_name.update(part.executors())

    def run(self, passes, gv) -> dict:
        """Run ``passes`` in order for the resident volume ``gv``: what they wrote, by name."""
        written = {}
        for p in passes:
            written.update(self.by_name[p.name](p, gv))
        return written


class Executors:
    """The classification passes on one :class:`~vkvol.rendering.device.Device`, and what they keep
    between frames: the TF image (re-uploaded only when its rows change), the 2D TF, label and
    channel-TF images, and the BRICKS grid of the volume being rendered (one device-local
    buffer, grown when a grid needs more room and rewritten when the TF, iso values, window or
    mode change)."""

    def __init__(self, device, programs, resident):
        gpu, ctx = device.gpu, device.ctx
        self.device, self.programs, self.resident = device, programs, resident
        self.tf_image = gpu.Image(ctx, (layout.TF_WIDTH, layout.TF_ROWS, 1), "rgba32f", gpu.SAMPLED)
        self._tf_bytes = b""
        self.tf2d_image = None  # created on the first render with a 2D TF
        self._tf2d_bytes = b""
        self.label_image = None  # the label table, (re)made for the label count of the render
        self._label_bytes = b""
        self.channel_tf_image = None  # created on the first render of a multi-channel volume
        self._channel_tf_bytes = b""
        self.bricks = gpu.Buffer(ctx, 8, gpu.buffer_usage("storage"), location="device")
        self._bricks_key = None

    def executors(self) -> dict:
        return {"tf": self.run_tf, "tf2d": self.run_tf2d, "gradients": self.run_gradients,
                "brick_ranges": self.run_brick_ranges, "bricks": self.run_bricks,
                "labels": self.run_labels, "overlay": self.run_overlay, "label_mask": self.run_label_mask,
                "channel_tf": self.run_channel_tf, "channel_bricks": self.run_channel_bricks}

    def run_tf(self, p: Pass, gv) -> dict:
        raw = p.args["rows"].tobytes()
        if raw != self._tf_bytes:  # re-upload only when the TF changed
            self._tf_bytes = b""  # unknown until the upload succeeds
            self.tf_image.upload(self.device.submitter, [p.args["rows"]])
            self._tf_bytes = raw
        return {"tf": self.tf_image}

    def run_tf2d(self, p: Pass, gv) -> dict:
        gpu = self.device.gpu
        if self.tf2d_image is None:
            self.tf2d_image = gpu.Image(self.device.ctx, (layout.TF2D_WIDTH, layout.TF2D_ROWS, 1), "rgba32f",
                                        gpu.SAMPLED)
        raw = p.args["table"].tobytes()
        if raw != self._tf2d_bytes:  # re-upload only when the table changed
            self._tf2d_bytes = b""
            self.tf2d_image.upload(self.device.submitter, [p.args["table"]])
            self._tf2d_bytes = raw
        return {"tf2d": self.tf2d_image}

    def run_labels(self, p: Pass, gv) -> dict:
        """The label table image: re-uploaded only when the table changed (hiding a label)."""
        gpu = self.device.gpu
        table = p.args["image"]
        extent = (table.shape[1], table.shape[0], 1)
        if self.label_image is not None and tuple(self.label_image.extent) != extent:
            old, self.label_image = self.label_image, None
            old.destroy()
        if self.label_image is None:
            self._label_bytes = b""
            self.label_image = gpu.Image(self.device.ctx, extent, "rgba32f", gpu.SAMPLED)
        raw = table.tobytes()
        if raw != self._label_bytes:
            self._label_bytes = b""
            self.label_image.upload(self.device.submitter, [table])
            self._label_bytes = raw
        return {"label_table": self.label_image}

    def run_label_mask(self, p: Pass, gv) -> dict:
        """A label volume's 0/1 visibility mask (label_mask.comp), kept while the visible labels hold."""
        d = self.device
        gpu, key = d.gpu, p.args["key"]
        held, gv.label_mask = gv.label_mask, None
        if held is not None and held[0] == key:
            gv.label_mask = held
            return {"label_mask": held[1]}
        img = held[1] if held is not None else gpu.Image(d.ctx, gv.facts.dims, "r32f", gpu.STORAGE_SAMPLED,
                                                         view="3d")
        program = self.programs.helper_program("label_mask", layout.LABEL_MASK, "label_mask.spv")
        try:
            gpu.run_once(d.submitter, program, {}, {
                "LM_PARAMS": p.args["params"], "LM_LABELS": (gv.image, d.sampler),
                "LM_TABLE": (self.label_image, d.sampler), "LM_OUT": (img,)},
                [(n + 3) // 4 for n in gv.facts.dims], target=img, timestamps=d.timestamps)
        except Exception:
            img.destroy()
            raise
        t = d.timestamps.read_ns()
        gv.precompute_ms["label_mask"] = (t[1] - t[0]) / 1e6
        gv.label_mask = (key, img)
        return {"label_mask": img}

    def run_overlay(self, p: Pass, gv) -> dict:
        """The overlay's label volume, resident as any volume (uploaded once)."""
        return {"overlay": self.resident.upload(p.args["volume"]).image}

    def run_channel_tf(self, p: Pass, gv) -> dict:
        """The channels' TF rows (vkvol.classify.channels), re-uploaded only when they change."""
        gpu = self.device.gpu
        if self.channel_tf_image is None:
            self.channel_tf_image = gpu.Image(self.device.ctx, (layout.TF_WIDTH, layout.MAX_CHANNELS, 1), "rgba32f",
                                              gpu.SAMPLED)
        raw = p.args["rows"].tobytes()
        if raw != self._channel_tf_bytes:
            self._channel_tf_bytes = b""
            self.channel_tf_image.upload(self.device.submitter, [p.args["rows"]])
            self._channel_tf_bytes = raw
        return {"channel_tf": self.channel_tf_image}

    def run_gradients(self, p: Pass, gv) -> dict:
        fmt = p.args["format"]
        return {f"gradient_{fmt}": self.gradient_image(gv, fmt)}

    def gradient_image(self, gv, fmt: str):
        """The precomputed-gradient image of ``gv`` in ``fmt`` (made once per volume)."""
        if fmt in gv.gradients:
            return gv.gradients[fmt]
        d, f = self.device, gv.facts
        gpu = d.gpu
        program = self.programs.helper_program(f"precompute_{fmt}", layout.PRECOMPUTE,
                                               f"precompute_gradients_{fmt}.spv")
        img = gpu.Image(d.ctx, f.dims, fmt, gpu.STORAGE_SAMPLED, view="3d")
        params = layout.PRECOMPUTE_PARAMS.zeros()
        params["dims"][:3] = f.dims
        params["scale"][:3] = min(f.spacing) / np.asarray(f.spacing)
        params["scale"][3] = f.s_scale
        params["offset"][0] = f.s_offset
        try:
            gpu.run_once(d.submitter, program, {}, {"GP_PARAMS": params.tobytes(),
                                                    "GP_VALUE": (gv.image, d.sampler), "GP_OUT": (img,)},
                         [(n + 3) // 4 for n in f.dims], target=img, timestamps=d.timestamps)
        except Exception:
            img.destroy()
            raise
        t = d.timestamps.read_ns()
        gv.precompute_ms[fmt] = (t[1] - t[0]) / 1e6
        gv.gradients[fmt] = img
        return img

    def run_brick_ranges(self, p: Pass, gv) -> dict:
        """The texel range of every brick of ``gv`` (computed on the GPU once, kept on the host)."""
        if gv.brick_ranges is not None:
            return {"brick_ranges": gv.brick_ranges}
        d = self.device
        program = self.programs.helper_program("bricks", layout.BRICK_MINMAX, "brick_minmax.spv")
        grid = gv.facts.brick_grid
        params = layout.BRICK_PARAMS.zeros()
        params["dims"][:3] = gv.facts.dims
        params["grid"][:3] = grid
        out = ordered_init((grid[2], grid[1], grid[0]))  # merged into by atomics, decoded below
        got = d.gpu.run_once(d.submitter, program, {}, {
            "BM_PARAMS": params.tobytes(), "BM_VOLUME": (gv.image, d.sampler), "BM_OUT": out},
            [(g + 3) // 4 for g in grid], read=["BM_OUT"], timestamps=d.timestamps)
        t = d.timestamps.read_ns()
        gv.precompute_ms["bricks"] = (t[1] - t[0]) / 1e6
        gv.brick_ranges = decode_ordered(got["BM_OUT"])
        return {"brick_ranges": gv.brick_ranges}

    def run_channel_bricks(self, p: Pass, gv) -> dict:
        """The BRICKS buffer of a multi-channel frame, from every channel's brick ranges (computed
        on the host once per volume)."""
        inputs = p.args["inputs"]
        key = ("channels", gv.image.uid, tuple((w.tobytes(), scale, offset, alpha.tobytes())
                                                for w, scale, offset, alpha in inputs))
        if key == self._bricks_key:
            return {"bricks": self.bricks}
        if gv.channel_brick_ranges is None:
            volume = gv.facts.volume()
            if volume is None:
                raise VkvolError("the volume was released while it was being rendered")
            t0 = time.perf_counter()
            gv.channel_brick_ranges = brick_ranges(volume.data)
            gv.precompute_ms["bricks"] = (time.perf_counter() - t0) * 1e3
        return self._store_bricks(key, skip_bricks(gv.channel_brick_ranges, inputs))

    def run_bricks(self, p: Pass, gv) -> dict:
        """Fill the BRICKS buffer for this volume, mode, TF, window and iso set."""
        a = p.args
        labels, overlay = a.get("labels"), a.get("overlay")
        ov = None if overlay is None else self.resident.upload(overlay)
        key = (gv.image.uid, a["u_scale"], a["u_offset"], a["margin"],
               None if a["alpha"] is None else a["alpha"].tobytes(), tuple(float(v) for v in a["iso_u"]),
               None if labels is None else labels.tobytes(),
               None if ov is None else (ov.image.uid, a["overlay_alpha"].tobytes()))
        if key == self._bricks_key:
            return {"bricks": self.bricks}
        if labels is not None:
            values = label_brick_values(gv.brick_ranges, a["u_scale"], a["u_offset"], labels)
        else:
            values = brick_values(gv.brick_ranges, a["u_scale"], a["u_offset"], a["margin"], a["alpha"], a["iso_u"])
        if ov is not None:  # the overlay's labels make their bricks occupied too
            ranges = self.run_brick_ranges(p, ov)["brick_ranges"]
            values = overlay_brick_values(values, label_brick_values(ranges, *a["overlay_map"], a["overlay_alpha"]))
        return self._store_bricks(key, values)

    def _store_bricks(self, key, values: np.ndarray) -> dict:
        """Upload BRICKS values (growing the buffer when they need more room) and remember their key."""
        gpu = self.device.gpu
        self._bricks_key = None  # until the buffer holds this key's values
        if self.bricks.size < values.nbytes:  # the new buffer first: self.bricks is never a destroyed one
            bricks = gpu.Buffer(self.device.ctx, values.nbytes, gpu.buffer_usage("storage"), location="device")
            self.bricks.destroy()
            self.bricks = bricks
        self.bricks.upload(self.device.submitter, values.tobytes())
        self._bricks_key = key
        return {"bricks": self.bricks}
