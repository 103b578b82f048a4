"""``vkvol bench`` pictures: the time-versus-error plot and the contact sheet with its label font.

Both draw from the report dict of :func:`vkvol.bench.harness.run_benchmark` (and, for the sheet, its
frames); nothing here renders or imports the renderer.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..util import atomic
from ..errors import VkvolError
from ..util.imageio import srgb_decode


def display_rgb(rgba: np.ndarray) -> np.ndarray:
    """Premultiplied linear RGB over black, clipped to the displayable [0, 1]: what the bench's
    image error compares and what the contact sheet shows, so the heat maps are that error."""
    return np.clip(np.nan_to_num(rgba[..., :3], nan=0.0), 0.0, 1.0)


PLOT_FORMATS = (".png", ".pdf", ".svg")


def require_matplotlib():
    """pyplot on the Agg backend (files only, no display); one line naming the extra to install
    when matplotlib is missing, so ``vkvol bench`` can fail before it measures."""
    try:  # matplotlib: the "plot" extra
        import matplotlib
    except ImportError:
        raise VkvolError("--plot needs matplotlib: pip install 'vkvol[plot]'") from None
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # the "plot" extra, as above
    return plt


def write_plot(path, report: dict) -> None:
    """GPU time per frame against mean angular error (left) and image RMSE (right), per mode
    and scene; modes without a normal appear on the right only."""
    plt = require_matplotlib()
    ref = report["settings"]["reference"]
    fig, axes = plt.subplots(1, 2, figsize=(12, 5), constrained_layout=True)
    for name in report["scenes"]:
        rows = [r for r in report["results"] if r["scene"] == name and r["gpu_ms"]["median"] is not None]
        for ax, key in zip(axes, ("angle", "rmse")):
            pts = []
            for r in rows:
                acc = r["accuracy"]
                y = (acc["angular_error_deg"] or {}).get("mean") if key == "angle" else acc["image_rmse"]
                if y is not None:
                    pts.append((r["gpu_ms"]["median"], y, r["mode"]))
            if not pts:
                continue
            ax.scatter([p[0] for p in pts], [p[1] for p in pts], label=name)
            for x, y, mode in pts:
                ax.annotate(mode, (x, y), fontsize=7, xytext=(3, 3), textcoords="offset points")
    axes[0].set_ylabel("mean angular error of the normal (deg)")
    axes[1].set_ylabel(f"image RMSE vs {ref['gradient']} at step/{ref['step_divisor']}")
    for ax in axes:
        # Errors span decades (RGBA8 vs central4, sphere vs Marschner-Lobb): log where possible.
        ys = [y for c in ax.collections for y in c.get_offsets()[:, 1]]
        if ys and min(ys) > 0:
            ax.set_yscale("log")
        ax.set_xlabel("GPU time per frame (ms, median)")
        ax.grid(alpha=0.3)
        if ax.get_legend_handles_labels()[0]:
            ax.legend()
    fig.suptitle(f"vkvol bench on {report['device']['name']}")
    path = Path(path)
    try:
        atomic.write_atomic(path, lambda tmp: fig.savefig(tmp, dpi=120, format=path.suffix.lstrip(".") or "png"),
                            "plot")
    finally:
        plt.close(fig)


# A 5x7 bitmap font (rows top to bottom, '#' = ink): labels need no font files or FreeType.
_GLYPHS = {
    "A": ".###. #...# #...# ##### #...# #...# #...#", "B": "####. #...# #...# ####. #...# #...# ####.",
    "C": ".###. #...# #.... #.... #.... #...# .###.", "D": "####. #...# #...# #...# #...# #...# ####.",
    "E": "##### #.... #.... ####. #.... #.... #####", "F": "##### #.... #.... ####. #.... #.... #....",
    "G": ".###. #...# #.... #.### #...# #...# .####", "H": "#...# #...# #...# ##### #...# #...# #...#",
    "I": ".###. ..#.. ..#.. ..#.. ..#.. ..#.. .###.", "J": "..### ...#. ...#. ...#. ...#. #..#. .##..",
    "K": "#...# #..#. #.#.. ##... #.#.. #..#. #...#", "L": "#.... #.... #.... #.... #.... #.... #####",
    "M": "#...# ##.## #.#.# #.#.# #...# #...# #...#", "N": "#...# #...# ##..# #.#.# #..## #...# #...#",
    "O": ".###. #...# #...# #...# #...# #...# .###.", "P": "####. #...# #...# ####. #.... #.... #....",
    "Q": ".###. #...# #...# #...# #.#.# #..#. .##.#", "R": "####. #...# #...# ####. #.#.. #..#. #...#",
    "S": ".#### #.... #.... .###. ....# ....# ####.", "T": "##### ..#.. ..#.. ..#.. ..#.. ..#.. ..#..",
    "U": "#...# #...# #...# #...# #...# #...# .###.", "V": "#...# #...# #...# #...# #...# .#.#. ..#..",
    "W": "#...# #...# #...# #.#.# #.#.# #.#.# .#.#.", "X": "#...# #...# .#.#. ..#.. .#.#. #...# #...#",
    "Y": "#...# #...# .#.#. ..#.. ..#.. ..#.. ..#..", "Z": "##### ....# ...#. ..#.. .#... #.... #####",
    "0": ".###. #...# #..## #.#.# ##..# #...# .###.", "1": "..#.. .##.. ..#.. ..#.. ..#.. ..#.. .###.",
    "2": ".###. #...# ....# ...#. ..#.. .#... #####", "3": "##### ...#. ..#.. ...#. ....# #...# .###.",
    "4": "...#. ..##. .#.#. #..#. ##### ...#. ...#.", "5": "##### #.... ####. ....# ....# #...# .###.",
    "6": "..##. .#... #.... ####. #...# #...# .###.", "7": "##### ....# ...#. ..#.. .#... .#... .#...",
    "8": ".###. #...# #...# .###. #...# #...# .###.", "9": ".###. #...# #...# .#### ....# ...#. .##..",
    " ": "..... ..... ..... ..... ..... ..... .....", "-": "..... ..... ..... ##### ..... ..... .....",
    ".": "..... ..... ..... ..... ..... .##.. .##..", ":": "..... .##.. .##.. ..... .##.. .##.. .....",
    "/": "....# ....# ...#. ..#.. .#... #.... #....", "%": "##..# ##..# ...#. ..#.. .#... #..## #..##",
    "(": "...#. ..#.. .#... .#... .#... ..#.. ...#.", ")": ".#... ..#.. ...#. ...#. ...#. ..#.. .#...",
    "=": "..... ..... ##### ..... ##### ..... .....", "+": "..... ..#.. ..#.. ##### ..#.. ..#.. .....",
    ",": "..... ..... ..... ..... .##.. ..#.. .#...", "_": "..... ..... ..... ..... ..... ..... #####",
    "?": ".###. #...# ....# ...#. ..#.. ..... ..#..",
}
GLYPH_W, GLYPH_H = 5, 7
LABEL_LINES = 3
SHEET_GAP = 2
_BG = 0.02  # linear grey of gaps and label bands
_INK = 1.0


def _glyph(ch: str) -> np.ndarray:
    rows = _GLYPHS.get(ch, _GLYPHS["?"]).split()
    return np.array([[c == "#" for c in row] for row in rows], dtype=bool)


def _scale(width: int) -> int:
    return max(1, width // 160)


def label_height(width: int) -> int:
    """Height of the label band above a tile ``width`` pixels wide."""
    s = _scale(width)
    return LABEL_LINES * (GLYPH_H + 2) * s + 2 * s


def _wrap(text: str, max_chars: int) -> list[str]:
    """Greedy wrap at spaces and after hyphens; overlong words are cut."""
    words, cur, out = [], "", []
    for ch in text:
        cur += ch
        if ch in " -":
            words.append(cur)
            cur = ""
    words.append(cur)
    line = ""
    for w in words:
        while len(w) > max_chars:
            if line:
                out.append(line.rstrip())
                line = ""
            out.append(w[:max_chars])
            w = w[max_chars:]
        if len(line) + len(w.rstrip()) > max_chars and line:
            out.append(line.rstrip())
            line = ""
        line += w
    if line.strip():
        out.append(line.rstrip())
    return out


def draw_label(width: int, text: str) -> np.ndarray:
    """A (label_height(width), width) float mask with ``text`` (upper-cased) drawn in the
    built-in 5x7 font, wrapped onto up to LABEL_LINES lines."""
    s = _scale(width)
    mask = np.zeros((label_height(width), width), np.float32)
    per_line = max(1, (width - 2 * s) // ((GLYPH_W + 1) * s))
    for li, line in enumerate(_wrap(text.upper(), per_line)[:LABEL_LINES]):
        y0 = s + li * (GLYPH_H + 2) * s + s
        for ci, ch in enumerate(line):
            x0 = s + ci * (GLYPH_W + 1) * s
            g = np.kron(_glyph(ch), np.ones((s, s), bool))
            mask[y0:y0 + g.shape[0], x0:x0 + g.shape[1]][g] = 1.0
    return mask


def sheet_size(n_modes: int, n_scenes: int, size) -> tuple[int, int]:
    """(width, height) of the contact sheet: a reference column plus one per mode; per scene a
    row of images and a row of error heat maps, each tile under a label band."""
    w, h = size
    cols, rows = n_modes + 1, 2 * n_scenes
    return cols * w + (cols + 1) * SHEET_GAP, rows * (h + label_height(w)) + (rows + 1) * SHEET_GAP


def _heat(err: np.ndarray, vmax: float) -> np.ndarray:
    """black -> red -> yellow -> white as display values in [0, 1]."""
    t = np.clip(err / vmax, 0.0, 1.0) if vmax > 0 else np.zeros_like(err)
    return np.stack([np.clip(3 * t, 0, 1), np.clip(3 * t - 1, 0, 1), np.clip(3 * t - 2, 0, 1)], axis=-1)


def contact_sheet(report: dict, frames: dict) -> np.ndarray:
    """All modes side by side, per scene: the shaded images (reference first), and below each
    the per-pixel RGB RMS error against the reference on a common scale per scene (saturating
    above it; the scale is the largest 99th percentile over the lit modes). Returns linear
    opaque RGBA for :func:`vkvol.util.imageio.write_image`."""
    ref_settings = report["settings"]["reference"]
    modes = report["settings"]["modes"]
    w, h = report["settings"]["size"]
    lh = label_height(w)
    W, H = sheet_size(len(modes), len(report["scenes"]), (w, h))
    sheet = np.full((H, W, 3), _BG, np.float32)

    def place(row, col, rgb, label):
        x = SHEET_GAP + col * (w + SHEET_GAP)
        y = SHEET_GAP + row * (lh + h + SHEET_GAP)
        band = draw_label(w, label)[..., None]
        sheet[y:y + lh, x:x + w] = _BG * (1 - band) + _INK * band
        sheet[y + lh:y + lh + h, x:x + w] = rgb

    for si, name in enumerate(report["scenes"]):
        ref = display_rgb(frames[name]["reference"])
        errs = {m: np.sqrt(np.mean((display_rgb(frames[name][m]) - ref) ** 2, axis=-1)) for m in modes}
        lit = [m for m in modes if m != "none"] or modes
        vmax = max(float(np.percentile(errs[m], 99)) for m in lit) or 1e-6
        rows = {r["mode"]: r for r in report["results"] if r["scene"] == name}
        place(2 * si, 0, ref, f"{name} reference {ref_settings['gradient']} step/{ref_settings['step_divisor']}")
        bar = np.broadcast_to(np.linspace(0, vmax, w, dtype=np.float32), (h, w))
        place(2 * si + 1, 0, srgb_decode(_heat(bar, vmax)), f"error scale 0 to {vmax:.3g}")
        for mi, m in enumerate(modes, start=1):
            acc = rows[m]["accuracy"]
            ang = acc["angular_error_deg"]
            place(2 * si, mi, display_rgb(frames[name][m]), m)
            place(2 * si + 1, mi, srgb_decode(_heat(errs[m], vmax)),
                  f"rmse {acc['image_rmse']:.4f} " + (f"angle {ang['mean']:.2f} deg" if ang else "angle n/a"))
    return np.concatenate([sheet, np.ones((H, W, 1), np.float32)], axis=-1)
