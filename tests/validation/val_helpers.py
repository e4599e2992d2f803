"""Helpers for the validation tests (no conftest here: it would shadow tests/conftest.py)."""

from __future__ import annotations

import html.parser
import subprocess
import sys
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[2]
PUBLISHED = REPO / "reports" / "default"

#: Cases of the stability study that genuinely fail the acceptance checks today, per study
#: set, with the reason. They are reported (table, README) and marked xfail(strict=True), so
#: the test turns red the moment one starts passing and its entry must be removed.
KNOWN_FAILURES: dict[str, dict[str, str]] = {"quick": {}, "default": {}}


def run_validation(*args, timeout=600, **kw) -> subprocess.CompletedProcess:
    """``python -m validation ARGS`` in a subprocess (text output)."""
    return subprocess.run([sys.executable, "-m", "validation", *args], capture_output=True,
                          text=True, timeout=timeout, cwd=REPO, stdin=subprocess.DEVNULL, **kw)


class _Refs(html.parser.HTMLParser):
    def __init__(self):
        super().__init__()
        self.refs: list[str] = []
        self.imgs: list[dict] = []

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        for key in ("src", "href"):
            v = a.get(key)
            if v and not v.startswith(("#", "http:", "https:", "mailto:")):
                self.refs.append(v)
        if tag == "img":
            self.imgs.append(a)


def html_refs(index: Path) -> tuple[list[str], list[dict]]:
    """Local files referenced by ``index`` (src/href) and its <img> attribute dicts."""
    p = _Refs()
    p.feed(index.read_text(encoding="utf-8"))
    return p.refs, p.imgs


def png_pixels(path: Path) -> np.ndarray:
    """(height, width, channels) uint8 pixels of a PNG, read with VTK (pyvista)."""
    import pyvista as pv
    img = pv.read(str(path))
    w, h, _ = img.dimensions
    arr = np.asarray(img.point_data.active_scalars)
    return arr.reshape(h, w, -1)


def check_png(path: Path, min_size=(300, 200), min_std=12.0, min_colours=8) -> dict:
    """Assert a PNG is a real figure: big enough, not flat, more than a few colours.

    Thresholds: a blank or single-colour render has std 0 and 1 colour; the sparsest real
    figure here (a pattern of black/white pores with a red front and text) has std > 60 and
    hundreds of colours (anti-aliased text), so 12 and 8 separate the two with margin.
    """
    px = png_pixels(path)
    h, w = px.shape[:2]
    assert w >= min_size[0] and h >= min_size[1], f"{path.name}: {w} x {h} px"
    rgb = px[..., :3].reshape(-1, 3)
    std = float(rgb.astype(float).std())
    colours = len(np.unique(rgb[:: max(1, rgb.shape[0] // 200_000)], axis=0))
    assert std > min_std, f"{path.name}: pixel std {std:.1f}"
    assert colours >= min_colours, f"{path.name}: {colours} colours"
    return dict(width=w, height=h, std=std, colours=colours)


def yade_available() -> bool:
    try:
        from dem_check import yade_available as avail
        return bool(avail("double"))
    except Exception:
        return False


def panel_pixels(path: Path, box, inset: int = 3, overlays=()) -> np.ndarray:
    """(k, 3) RGB pixels inside one panel's box (left, top, right, bottom), ``inset`` px in
    from each side so that the axes frame is left out, without the pixels of the
    ``overlays`` boxes (the scale bar drawn over a field)."""
    from PIL import Image
    with Image.open(path) as im:
        rgb = np.asarray(im.convert("RGB"))
    keep = np.zeros(rgb.shape[:2], dtype=bool)
    left, top, right, bottom = box
    keep[top + inset:bottom - inset, left + inset:right - inset] = True
    for l_, t_, r_, b_ in overlays:
        keep[max(t_, 0):max(b_, 0), max(l_, 0):max(r_, 0)] = False
    return rgb[keep]


#: a drawn panel (field or chart) must show more than a flat fill or some text: the pixel
#: std of its plot area (the largest over the RGB channels, without the scale bar drawn over
#: it) above MIN_PANEL_STD (a flat fill has exactly 0), and some chromatic pixels (max - min
#: of RGB > 40): the report's text is black or grey, so a panel holding only text has none,
#: while every field (viridis, magma, RdBu, cividis, the patterns' red front) and every chart
#: (coloured points and lines) has some; MIN_PANEL_CHROMA = 0.2 % of the area is ~100 px of a
#: 230 x 230 px panel, less than one marker row, so only a colourless panel fails
MIN_PANEL_STD = 4.0
MIN_PANEL_CHROMA = 0.002
#: a greyed panel is mostly its grey fill (its failure text covers < 25 % of it)
MIN_GREY_SHARE = 0.6


def panel_stats(path: Path, box, overlays=()) -> dict:
    px = panel_pixels(path, box, overlays=overlays).reshape(-1, 3)
    colours, counts = np.unique(px, axis=0, return_counts=True)
    dominant = colours[counts.argmax()]
    pi = px.astype(int)
    chroma = float(np.mean(pi.max(axis=1) - pi.min(axis=1) > 40))
    return dict(std=float(px.astype(float).std(axis=0).max()), chroma=chroma,
                dominant="#%02x%02x%02x" % tuple(int(c) for c in dominant))


def check_panels(path: Path) -> list[dict]:
    """Assert every panel recorded in a figure's ``panels`` chunk (validation.render.Sheet)
    is what it says: a drawn panel is not flat and not only text, a greyed panel is grey
    and names its failure, a field that is one colour on its (shared) scale says so. Returns the panel records with their pixel stats."""
    from validation.render import GREY, read_panels
    panels = read_panels(path)
    assert panels, f"{path.name}: no panel records (not written by validation.render.Sheet)"
    for p in panels:
        st = panel_stats(path, p["box"], p.get("overlays", ()))
        p.update(st)
        where = f"{path.name}: panel {p['name']!r}"
        if p["state"] == "greyed":
            px = panel_pixels(path, p["box"]).reshape(-1, 3)
            grey = np.array([int(GREY[i:i + 2], 16) for i in (1, 3, 5)])
            share = float(np.mean(np.all(px == grey, axis=1)))
            assert share >= MIN_GREY_SHARE, f"{where}: greyed but only {share:.0%} grey"
            assert p["label"].strip(), f"{where}: greyed without a label"
        elif p["state"] == "uniform":  # a field of one colour on its scale, labelled so
            assert "uniform on this scale" in p["label"], where
        else:
            assert st["std"] > MIN_PANEL_STD, f"{where}: flat (pixel std {st['std']:.1f})"
            assert st["chroma"] > MIN_PANEL_CHROMA, \
                f"{where}: colourless ({st['chroma']:.2%} chromatic pixels): only text?"
    return panels
