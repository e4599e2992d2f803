"""Cluster rules of the drying model as pure functions (model spec §3).

Volumes are in m^3, radii in m. Nothing here holds state: the engine
(:mod:`netmodel.drying`) owns the clusters and calls these rules.
"""

from __future__ import annotations

import numpy as np

from .meniscus import cluster_curvature, cluster_max_radius, meniscus_volume


def critical_deficits(owner, radius, n_pores, alive, pore_volume: float,
                      radius4=None) -> np.ndarray:
    """V*_c (m^3) per cluster id; V_p for single-pore clusters; inf for dead ids.

    owner, radius: the cluster id and throat radius of every meniscus (``radius4``: its
    fourth power, m^4, if the caller keeps it); n_pores, alive: per cluster id. V*_c is
    the deficit at which the cluster's largest meniscus is a hemisphere.
    A cluster cannot lose more than the liquid it holds, so V*_c is capped at n_c V_p: if
    its menisci could take up more than that (throats comparable to the pore size, which
    deformation can produce), it dries out pore by pore before any meniscus reaches its
    hemisphere. Under normal radii (r < 0.8 a) the cap never binds. A single-pore cluster
    pins at its critical curvature and dries in place: V* = V_p.
    """
    n_ids = len(n_pores)
    rmax = cluster_max_radius(owner, radius, n_ids)
    vstar = np.bincount(owner, meniscus_volume(2.0 / rmax[owner], radius, radius4),
                        minlength=n_ids)
    capacity = n_pores * pore_volume
    vstar = np.where(n_pores == 1, pore_volume, np.minimum(vstar, capacity))
    return np.where(alive, vstar, np.inf)


def split_deficit(remaining: float, counts: np.ndarray, part: np.ndarray,
                  radius: np.ndarray, key: np.ndarray, pore_volume: float,
                  common_curvature=None) -> np.ndarray:
    """Share a split cluster's deficit among its parts (spec §3, splitting rules).

    remaining: the deficit left after redistribution (m^3); counts: pores per part;
    part, radius, key: for every meniscus of the parts, its part index (0..len(counts)-1),
    throat radius (m) and tie-break key (smaller wins). Returns the deficit of each part.

    - remaining <= 0: shared in proportion to pore count (the parts stay flat, C = 0).
    - 0 < remaining < V*(union): every part takes the common curvature C' at which the
      union of all menisci holds ``remaining``; its share is the volume of its own menisci.
    - remaining >= V*(union): each part sits at the union's critical curvature (its share
      of V*), and the excess goes to the part owning the largest throat, which invades
      again at the same time. A part cannot hold more deficit than its liquid (n_k V_p:
      a single pore dries at V_p), so any surplus passes on to the part with the
      next-largest throat. This keeps the volume balance exact.

    ``common_curvature(deficit, radius)``: C' (1/m) of the union as
    :func:`netmodel.meniscus.cluster_curvature` gives it for one cluster (the compiled
    :func:`netmodel.compiled.common_curvature`, the same number), or None for that rule.
    """
    counts = np.asarray(counts)
    n_parts = len(counts)
    if remaining <= 0:
        return remaining * counts / counts.sum()
    rmax = radius.max()
    parts_star = np.bincount(part, meniscus_volume(2.0 / rmax, radius), minlength=n_parts)
    v_star = parts_star.sum()
    if remaining >= v_star:
        shares = parts_star.copy()
        order = np.lexsort((key, -radius))
        _, first = np.unique(part[order], return_index=True)
        parts_by_throat = part[order][np.sort(first)]
        capacity = counts * pore_volume
        surplus = remaining - v_star
        for k in parts_by_throat:
            take = min(surplus, capacity[k] - shares[k])
            shares[k] += take
            surplus -= take
            if surplus <= 0:
                break
        return shares
    if common_curvature is None:
        zero = np.zeros(len(radius), dtype=np.int64)
        c_common = cluster_curvature(np.array([remaining]), zero, radius, 1)[0]
    else:
        c_common = common_curvature(remaining, radius)
    volumes = np.bincount(part, meniscus_volume(c_common, radius), minlength=n_parts)
    return remaining * volumes / volumes.sum()


def invasion_throats(owner, radius, key, n_ids: int) -> tuple[np.ndarray, np.ndarray]:
    """Per cluster id, the meniscus index of its largest throat (tie: smallest key).

    Returns (meniscus index, key); -1 and the largest int64 for ids without menisci.
    """
    order = np.lexsort((key, -radius, owner))
    ids, first = np.unique(owner[order], return_index=True)
    best = np.full(n_ids, -1, dtype=np.int64)
    best[ids] = order[first]
    best_key = np.full(n_ids, np.iinfo(np.int64).max, dtype=np.int64)
    best_key[ids] = key[best[ids]]
    return best, best_key


def pinned_thresholds(owner, radius, key, liquid_pore, n_pores, alive, pore_volume: float,
                      pore_throat, pore_other, liquid_flat, throat_radius) -> np.ndarray:
    """Invasion deficits (m^3) per cluster id without redistribution (``drying.redistribution
    = false``, classic invasion-percolation drying); inf for dead ids.

    owner, radius, key, liquid_pore: cluster id, radius (m), tie-break key and liquid pore of
    every meniscus; n_pores, alive: per cluster id; pore_throat, pore_other: the topology's
    (n_pores, 4) throats of each pore and the pore behind each (< 0: boundary layer or wall);
    liquid_flat: occupancy; throat_radius: radius (m) of every throat.

    A cluster reaches its critical curvature C* = 2 / r_max; then the pore P behind its
    invasion throat (the largest, as in :func:`invasion_throats`) empties by evaporation
    while C stays pinned at C*, so every other meniscus keeps its volume. The pore is empty
    when the deficit has grown by V_p beyond what the menisci of the remaining cluster hold
    at C*: V_c = V_p + sum over the cluster's menisci outside P of dV(C*; r) + sum over P's
    throats to liquid pores (the new menisci) of dV(C*; r). After the event the deficit is
    V_c - V_p, the remaining cluster is still at C*. Capped at n_c V_p like V*_c; a
    single-pore cluster dries in place: V_c = V_p.
    """
    n_ids = len(n_pores)
    out = np.full(n_ids, np.inf)
    if len(owner) == 0:
        return np.where(alive & (n_pores == 1), pore_volume, out)
    best, _ = invasion_throats(owner, radius, key, n_ids)
    has = best >= 0
    rmax = np.where(has, radius[np.maximum(best, 0)], 1.0)
    c_star = 2.0 / rmax
    pore = np.where(has, liquid_pore[np.maximum(best, 0)], -1)
    kept = liquid_pore != pore[owner]
    held = np.bincount(owner, np.where(kept, meniscus_volume(c_star[owner], radius), 0.0),
                       minlength=n_ids)
    ids = np.flatnonzero(has)
    throats, behind = pore_throat[pore[ids]], pore_other[pore[ids]]
    new = (throats >= 0) & (behind >= 0)
    new[new] = liquid_flat[behind[new]]
    r_new = np.where(new, throat_radius[np.maximum(throats, 0)], 1.0)
    added = np.where(new, meniscus_volume(c_star[ids][:, None], r_new), 0.0).sum(axis=1)
    total = np.zeros(n_ids)
    total[ids] = held[ids] + added + pore_volume
    total = np.minimum(total, n_pores * pore_volume)
    total = np.where(n_pores == 1, pore_volume, total)
    return np.where(alive & (has | (n_pores == 1)), total, out)
