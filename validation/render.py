"""Figure sheets: pyvista renders the lattice fields, matplotlib lays them out.

Geometry is drawn in lattice units (one pore = one unit square, x to the right, depth
down): pore (i, j) covers x in [i, i+1], depth in [j, j+1]; particle (I, J) sits at
x = I, depth J (the pore corners). pyvista renders a field (cells, arrows, lines) into an
image with a parallel camera framing exactly its extent; matplotlib places that image on
axes in pore units, adds titles with proper symbols, one colour bar per group of panels that
share a colour scale, a scale bar in particle radii R, greyed panels for what cannot be drawn
(a failed or unconverged solve), and the 2-D charts. Every function only draws arrays it is
given.

Each saved PNG carries a ``panels`` text chunk (JSON): for every panel its name, state
("field", "uniform", "chart" or "greyed"), label, colour-scale group and limits, its pixel box and the
boxes of what is drawn over the field (the scale bar), so tests can check every panel of a
committed figure (:func:`read_panels`).
"""

from __future__ import annotations

import io
import json
import math
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

__all__ = ["pv", "Sheet", "Panel", "pore_mesh", "particle_mesh", "PALETTE", "GREY",
           "read_panels", "front_line"]

os.environ.setdefault("PYVISTA_OFF_SCREEN", "true")
import pyvista as pv  # noqa: E402

pv.OFF_SCREEN = True
try:
    pv.vtk_verbosity("off")  # no "bad X server connection" chatter on headless machines
except Exception:  # pragma: no cover - older pyvista
    pass

import matplotlib  # noqa: E402  (a pyvista dependency: its colour maps)

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib import colors as mcolors  # noqa: E402
from matplotlib.ticker import MaxNLocator  # noqa: E402

#: line/marker colours (colour-blind-safe Okabe-Ito order)
PALETTE = ["#0072B2", "#D55E00", "#009E73", "#CC79A7", "#E69F00", "#56B4E9", "#000000",
           "#F0E442"]
#: fill of a greyed panel (a field that is not drawn: failed / unconverged solve)
GREY = "#c8c8c8"
#: pixels of one rendered field image along its longer side (downsampled by matplotlib)
RENDER_PX = 480
DPI = 100

STYLE = {"font.size": 9, "axes.titlesize": 9, "axes.labelsize": 9, "xtick.labelsize": 8,
         "ytick.labelsize": 8, "legend.fontsize": 8, "font.family": "DejaVu Sans",
         "mathtext.fontset": "dejavusans", "savefig.facecolor": "white",
         "figure.facecolor": "white", "axes.grid": False}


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


def front_line(front_depth: np.ndarray) -> np.ndarray:
    """Step polyline (k, 3) along the drying front: per column i, the bottom edge of its
    deepest open-face-connected air pore (depth d -> y = -(d+1)); -1 (none) -> the top."""
    pts = []
    for i, d in enumerate(np.asarray(front_depth, dtype=int)):
        y = -(d + 1.0) if d >= 0 else 0.0
        pts += [(i, y, 0.05), (i + 1, y, 0.05)]
    return np.array(pts, dtype=float)


#: a symmetric-log colour scale is linear within +-SYMLOG_LINEAR x its limit (two decades
#: of logarithmic scale outside it)
SYMLOG_LINEAR = 1e-2


def make_norm(clim, log: bool | str = False):
    """Colour norm for limits ``clim``: linear, log=True: logarithmic, log="symlog":
    symmetric logarithmic (linear within +-SYMLOG_LINEAR of the larger limit)."""
    lo, hi = float(clim[0]), float(clim[1])
    if log == "symlog":
        m = max(abs(lo), abs(hi)) or 1.0
        return mcolors.SymLogNorm(SYMLOG_LINEAR * m, linscale=0.5, vmin=lo, vmax=hi, base=10,
                                  clip=True)
    if log:
        return mcolors.LogNorm(lo, hi, clip=True)
    if lo == hi:
        lo, hi = lo - 0.5 * (abs(lo) or 1.0), hi + 0.5 * (abs(hi) or 1.0)
    return mcolors.Normalize(lo, hi, clip=True)


def render_field(mesh, cmap, norm, extent, arrows=None, lines=(), nan_colour="#e8e8e8",
                 size=None):
    """RGB image (h, w, 3) of ``mesh`` cell data ``v`` coloured by matplotlib's ``cmap`` and
    ``norm`` (so the colour bar drawn by matplotlib is exact), rendered by pyvista with a
    parallel camera framing extent = (x0, y_top, width, height) in world units (y up);
    size: (width, height) px (default: RENDER_PX along the longer side).

    arrows: (centres (k, 3), vectors (k, 3)) drawn as red glyphs; lines: [(points (k, 3),
    colour, width px)]."""
    x0, y0, w, h = extent
    if size is not None:
        W, H = size
    elif w >= h:
        W, H = RENDER_PX, max(8, int(round(RENDER_PX * h / w)))
    else:
        W, H = max(8, int(round(RENDER_PX * w / h))), RENDER_PX
    v = np.asarray(mesh.cell_data["v"], dtype=float)
    cm = plt.get_cmap(cmap)
    rgb = np.array(cm(norm(np.where(np.isfinite(v), v, np.nan))), dtype=float)[:, :3]
    rgb[~np.isfinite(v)] = mcolors.to_rgb(nan_colour)
    m = mesh.copy()
    m.cell_data["rgb"] = (rgb * 255).round().astype(np.uint8)
    pl = pv.Plotter(off_screen=True, window_size=(W, H), border=False)
    pl.set_background("white")
    pl.add_mesh(m, scalars="rgb", rgb=True, show_scalar_bar=False, lighting=False)
    for pts, colour, width in lines:
        pl.add_mesh(pv.lines_from_points(pts), color=colour, line_width=width, lighting=False)
    if arrows is not None:
        centres, vectors = arrows
        pd = pv.PolyData(centres)
        pd["vec"] = vectors
        glyphs = pd.glyph(orient="vec", scale="vec", factor=1.0,
                          geom=pv.Arrow(tip_length=0.35, tip_radius=0.16, shaft_radius=0.06))
        if glyphs.n_points:
            pl.add_mesh(glyphs, color="#FF2A00", lighting=False)
    cam = pl.camera
    cam.parallel_projection = True
    cx, cy = x0 + w / 2.0, y0 - h / 2.0
    cam.focal_point = (cx, cy, 0.0)
    cam.position = (cx, cy, 10.0 * max(w, h, 1.0))
    cam.up = (0.0, 1.0, 0.0)
    cam.parallel_scale = h / 2.0
    img = np.asarray(pl.screenshot(return_img=True, transparent_background=False))[..., :3]
    pl.close()
    return img


def draw_scale_bar(ax, extent, length, text):
    """A scale bar of ``length`` (data units) labelled ``text`` in the lower left of a map
    drawn over ``extent`` = (x0, y0, width, height) with depth downwards; returns its
    artists."""
    x0, y0, w, h = extent
    xs = x0 + 0.06 * w
    yb = -(y0 - h) - 0.06 * h
    a1, = ax.plot([xs, xs + length], [yb, yb], color="white", lw=4.5, solid_capstyle="butt")
    a2, = ax.plot([xs, xs + length], [yb, yb], color="black", lw=2.5, solid_capstyle="butt")
    a3 = ax.text(xs + length / 2.0, yb - 0.025 * h, text, ha="center", va="bottom",
                 fontsize=8, color="black",
                 bbox=dict(boxstyle="round,pad=0.15", fc="white", ec="none", alpha=0.8))
    return [a1, a2, a3]


@dataclass
class Panel:
    name: str
    state: str  # "field" | "uniform" (a field of one colour, said so) | "chart" | "greyed"
    label: str = ""
    group: str = ""
    clim: tuple | None = None
    ax: object = None
    mappable: object = None
    overlays: list = field(default_factory=list)  # artists drawn over the field (scale bar)

    def record(self, fig_h: int) -> dict:
        bb = self.ax.get_window_extent()
        box = [int(round(bb.x0)), int(round(fig_h - bb.y1)), int(round(bb.x1)),
               int(round(fig_h - bb.y0))]  # left, top, right, bottom in image pixels
        masks = []
        r = self.ax.figure.canvas.get_renderer()
        for a in self.overlays:
            if hasattr(a, "get_bbox_patch"):  # text: its box
                ob, pad = (a.get_bbox_patch() or a).get_window_extent(r), 1
            else:  # a line: its extent does not include its width
                ob = a.get_window_extent(r)
                pad = int(math.ceil(a.get_linewidth() * self.ax.figure.dpi / 144.0)) + 1
            masks.append([int(math.floor(ob.x0)) - pad, int(math.floor(fig_h - ob.y1)) - pad,
                          int(math.ceil(ob.x1)) + pad, int(math.ceil(fig_h - ob.y0)) + pad])
        return dict(name=self.name, state=self.state, label=self.label, group=self.group,
                    clim=None if self.clim is None else [float(c) for c in self.clim],
                    box=box, overlays=masks)


class Sheet:
    """A grid of matplotlib axes; fields rendered by pyvista (:func:`render_field`).

    shape: (rows, cols); panel: (width, height) in inches of one panel (colour bars and
    titles included by constrained layout). Draw with :meth:`field`, :meth:`pattern`,
    :meth:`greyed`, :meth:`chart`; add shared colour bars with :meth:`colourbar`; then
    :meth:`save`.
    """

    def __init__(self, shape, panel=(2.6, 2.9), title: str = "", **gridspec):
        plt.rcParams.update(STYLE)
        self.shape = shape
        self.fig, axes = plt.subplots(*shape, figsize=(shape[1] * panel[0], shape[0] * panel[1]),
                                      dpi=DPI, squeeze=False, layout="constrained",
                                      gridspec_kw=gridspec or None)
        self.axes = axes
        self.panels: list[Panel] = []
        self._used = set()
        self._renders = []
        if title:
            self.fig.suptitle(title, fontsize=10)

    def ax(self, row, col):
        self._used.add((row, col))
        return self.axes[row][col]

    # ---------------------------------------------------------------- fields
    def field(self, row, col, mesh, title, name, clim, cmap="viridis", log=False,
              extent=None, arrows=None, lines=(), group="", scale=None):
        """A colour map of ``mesh`` cell data ``v`` on axes in pore units.

        extent: (x0, y_top, width, height) world box (default: the mesh bounds);
        scale: (length in lattice units, text) of the scale bar, e.g. (2, "4 R")."""
        ax = self.ax(row, col)
        if extent is None:
            b = mesh.bounds
            extent = (b[0], b[3], b[1] - b[0], b[3] - b[2])
        norm = make_norm(clim, log)
        x0, y0, w, h = extent
        ax.set_xlim(x0, x0 + w)
        ax.set_ylim(-(y0 - h), -y0)  # depth grows downwards
        ax.set_aspect("equal")
        # rendered in save(), once the layout fixes the axes' size in pixels (one rendered
        # pixel per PNG pixel: no resampling of the field)
        self._renders.append((ax, mesh, cmap, norm, extent, arrows, lines))
        ax.set_xlabel("x (pores)")
        ax.set_ylabel("depth (pores)")
        ax.xaxis.set_major_locator(MaxNLocator(nbins=5, integer=True))
        ax.yaxis.set_major_locator(MaxNLocator(nbins=5, integer=True))
        ax.set_title(title)
        overlays = draw_scale_bar(ax, extent, *scale) if scale is not None else []
        p = Panel(name, "field", title, group, tuple(norm_limits(norm)), ax)
        p.overlays = overlays
        v = np.asarray(mesh.cell_data["v"], dtype=float)
        v = v[np.isfinite(v)]
        nv = np.asarray(norm(v), dtype=float) if v.size else np.zeros(1)
        if v.size == 0 or float(nv.max() - nv.min()) < 1.0 / 256:
            # one colour of the 256-entry map: the field is uniform on this (shared) scale;
            # say so on the panel rather than leave a flat square
            lo, hi = (float(v.min()), float(v.max())) if v.size else (math.nan, math.nan)
            p.state = "uniform"
            p.label = f"{title}: uniform on this scale, {lo:.3g} to {hi:.3g}"
            ax.text(0.5, 0.5, f"uniform on this scale:\n{lo:.3g} to {hi:.3g}", ha="center",
                    va="center", transform=ax.transAxes, fontsize=8,
                    bbox=dict(boxstyle="round,pad=0.3", fc="white", ec="#888888"))
        p.mappable = matplotlib.cm.ScalarMappable(norm=norm, cmap=cmap)
        self.panels.append(p)
        return p


    def pattern(self, row, col, liquid, front_depth, title, name, scale=None):
        """Air (black) and liquid (white) pores with the drying-front line (red)."""
        ny, nx = liquid.shape
        p = self.field(row, col, pore_mesh(liquid.astype(float)), title, name, (0.0, 1.0),
                       cmap=mcolors.ListedColormap(["black", "white"]),
                       extent=(0.0, 0.0, float(nx), float(ny)),
                       lines=[(front_line(front_depth), "red", 3)], scale=scale)
        p.mappable = None
        return p

    def greyed(self, row, col, title, label, name, extent=None):
        """A panel for a field that is not drawn (a failed or unconverged solve, a DEM
        that left the lattice): grey, with the failure written on it."""
        ax = self.ax(row, col)
        ax.set_facecolor(GREY)
        if extent is not None:
            x0, y0, w, h = extent
            ax.set_xlim(x0, x0 + w)
            ax.set_ylim(-(y0 - h), -y0)
            ax.set_aspect("equal")
        ax.set_xticks([])
        ax.set_yticks([])
        for s in ax.spines.values():
            s.set_color("#888888")
        ax.set_title(title)
        ax.text(0.5, 0.5, label, ha="center", va="center", transform=ax.transAxes,
                fontsize=8, wrap=True, color="#222222")
        p = Panel(name, "greyed", f"{title}: {label}", "", None, ax)
        p.mappable = None
        self.panels.append(p)
        return p

    def chart(self, row, col, name, title=""):
        ax = self.ax(row, col)
        ax.grid(True, which="major", color="#dddddd", lw=0.6)
        if title:
            ax.set_title(title)
        p = Panel(name, "chart", title, "", None, ax)
        p.mappable = None
        self.panels.append(p)
        return ax

    def colourbar(self, panels, label, **kw):
        """One colour bar for ``panels`` (which must share their colour scale)."""
        drawn = [p for p in panels if p.state in ("field", "uniform") and p.mappable is not None]
        if not drawn:
            return None
        # greyed panels of the group give up the same room, so all panels are one size
        room = [p.ax for p in panels]
        lims = {tuple(p.clim) for p in drawn}
        assert len(lims) == 1, f"panels {[p.name for p in drawn]} do not share a colour scale"
        kw.setdefault("location", "bottom")
        kw.setdefault("shrink", 0.9)
        kw.setdefault("aspect", 25 * len(drawn))
        cb = self.fig.colorbar(drawn[0].mappable, ax=room, **kw)
        norm = drawn[0].mappable.norm
        if isinstance(norm, mcolors.SymLogNorm):  # decades either side of zero, no crowding
            m = max(abs(norm.vmin), abs(norm.vmax))
            ticks = [-m, -0.1 * m, 0.0, 0.1 * m, m]
            cb.set_ticks(ticks, labels=[f"{t:.1g}" for t in ticks])
        cb.set_label(label)
        return cb

    def blank(self, row, col):
        ax = self.ax(row, col)
        ax.set_axis_off()
        return ax

    def save(self, path) -> Path:
        path = Path(path)
        for r in range(self.shape[0]):
            for c in range(self.shape[1]):
                if (r, c) not in self._used:
                    self.axes[r][c].set_axis_off()
        self.fig.canvas.draw()
        for ax, mesh, cmap, norm, extent, arrows, lines in self._renders:
            bb = ax.get_window_extent()
            x0, y0, w, h = extent
            img = render_field(mesh, cmap, norm, extent, arrows=arrows, lines=lines,
                               size=(max(8, int(round(bb.width))), max(8, int(round(bb.height)))))
            ax.imshow(img, extent=(x0, x0 + w, -(y0 - h), -y0), interpolation="nearest",
                      aspect="equal")
        self.fig.canvas.draw()
        w, h = self.fig.canvas.get_width_height()
        records = [p.record(h) for p in self.panels]
        buf = io.BytesIO()
        self.fig.savefig(buf, dpi=DPI, format="png")
        plt.close(self.fig)
        # RGB (no alpha: the page is white) and optimised, with the panel records
        from PIL import Image, PngImagePlugin
        info = PngImagePlugin.PngInfo()
        info.add_text("panels", json.dumps(records))
        with Image.open(buf) as im:
            im.convert("RGB").save(path, format="PNG", optimize=True, pnginfo=info)
        self.size_px = (w, h)
        return path

    @property
    def shape_px(self):
        return self.size_px


def norm_limits(norm) -> tuple[float, float]:
    return float(norm.vmin), float(norm.vmax)


def read_panels(path) -> list[dict]:
    """The ``panels`` records :meth:`Sheet.save` wrote into a PNG (empty if none)."""
    from PIL import Image
    with Image.open(path) as im:
        text = im.info.get("panels") or getattr(im, "text", {}).get("panels")
    return json.loads(text) if text else []
