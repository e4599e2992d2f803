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
