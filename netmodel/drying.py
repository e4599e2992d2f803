"""The event-driven drying engine (model spec §2, §3, §5; paper §2.1 steps i-v).

One loop iteration is one event, one invaded pore:

(i)   vapour rates of the current pattern, per cluster (``VapourSolver``);
(ii)  if some cluster is already at or past its critical deficit, it invades now
      (a burst: zero time step); otherwise time advances to the next critical state,
      tau = min_c (V*_c - dV_c) / Q_c, and every cluster's deficit grows by Q_c tau;
(iii) the pore behind the cluster's largest interface throat empties, its liquid
      stays in the cluster (redistribution) and the cluster is relabelled and split;
(iv)  curvatures and pressures follow from the deficits (computed only when a
      consumer needs them: mechanics or a snapshot);
(v)   the mechanics coupling, if the scene has one, changes the throat radii.

Deterministic tie-breaks (documented in the README):

- among interface throats of equal radius, the one nearest the open face wins, then
  the leftmost (``Network.throat_keys``);
- clusters critical at the same time invade one per event, at equal time, in the
  order of their invasion throat's key;
- "same time" means within a relative deficit tolerance ``CRITICAL_RTOL``.
"""

from __future__ import annotations

import time as _time
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np
from scipy import ndimage

from .errors import NetmodelError
from .meniscus import cluster_curvature, cluster_max_radius, meniscus_volume
from .network import Network, initial_throat_radii
from .vapour import Menisci, VapourSolver, find_menisci

#: a cluster whose deficit is within this fraction of its critical deficit is critical
CRITICAL_RTOL = 1e-12


@dataclass
class Snapshot:
    """The pattern at one instant, with its attributes."""

    kind: str  #: "saturation" or "breakthrough"
    saturation: float
    time_nd: float
    liquid: np.ndarray  #: (ny, nx) bool
    pressure: np.ndarray  #: (ny, nx) gauge pressure of the liquid, Pa; 0 in air
    cluster: np.ndarray  #: (ny, nx) cluster id, -1 in air
    front_depth: np.ndarray  #: (nx,) deepest air row connected to the open face, -1 if none
    extra: dict[str, np.ndarray] = field(default_factory=dict)


@dataclass
class DryingResult:
    """Everything a run produces; written to HDF5 by :mod:`netmodel.results`."""

    series: dict[str, np.ndarray]
    snapshots: list[Snapshot]
    breakthrough: dict[str, float] | None
    network: dict[str, np.ndarray]
    final: dict[str, np.ndarray]
    timing: dict[str, float]
    stop_reason: str
    complete: bool
    mechanics: dict[str, np.ndarray] = field(default_factory=dict)
    mechanics_flags: dict[str, float | int] = field(default_factory=dict)


class StalledError(NetmodelError):
    """No cluster evaporates although liquid is left (cannot happen for a valid scene)."""


def front_depth(liquid: np.ndarray) -> np.ndarray:
    """Per column, the deepest air pore connected to the open face through air (-1: none)."""
    air = ~liquid
    lab, _ = ndimage.label(air)
    top = np.unique(lab[0][air[0]])
    connected = np.isin(lab, top) & air
    rows = np.arange(liquid.shape[0])[:, None]
    return np.where(connected, rows, -1).max(axis=0)


class DryingModel:
    """State of one drying run: occupancy, clusters and their deficits, time.

    Parameters
    ----------
    scene : resolved scene dict (see :mod:`netmodel.scene`).
    coupling : step (v). ``"auto"`` (default) builds a
        :class:`~netmodel.coupling.MechanicsCoupling` for a deformable scene and nothing
        at all for ``mechanics.model = "rigid"`` (the mechanics package is not even
        imported). Any object with ``after_event(model)``, ``snapshot_fields(model)``,
        ``series(n_rows)`` and ``fields()`` may be passed instead; ``None`` forces rigid.
    """

    def __init__(self, scene: dict, coupling: Any = "auto"):
        self.scene = scene
        self.network = net = Network.from_scene(scene)
        fluid = scene["fluid"]
        self.surface_tension = fluid["surface_tension"]
        self.liquid_density = fluid["liquid_density"]
        prefactor = fluid["saturated_vapour_density"] * fluid["vapour_diffusivity"]
        self.vapour = VapourSolver(net, prefactor)
        r_v, r_h = initial_throat_radii(
            net, scene["network"]["mean_throat_radius"],
            scene["disorder"]["lambda"], scene["disorder"]["seed"],
        )
        self.throat_radius_initial_vertical = r_v
        self.throat_radius_initial_horizontal = r_h
        self.throat_radius_vertical = r_v.copy()
        self.throat_radius_horizontal = r_h.copy()
        self.key_v, self.key_h = net.throat_keys()
        if isinstance(coupling, str) and coupling == "auto":
            coupling = None
            if scene["mechanics"]["model"] != "rigid":
                from .coupling import MechanicsCoupling

                coupling = MechanicsCoupling(scene)
        self.coupling = coupling

        # dimensionless scales (§3.2): e0 in m/s, t0 in s
        phi_sat = 1.0
        self.e0 = (fluid["saturated_vapour_density"] / self.liquid_density) \
            * fluid["vapour_diffusivity"] * phi_sat / net.bl_height
        self.t0 = net.porosity * net.depth / self.e0
        self.open_area = net.nx * net.lattice_spacing**2
        self.total_volume = net.nx * net.ny * net.pore_volume

        ny, nx = net.ny, net.nx
        self.liquid = np.ones((ny, nx), dtype=bool)
        self.cluster = np.zeros((ny, nx), dtype=np.int64)
        self.deficit = np.zeros(1)  #: per cluster id, m^3
        self.n_pores = np.array([ny * nx], dtype=np.int64)
        self.alive = np.array([True])
        self.time = 0.0  #: s
        self._curvature_guess = np.zeros(1)  #: last curvatures, a warm start only
        self.evaporated = 0.0  #: m^3

    # ----------------------------------------------------------------- clusters
    @property
    def n_ids(self) -> int:
        return len(self.deficit)

    def menisci(self) -> tuple[Menisci, np.ndarray]:
        """Interface throats of the current pattern and the cluster id owning each."""
        m = find_menisci(self.liquid, self.throat_radius_vertical,
                         self.throat_radius_horizontal, self.key_v, self.key_h)
        return m, self.cluster.ravel()[m.liquid_pore]

    def critical_deficits(self, m: Menisci, owner: np.ndarray) -> np.ndarray:
        """V*_c (m^3) per cluster id; V_p for single-pore clusters; inf for dead ids.

        A cluster cannot lose more than the liquid it holds, so V*_c is capped at
        n_c V_p: if its menisci could take up more than that (throats comparable to the
        pore size, which deformation can produce), it dries out pore by pore before any
        meniscus reaches its hemisphere. Under normal radii (r < 0.8 a) the cap never binds.
        """
        vstar = np.bincount(
            owner,
            meniscus_volume(2.0 / cluster_max_radius(owner, m.radius, self.n_ids)[owner], m.radius),
            minlength=self.n_ids,
        )
        capacity = self.n_pores * self.network.pore_volume
        vstar = np.where(self.n_pores == 1, self.network.pore_volume, np.minimum(vstar, capacity))
        return np.where(self.alive, vstar, np.inf)

    def curvatures(self, m: Menisci | None = None, owner: np.ndarray | None = None) -> np.ndarray:
        """C_c (1/m) per cluster id; single-pore clusters pin at 2 / max r (spec §3)."""
        if m is None:
            m, owner = self.menisci()
        rmax = cluster_max_radius(owner, m.radius, self.n_ids)
        guess = self._curvature_guess
        if len(guess) < self.n_ids:
            guess = np.concatenate([guess, np.zeros(self.n_ids - len(guess))])
        c = cluster_curvature(self.deficit, owner, m.radius, self.n_ids, rmax=rmax, guess=guess)
        single = (self.n_pores == 1) & (rmax > 0)
        c = np.where(single, 2.0 / np.where(rmax > 0, rmax, 1.0), c)
        c = np.where(self.alive, c, 0.0)
        self._curvature_guess = c
        return c

    def pressure(self, m: Menisci | None = None, owner: np.ndarray | None = None) -> np.ndarray:
        """Gauge pressure of every pore (Pa, (ny, nx)): -gamma C_c in liquid, 0 in air."""
        c = self.curvatures(m, owner)
        p = -self.surface_tension * c[np.maximum(self.cluster, 0)]
        return np.where(self.liquid, p, 0.0)

    def invasion_throats(self, m: Menisci, owner: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Per cluster id, the meniscus index of its largest throat (tie: smallest key).

        Returns (meniscus index, key); -1 and a huge key for ids without menisci.
        """
        order = np.lexsort((m.key, -m.radius, owner))
        ids, first = np.unique(owner[order], return_index=True)
        best = np.full(self.n_ids, -1, dtype=np.int64)
        best[ids] = order[first]
        key = np.full(self.n_ids, np.iinfo(np.int64).max, dtype=np.int64)
        key[ids] = m.key[best[ids]]
        return best, key

    def saturation(self) -> float:
        """Liquid volume over total pore volume (-)."""
        alive = self.alive
        liquid = np.sum(self.n_pores[alive] * self.network.pore_volume - self.deficit[alive])
        return float(liquid / self.total_volume)

    def _new_ids(self, count: int) -> np.ndarray:
        start = self.n_ids
        self.deficit = np.concatenate([self.deficit, np.zeros(count)])
        self.n_pores = np.concatenate([self.n_pores, np.zeros(count, dtype=np.int64)])
        self.alive = np.concatenate([self.alive, np.ones(count, dtype=bool)])
        return np.arange(start, start + count)

    def invade(self, c: int, pore: int) -> None:
        """Empty ``pore`` of cluster ``c``; redistribute its liquid; relabel and split."""
        ny, nx = self.liquid.shape
        j, i = divmod(pore, nx)
        self.liquid[j, i] = False
        self.cluster[j, i] = -1
        v_p = self.network.pore_volume
        remaining = self.deficit[c] - v_p
        n_left = self.n_pores[c] - 1
        if n_left == 0:
            self.alive[c] = False
            self.deficit[c] = 0.0
            self.n_pores[c] = 0
            return
        ys, xs = np.nonzero(self.cluster == c)
        y0, y1, x0, x1 = ys.min(), ys.max() + 1, xs.min(), xs.max() + 1
        sub = self.cluster[y0:y1, x0:x1] == c
        lab, count = ndimage.label(sub)
        if count == 1:
            self.deficit[c] = remaining
            self.n_pores[c] = n_left
            return
        ids = self._new_ids(count)
        box = self.cluster[y0:y1, x0:x1]
        box[sub] = ids[lab[sub] - 1]
        self.n_pores[ids] = np.bincount(lab[sub] - 1, minlength=count)
        self.alive[c] = False
        self.deficit[c] = 0.0
        self.n_pores[c] = 0
        self.deficit[ids] = self._split_deficit(remaining, ids)

    def _split_deficit(self, remaining: float, ids: np.ndarray) -> np.ndarray:
        """Share a split cluster's deficit among its parts (spec §3, splitting rules)."""
        counts = self.n_pores[ids]
        if remaining <= 0:
            return remaining * counts / counts.sum()
        m, owner = self.menisci()
        sel = np.isin(owner, ids)
        local = np.searchsorted(ids, owner[sel])
        r = m.radius[sel]
        rmax = r.max()
        parts_star = np.bincount(local, meniscus_volume(2.0 / rmax, r), minlength=len(ids))
        v_star = parts_star.sum()
        if remaining >= v_star:
            # Each part sits at the union's critical curvature; the excess goes to the part
            # owning the largest throat. A part cannot hold more deficit than its liquid
            # (n_k V_p: a single pore dries at V_p), so any surplus passes on to the part
            # with the next-largest throat. This keeps the volume balance exact.
            shares = parts_star.copy()
            order = np.lexsort((m.key[sel], -r))
            _, first = np.unique(local[order], return_index=True)
            parts_by_throat = local[order][np.sort(first)]
            capacity = counts * self.network.pore_volume
            surplus = remaining - v_star
            for k in parts_by_throat:
                take = min(surplus, capacity[k] - shares[k])
                shares[k] += take
                surplus -= take
                if surplus <= 0:
                    break
            return shares
        zero = np.zeros(len(r), dtype=np.int64)
        c_common = cluster_curvature(np.array([remaining]), zero, r, 1)[0]
        parts = np.bincount(local, meniscus_volume(c_common, r), minlength=len(ids))
        return remaining * parts / parts.sum()

    # --------------------------------------------------------------- the loop
    def rates(self, m: Menisci, owner: np.ndarray) -> np.ndarray:
        """Q_c (m^3/s) per cluster id from a fresh vapour solve of the current pattern."""
        psi, psi_bl = self.vapour.solve(self.liquid, self.throat_radius_vertical,
                                        self.throat_radius_horizontal, m)
        q_m = self.vapour.meniscus_rates(m, psi, psi_bl, self.liquid_density)
        return np.bincount(owner, q_m, minlength=self.n_ids)

    def rate_nd(self, q: np.ndarray) -> float:
        """e~ = (sum Q_c / open area) / e0 (-)."""
        return float(q[self.alive].sum() / self.open_area / self.e0)

    def snapshot(self, kind: str, saturation: float, time_nd: float) -> Snapshot:
        extra = self.coupling.snapshot_fields(self) if self.coupling is not None else {}
        return Snapshot(kind, saturation, time_nd, self.liquid.copy(), self.pressure(),
                        self.cluster.copy(), front_depth(self.liquid), extra)

    def run(self, progress: Callable[[int, float, float, float], None] | None = None) -> DryingResult:
        """Dry until the scene's stop condition; interruptible (see ``partial``).

        ``progress(events, S, t~, fraction)`` is called after every event; ``fraction`` in
        [0, 1] is the deepest invaded row over ny (breakthrough stops) or the share of the
        liquid to evaporate that has gone (saturation stops).
        """
        wall0 = _time.perf_counter()
        net = self.network
        stop = self.scene["stop"]
        pending = sorted(self.scene["output"]["snapshots"], reverse=True)
        self._rows: list[tuple] = []
        self._snapshots: list[Snapshot] = []
        self._breakthrough: dict[str, float] | None = None
        self._stop_reason = "interrupted"
        self._wall0 = wall0
        self.vapour_seconds = 0.0
        self.mechanics_seconds = 0.0

        m, owner = self.menisci()
        t_v = _time.perf_counter()
        q = self.rates(m, owner)
        self.vapour_seconds += _time.perf_counter() - t_v
        sat = self.saturation()
        self._rows.append((0.0, sat, self.rate_nd(q), -1, int(self.alive.sum())))

        deepest = -1  # deepest row invaded so far: the progress towards breakthrough
        while True:
            vstar = self.critical_deficits(m, owner)
            critical = self.alive & (self.deficit >= vstar * (1.0 - CRITICAL_RTOL))
            if not critical.any():
                with np.errstate(divide="ignore", invalid="ignore"):
                    tau = np.where(self.alive & (q > 0), (vstar - self.deficit) / q, np.inf)
                c_next = int(np.argmin(tau))
                dt = float(tau[c_next])
                if not np.isfinite(dt):
                    raise StalledError("no liquid cluster evaporates, but liquid is left")
                e_nd = self.rate_nd(q)
                sat_prev, t_prev_nd = sat, self.time / self.t0
                self.deficit = np.where(self.alive, self.deficit + q * dt, self.deficit)
                self.evaporated += float(q[self.alive].sum()) * dt
                self.time += dt
                sat = self.saturation()
                while pending and sat <= pending[0]:
                    s = pending.pop(0)
                    t_s = t_prev_nd + (sat_prev - s) / e_nd if e_nd > 0 else t_prev_nd
                    self._snapshots.append(self.snapshot("saturation", s, t_s))
                critical = self.alive & (self.deficit >= vstar * (1.0 - CRITICAL_RTOL))
                critical[c_next] = True
            best, key = self.invasion_throats(m, owner)
            c = int(np.argmin(np.where(critical, key, np.iinfo(np.int64).max)))
            pore = int(m.liquid_pore[best[c]])
            self.invade(c, pore)
            if self.coupling is not None:
                t_m = _time.perf_counter()
                self.coupling.after_event(self)
                self.mechanics_seconds += _time.perf_counter() - t_m
            m, owner = self.menisci()
            t_v = _time.perf_counter()
            q = self.rates(m, owner) if self.alive.any() else np.zeros(self.n_ids)
            self.vapour_seconds += _time.perf_counter() - t_v
            sat = self.saturation()
            e_nd = self.rate_nd(q)
            t_nd = self.time / self.t0
            self._rows.append((t_nd, sat, e_nd, pore, int(self.alive.sum())))
            deepest = max(deepest, pore // net.nx)
            if progress is not None:
                if stop["at"] == "breakthrough":
                    fraction = (deepest + 1) / net.ny
                else:
                    fraction = (1.0 - sat) / (1.0 - stop["saturation"])
                progress(len(self._rows) - 1, sat, t_nd, fraction)
            if self._breakthrough is None and pore // net.nx == net.ny - 1:
                self._breakthrough = {"saturation": sat, "time_nd": t_nd, "rate_nd": e_nd}
                self._snapshots.append(self.snapshot("breakthrough", sat, t_nd))
                if stop["at"] == "breakthrough":
                    self._stop_reason = "breakthrough"
                    break
            if not self.alive.any():
                self._stop_reason = "dry"
                break
            if stop["at"] == "saturation" and sat <= stop["saturation"]:
                self._stop_reason = "saturation"
                break
        return self.partial(complete=True)

    def partial(self, complete: bool = False) -> DryingResult:
        """The result so far; after an interruption, everything up to the last full event."""
        rows = list(getattr(self, "_rows", []))
        cols = list(zip(*rows)) if rows else [[]] * 5
        series = {
            "time_nd": np.array(cols[0], dtype=float),
            "saturation": np.array(cols[1], dtype=float),
            "rate_nd": np.array(cols[2], dtype=float),
            "invaded_pore": np.array(cols[3], dtype=np.int64),
            "cluster_count": np.array(cols[4], dtype=np.int64),
        }
        wall = _time.perf_counter() - getattr(self, "_wall0", _time.perf_counter())
        n_events = max(len(rows) - 1, 0)
        timing = {
            "wall_time_s": wall,
            "vapour_solve_s": getattr(self, "vapour_seconds", 0.0),
            "events": float(n_events),
            "events_per_s": n_events / wall if wall > 0 else 0.0,
        }
        network = {
            "throat_radius_initial_vertical": self.throat_radius_initial_vertical,
            "throat_radius_initial_horizontal": self.throat_radius_initial_horizontal,
            "throat_radius_vertical": self.throat_radius_vertical,
            "throat_radius_horizontal": self.throat_radius_horizontal,
        }
        final = {"liquid": self.liquid.copy(), "cluster": self.cluster.copy()}
        mechanics, mechanics_flags = {}, {}
        if self.coupling is not None:
            series.update(self.coupling.series(len(rows)))
            mechanics = self.coupling.fields()
            mechanics_flags = self.coupling.flags()
            timing["mechanics_solve_s"] = getattr(self, "mechanics_seconds", 0.0)
        return DryingResult(series, list(getattr(self, "_snapshots", [])),
                            getattr(self, "_breakthrough", None), network, final, timing,
                            getattr(self, "_stop_reason", "interrupted") if complete
                            else "interrupted", complete, mechanics, mechanics_flags)
