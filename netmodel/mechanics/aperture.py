"""Throat (window) radius as a function of the contact overlap it crosses (Eq. 7).

Geometry (spec §4): the throat crossing a contact is the window between the two
in-plane neighbours and their out-of-plane images, a rectangle of sides
(2a - h) x 2a; the largest sphere through it has radius

    r_geo(h) = sqrt(a^2 + (a - h/2)^2) - R            (m).

Eq. 7 of the paper is its linearisation,

    dr = -dh (1 - eps) / (2 sqrt(1 + (1 - eps)^2)),   eps = h / (2a).

Initial throat radii are random (disorder); the geometry only supplies
increments. Two update modes, selectable by name:

- ``"eq7"``  : the paper's scheme, r += Eq. 7 increment with h taken before the
               step and dh = h_after - h_before (first order per step, so the
               radii drift from ``"exact"`` by O(dh^2) per step).
- ``"exact"``: r = r_init + r_geo(h) - r_geo(h0), no accumulation error.

Radii are clipped from below at ``min_radius`` (default ``1e-3 a``, see
:data:`DEFAULT_MIN_RADIUS_FRACTION`), because a closed window (r <= 0) has no
capillary threshold; the number of clipped throats is returned so the caller
can report it. Open contacts (h <= 0) are fine here: the window simply widens.

Contact -> throat map (spec §1): vertical throat (i, j) crosses horizontal
contact [J=j, I=i], so it reads ``overlap_horizontal[:ny, :]``; horizontal
throat (i, j) crosses vertical contact [J=j, I=i+1], so it reads
``overlap_vertical[:, 1:nx]``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = [
    "DEFAULT_MIN_RADIUS_FRACTION",
    "RADIUS_UPDATE_MODES",
    "ThroatRadiusUpdate",
    "window_radius",
    "eq7_increment",
    "vertical_throat_overlap",
    "horizontal_throat_overlap",
    "updated_throat_radii",
    "update_throat_radii",
]

#: default lower clip of a throat radius, as a fraction of a (m / m)
DEFAULT_MIN_RADIUS_FRACTION = 1e-3

#: names accepted by ``mode``
RADIUS_UPDATE_MODES = ("eq7", "exact")


def window_radius(contact_overlap, a: float, R: float):
    """Geometric window radius r_geo(h) = sqrt(a^2 + (a - h/2)^2) - R (m).

    contact_overlap: h (m), any shape; a: half the lattice spacing (m);
    R: particle radius (m).
    """
    h = np.asarray(contact_overlap, dtype=float)
    half_side = a - 0.5 * h
    return np.sqrt(a * a + half_side * half_side) - R


def eq7_increment(contact_overlap, overlap_increment, a: float):
    """Eq. 7: dr = -dh (1 - eps) / (2 sqrt(1 + (1 - eps)^2)), eps = h / 2a (m).

    contact_overlap: h before the step (m); overlap_increment: dh (m);
    a: half the lattice spacing (m). Equals dh * d r_geo / dh at h.
    """
    one_minus_eps = 1.0 - np.asarray(contact_overlap, dtype=float) / (2.0 * a)
    return (-np.asarray(overlap_increment, dtype=float) * one_minus_eps
            / (2.0 * np.sqrt(1.0 + one_minus_eps * one_minus_eps)))


def vertical_throat_overlap(overlap_horizontal):
    """Overlap (m) of the contact each vertical throat crosses: shape (ny, nx).

    overlap_horizontal: horizontal contacts, shape (ny+1, nx), entry [J, I].
    The bottom-wall row J = ny carries no throat.
    """
    return np.asarray(overlap_horizontal)[:-1, :]


def horizontal_throat_overlap(overlap_vertical):
    """Overlap (m) of the contact each horizontal throat crosses: shape (ny, nx-1).

    overlap_vertical: vertical contacts, shape (ny, nx+1), entry [J, I].
    The wall columns I = 0 and I = nx carry no throat.
    """
    return np.asarray(overlap_vertical)[:, 1:-1]


@dataclass(frozen=True)
class ThroatRadiusUpdate:
    """New throat radii after a mechanics step.

    vertical: (ny, nx) radii of vertical throats (m); horizontal: (ny, nx-1) (m);
    clipped: number of throats whose radius fell below ``min_radius`` and was
    raised to it in this update.
    """

    vertical: np.ndarray
    horizontal: np.ndarray
    clipped: int


def _validate_mode(mode: str) -> None:
    if mode not in RADIUS_UPDATE_MODES:
        raise ValueError(
            f"throat radius update mode must be one of {RADIUS_UPDATE_MODES}, got {mode!r}")


def _new_radii(mode, radius, overlap_after, overlap_before, initial_radius,
               initial_overlap, a, R):
    if mode == "eq7":
        if overlap_before is None:
            raise ValueError("mode 'eq7' needs the overlaps before the step "
                             "(previous_overlap_horizontal, previous_overlap_vertical)")
        return radius + eq7_increment(overlap_before, overlap_after - overlap_before, a)
    if initial_radius is None or initial_overlap is None:
        raise ValueError("mode 'exact' needs initial_radius_vertical, "
                         "initial_radius_horizontal and initial_overlap (h0)")
    return (initial_radius + window_radius(overlap_after, a, R)
            - window_radius(initial_overlap, a, R))


def updated_throat_radii(
    throat_radius_vertical,
    throat_radius_horizontal,
    overlap_horizontal,
    overlap_vertical,
    *,
    mode: str,
    a: float,
    R: float,
    previous_overlap_horizontal=None,
    previous_overlap_vertical=None,
    initial_radius_vertical=None,
    initial_radius_horizontal=None,
    initial_overlap: float | None = None,
    min_radius: float | None = None,
) -> ThroatRadiusUpdate:
    """Throat radii after the contacts moved to new overlaps (pure; inputs untouched).

    throat_radius_vertical (ny, nx), throat_radius_horizontal (ny, nx-1): current
    radii (m), used by ``"eq7"``. overlap_horizontal (ny+1, nx), overlap_vertical
    (ny, nx+1): contact overlaps after the step (m). mode: ``"eq7"`` or ``"exact"``.
    a: half lattice spacing (m). R: particle radius (m).
    ``"eq7"`` needs previous_overlap_horizontal/vertical (overlaps before the step, m).
    ``"exact"`` needs initial_radius_vertical/horizontal (the random radii, m) and
    initial_overlap = h0 (m).
    min_radius: lower clip (m), default ``DEFAULT_MIN_RADIUS_FRACTION * a``.
    """
    _validate_mode(mode)
    if min_radius is None:
        min_radius = DEFAULT_MIN_RADIUS_FRACTION * a
    if not min_radius > 0.0:
        raise ValueError(f"min_radius must be > 0 m, got {min_radius!r}")
    h_v = vertical_throat_overlap(overlap_horizontal)
    h_h = horizontal_throat_overlap(overlap_vertical)
    prev_v = prev_h = None
    if previous_overlap_horizontal is not None:
        prev_v = vertical_throat_overlap(previous_overlap_horizontal)
    if previous_overlap_vertical is not None:
        prev_h = horizontal_throat_overlap(previous_overlap_vertical)
    if mode == "eq7" and (prev_v is None or prev_h is None):
        prev_v = prev_h = None  # let _new_radii raise one clear message
    r_v = _new_radii(mode, np.asarray(throat_radius_vertical, dtype=float), h_v, prev_v,
                     initial_radius_vertical, initial_overlap, a, R)
    r_h = _new_radii(mode, np.asarray(throat_radius_horizontal, dtype=float), h_h, prev_h,
                     initial_radius_horizontal, initial_overlap, a, R)
    low_v = r_v < min_radius
    low_h = r_h < min_radius
    clipped = int(np.count_nonzero(low_v) + np.count_nonzero(low_h))
    r_v = np.where(low_v, min_radius, r_v)
    r_h = np.where(low_h, min_radius, r_h)
    return ThroatRadiusUpdate(vertical=r_v, horizontal=r_h, clipped=clipped)


def update_throat_radii(throat_radius_vertical: np.ndarray,
                        throat_radius_horizontal: np.ndarray, *args, **kwargs) -> int:
    """In-place version of :func:`updated_throat_radii`; returns the number of clipped throats.

    throat_radius_vertical (ny, nx) and throat_radius_horizontal (ny, nx-1) are
    float arrays (m) overwritten with the new radii. All other arguments as in
    :func:`updated_throat_radii`.
    """
    update = updated_throat_radii(throat_radius_vertical, throat_radius_horizontal,
                                  *args, **kwargs)
    throat_radius_vertical[...] = update.vertical
    throat_radius_horizontal[...] = update.horizontal
    return update.clipped
