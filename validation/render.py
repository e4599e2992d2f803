"""Off-screen pyvista rendering: lattice fields, drying patterns, 2-D charts, PNG output.

Geometry is drawn in lattice units (one pore = one unit square, x to the right, depth
down): pore (i, j) covers x in [i, i+1], y in [-(j+1), -j]; particle (I, J) sits at
(I, -J). Every function here only draws arrays it is given.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

__all__ = ["pv", "Figure", "pore_mesh", "particle_mesh", "PALETTE", "fmt_clim"]

os.environ.setdefault("PYVISTA_OFF_SCREEN", "true")
import pyvista as pv  # noqa: E402

pv.OFF_SCREEN = True
try:
    pv.vtk_verbosity("off")  # no "bad X server connection" chatter on headless machines
except Exception:  # pragma: no cover - older pyvista
    pass
pv.global_theme.font.family = "arial"

#: line/marker colours (colour-blind-safe Okabe-Ito order)
PALETTE = ["#0072B2", "#D55E00", "#009E73", "#CC79A7", "#E69F00", "#56B4E9", "#000000",
           "#F0E442"]


_ASCII = {"λ": "lambda", "ε₀": "eps0", "ε": "eps", "Δ": "d", "−": "-", "‖": "", "∣": "",
          "|": "", "±": "+/-", "×": "x", "≤": "<=", "≥": ">=", "$": "USD"}


def safe_text(text: str) -> str:
    """Text VTK renders as written: its FreeType path has no Greek glyphs, and a '|' or '$'
    sends the string to matplotlib's MathText parser, which mangles it. ASCII only."""
    for k, v in _ASCII.items():
        text = text.replace(k, v)
    return text.encode("ascii", "replace").decode("ascii")


def pore_mesh(values: np.ndarray, name: str = "v") -> "pv.ImageData":
    """(ny, nx) per-pore values as cell data of a unit-square grid (row 0 at the top)."""
    ny, nx = values.shape
    g = pv.ImageData(dimensions=(nx + 1, ny + 1, 1), origin=(0.0, -float(ny), 0.0),
                     spacing=(1.0, 1.0, 1.0))
    g.cell_data[name] = np.asarray(values, dtype=float)[::-1, :].ravel()
    return g


def particle_mesh(values: np.ndarray, name: str = "v") -> "pv.ImageData":
    """(ny+1, nx+1) per-particle values as cells centred on the particles."""
    ny1, nx1 = values.shape
    g = pv.ImageData(dimensions=(nx1 + 1, ny1 + 1, 1), origin=(-0.5, -float(ny1) + 0.5, 0.0),
                     spacing=(1.0, 1.0, 1.0))
    g.cell_data[name] = np.asarray(values, dtype=float)[::-1, :].ravel()
    return g


def fmt_clim(lo: float, hi: float) -> str:
    """printf format for colour-bar labels spanning [lo, hi]."""
    span = max(abs(lo), abs(hi))
    if span == 0 or 1e-2 <= span < 1e3:
        return "%.3g"
    return "%.1e"


class Figure:
    """A grid of panels rendered off-screen into one PNG.

    shape: (rows, cols); panel: (width, height) px of one panel. Use :meth:`field`,
    :meth:`pattern`, :meth:`chart` and :meth:`note` per panel, then :meth:`save`.
    """

    def __init__(self, shape: tuple[int, int], panel: tuple[int, int] = (330, 360)):
        self.shape = shape
        self.panel = panel
        w, h = shape[1] * panel[0], shape[0] * panel[1]
        self.pl = pv.Plotter(off_screen=True, shape=shape, window_size=(w, h), border=False)
        self.pl.set_background("white")
        self._bars = 0

    @property
    def shape_px(self) -> tuple[int, int]:
        """(width, height) of the PNG in pixels."""
        return self.shape[1] * self.panel[0], self.shape[0] * self.panel[1]

    # ---------------------------------------------------------------- panels
    def _title(self, text: str, size: int = 12):
        """Centred title lines at the top of the current panel (fixed pixel size)."""
        actor = self.pl.add_text(safe_text(text), position=(self.panel[0] / 2.0,
                                                             self.panel[1] - 6.0),
                                 font_size=size, color="black")
        prop = actor.GetTextProperty()
        prop.SetJustificationToCentered()
        prop.SetVerticalJustificationToTop()
        prop.SetFontSize(size + 2)

    def _frame(self, nx: float, ny: float, x0: float = 0.0, y0: float = 0.0,
               bottom: float = 0.24, top: float = 0.14):
        """Top-down parallel camera fitting the box [x0, x0+nx] x [y0-ny, y0] between a
        title band (``top`` of the panel height) and a colour-bar band (``bottom``)."""
        w, h = self.panel
        f = 1.0 - bottom - top
        aspect = w / h
        scale = max(ny / (2 * f), nx / (2 * 0.92 * aspect))
        cx, cy = x0 + nx / 2.0, y0 - ny / 2.0
        yc = bottom + f / 2.0  # where the box centre sits, as a fraction of the height
        fy = cy - (yc - 0.5) * 2 * scale
        cam = self.pl.camera
        cam.parallel_projection = True
        cam.focal_point = (cx, fy, 0.0)
        cam.position = (cx, fy, 10.0 * max(nx, ny, 1))
        cam.up = (0.0, 1.0, 0.0)
        cam.parallel_scale = scale

    def _bar_args(self, title: str, fmt: str) -> dict:
        self._bars += 1
        # pyvista keys colour bars by title: make every one unique (trailing spaces only)
        return dict(title=safe_text(title) + " " * self._bars, vertical=False, position_x=0.1,
                    position_y=0.035, width=0.8, height=0.1, title_font_size=13,
                    label_font_size=12, fmt=fmt, n_labels=2, color="black", shadow=False,
                    font_family="arial")

    def _bar_labels_below(self, actor) -> None:
        # horizontal bar: title above, tick labels below (they overlap otherwise)
        bar = self.pl.scalar_bars[actor] if isinstance(actor, str) else actor
        bar.SetTextPositionToPrecedeScalarBar()

    def field(self, row: int, col: int, mesh, title: str, bar_title: str,
              clim: tuple[float, float] | None = None, cmap: str = "viridis",
              extent: tuple[float, float, float, float] | None = None,
              lines: list | None = None, arrows: tuple | None = None):
        """A colour map of ``mesh`` cell data ``v``; extent = (x0, y0, width, height).

        lines: extra polylines [(points (k, 3), colour, width)]; arrows: (centres (k, 3),
        vectors (k, 3)) drawn in black on top.
        """
        self.pl.subplot(row, col)
        v = mesh.cell_data["v"]
        finite = v[np.isfinite(v)]
        if clim is None:
            clim = (float(finite.min()), float(finite.max())) if finite.size else (0.0, 1.0)
        if clim[0] == clim[1]:
            clim = (clim[0] - 0.5 * (abs(clim[0]) or 1.0), clim[1] + 0.5 * (abs(clim[1]) or 1.0))
        args = self._bar_args(bar_title, fmt_clim(*clim))
        self.pl.add_mesh(mesh, scalars="v", cmap=cmap, clim=clim, show_edges=False,
                         lighting=False, nan_color="lightgray", scalar_bar_args=args)
        self._bar_labels_below(args["title"])
        self.pl.add_mesh(mesh.outline(), color="gray", line_width=1)
        for pts, colour, width in lines or []:
            self.pl.add_mesh(pv.lines_from_points(pts), color=colour, line_width=width)
        if arrows is not None:
            centres, vectors = arrows
            pd = pv.PolyData(centres)
            pd["vec"] = vectors
            glyphs = pd.glyph(orient="vec", scale="vec", factor=1.0,
                              geom=pv.Arrow(tip_length=0.35, tip_radius=0.16,
                                            shaft_radius=0.06))
            self.pl.add_mesh(glyphs, color="#FF2A00", lighting=False)
        self._title(title)
        if extent is None:
            b = mesh.bounds
            extent = (b[0], b[3], b[1] - b[0], b[3] - b[2])
        x0, y0, w, h = extent
        self._frame(w, h, x0, y0)

    def pattern(self, row: int, col: int, liquid: np.ndarray, front_depth: np.ndarray,
                title: str, legend: str = "black air, white liquid, red front"):
        """Air (black) and liquid (white) pores with the drying-front line (red)."""
        self.pl.subplot(row, col)
        ny, nx = liquid.shape
        mesh = pore_mesh(liquid.astype(float))
        self.pl.add_mesh(mesh, scalars="v", cmap=["black", "white"], clim=(0, 1),
                         show_scalar_bar=False, lighting=False)
        self.pl.add_mesh(mesh.outline(), color="gray", line_width=1)
        self.pl.add_mesh(pv.lines_from_points(front_line(front_depth)), color="red",
                         line_width=3)
        self._title(title)
        self.pl.add_text(legend, position=(6, 8), font_size=7, color="black")
        self._frame(nx, ny, bottom=0.12)

    def chart(self, row: int, col: int):
        """A :class:`pyvista.Chart2D` filling the panel (returned for plotting)."""
        self.pl.subplot(row, col)
        ch = pv.Chart2D()
        ch.background_color = "white"
        ch.x_axis.label_size = 15
        ch.y_axis.label_size = 15
        ch.x_axis.tick_label_size = 13
        ch.y_axis.tick_label_size = 13
        ch.GetTitleProperties().SetFontSize(15)
        ch.GetTitleProperties().SetBold(True)
        ch.legend.SetLabelSize(12)
        self.pl.add_chart(ch)
        return ch

    def text3d(self, text: str, centre: tuple[float, float], height: float,
               colour: str = "black", align: str = "center") -> None:
        """World-space text (one mesh per line, each ``height`` tall, lines stacked),
        centred on ``centre`` (or right-aligned to it with align="right")."""
        lines = safe_text(text).split("\n")
        gap = 1.35 * height
        y0 = centre[1] + gap * (len(lines) - 1) / 2.0
        for k, line in enumerate(lines):
            if not line.strip():
                continue
            mesh = pv.Text3D(line, depth=0.0, height=height)
            b = mesh.bounds
            w = b[1] - b[0]
            cx = centre[0] - w / 2.0 if align == "right" else centre[0]
            mesh.translate((cx - (b[0] + b[1]) / 2.0, y0 - k * gap - (b[2] + b[3]) / 2.0,
                            0.2 - b[4]), inplace=True)
            self.pl.add_mesh(mesh, color=colour, lighting=False)

    def note(self, row: int, col: int, text: str, size: int = 11):
        """A panel holding only text (for a missing field, with the reason)."""
        self.pl.subplot(row, col)
        self.pl.add_text(safe_text(text), position="upper_left", font_size=size, color="black")

    def save(self, path: str | Path) -> Path:
        path = Path(path)
        self.pl.screenshot(str(path), transparent_background=False)
        self.pl.close()
        return path


def front_line(front_depth: np.ndarray) -> np.ndarray:
    """Step polyline (k, 3) along the drying front: per column i, the bottom edge of its
    deepest open-face-connected air pore (depth d -> y = -(d+1)); -1 (none) -> the top."""
    pts = []
    for i, d in enumerate(np.asarray(front_depth, dtype=int)):
        y = -(d + 1.0) if d >= 0 else 0.0
        pts += [(i, y, 0.05), (i + 1, y, 0.05)]
    return np.array(pts, dtype=float)
