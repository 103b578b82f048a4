"""Where a render's frames go: image files (one per frame) or one video (.mp4, .gif).

Both kinds take frames one at a time, so a turntable never holds all of them in memory, and both
leave only complete files: an image is written atomically when its frame arrives; a video grows
in a :class:`vkvol.util.atomic.PendingFile` temporary that is renamed into place by :meth:`close` and
removed by :meth:`abort`. Videos go through imageio's public writer API (``imageio.v2``), GIFs
through OpenImageIO where it has a GIF writer.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import OpenImageIO as oiio

from ..errors import VkvolError
from ..rendering.result import save
from ..util.atomic import PendingFile, check_writable
from ..util.imageio import check_output_path, display_pixels

VIDEO_EXTENSIONS = (".mp4", ".gif")
# A frame-number pattern in an output file name: %d, %3d or %03d.
_FRAME_NUMBER = re.compile(r"%\d*d")


class ImageFrames:
    """Frames as image files, each written atomically (by :func:`vkvol.save`).

    ``output`` is a file name, or a pattern whose file name holds one ``%d``/``%03d`` that the
    frame number (from 0) replaces; more than one frame needs the pattern.
    """

    def __init__(self, output: str, frames: int, aov_keys: list[str]):
        self.output, self.aov_keys = output, aov_keys
        name = Path(output).name.replace("%%", "")
        self.numbered = len(_FRAME_NUMBER.findall(name)) == 1 and name.count("%") == 1
        if "%" in str(Path(output).parent) or ("%" in name and not self.numbered):
            raise VkvolError(f"output {output}: a frame-number pattern is one %d or %03d in the file "
                             "name, e.g. frames/head_%03d.png")
        if frames > 1 and not self.numbered:
            raise VkvolError(f"--turntable {frames} writes {frames} images: give -o a pattern with the "
                             f"frame number, e.g. frames/head_%03d.png, or an .mp4/.gif file (got {output})")
        check_output_path(self.path(0))  # fail before minutes of rendering, not after
        self.written: list[str] = []

    def path(self, k: int) -> str:
        return self.output % k if self.numbered else self.output

    def add(self, result, metadata: dict) -> None:
        path = self.path(len(self.written))
        aov = {k: v for k, v in result.aov.items() if k in self.aov_keys and k != "A"} if self.aov_keys else None
        save(path, result, aov=aov, metadata=metadata)
        self.written.append(path)

    def close(self) -> None:
        """Nothing to finish: every frame was complete when written."""

    def abort(self) -> None:
        """Nothing to undo: the frames written so far are complete files."""

    def describe(self) -> str:
        if len(self.written) == 1:
            return self.written[0]
        return f"{len(self.written)} frames {self.written[0]} .. {self.written[-1]}"


class VideoFile:
    """Frames as one .mp4 (imageio + imageio-ffmpeg) or .gif (OpenImageIO, else imageio) file.

    Written to a temporary file beside ``path`` that replaces ``path`` when complete, so an
    interrupted render leaves no partial video. Videos carry no vkvol metadata. ``gif_via_oiio``
    picks the GIF writer (None: OpenImageIO when it has one).
    """

    def __init__(self, path: str, frames: int, fps: float, size: tuple[int, int],
                 gif_via_oiio: bool | None = None):
        self.path, self.frames, self.fps = Path(path), frames, fps
        ext = self.path.suffix.lower()
        if not (np.isfinite(fps) and fps > 0):
            raise VkvolError(f"--fps must be a positive number, got {fps:g}")
        check_writable(self.path, "video")
        if gif_via_oiio is None:
            gif_via_oiio = oiio_writes_gif()
        self.use_oiio = ext == ".gif" and gif_via_oiio
        if not self.use_oiio:
            _require_imageio(path, ffmpeg=ext == ".mp4")
        if ext == ".mp4" and (size[0] % 2 or size[1] % 2):
            raise VkvolError(f"cannot write {path}: H.264 video needs an even width and height, got "
                             f"{size[0]}x{size[1]}")
        self.pending = PendingFile(self.path, "video")
        self.writer = None
        self.count = 0

    def add(self, result, metadata: dict) -> None:
        pixels = display_pixels(result.rgba, result.background)
        if self.use_oiio:
            self._add_oiio(pixels)
        else:
            if self.writer is None:
                self.writer = self._open_imageio()
            self.writer.append_data(pixels)
        self.count += 1

    def _open_imageio(self):
        # imageio (with imageio-ffmpeg for .mp4): the "video" extra
        import imageio.v2 as iio
        tmp = self.pending.tmp
        if self.path.suffix.lower() == ".mp4":
            # macro_block_size 2: keep even sizes as they are (the default rescales to 16s)
            return iio.get_writer(tmp, format="FFMPEG", fps=self.fps, codec="libx264",
                                  pixelformat="yuv420p", macro_block_size=2)
        return iio.get_writer(tmp, mode="I", duration=1000.0 / self.fps, loop=0)

    def _add_oiio(self, pixels: np.ndarray) -> None:
        tmp = str(self.pending.tmp)
        h, w = pixels.shape[:2]
        spec = oiio.ImageSpec(w, h, 3, oiio.UINT8)
        spec.attribute("FramesPerSecond", oiio.TypeRational, (round(self.fps * 1000), 1000))
        spec.attribute("gif:LoopCount", 0)  # loop forever
        if self.writer is None:
            self.writer = oiio.ImageOutput.create(tmp)
            ok = self.writer.open(tmp, [spec] * self.frames)
        else:
            ok = self.writer.open(tmp, spec, "AppendSubimage")
        if not ok or not self.writer.write_image(pixels):
            raise VkvolError(f"cannot write {self.path}: {self.writer.geterror() or oiio.geterror()}")

    def close(self) -> None:
        """Finish the file and rename it into place (the caller aborts when this raises)."""
        writer, self.writer = self.writer, None
        if writer is not None:
            writer.close()
        self.pending.commit()

    def abort(self) -> None:
        writer, self.writer = self.writer, None
        if writer is not None:
            try:
                writer.close()
            except Exception:
                pass  # the file is being thrown away; the error that brought us here is the one to report
        self.pending.discard()

    def describe(self) -> str:
        return f"{self.path}, {self.count} frames at {self.fps:g} fps"


def oiio_writes_gif() -> bool:
    """Whether this OpenImageIO build has a GIF writer."""
    return oiio.ImageOutput.create("x.gif") is not None


def _require_imageio(path, ffmpeg: bool) -> None:
    try:  # imageio and imageio-ffmpeg: the "video" extra
        import imageio.v2  # noqa: F401
        if ffmpeg:
            import imageio_ffmpeg  # noqa: F401
    except ImportError:
        raise VkvolError(f"writing {path} needs imageio{' and imageio-ffmpeg' if ffmpeg else ''}: "
                         "pip install 'vkvol[video]'") from None


def open_output(output: str, frames: int, aov_keys: list[str], *, fps: float, size: tuple[int, int],
                gif_via_oiio: bool | None = None):
    """The destination of ``frames`` frames at ``output``, checked before anything is rendered:
    a :class:`VideoFile` for .mp4/.gif, else :class:`ImageFrames`."""
    if Path(output).suffix.lower() in VIDEO_EXTENSIONS:
        return VideoFile(output, frames, fps, size, gif_via_oiio)
    return ImageFrames(output, frames, aov_keys)
