"""Figures of merit read off stored result fields (reading and differencing only, no physics).

All functions take a :class:`validation.inputs.H5Input` of kind ``netmodel`` and return
plain numbers; dimensionless unless a unit is given.
"""

from __future__ import annotations

import math

import numpy as np

from .inputs import H5Input

__all__ = ["volume_balance_error", "nonfinite_count", "series_max", "case_summary",
           "LEFT_LATTICE_OVER_R"]

#: |u| / R above which a particle has left its lattice site: the small-displacement lattice
#: (and its contact list) no longer describes the packing. The same threshold dem_check
#: uses to call a DEM packing "buckled" (max |u|/R > 0.5).
LEFT_LATTICE_OVER_R = 0.5


def volume_balance_error(res: H5Input) -> float:
    """max over events k >= 1 of |1 - S_k - int_0^{t~_k} e~ dt~| / (1 - S_k) (-).

    e~ is piecewise constant (row k holds from event k to event k+1), so the integral is the
    running sum of rate_nd[k] (t~[k+1] - t~[k]). Rows with 1 - S_k <= 0 (none in a valid run
    after row 0) are compared absolutely. NaN if the series is too short (< 2 rows).
    """
    t = np.asarray(res.ds("series/time_nd"), dtype=float)
    s = np.asarray(res.ds("series/saturation"), dtype=float)
    e = np.asarray(res.ds("series/rate_nd"), dtype=float)
    if t.size < 2:
        return float("nan")
    integral = np.concatenate([[0.0], np.cumsum(e[:-1] * np.diff(t))])
    lost = 1.0 - s
    with np.errstate(divide="ignore", invalid="ignore"):
        err = np.abs(lost - integral) / np.where(lost > 0, lost, 1.0)
    err = err[1:]
    if not np.all(np.isfinite(err)):
        return float("inf")
    return float(err.max())


def nonfinite_count(res: H5Input) -> tuple[int, list[str]]:
    """NaN/inf values over every numeric dataset of the file, and the datasets holding them.

    No dataset of a netmodel drying result is NaN by design. The scan is recorded in the
    report's extract (root attrs ``validation_nonfinite_count``, ``..._where``,
    ``..._datasets``), which does not copy every array; on an extract the recorded scan of
    the original file is returned.
    """
    a = res.root_attrs
    if "validation_nonfinite_count" in a:
        where = str(a.get("validation_nonfinite_where", ""))
        return int(a["validation_nonfinite_count"]), [w for w in where.split(",") if w]
    total, where = 0, []
    names = res.all_datasets()
    for name in names:
        v = res.peek(name)
        if isinstance(v, np.ndarray) and v.dtype.kind in "fc":
            bad = int(np.count_nonzero(~np.isfinite(v)))
        elif isinstance(v, (float, np.floating)):
            bad = int(not math.isfinite(float(v)))
        else:
            continue
        if bad:
            total += bad
            where.append(name)
    res.extract_attrs.update(validation_nonfinite_count=total,
                             validation_nonfinite_where=",".join(where),
                             validation_nonfinite_datasets=len(names))
    return total, where


def series_max(res: H5Input, name: str) -> float:
    """Max of ``/series/<name>`` over all rows (NaN if absent or empty)."""
    if not res.has(f"series/{name}"):
        return float("nan")
    v = np.asarray(res.ds(f"series/{name}"), dtype=float)
    return float(np.nanmax(v)) if v.size and np.any(np.isfinite(v)) else float("nan")


def case_summary(res: H5Input) -> dict:
    """Every per-case number of the stability table, read from one netmodel result.

    Keys: complete, stop_reason, events, S_BT, t_BT, e_BT (NaN without breakthrough),
    S_min, S_monotone (S never rises), t_monotone (t~ never falls), volume_balance,
    residual_max (max /series/mechanics_residual), open_contacts_max, open_contact_events
    (events >= 1 with an open contact), non_unique_events (newton_2d: events after which
    the branch search found >= 2 stable equilibria), fallbacks (sum),
    clipped_max, max_u_over_R, unconverged (events), min_eig_row0 and min_eig_min
    (newton_2d, -), unstable_events (newton_2d rows >= 1 with eigenvalue < 0), nonfinite,
    nonfinite_where, wall_time_s (/timing, s), mechanics_solve_s (s).
    """
    a = res.attrs("/")
    s = np.asarray(res.ds("series/saturation"), dtype=float)
    t = np.asarray(res.ds("series/time_nd"), dtype=float)
    out = dict(complete=bool(a.get("complete", False)), stop_reason=str(a.get("stop_reason", "")),
               events=int(s.size - 1))
    bt = res.attrs("breakthrough") if res.has("breakthrough") else {}
    out["S_BT"] = float(bt.get("saturation", np.nan))
    out["t_BT"] = float(bt.get("time_nd", np.nan))
    out["e_BT"] = float(bt.get("rate_nd", np.nan))
    with np.errstate(invalid="ignore"):
        out["S_min"] = float(np.min(s)) if s.size else float("nan")
        out["S_monotone"] = bool(np.all(np.diff(s) <= 1e-12)) if s.size > 1 else True
        out["t_monotone"] = bool(np.all(np.diff(t) >= 0)) if t.size > 1 else True
    out["volume_balance"] = volume_balance_error(res)
    out["residual_max"] = series_max(res, "mechanics_residual")
    out["open_contacts_max"] = series_max(res, "open_contacts")
    out["fallbacks"] = (int(np.sum(res.ds("series/mechanics_fallbacks")))
                        if res.has("series/mechanics_fallbacks") else 0)
    out["clipped_max"] = series_max(res, "clipped_throats")
    out["max_u_over_R"] = series_max(res, "max_displacement_over_R")
    mech = res.attrs("mechanics") if res.has("mechanics") else {}
    out["large_displacement_events"] = int(mech.get("large_displacement_events", 0))
    out["non_unique_events"] = int(mech.get("non_unique_events", 0))
    out["open_contact_events"] = (int(np.count_nonzero(np.asarray(res.ds("series/open_contacts"))
                                                       [1:] > 0))
                                  if res.has("series/open_contacts") else 0)
    out["unconverged"] = (int(np.count_nonzero(~np.asarray(res.ds("series/mechanics_converged"),
                                                             dtype=bool)))
                          if res.has("series/mechanics_converged") else 0)
    if res.has("series/min_tangent_eigenvalue_over_K"):
        lam = np.asarray(res.ds("series/min_tangent_eigenvalue_over_K"), dtype=float)
        out["min_eig_row0"] = float(lam[0])
        out["min_eig_min"] = float(np.nanmin(lam)) if np.any(np.isfinite(lam)) else float("nan")
        out["unstable_events"] = int(np.count_nonzero(lam[1:] < 0))
    else:
        out["min_eig_row0"] = out["min_eig_min"] = float("nan")
        out["unstable_events"] = 0
    out["nonfinite"], out["nonfinite_where"] = nonfinite_count(res)
    timing = res.attrs("timing") if res.has("timing") else {}
    out["wall_time_s"] = float(timing.get("wall_time_s", np.nan))
    out["mechanics_solve_s"] = float(timing.get("mechanics_solve_s", np.nan))
    return out
