"""Small PNG charts drawn with Pillow: panels with axes, ticks, points, lines, bars and a legend.

A study's plots are a few hundred points and lines each; matplotlib took 3.4 of the 4.3 s of the
payload example's command (importing pyplot, laying out text, Agg rendering), 15x the study
itself.  Pillow draws the same charts in milliseconds.  Each chart's shapes are drawn at
:data:`SUPERSAMPLE` times its size and reduced by averaging (the lines and points come out
anti-aliased); its text is drawn after the reduction, at the chart's own size, where FreeType
smooths it as well (a quarter of the glyph pixels to render).  ``benchmarks/bench_charts.py``
measures the payload example's 7 charts, their text and their PNG deflate.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from functools import cache
from importlib.util import find_spec
from pathlib import Path

#: Drawing scale before the final reduction (anti-aliasing by supersampling).
SUPERSAMPLE = 2
GRID = (225, 225, 225)
INK = (30, 30, 30)


@cache
def _font(size_px: int):
    """DejaVu Sans (shipped with matplotlib, the [sweep] extra; found without importing it), else
    Pillow's built-in font."""
    from PIL import ImageFont

    spec = find_spec("matplotlib")
    if spec is not None and spec.origin:
        ttf = Path(spec.origin).parent / "mpl-data" / "fonts" / "ttf" / "DejaVuSans.ttf"
        if ttf.is_file():
            return ImageFont.truetype(str(ttf), size_px)
    try:
        return ImageFont.load_default(size=size_px)
    except TypeError:          # Pillow < 10.1: one bitmap size
        return ImageFont.load_default()


#: The text sizes the charts use [px of the final image].
TEXT_SIZES = (9, 10, 11, 13)


def load_pillow() -> None:
    """Import Pillow's drawing modules and open the fonts now: before a process forks the children
    that draw charts, so that it and they do not each pay for them (15-20 ms)."""
    from PIL import Image, ImageDraw  # noqa: F401

    for size in TEXT_SIZES:
        _font(size)


def colour(hex_rgb: str) -> tuple[int, int, int]:
    h = hex_rgb.lstrip("#")
    return int(h[0:2], 16), int(h[2:4], 16), int(h[4:6], 16)


def nice_ticks(lo: float, hi: float, n: int = 6) -> list[float]:
    """About ``n`` ticks at 1, 2 or 5 times a power of ten inside [lo, hi]."""
    if not (math.isfinite(lo) and math.isfinite(hi)) or hi <= lo:
        return [lo] if math.isfinite(lo) else []
    raw = (hi - lo) / max(1, n)
    mag = 10.0 ** math.floor(math.log10(raw))
    step = next(m * mag for m in (1, 2, 2.5, 5, 10) if m * mag >= raw)
    first = math.ceil(lo / step - 1e-9) * step
    return [round(first + k * step, 12) for k in range(int((hi - first) / step + 1e-9) + 1)]


def tick_label(v: float) -> str:
    return f"{v:.6g}" if abs(v) >= 1e-12 else "0"


def limits(values: Sequence[float], pad: float = 0.05, zero: bool = False) -> tuple[float, float]:
    """Axis range of the finite ``values`` with ``pad`` of margin (and 0 inside it with ``zero``)."""
    finite = [float(v) for v in values if v is not None and math.isfinite(v)]
    if zero:
        finite.append(0.0)
    if not finite:
        return 0.0, 1.0
    lo, hi = min(finite), max(finite)
    if hi - lo < 1e-12 * max(1.0, abs(hi)):
        lo, hi = lo - 0.5 * max(abs(lo), 1.0) * 0.1, hi + 0.5 * max(abs(hi), 1.0) * 0.1
    span = hi - lo
    return (lo if zero and lo == 0.0 else lo - pad * span), hi + pad * span


class Chart:
    """A PNG of ``width`` x ``height`` pixels holding one or more :class:`Panel` s.  Positions and
    sizes are pixels of the final image; the shapes are drawn on :attr:`draw` at ``s`` times them."""

    def __init__(self, width: int, height: int, title: str = "", supersample: int = SUPERSAMPLE):
        """``supersample``: the drawing scale of the shapes; 1 for a chart of axis-aligned shapes and
        text only (bars, grid lines, horizontal levels), which have no edge to anti-alias: a quarter
        of the pixels to fill, draw and reduce."""
        from PIL import Image, ImageDraw

        self.size = (width, height)
        self.s = supersample
        self.image = Image.new("RGB", (width * self.s, height * self.s), "white")
        self.draw = ImageDraw.Draw(self.image)
        #: the text, drawn by :meth:`save` after the reduction: (xy, text, size, anchor, fill, vertical)
        self._labels: list[tuple[tuple[float, float], str, int, str, tuple[int, int, int], bool]] = []
        if title:
            self.text((width / 2, 6), title, 13, anchor="ma")

    def text(self, xy: tuple[float, float], text: str, size: int = 11, anchor: str = "la",
             fill: tuple[int, int, int] = INK) -> None:
        """Text at ``xy``, one or more lines, ``size`` px high (Pillow's ``anchor``); on top of every shape."""
        self._labels.append((xy, text, size, anchor, fill, False))

    def vertical_text(self, xy: tuple[float, float], text: str, size: int = 11) -> None:
        """Text rotated by 90 degrees, centred on ``xy`` (a y-axis label)."""
        self._labels.append((xy, text, size, "mm", INK, True))

    @staticmethod
    def text_width(text: str, size: int) -> float:
        """The width of one line of ``text`` at ``size`` [px of the final image]."""
        return _font(size).getlength(text)

    def panel(self, box: tuple[float, float, float, float], xlim: tuple[float, float], ylim: tuple[float, float],
              title: str = "", xlabel: str = "", ylabel: str = "",
              xticks: Sequence[tuple[float, str]] | None = None) -> Panel:
        return Panel(self, box, xlim, ylim, title, xlabel, ylabel, xticks)

    def save(self, path: Path) -> Path:
        """Reduce the shapes to the chart's size, draw the text on them and write the PNG."""
        from PIL import Image, ImageDraw

        small = self.image.reduce(self.s) if self.s > 1 else self.image
        draw = ImageDraw.Draw(small)
        for (x, y), text, size, anchor, fill, vertical in self._labels:
            font = _font(size)
            if not vertical:
                draw.multiline_text((x, y), text, font=font, fill=fill, anchor=anchor,
                                    align="center" if anchor[0] == "m" else "left")
                continue
            box = draw.textbbox((0, 0), text, font=font)
            strip = Image.new("RGB", (box[2] - box[0] + 4, box[3] - box[1] + 4), "white")
            ImageDraw.Draw(strip).text((2 - box[0], 2 - box[1]), text, font=font, fill=fill)
            strip = strip.transpose(Image.Transpose.ROTATE_90)
            small.paste(strip, (int(x - strip.width / 2), int(y - strip.height / 2)))
        Path(path).write_bytes(png_rgb8(small.tobytes(), *small.size))
        return path


def _deflate(data, level: int) -> bytes:
    """The zlib stream (RFC 1950, what a PNG's IDAT holds) of ``data``, a bytes-like object: by ISA-L
    (python-isal, in the [sweep] extra) where it is installed, else by zlib.  ISA-L's level 1
    deflated the payload example's 10 MB of chart rows 15x faster than zlib's level 1, into 12 %
    fewer bytes (``benchmarks/bench_charts.py``: 2.2 against 34 ms)."""
    try:
        from isal import isal_zlib
    except ImportError:
        import zlib

        return zlib.compress(data, level)
    return isal_zlib.compress(data, min(level, isal_zlib.ISAL_BEST_COMPRESSION))


def png_rgb8(rgb: bytes, width: int, height: int, level: int = 1) -> bytes:
    """The PNG file of an 8-bit RGB image (``rgb``: its rows top to bottom, 3 bytes a pixel).

    Written here rather than by Pillow's ``save``, which imports five image plugins and tries a filter
    on every row: a chart is flat colour, so rows without a filter, deflated at ``level`` 1
    (:func:`_deflate`), are as small.  The layout (PNG specification, ISO/IEC
    15948): the signature, IHDR (size, bit depth 8, colour type 2 = RGB, no interlace), one IDAT
    holding the zlib stream of the rows each led by its filter type byte (0 = none), IEND; each chunk
    is length, type, data and the CRC-32 of type and data."""
    import struct
    import zlib

    import numpy as np

    stride = 3 * width
    if len(rgb) != stride * height:
        raise ValueError(f"{len(rgb)} bytes of pixels for a {width} x {height} RGB image ({stride * height} expected)")
    # each row led by its filter type byte 0: one copy of the pixels (a join of row slices was 3 ms a chart)
    framed = np.zeros((height, stride + 1), dtype=np.uint8)
    framed[:, 1:] = np.frombuffer(rgb, dtype=np.uint8).reshape(height, stride)

    def chunk(kind: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))

    header = struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0)
    return (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", header) + chunk(b"IDAT", _deflate(framed, level))
            + chunk(b"IEND", b""))


class Panel:
    """Axes in the pixel box (left, top, right, bottom) mapping ``xlim`` x ``ylim``."""

    def __init__(self, chart: Chart, box, xlim, ylim, title, xlabel, ylabel, xticks):
        self.c, self.box, self.xlim, self.ylim = chart, box, xlim, ylim
        self._legend: list[tuple[str, tuple[int, int, int], str]] = []
        left, top, right, bottom = box
        d, s = chart.draw, chart.s
        yt = [(v, tick_label(v)) for v in nice_ticks(*ylim)]
        xt = list(xticks) if xticks is not None else [(v, tick_label(v)) for v in nice_ticks(*xlim)]
        for v, label in yt:
            y = self.y(v)
            d.line([(left * s, y * s), (right * s, y * s)], fill=GRID, width=s)
            chart.text((left - 4, y), label, 10, anchor="rm")
        for v, label in xt:
            x = self.x(v)
            if xticks is None:
                d.line([(x * s, top * s), (x * s, bottom * s)], fill=GRID, width=s)
            d.line([(x * s, bottom * s), (x * s, (bottom + 4) * s)], fill=INK, width=s)
            chart.text((x, bottom + 6), label, 10, anchor="ma")
        d.rectangle([left * s, top * s, right * s, bottom * s], outline=INK, width=s)
        if title:
            chart.text(((left + right) / 2, top - 6), title, 11, anchor="md")
        if xlabel:
            chart.text(((left + right) / 2, bottom + 22), xlabel, 11, anchor="ma")
        if ylabel:
            width = max((chart.text_width(label, 10) for _, label in yt), default=0)
            chart.vertical_text((left - width - 18, (top + bottom) / 2), ylabel)

    def x(self, v: float) -> float:
        (a, b), (left, _, right, _) = self.xlim, self.box
        return left + (v - a) / (b - a) * (right - left)

    def y(self, v: float) -> float:
        (a, b), (_, top, _, bottom) = self.ylim, self.box
        return bottom - (v - a) / (b - a) * (bottom - top)

    def _xy(self, xs, ys) -> list[tuple[float, float]]:
        s = self.c.s
        return [(self.x(x) * s, self.y(y) * s) for x, y in zip(xs, ys, strict=True)
                if x is not None and y is not None and math.isfinite(x) and math.isfinite(y)]

    def points(self, xs, ys, rgb: tuple[int, int, int], radius: float = 2.5, label: str = "",
               marker: str = "o") -> None:
        """Markers: ``o`` a disc, ``_`` a short horizontal bar."""
        r = radius * self.c.s
        for px, py in self._xy(xs, ys):
            if marker == "_":
                self.c.draw.line([(px - 2 * r, py), (px + 2 * r, py)], fill=rgb, width=int(1.2 * r))
            else:
                self.c.draw.ellipse([px - r, py - r, px + r, py + r], fill=rgb)
        if label:
            self._legend.append((label, rgb, marker))

    def line(self, xs, ys, rgb: tuple[int, int, int], width: float = 1.5, label: str = "",
             dashed: bool = False) -> None:
        pts = self._xy(xs, ys)
        w = max(1, round(width * self.c.s))
        if dashed:
            for (x0, y0), (x1, y1) in zip(pts, pts[1:], strict=False):
                n = max(1, int(math.hypot(x1 - x0, y1 - y0) / (6 * self.c.s)))
                for k in range(0, n, 2):
                    self.c.draw.line([(x0 + (x1 - x0) * k / n, y0 + (y1 - y0) * k / n),
                                      (x0 + (x1 - x0) * (k + 1) / n, y0 + (y1 - y0) * (k + 1) / n)],
                                     fill=rgb, width=w)
        elif len(pts) > 1:
            self.c.draw.line(pts, fill=rgb, width=w, joint="curve")
        if label:
            self._legend.append((label, rgb, "--" if dashed else "-"))

    def bars(self, xs, heights, width: float, rgb: tuple[int, int, int], bottoms=None, label: str = "") -> None:
        s = self.c.s
        for i, (x, h) in enumerate(zip(xs, heights, strict=True)):
            b = 0.0 if bottoms is None else bottoms[i]
            if h is None or not math.isfinite(h) or not math.isfinite(b):
                continue
            x0, x1 = self.x(x - width / 2) * s, self.x(x + width / 2) * s
            y0, y1 = sorted((self.y(b + h) * s, self.y(b) * s))
            self.c.draw.rectangle([x0, y0, x1, y1], fill=rgb)
        if label:
            self._legend.append((label, rgb, "box"))

    def annotate(self, x: float, y: float, text: str) -> None:
        self.c.text((self.x(x) - 3, self.y(y) - 3), text, 9, anchor="rd")

    def legend(self, where: str = "upper left", columns: int = 1) -> None:
        """The labelled series of this panel in a box at a corner (``upper left``, ``lower right``, ...)."""
        if not self._legend:
            return
        c, s = self.c, self.c.s
        widths = [c.text_width(label, 9) + 24 for label, _, _ in self._legend]
        col_w = max(widths)
        rows = -(-len(self._legend) // columns)
        w, h = col_w * columns + 6, rows * 14 + 6
        left, top, right, bottom = self.box
        x0 = left + 6 if "left" in where else right - 6 - w
        y0 = top + 6 if "upper" in where else bottom - 6 - h
        c.draw.rectangle([x0 * s, y0 * s, (x0 + w) * s, (y0 + h) * s], fill="white", outline=GRID, width=s)
        for k, (label, rgb, kind) in enumerate(self._legend):
            cx, cy = x0 + 4 + (k // rows) * col_w, y0 + 10 + (k % rows) * 14
            if kind in ("-", "--"):
                c.draw.line([(cx * s, cy * s), ((cx + 16) * s, cy * s)], fill=rgb, width=2 * s)
            elif kind == "box":
                c.draw.rectangle([cx * s, (cy - 4) * s, (cx + 16) * s, (cy + 4) * s], fill=rgb)
            else:
                c.draw.ellipse([(cx + 5) * s, (cy - 3) * s, (cx + 11) * s, (cy + 3) * s], fill=rgb)
            c.text((cx + 20, cy), label, 9, anchor="lm")
