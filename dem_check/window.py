"""The largest sphere that passes through a ring of spheres: throat apertures from positions.

Pure geometry, independent of netmodel's window formula: nothing here calls netmodel or
YADE, and no lattice direction, overlap or small-displacement assumption is built in.

A throat (spec §1) crosses the contact between two in-plane neighbours p1, p2; in the third
dimension the layer repeats with period P (spec §4: P = 2a), so the throat's window is the
ring p1, p2, p2 + P e_z, p1 + P e_z (:func:`window_ring`). A sphere passes through a ring
of spheres (centres c_k, radii R_k) whose centres lie in one plane exactly when it fits,
somewhere on the plane inside the ring's polygon, between all of them: its largest radius
is

    r = max over x in the polygon of  min_k ( |x - c_k| - R_k ).

(Off the plane the clearance to every c_k only grows, by the reflection symmetry of the
ring, so the passage's bottleneck is in the plane; leaving the polygon means crossing the
line of two ring spheres, which touch or overlap in a closed window.) The function inside
is a minimum of distance functions, none of which has a maximum inside the polygon, and
along a bisector of two of them the distance grows away from their midpoint; so the
maximum is at a point equidistant (in clearance) from three centres inside the polygon, at
a point of the polygon's boundary equidistant from two, or at a vertex.
:func:`largest_passing_sphere` enumerates exactly these candidates (each a closed-form
root of a quadratic) and keeps the best: an exact construction, no iteration, no starting
point. A negative radius means the ring is closed even for a point.

Units: metres throughout.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

__all__ = ["PassingSphere", "window_ring", "largest_passing_sphere", "throat_window_radii"]


@dataclass(frozen=True)
class PassingSphere:
    """The largest sphere through a ring of spheres.

    radius: its radius (m; < 0: the ring is closed); centre: (3,) its centre (m), on the
    ring's plane; touching: indices of the ring spheres it touches (clearance within
    1e-12 of the ring's size of the smallest).
    """

    radius: float
    centre: np.ndarray
    touching: tuple


def window_ring(p1, p2, period: float) -> np.ndarray:
    """The window ring of a throat: (4, 3) centres p1, p2, p2 + P e_z, p1 + P e_z (m), in
    ring order.

    p1, p2: centres of the two in-plane neighbours, 2 or 3 components (m; a 2-D point gets
    z = 0); period: P, the out-of-plane distance between a particle and its image (m).
    """
    a = np.zeros(3)
    b = np.zeros(3)
    p1 = np.asarray(p1, dtype=float)
    p2 = np.asarray(p2, dtype=float)
    a[:p1.size] = p1
    b[:p2.size] = p2
    lift = np.array([0.0, 0.0, float(period)])
    return np.stack([a, b, b + lift, a + lift])


def _plane(centres: np.ndarray, coplanar_tol: float):
    """(origin, basis (2, 3), 2-D coordinates (k, 2), size) of the ring's plane."""
    origin = centres.mean(axis=0)
    rel = centres - origin
    size = float(np.max(np.linalg.norm(rel, axis=1)))
    if not size > 0:
        raise ValueError("window ring: all centres coincide")
    _, sv, vt = np.linalg.svd(rel)
    if sv[1] <= 1e-12 * size:
        raise ValueError("window ring: the centres are collinear, the window has no area")
    off = float(np.max(np.abs(rel @ vt[2])))
    if off > coplanar_tol * size:
        raise ValueError(f"window ring: the centres are not coplanar (out of plane by "
                         f"{off:.3e} m, {off / size:.1e} of the ring size; allowed "
                         f"{coplanar_tol:g})")
    basis = vt[:2]
    return origin, basis, rel @ basis.T, size


def _convex_orientation(poly: np.ndarray, size: float) -> float:
    """+1 / -1 for a counter-clockwise / clockwise convex polygon; ValueError otherwise."""
    edges = np.roll(poly, -1, axis=0) - poly
    turn = edges[:, 0] * np.roll(edges, -1, axis=0)[:, 1] - edges[:, 1] * np.roll(edges, -1,
                                                                                 axis=0)[:, 0]
    tol = 1e-12 * size * size
    if np.all(turn > -tol):
        return 1.0
    if np.all(turn < tol):
        return -1.0
    raise ValueError("window ring: the centres, in the given order, are not a convex polygon")


def _inside(x: np.ndarray, poly: np.ndarray, orient: float, tol: float) -> bool:
    edges = np.roll(poly, -1, axis=0) - poly
    rel = x[None, :] - poly
    cross = edges[:, 0] * rel[:, 1] - edges[:, 1] * rel[:, 0]
    return bool(np.all(orient * cross >= -tol * np.linalg.norm(edges, axis=1)))


def _quadratic_roots(qa: float, qb: float, qc: float, scale: float) -> list[float]:
    """Real roots of qa t^2 + qb t + qc = 0 (a linear or constant equation if qa ~ 0)."""
    if abs(qa) <= 1e-14 * (abs(qb) / scale + abs(qc) / scale ** 2):
        return [] if qb == 0 else [-qc / qb]
    disc = qb * qb - 4.0 * qa * qc
    if disc < 0:
        if disc > -1e-12 * qb * qb:
            disc = 0.0
        else:
            return []
    root = np.sqrt(disc)
    # the stable pair of formulas (no cancellation)
    q = -0.5 * (qb + np.copysign(root, qb)) if qb != 0 else -0.5 * root
    out = [q / qa]
    if q != 0:
        out.append(qc / q)
    return out


def _three_way(c: np.ndarray, r: np.ndarray, scale: float) -> list[np.ndarray]:
    """Points x (2-D) with |x - c_k| - r_k equal for the three given circles (<= 2)."""
    # |x - c_k|^2 = (t + r_k)^2; differences of pairs are linear in (x, t):
    # 2 (c_0 - c_k) . x - 2 (r_k - r_0) t = r_k^2 - r_0^2 - |c_k|^2 + |c_0|^2,  k = 1, 2
    A = 2.0 * np.array([c[0] - c[1], c[0] - c[2]])
    if abs(np.linalg.det(A)) <= 1e-12 * np.max(np.abs(A)) ** 2:
        return []  # collinear centres: no finite three-way point
    rhs0 = np.array([r[k] ** 2 - r[0] ** 2 - c[k] @ c[k] + c[0] @ c[0] for k in (1, 2)])
    rhs1 = np.array([2.0 * (r[k] - r[0]) for k in (1, 2)])
    x0 = np.linalg.solve(A, rhs0)
    x1 = np.linalg.solve(A, rhs1)  # x = x0 + x1 t
    d = x0 - c[0]
    roots = _quadratic_roots(x1 @ x1 - 1.0, 2.0 * (x1 @ d - r[0]), d @ d - r[0] ** 2, scale)
    return [x0 + x1 * t for t in roots if t + r[0] >= -1e-12 * scale]


def _two_way_on_segment(v0, v1, ci, ri, cj, rj, scale: float) -> list[np.ndarray]:
    """Points x = v0 + s (v1 - v0), s in [0, 1], with |x - ci| - ri = |x - cj| - rj."""
    e = v1 - v0
    # A(s) = |x - ci|^2, B(s) = |x - cj|^2 have the same s^2 term, so A - B = lin(s);
    # sqrt(A) - sqrt(B) = dr  =>  (A - B - dr^2)^2 = 4 dr^2 B  (a quadratic in s)
    dr = ri - rj
    fi, fj = v0 - ci, v0 - cj
    l0 = fi @ fi - fj @ fj - dr * dr
    l1 = 2.0 * (e @ (fi - fj))
    b2, b1, b0 = e @ e, 2.0 * (e @ fj), fj @ fj
    if dr == 0.0:
        roots = [] if l1 == 0 else [-l0 / l1]
    else:
        w = 4.0 * dr * dr
        roots = _quadratic_roots(l1 * l1 - w * b2, 2.0 * l0 * l1 - w * b1, l0 * l0 - w * b0,
                                 1.0)
    out = []
    for s in roots:
        if -1e-12 <= s <= 1.0 + 1e-12:
            x = v0 + min(max(s, 0.0), 1.0) * e
            # squaring admits the other branch (sqrt(A) + sqrt(B) = |dr|): keep true roots
            if abs((np.linalg.norm(x - ci) - ri) - (np.linalg.norm(x - cj) - rj)) <= 1e-9 * scale:
                out.append(x)
    return out


def largest_passing_sphere(centres, radii, *, coplanar_tol: float = 1e-9) -> PassingSphere:
    """The largest sphere that passes through a ring of spheres (exact construction).

    centres: (k, 3) sphere centres (m), k >= 3, in ring order (consecutive spheres are
    neighbours on the ring), coplanar and forming a convex polygon in that order; radii:
    (k,) or one radius (m). coplanar_tol: largest allowed distance of a centre from the
    ring's best-fit plane, as a fraction of the ring size (a ring of two particles and
    their periodic images is exactly planar; this only absorbs rounding).

    Returns the radius (m) and centre of the largest sphere through the ring (module
    docstring). Raises ValueError for fewer than 3 centres, coincident, collinear,
    non-coplanar or non-convex rings, or negative radii.
    """
    c3 = np.asarray(centres, dtype=float)
    if c3.ndim != 2 or c3.shape[1] != 3 or c3.shape[0] < 3:
        raise ValueError(f"window ring: centres must have shape (k >= 3, 3), got {c3.shape}")
    if not np.all(np.isfinite(c3)):
        raise ValueError("window ring: centres must be finite (m)")
    rad = np.broadcast_to(np.asarray(radii, dtype=float), (c3.shape[0],)).copy()
    if not np.all(np.isfinite(rad)) or np.any(rad < 0):
        raise ValueError("window ring: radii must be finite and >= 0 (m)")
    origin, basis, poly, size = _plane(c3, coplanar_tol)
    orient = _convex_orientation(poly, size)
    k = poly.shape[0]

    def clearance(x):
        return float(np.min(np.linalg.norm(poly - x[None, :], axis=1) - rad))

    candidates = [poly[i] for i in range(k)]
    for trio in itertools.combinations(range(k), 3):
        idx = list(trio)
        for x in _three_way(poly[idx], rad[idx], size):
            if _inside(x, poly, orient, 1e-12 * size):
                candidates.append(x)
    for a in range(k):
        v0, v1 = poly[a], poly[(a + 1) % k]
        for i, j in itertools.combinations(range(k), 2):
            candidates.extend(_two_way_on_segment(v0, v1, poly[i], rad[i], poly[j], rad[j],
                                                  size))
    values = np.array([clearance(x) for x in candidates])
    best = int(np.argmax(values))
    x = candidates[best]
    gaps = np.linalg.norm(poly - x[None, :], axis=1) - rad
    touching = tuple(int(i) for i in np.flatnonzero(gaps <= values[best] + 1e-12 * size))
    return PassingSphere(radius=float(values[best]), centre=origin + x @ basis,
                         touching=touching)


def throat_window_radii(displacement, spacing: float, radius: float, period: float):
    """The window radius of every throat of a lattice state, from particle positions (m).

    displacement: (ny+1, nx+1, 2) particle displacements (m) from the square lattice of
    centre spacing ``spacing`` (m): particle (I, J) sits at (I s, J s) + u[J, I] (project
    axes, [J, I] layout; the DEM's positions are stored this way). radius: R (m), every
    particle; period: P, the out-of-plane distance of the images (m; spec §4: 2a).

    Throats (spec §1): vertical throat (i, j), between pores (i, j-1) and (i, j), crosses
    the contact of particles (I=i, J=j) and (i+1, j); horizontal throat (i, j), between
    pores (i, j) and (i+1, j), crosses that of (i+1, j) and (i+1, j+1). Each throat's
    window is the ring of those two particles and their images (:func:`window_ring`), in
    their actual positions (transverse offsets included). Each ring is built about its
    first particle's lattice site, p1 = u1 and p2 = s e + u2, so the radii keep the
    precision of the displacements (absolute coordinates ~ n s would cost eps n s).
    Returns (vertical (ny, nx), horizontal (ny, nx-1)) radii of the largest passing
    spheres (m); NaN where a ring is degenerate (its two particles at one point, so the
    window has no area), which only a packing far off the lattice can produce.
    """
    u = np.asarray(displacement, dtype=float)
    if u.ndim != 3 or u.shape[2] != 2:
        raise ValueError(f"displacement must have shape (ny+1, nx+1, 2), got {u.shape}")
    ny, nx = u.shape[0] - 1, u.shape[1] - 1
    ex = np.array([float(spacing), 0.0])
    ey = np.array([0.0, float(spacing)])
    vertical = np.empty((ny, nx))
    horizontal = np.empty((ny, max(nx - 1, 0)))

    def radius_of(p1, p2):
        try:
            return largest_passing_sphere(window_ring(p1, p2, period), radius).radius
        except ValueError:  # coincident or collinear ring
            return float("nan")

    for j in range(ny):
        for i in range(nx):
            vertical[j, i] = radius_of(u[j, i], ex + u[j, i + 1])
        for i in range(nx - 1):
            horizontal[j, i] = radius_of(u[j, i + 1], ey + u[j + 1, i + 1])
    return vertical, horizontal
