# cython: language_level=3, boundscheck=False, wraparound=False, cdivision=True
# cython: initializedcheck=False
"""Compiled stage (ii) of a drying event (optional; built by ``pip install``).

Stage (ii) is a few dozen NumPy calls on arrays of a few hundred to a few thousand menisci
and clusters, each paying its own call; these loops do the same arithmetic in one pass
each: the rigid runs' critical deficits, and for every model the next event and the
invasion throat. They compute what the NumPy rules they stand for compute,
operation by operation and in the same order (no contraction into fused multiply-adds:
the module is built with ``-ffp-contract=off``), so the engine gives the same numbers bit
for bit with or without them (tested; :mod:`netmodel.drying` falls back to NumPy where
the module is not built).
"""

from libc.math cimport sqrt
from libc.stdint cimport int64_t, uint8_t

cdef double INF = float("inf")


def critical_deficits(const int64_t[::1] owner, const double[::1] radius,
                      const int64_t[::1] throat, const double[::1] throat_radius4,
                      const int64_t[::1] n_pores, const uint8_t[::1] alive,
                      double pore_volume, double pi_6, double[::1] rmax, double[::1] out):
    """:func:`netmodel.clusters.critical_deficits` of menisci with owners ``owner``, radii
    ``radius`` (m) in throats ``throat`` whose r^4 is ``throat_radius4`` (m^4, per
    throat): V*_c (m^3) per cluster id into ``out``; ``rmax`` (per id, zeros on entry)
    receives the largest meniscus radius; ``pi_6`` = np.pi / 6. Per meniscus
    meniscus_volume(2 / rmax, r) as :mod:`netmodel.meniscus` evaluates it, summed per
    cluster in meniscus order (as np.bincount does)."""
    cdef Py_ssize_t k, c, n = owner.shape[0], n_ids = n_pores.shape[0]
    cdef double r, x, cap, s, one_s
    for k in range(n):
        if radius[k] > rmax[owner[k]]:
            rmax[owner[k]] = radius[k]
    for c in range(n_ids):
        out[c] = 0.0
    for k in range(n):
        r = radius[k]
        x = (2.0 / rmax[owner[k]]) * r / 2.0
        x = min(max(x, 0.0), 1.0)
        cap = 2.0 * x / r
        s = sqrt((1.0 - x) * (1.0 + x))
        one_s = 1.0 + s
        out[owner[k]] += pi_6 * cap * throat_radius4[throat[k]] * (2.0 + s) / (one_s * one_s)
    for c in range(n_ids):
        if not alive[c]:
            out[c] = INF
        elif n_pores[c] == 1:
            out[c] = pore_volume
        else:
            out[c] = min(out[c], n_pores[c] * pore_volume)


def next_event(const uint8_t[::1] alive, const double[::1] deficit,
               const double[::1] threshold, const double[::1] q, double critical_factor):
    """(burst, c_next, dt): whether any live cluster is at its threshold (deficit >=
    threshold * critical_factor, :func:`netmodel.drying.critical_clusters`), else the
    cluster that reaches its threshold first at rates ``q`` (m^3/s) and the time (s) until
    then (:func:`netmodel.drying.time_to_thresholds` and its first minimum; inf when no
    cluster evaporates)."""
    cdef Py_ssize_t c, n = alive.shape[0], best = 0
    cdef double tau, dt = INF
    for c in range(n):
        if alive[c] and deficit[c] >= threshold[c] * critical_factor:
            return True, -1, 0.0
    for c in range(n):
        if alive[c] and q[c] > 0:
            tau = (threshold[c] - deficit[c]) / q[c]
            if tau < dt:
                dt, best = tau, c
    return False, best, dt


def invasion_pore(const uint8_t[::1] alive, const double[::1] deficit,
                  const double[::1] threshold, double critical_factor, Py_ssize_t forced,
                  const int64_t[::1] owner, const double[::1] radius,
                  const int64_t[::1] key, const int64_t[::1] liquid_pore):
    """(c, pore) when exactly one cluster is critical (``forced``, if >= 0, counts as
    critical): that cluster and the liquid pore behind its largest meniscus (tie: the
    smallest key), as :meth:`netmodel.drying.DryingModel.advance` picks it; (-1, -1)
    when several are (or none has a meniscus), for the general rule."""
    cdef Py_ssize_t c, k, n = alive.shape[0], found = -1, best = -1
    cdef double r_best = -INF
    for c in range(n):
        if c == forced or (alive[c] and deficit[c] >= threshold[c] * critical_factor):
            if found >= 0:
                return -1, -1
            found = c
    if found < 0:
        return -1, -1
    for k in range(owner.shape[0]):
        if owner[k] == found and (radius[k] > r_best or (
                best >= 0 and radius[k] == r_best and key[k] < key[best])):
            r_best, best = radius[k], k
    if best < 0:
        return -1, -1
    return found, liquid_pore[best]
