"""The event-driven drying engine (model spec §2, §3, §5; paper §2.1 steps i-v).

One pass of :meth:`DryingModel.run` is one event, in the paper's order:

(i)   :meth:`~DryingModel.rates` - vapour rates of the current pattern, per cluster;
      they complete the record of the event that made this pattern, which is then
      committed (observers see it, stop conditions are checked);
(ii)  :meth:`~DryingModel.advance` - bursts first: a cluster already at or past its
      critical deficit (the excess of a split, or a threshold that deformation lowered)
      invades at once, with zero time step; otherwise time advances to the next critical
      state, tau = min_c (V*_c - dV_c) / Q_c, and every deficit grows by Q_c tau
      (``drying.redistribution = false``: the threshold of :meth:`invasion_thresholds`
      instead of V*_c; ``mechanics.coupling = "quasi_static"``: first the grains are moved
      to the equilibrium at the next invasion, :mod:`netmodel.quasistatic`);
(iii) :meth:`~DryingModel.invade` - the pore behind the chosen cluster's largest interface
      throat empties, its liquid stays in the cluster (redistribution), the cluster is
      relabelled and split;
(iv)  :meth:`~DryingModel.pressures` - curvatures and pore pressures from the deficits
      (only when the scene has a coupling, or for a snapshot);
(v)   :meth:`~DryingModel.deform` - the coupling (mechanics) moves the grains and changes
      the throat radii; clusters pushed past their new critical deficit burst in (ii) of
      the next pass.

Everything that changes during a run lives in one :class:`RunState`, created with the
model. A result (:meth:`DryingModel.result`) is that state after its last recorded event;
a stop requested from outside (:meth:`DryingModel.request_stop`, e.g. by a signal handler)
takes effect right after the next record, so an interrupted result is always consistent.

Deterministic tie-breaks (documented in the README):

- among interface throats of equal radius, the one nearest the open face wins, then
  the leftmost (``Network.throat_keys``);
- clusters critical at the same time invade one per event, at equal time, in the
  order of their invasion throat's key;
- "same time" means within a relative deficit tolerance ``CRITICAL_RTOL``.
"""

from __future__ import annotations

import time as _time
from collections import deque
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, NamedTuple, Protocol, runtime_checkable

import numpy as np

from . import compiled
from .clusters import (critical_deficits, invasion_throats, pinned_thresholds,
                       split_deficit)
from .errors import NetmodelError
from .interface import Interface
from .meniscus import (CURVATURE_MAX_ITERATIONS, CURVATURE_RTOL, cluster_curvature,
                       cluster_max_radius)
from .network import Network, Topology, initial_throat_radii
from .vapour import Menisci, find_menisci, make_vapour, meniscus_rates

if TYPE_CHECKING:
    from .result import Result

#: a cluster whose deficit is within this fraction of its critical deficit is critical
CRITICAL_RTOL = 1e-12
_CRITICAL_FACTOR = 1.0 - CRITICAL_RTOL  # as critical_clusters computes it


def critical_clusters(alive: np.ndarray, deficit: np.ndarray,
                      thresholds: np.ndarray) -> np.ndarray:
    """Per cluster id: alive and at its invasion threshold (m^3) within ``CRITICAL_RTOL``."""
    return alive & (deficit >= thresholds * _CRITICAL_FACTOR)


def time_to_thresholds(alive: np.ndarray, q: np.ndarray, deficit: np.ndarray,
                       thresholds: np.ndarray) -> np.ndarray:
    """Per cluster id, the time (s) at rates ``q`` (m^3/s) until its deficit (m^3) reaches
    its threshold; inf for dead or non-evaporating clusters."""
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(alive & (q > 0), (thresholds - deficit) / q, np.inf)


def one_blas_thread():
    """A context in which the BLAS libraries loaded so far (NumPy's and SciPy's OpenBLAS,
    the one CHOLMOD links) run on one thread; the engine builds its state and runs its
    event loop in it. The dense products and solves of the vapour's low-rank update
    (``numpy.linalg``) round differently with OpenBLAS's thread count: `paper` with
    ``vapour.radius_tolerance = 3e-3`` at 30 x 30 gave time series 4e-11 apart (relative)
    with 1 and 2 threads. Pinned, a run's file is the same whatever the machine's cores or
    ``OPENBLAS_NUM_THREADS`` (tests/test_drying.py), and no time is lost: a second thread
    bought none in the measured runs (README, Benchmarks). The previous limits are back on
    exit."""
    from threadpoolctl import threadpool_limits

    return threadpool_limits(limits=1, user_api="blas")


class StalledError(NetmodelError):
    """No cluster evaporates although liquid is left (cannot happen for a valid scene)."""


class EventRecord(NamedTuple):
    """One row of ``/series``: the state just after an event (row 0: the saturated state)."""

    time_nd: float  #: t~ of the event
    saturation: float  #: S just after it
    rate_nd: float  #: e~ of the pattern it left
    invaded_pore: int  #: flat index j*nx+i of the pore emptied; -1 in row 0
    cluster_count: int  #: liquid clusters it left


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
    extra: dict[str, np.ndarray] = field(default_factory=dict)  #: coupling fields


class Pattern(NamedTuple):
    """The interface of the current occupancy: its menisci and the cluster owning each."""

    menisci: Menisci
    owner: np.ndarray


class Step(NamedTuple):
    """Outcome of stage (ii): the cluster that invades, the pore behind its invasion
    throat, the time step taken (s) and whether it was a burst (no time step)."""

    cluster: int
    pore: int
    dt: float
    burst: bool


@dataclass
class RunState:
    """Everything that changes during one run (SI units).

    Pattern: ``liquid`` (ny, nx) bool and ``cluster`` (ny, nx) ids (-1 in air); per cluster
    id: ``deficit`` (m^3, evaporated from flat menisci net of redistribution), ``n_pores``,
    ``alive``; the current throat radii (m); time (s) and the volume evaporated (m^3).
    Record: the committed ``rows``, the event ``pending`` until its rates are known,
    ``snapshots``, ``breakthrough`` and why the run stopped.
    """

    liquid: np.ndarray
    cluster: np.ndarray
    deficit: np.ndarray
    n_pores: np.ndarray
    alive: np.ndarray
    throat_radius_vertical: np.ndarray
    throat_radius_horizontal: np.ndarray
    time: float = 0.0
    evaporated: float = 0.0
    rows: list[EventRecord] = field(default_factory=list)
    pending: EventRecord | None = None
    snapshots: list[Snapshot] = field(default_factory=list)
    breakthrough: dict[str, float] | None = None
    stop_reason: str = "interrupted"
    stop_requested: str | None = None
    failure: str | None = None
    curvature_guess: np.ndarray = field(default_factory=lambda: np.zeros(1))
    vapour_seconds: float = 0.0
    mechanics_seconds: float = 0.0
    started: float | None = None  #: perf_counter at the start of run()
    finished: float | None = None
    earlier_wall_s: float = 0.0  #: wall time of the segments before a resume, s

    @classmethod
    def saturated(cls, ny: int, nx: int, r_v: np.ndarray, r_h: np.ndarray) -> "RunState":
        """The initial state: every pore liquid, one cluster with zero deficit."""
        return cls(liquid=np.ones((ny, nx), dtype=bool),
                   cluster=np.zeros((ny, nx), dtype=np.int64), deficit=np.zeros(1),
                   n_pores=np.array([ny * nx], dtype=np.int64), alive=np.array([True]),
                   throat_radius_vertical=r_v.copy(), throat_radius_horizontal=r_h.copy())

    @property
    def n_ids(self) -> int:
        return len(self.deficit)

    @property
    def events(self) -> int:
        """Events recorded so far (row 0 is not an event)."""
        return max(len(self.rows) - 1, 0)

    def new_ids(self, count: int) -> np.ndarray:
        """Append ``count`` fresh cluster ids (zero deficit, alive) and return them."""
        start = self.n_ids
        self.deficit = np.concatenate([self.deficit, np.zeros(count)])
        self.n_pores = np.concatenate([self.n_pores, np.zeros(count, dtype=np.int64)])
        self.alive = np.concatenate([self.alive, np.ones(count, dtype=bool)])
        return np.arange(start, start + count)

    def retire(self, c: int) -> None:
        """Cluster id ``c`` no longer exists (emptied, or split into new ids)."""
        self.alive[c] = False
        self.deficit[c] = 0.0
        self.n_pores[c] = 0


@runtime_checkable
class Coupling(Protocol):
    """What the engine and the CLI use of a step-(v) coupling (mechanics).

    ``None`` stands for "no coupling" (a rigid medium): then nothing of this is built and
    the mechanics code is never imported.
    """

    name: str  #: the model's name, e.g. ``mechanics.model``

    def deform(self, model: "DryingModel", pressure: np.ndarray) -> None:
        """Step (v): equilibrium under ``pressure`` (ny, nx) Pa; update the model's radii.

        Appends one row to its series. Raises :class:`NetmodelError` when it cannot go on
        (after appending a row that says so)."""

    def series(self, n_rows: int) -> dict[str, np.ndarray]:
        """Per-event series (``/series/...``), the first ``n_rows`` rows."""

    def fields(self) -> dict[str, np.ndarray]:
        """The current state's fields (``/mechanics/...``)."""

    def snapshot_fields(self, model: "DryingModel") -> dict[str, np.ndarray]:
        """Fields stored with a snapshot (``/snapshots/<k>/...``)."""

    def flags(self) -> dict[str, float | int]:
        """Run-level counts of events the model flags (``/mechanics`` attributes)."""

    def warnings(self) -> list[str]:
        """One line per validity concern of the run so far (empty if none)."""


class Observer(Protocol):
    """Watches a run; called by the engine, never changes its physics."""

    def on_advance(self, model: "DryingModel", saturation_before: float,
                   time_before_nd: float) -> None:
        """Time advanced in stage (ii) from (``saturation_before``, ``time_before_nd``)."""

    def on_record(self, model: "DryingModel", record: EventRecord) -> None:
        """An event was committed (row 0, the saturated state, included)."""


class SnapshotRecorder:
    """Stores the pattern when S passes each requested saturation, and at breakthrough."""

    def __init__(self, saturations):
        self.pending = sorted(saturations, reverse=True)

    def on_advance(self, model, saturation_before, time_before_nd):
        if not self.pending:  # nothing requested (the default), or every one stored
            return
        sat = model.saturation()
        while self.pending and sat <= self.pending[0]:
            rate_nd = model.state.rows[-1].rate_nd  # constant over the interval
            s = self.pending.pop(0)
            t_s = time_before_nd + (saturation_before - s) / rate_nd if rate_nd > 0 \
                else time_before_nd
            model.state.snapshots.append(model.snapshot("saturation", s, t_s))

    def on_record(self, model, record):
        bt = model.state.breakthrough
        if bt is not None and bt["time_nd"] == record.time_nd and record.invaded_pore >= 0 \
                and record.invaded_pore // model.network.nx == model.network.ny - 1 \
                and not any(s.kind == "breakthrough" for s in model.state.snapshots):
            model.state.snapshots.append(
                model.snapshot("breakthrough", record.saturation, record.time_nd))


class ProgressObserver:
    """Calls ``callback(events, S, t~, fraction)`` after every recorded event.

    ``fraction`` in [0, 1] is the deepest invaded row over ny (breakthrough stops) or the
    share of the liquid to evaporate that has gone (saturation stops).
    """

    def __init__(self, callback):
        self.callback = callback
        self.deepest = -1

    def on_advance(self, model, saturation_before, time_before_nd):
        pass

    def on_record(self, model, record):
        net, stop = model.network, model.scene["stop"]
        if record.invaded_pore >= 0:
            self.deepest = max(self.deepest, record.invaded_pore // net.nx)
        if stop["at"] == "breakthrough":
            fraction = (self.deepest + 1) / net.ny
        else:
            fraction = (1.0 - record.saturation) / (1.0 - stop["saturation"])
        self.callback(model.state.events, record.saturation, record.time_nd, fraction)


def _four_neighbours(p: int, ny: int, nx: int):
    """The 4 throat neighbours of flat pore ``p`` of an ny x nx lattice, each as (flat
    index, inside the lattice); an outside one's index is meaningless."""
    j, i = divmod(p, nx)
    return ((p - nx, j > 0), (p + nx, j < ny - 1), (p - 1, i > 0), (p + 1, i < nx - 1))


def _flood_parts(flat: np.ndarray, c: int, seeds: list[int], ny: int, nx: int):
    """DryingModel._split's flood (see netmodel._events.split_flood, its compiled form):
    the parts of cluster ``c`` flooded from ``seeds`` in turn, one pore each a round,
    until all but one are complete; each flooded pore of part k gets -2 - k in ``flat``.
    Returns (each part's pores in the order reached, the part left unfinished)."""
    members = [[p] for p in seeds]
    queues = [deque([p]) for p in seeds]
    for k, p in enumerate(seeds):
        flat[p] = -2 - k  # flooded by part k (air is -1)
    going = list(range(len(seeds)))
    while len(going) > 1:
        for k in tuple(going):
            queue = queues[k]
            if not queue:  # part k is complete
                going.remove(k)
                if len(going) == 1:
                    break
                continue
            p = queue.popleft()
            for q, inside in _four_neighbours(p, ny, nx):
                if inside and flat[q] == c:
                    flat[q] = -2 - k
                    queue.append(q)
                    members[k].append(q)
    return members, going[0]


def front_depth(liquid: np.ndarray) -> np.ndarray:
    """Per column, the deepest air pore connected to the open face through air (-1: none)."""
    ny, nx = liquid.shape
    air = (~liquid).ravel()
    connected = np.zeros(ny * nx, dtype=bool)
    queue = deque(np.flatnonzero(air[:nx]).tolist())  # the top row's air meets the face
    connected[queue] = True
    while queue:  # flood the air through the throats (4-neighbours)
        p = queue.popleft()
        for q, inside in _four_neighbours(p, ny, nx):
            if inside and air[q] and not connected[q]:
                connected[q] = True
                queue.append(q)
    rows = np.arange(ny)[:, None]
    return np.where(connected.reshape(ny, nx), rows, -1).max(axis=0)


def cluster_boxes(cluster: np.ndarray, n_ids: int) -> np.ndarray:
    """(n_ids, 4) int: per cluster id the bounding box (y0, y1, x0, x1) of its pores in
    ``cluster`` (ids per pore, -1 for air); zeros for an id without pores."""
    ny, nx = cluster.shape
    flat = cluster.ravel()
    pores = np.flatnonzero(flat >= 0)
    ids = flat[pores]
    j, i = np.divmod(pores, nx)
    boxes = np.zeros((n_ids, 4), dtype=np.int64)
    lo_j, hi_j = np.full(n_ids, ny), np.full(n_ids, -1)
    lo_i, hi_i = np.full(n_ids, nx), np.full(n_ids, -1)
    np.minimum.at(lo_j, ids, j)
    np.maximum.at(hi_j, ids, j)
    np.minimum.at(lo_i, ids, i)
    np.maximum.at(hi_i, ids, i)
    has = hi_j >= 0
    boxes[has] = np.stack([lo_j, hi_j + 1, lo_i, hi_i + 1], axis=1)[has]
    return boxes


def build_coupling(scene: dict) -> Coupling | None:
    """The scene's step-(v) coupling, or None for a rigid medium (mechanics not imported)."""
    if scene["mechanics"]["model"] == "rigid":
        return None
    from .coupling import MechanicsCoupling

    return MechanicsCoupling(scene)


class DryingModel:
    """One drying run of a resolved scene: the stages of §2.1 and the run state.

    Parameters
    ----------
    scene : resolved scene dict (see :mod:`netmodel.scene`).
    coupling : step (v). ``"auto"`` (default) builds the scene's coupling
        (:func:`build_coupling`: none for ``mechanics.model = "rigid"``); ``None`` forces a
        rigid medium; any :class:`Coupling` may be passed instead.
    observers : extra :class:`Observer` objects (progress displays, ...); the snapshot
        recorder of ``output.snapshots`` is always installed.
    """

    def __init__(self, scene: dict, coupling: Any = "auto", observers=()):
        self.scene = scene
        self.network = net = Network.from_scene(scene)
        fluid = scene["fluid"]
        self.surface_tension = fluid["surface_tension"]
        self.liquid_density = fluid["liquid_density"]
        r_v, r_h = initial_throat_radii(
            net, scene["network"]["mean_throat_radius"],
            scene["disorder"]["lambda"], scene["disorder"]["seed"],
        )
        self.throat_radius_initial_vertical = r_v
        self.throat_radius_initial_horizontal = r_h
        self.coupling = build_coupling(scene) if isinstance(coupling, str) and coupling == "auto" \
            else coupling
        self.observers = [SnapshotRecorder(scene["output"]["snapshots"]), *observers]
        #: ``mechanics.coupling = "quasi_static"``: moves the grains to the equilibrium at
        #: the next invasion before stage (ii) (:mod:`netmodel.quasistatic`); None otherwise
        self.quasi_static = None
        if self.coupling is not None and scene["mechanics"]["coupling"] == "quasi_static":
            from .quasistatic import QuasiStatic

            self.quasi_static = QuasiStatic()

        # dimensionless scales (§3.2): e0 in m/s, t0 in s
        phi_sat = 1.0
        self.e0 = (fluid["saturated_vapour_density"] / self.liquid_density) \
            * fluid["vapour_diffusivity"] * phi_sat / net.bl_height
        self.t0 = net.porosity * net.depth / self.e0
        self.open_area = net.nx * net.lattice_spacing**2
        self.total_volume = net.nx * net.ny * net.pore_volume

        self.state = RunState.saturated(net.ny, net.nx, r_v, r_h)
        #: the current saturation while the loop's advance runs (its last record's), else None
        self._saturation_now: float | None = None
        #: during advance from the loop: q[alive].sum() of its rates (m^3/s), else None
        self._live_rate = None
        self.topology = Topology(net)
        self.key_v, self.key_h = self.topology.key_v, self.topology.key_h  # tie-break keys
        self.sync()

    def sync(self) -> None:
        """Rebuild what the engine derives from its :class:`RunState`: the interface
        (menisci), the cluster bounding boxes, the per-throat radii and the vapour factor.
        Done at construction; call it again after setting the state by hand."""
        with one_blas_thread():
            self._sync()

    def _sync(self) -> None:
        s, net, fluid = self.state, self.network, self.scene["fluid"]
        self.interface = Interface(self.topology, s.liquid)
        self._radius = self.topology.radius(s.throat_radius_vertical, s.throat_radius_horizontal)
        #: per throat r^4 (m^4) where the radii never move (no coupling), else None
        self._radius4 = self._radius ** 4 if self.coupling is None else None
        self._box = cluster_boxes(s.cluster, s.n_ids)  #: per cluster id (y0, y1, x0, x1)
        prefactor = fluid["saturated_vapour_density"] * fluid["vapour_diffusivity"]
        self.vapour = make_vapour(net, prefactor, s.liquid, s.throat_radius_vertical,
                                  s.throat_radius_horizontal, self.scene["vapour"]["solver"],
                                  self.scene["vapour"]["refactor_every"],
                                  self.scene["vapour"]["radius_tolerance"],
                                  self.scene["vapour"]["factorisation"], self.kernels)

    # ------------------------------------------------------- views of the state
    @property
    def kernels(self):
        """The compiled kernels (:mod:`netmodel.kernels`) the coupling's solver runs, which
        the engine uses for its own deformable per-event arithmetic too; None: NumPy."""
        return getattr(self.coupling, "kernels", None)

    @property
    def liquid(self) -> np.ndarray:
        return self.state.liquid

    @property
    def cluster(self) -> np.ndarray:
        return self.state.cluster

    @property
    def deficit(self) -> np.ndarray:
        return self.state.deficit

    @property
    def n_pores(self) -> np.ndarray:
        return self.state.n_pores

    @property
    def alive(self) -> np.ndarray:
        return self.state.alive

    @property
    def throat_radius_vertical(self) -> np.ndarray:
        return self.state.throat_radius_vertical

    @property
    def throat_radius_horizontal(self) -> np.ndarray:
        return self.state.throat_radius_horizontal

    @property
    def n_ids(self) -> int:
        return self.state.n_ids

    # ----------------------------------------------------------------- pattern
    def pattern(self) -> Pattern:
        """Interface throats of the current occupancy and radii, with their owners
        (from the interface kept up to date by :meth:`invade`)."""
        return Pattern(*self.interface.owned_menisci(self._radius, self.state.cluster.ravel()))

    def _with_radii(self, pattern: Pattern) -> Pattern:
        """``pattern`` (from :meth:`pattern`) with its menisci's radii taken anew from the
        current throat radii: :meth:`pattern` after the grains moved, when neither the
        interface nor the clusters changed since (its other arrays are shared: nothing
        writes into a pattern's arrays)."""
        m, owner = pattern
        return Pattern(Menisci(m.liquid_pore, m.air_pore, m.bl_column, self._radius[m.throat],
                               m.key, m.throat, m.front), owner)

    def menisci(self) -> tuple[Menisci, np.ndarray]:
        """(menisci, owner) found from scratch in the current state (any hand-set state)."""
        s = self.state
        m = find_menisci(s.liquid, s.throat_radius_vertical, s.throat_radius_horizontal,
                         self.key_v, self.key_h)
        return m, s.cluster.ravel()[m.liquid_pore]

    def critical_deficits(self, m: Menisci, owner: np.ndarray) -> np.ndarray:
        """V*_c (m^3) per cluster id (see :func:`netmodel.clusters.critical_deficits`)."""
        s = self.state
        kernels = self.kernels
        if kernels is not None:  # deformable runs: the same numbers, one compiled pass
            return kernels.critical_deficits(owner, m.radius, m.radius ** 4, s.n_pores,
                                             s.alive, self.network.pore_volume)
        # rigid runs: every throat keeps its radius, so its r^4 is taken once (see _sync)
        if self._radius4 is None or m.throat is None:
            return critical_deficits(owner, m.radius, s.n_pores, s.alive,
                                     self.network.pore_volume)
        fast = compiled.events
        if fast is not None:  # the same numbers, one compiled pass
            out = np.empty(s.n_ids)
            fast.critical_deficits(owner, m.radius, m.throat, self._radius4, s.n_pores,
                                   s.alive, self.network.pore_volume,
                                   np.pi / 6.0, out)
            return out
        return critical_deficits(owner, m.radius, s.n_pores, s.alive, self.network.pore_volume,
                                 self._radius4[m.throat])

    def invasion_thresholds(self, m: Menisci, owner: np.ndarray,
                            radius: np.ndarray | None = None) -> np.ndarray:
        """Deficit (m^3) per cluster id at which its next invasion happens.

        ``drying.redistribution = true`` (the paper): V*_c, the invasion is instantaneous
        and the pore's liquid then refills the cluster. ``false``: the curvature stays
        pinned at C* while the pore empties (:func:`netmodel.clusters.pinned_thresholds`).
        ``radius``: per-throat radii (m), default the current ones; ``m.radius`` must be
        ``radius[m.throat]``.
        """
        if self.scene["drying"]["redistribution"]:
            return self.critical_deficits(m, owner)
        s, topo = self.state, self.topology
        return pinned_thresholds(owner, m.radius, m.key, m.liquid_pore, s.n_pores, s.alive,
                                 self.network.pore_volume, topo.pore_throat, topo.pore_other,
                                 s.liquid.ravel(), self._radius if radius is None else radius)

    def saturation(self) -> float:
        """Liquid volume over total pore volume (-)."""
        s = self.state
        fast = compiled.events
        if fast is not None:  # np.sum's number, compiled
            liquid = fast.live_liquid(s.alive, s.n_pores, s.deficit, self.network.pore_volume)
        else:
            liquid = np.sum(s.n_pores[s.alive] * self.network.pore_volume - s.deficit[s.alive])
        return float(liquid / self.total_volume)

    def rate_nd(self, q: np.ndarray, live_rate: float | None = None) -> float:
        """e~ = (sum Q_c / open area) / e0 (-); ``live_rate``: sum Q_c over the live
        clusters (m^3/s, :meth:`_live_rate_of`) where the caller has it."""
        total = self._live_rate_of(q) if live_rate is None else live_rate
        return float(total / self.open_area / self.e0)

    def _live_clusters(self) -> int:
        """How many clusters are alive (compiled: the same count)."""
        fast = compiled.events
        return fast.count_alive(self.state.alive) if fast is not None \
            else int(self.state.alive.sum())

    def _live_rate_of(self, q: np.ndarray) -> float:
        """sum Q_c over the live clusters (m^3/s), ``q[alive].sum()`` (compiled: the same
        number)."""
        fast = compiled.events
        return fast.live_sum(self.state.alive, q) if fast is not None \
            else q[self.state.alive].sum()

    # ------------------------------------------------------------ (i) rates
    def rates(self, m: Menisci, owner: np.ndarray) -> np.ndarray:
        """Stage (i): Q_c (m^3/s) per cluster id from a vapour solve of the pattern."""
        s = self.state
        if not self._live_clusters():
            return np.zeros(s.n_ids)
        t = _time.perf_counter()
        psi = self.vapour.front_psi(m)
        radius = self.vapour.conductance_radius(m)
        fast = compiled.events
        if fast is not None:  # meniscus_rates and the bincount in one compiled pass
            q = np.zeros(s.n_ids)
            fast.cluster_rates(radius, psi, owner, self.vapour.prefactor * np.pi,
                               self.network.a, self.liquid_density, q)
        else:
            q = np.bincount(owner, meniscus_rates(radius, psi, self.vapour.prefactor,
                                                  self.network.a, self.liquid_density),
                            minlength=s.n_ids)
        s.vapour_seconds += _time.perf_counter() - t
        return q

    # ---------------------------------------------------- (ii) advance time
    def advance(self, pattern: Pattern, q: np.ndarray) -> Step:
        """Stage (ii): bursts first, else advance to the next critical state.

        Returns the cluster that invades now: among the critical clusters, the one whose
        invasion throat has the smallest tie-break key.
        """
        s = self.state
        m, owner = pattern
        vstar = self.invasion_thresholds(m, owner)
        fast = compiled.events
        if fast is not None:  # the same rules in one compiled pass each
            burst, c_next, dt = fast.next_event(s.alive, s.deficit, vstar, q,
                                                _CRITICAL_FACTOR)
        else:
            critical = critical_clusters(s.alive, s.deficit, vstar)
            c_next, dt, burst = -1, 0.0, bool(critical.any())
            if not burst:
                tau = time_to_thresholds(s.alive, q, s.deficit, vstar)
                c_next = int(np.argmin(tau))
                dt = float(tau[c_next])
        if not burst:
            if not np.isfinite(dt):
                raise StalledError("no liquid cluster evaporates, but liquid is left")
            # the observers' saturation before: the loop's last record has it (same state)
            sat_before = self.saturation() if self._saturation_now is None \
                else self._saturation_now
            t_before_nd = s.time / self.t0
            s.deficit = np.where(s.alive, s.deficit + q * dt, s.deficit)
            live = self._live_rate_of(q) if self._live_rate is None else self._live_rate
            s.evaporated += float(live) * dt
            s.time += dt
            for obs in self.observers:
                obs.on_advance(self, sat_before, t_before_nd)
        if fast is not None:  # one critical cluster (the common case), else -1
            c, pore = fast.invasion_pore(s.alive, s.deficit, vstar,
                                         _CRITICAL_FACTOR, c_next, owner, m.radius, m.key,
                                         m.liquid_pore)
            if c >= 0:
                return Step(c, pore, dt, burst)
        critical = critical_clusters(s.alive, s.deficit, vstar)
        if not burst:
            critical[c_next] = True
        # the invasion throat of each critical cluster: its largest (tie: smallest key)
        ids = np.flatnonzero(critical)
        if ids.size == 1:  # the common case: no sort, the largest radius then the key
            c = int(ids[0])
            sub = np.flatnonzero(owner == c)
            r = m.radius[sub]
            tied = sub[r == r.max()]
            return Step(c, int(m.liquid_pore[tied[np.argmin(m.key[tied])]]), dt, burst)
        sub = np.flatnonzero(critical[owner])
        best, key = invasion_throats(owner[sub], m.radius[sub], m.key[sub], s.n_ids)
        c = int(np.argmin(np.where(critical, key, np.iinfo(np.int64).max)))
        return Step(c, int(m.liquid_pore[sub[best[c]]]), dt, burst)

    # ------------------------------------------- (iii) invade, redistribute, split
    def invade(self, c: int, pore: int) -> None:
        """Stage (iii): empty ``pore`` of cluster ``c``; redistribute its liquid; split."""
        s = self.state
        nx = self.network.nx
        j, i = divmod(pore, nx)
        s.liquid[j, i] = False
        s.cluster[j, i] = -1
        self.interface.empty(pore, s.liquid.ravel())
        self.vapour.empty(pore)
        remaining = s.deficit[c] - self.network.pore_volume  # redistribution
        n_left = s.n_pores[c] - 1
        if n_left == 0:
            s.retire(c)
            return
        seeds = self._ring_seeds(j, i, c)
        if len(seeds) <= 1:  # still one cluster (exact, see _ring_seeds)
            s.deficit[c] = remaining
            s.n_pores[c] = n_left
            return
        ids = self._split(c, seeds)
        s.retire(c)
        s.deficit[ids] = self._split_deficit(remaining, ids)

    def _split(self, c: int, seeds: list[int]) -> np.ndarray:
        """Give the parts of cluster ``c``, one holding each of ``seeds`` (flat pores, one
        per part), new ids and bounding boxes; return the ids.

        The parts are flooded from their seeds in turn, one pore each, until all but one
        are complete: the last is the rest of the cluster, so the work is that of the
        smaller parts (most splits cut off a few pores). The ids follow the parts' first
        pores in raster order, as a labelling of the cluster's box numbers them.
        """
        s = self.state
        cluster = s.cluster
        flat = cluster.ravel()  # a view: marks and ids written here land in the lattice
        ny, nx = cluster.shape
        fast = compiled.events
        if fast is not None:  # the same flood, compiled
            capacity = int(s.n_pores[c])
            flooded = np.empty(len(seeds) * capacity, dtype=np.int64)
            counts = np.empty(len(seeds), dtype=np.int64)
            rest = fast.split_flood(flat, c, np.asarray(seeds, dtype=np.int64), ny, nx,
                                    capacity, flooded, counts)
            members = [flooded[k * capacity:k * capacity + n] for k, n in enumerate(counts)]
        else:
            members, rest = _flood_parts(flat, c, seeds, ny, nx)
        flat[members[rest]] = c  # the unfinished part: every pore of c that is left
        y0, y1, x0, x1 = self._box[c]
        inside = cluster[y0:y1, x0:x1] == c
        rows, cols = np.flatnonzero(inside.any(axis=1)), np.flatnonzero(inside.any(axis=0))
        first = divmod(int(np.argmax(inside)), x1 - x0)
        parts = []  # (first pore, part, box)
        for k, pores in enumerate(members):
            if k == rest:
                parts.append(((y0 + first[0]) * nx + x0 + first[1], k,
                              (y0 + rows[0], y0 + rows[-1] + 1, x0 + cols[0], x0 + cols[-1] + 1)))
            else:
                jj, ii = np.divmod(np.asarray(pores), nx)
                parts.append((int(np.min(pores)), k,
                              (jj.min(), jj.max() + 1, ii.min(), ii.max() + 1)))
        parts.sort()
        ids = s.new_ids(len(parts))
        for new_id, (_, k, _) in zip(ids.tolist(), parts):
            if k == rest:
                cluster[y0:y1, x0:x1][inside] = new_id
                s.n_pores[new_id] = np.count_nonzero(inside)
            else:
                flat[members[k]] = new_id
                s.n_pores[new_id] = len(members[k])
        self._box = np.concatenate([self._box, np.array([b for _, _, b in parts],
                                                        dtype=np.int64)])
        return ids

    #: the 8 pores around a pore, in ring order (dy, dx); the odd ones share a throat with it
    _RING = ((-1, -1), (-1, 0), (-1, 1), (0, 1), (1, 1), (1, 0), (1, -1), (0, -1))

    def _ring_seeds(self, j: int, i: int, c: int) -> list[int]:
        """Pieces of cluster ``c`` around the just-emptied pore (j, i), judged on its ring:
        one pore (flat index) of each.

        Finds the runs of cluster-``c`` pores along the ring of 8 neighbours that hold one
        of the 4 throat neighbours (and returns that neighbour of each). One run: the
        cluster is still connected. Two or more: it has split into that many parts. Exact,
        because air is always connected to the open face (every pore empties next to air),
        so no liquid path can close a loop around an air pore: a path joining two runs
        would, with (j, i), enclose the air (or the bottom and side walls, which lie
        outside the medium) between them.
        """
        cluster, (ny, nx) = self.state.cluster, self.state.cluster.shape
        if 0 < j < ny - 1 and 0 < i < nx - 1:  # the ring read at once, as Python ints
            (a, b, d), (h, _, e), (g, f, k) = cluster[j - 1:j + 2, i - 1:i + 2].tolist()
            inside = [a == c, b == c, d == c, e == c, k == c, f == c, g == c, h == c]
        else:
            inside = [0 <= j + dy < ny and 0 <= i + dx < nx and cluster[j + dy, i + dx] == c
                      for dy, dx in self._RING]
        if all(inside):
            return [j * nx + i]  # one piece (the pore itself stands for it)
        start = inside.index(False)
        seeds, in_run, seed = [], False, -1
        for k in range(1, 9):
            pos = (start + k) % 8
            if inside[pos]:
                if not in_run:
                    in_run, seed = True, -1
                if pos % 2 == 1 and seed < 0:
                    dy, dx = self._RING[pos]
                    seed = (j + dy) * nx + i + dx
            elif in_run:
                if seed >= 0:
                    seeds.append(seed)
                in_run = False
        return seeds

    def _split_deficit(self, remaining: float, ids: np.ndarray) -> np.ndarray:
        """The split rule (:func:`netmodel.clusters.split_deficit`) on the new parts
        ``ids``, the newest cluster ids (consecutive, from :meth:`RunState.new_ids`)."""
        counts = self.state.n_pores[ids]
        if remaining <= 0:
            return split_deficit(remaining, counts, None, None, None, self.network.pore_volume)
        m, owner = self.pattern()
        sel = owner >= ids[0]  # the parts are the newest ids, ids[0], ids[0] + 1, ...
        return split_deficit(remaining, counts, owner[sel] - ids[0], m.radius[sel], m.key[sel],
                             self.network.pore_volume,
                             compiled.common_curvature if compiled.events is not None else None)

    # ------------------------------------------------- (iv) curvatures, pressures
    def curvatures(self, m: Menisci | None = None, owner: np.ndarray | None = None) -> np.ndarray:
        """C_c (1/m) per cluster id; single-pore clusters pin at 2 / max r (spec §3)."""
        s = self.state
        m, owner, guess = self._warm_start(m, owner)
        c = self.curvatures_of(s.deficit, owner, m.radius, guess)
        s.curvature_guess = c
        return c

    def _warm_start(self, m: Menisci | None, owner: np.ndarray | None):
        """(menisci, owners, guess): the current pattern's menisci where ``m`` is None, and
        the curvature Newton warm start (the last curvatures, 0 for newer ids; 1/m)."""
        s = self.state
        if m is None:
            m, owner = self.pattern()
        guess = s.curvature_guess
        if len(guess) < s.n_ids:
            guess = np.concatenate([guess, np.zeros(s.n_ids - len(guess))])
        return m, owner, guess

    def curvatures_of(self, deficit: np.ndarray, owner: np.ndarray, radius: np.ndarray,
                      guess: np.ndarray | None = None) -> np.ndarray:
        """C_c (1/m) per cluster id of the deficits ``deficit`` (m^3) with meniscus radii
        ``radius`` (m) by the engine's rule (single-pore clusters pinned at 2 / max r, dead
        ids 0); ``guess`` is the Newton warm start. The state is untouched."""
        s = self.state
        rmax = cluster_max_radius(owner, radius, s.n_ids)
        single = (s.n_pores == 1) & (rmax > 0)
        # a single pore's curvature is set below: no solve for it (a zero deficit is no
        # solve; each cluster's solve is independent of the others')
        kernels = self.kernels
        if kernels is not None:  # deformable runs: the same iteration, compiled
            c = kernels.cluster_curvature(np.where(single, 0.0, deficit), owner, radius,
                                          radius ** 4, rmax,
                                          np.zeros(s.n_ids) if guess is None else guess,
                                          CURVATURE_RTOL, CURVATURE_MAX_ITERATIONS)
        else:
            c = cluster_curvature(np.where(single, 0.0, deficit), owner, radius, s.n_ids,
                                  rmax=rmax, guess=guess)
        c = np.where(single, 2.0 / np.where(rmax > 0, rmax, 1.0), c)
        return np.where(s.alive, c, 0.0)

    def pressures(self, m: Menisci | None = None, owner: np.ndarray | None = None) -> np.ndarray:
        """Stage (iv): gauge pressure of every pore (Pa, (ny, nx)): -gamma C_c in liquid, 0 in air."""
        fused = getattr(self.kernels, "cluster_pressures", None)
        if fused is None:
            return self.pressures_of(self.curvatures(m, owner))
        # the compiled module: curvatures_of and pressures_of in one call, the same numbers
        s = self.state
        m, owner, guess = self._warm_start(m, owner)
        s.curvature_guess, pressure = fused(
            s.deficit, owner, m.radius, m.radius ** 4, s.n_pores, s.alive.view(np.uint8),
            guess, CURVATURE_RTOL, CURVATURE_MAX_ITERATIONS, s.cluster.reshape(-1),
            -self.surface_tension)
        return pressure.reshape(s.cluster.shape)

    def pressures_of(self, curvature: np.ndarray) -> np.ndarray:
        """Gauge pressure of every pore (Pa, (ny, nx)) for cluster curvatures ``curvature``
        (1/m per cluster id): -gamma C_c in liquid, 0 in air."""
        # a liquid pore holds its cluster's id, an air pore -1: the appended 0 Pa
        return np.append(-self.surface_tension * curvature, 0.0)[self.state.cluster]

    # ------------------------------------------------ (v) mechanics, radii
    def deform(self, pressure: np.ndarray) -> None:
        """Stage (v): the coupling moves the grains and updates the throat radii."""
        s = self.state
        t = _time.perf_counter()
        try:
            self.coupling.deform(self, pressure)
        finally:
            s.mechanics_seconds += _time.perf_counter() - t
        self._radius = self.topology.radius(s.throat_radius_vertical, s.throat_radius_horizontal)
        self.vapour.set_radii(s.throat_radius_vertical, s.throat_radius_horizontal,
                              self._radius)  # replaced, never written into

    # ------------------------------------------------------------- recording
    def snapshot(self, kind: str, saturation: float, time_nd: float) -> Snapshot:
        """The current pattern with its pressures (and the coupling's fields)."""
        s = self.state
        extra = self.coupling.snapshot_fields(self) if self.coupling is not None else {}
        return Snapshot(kind, saturation, time_nd, s.liquid.copy(), self.pressures(),
                        s.cluster.copy(), front_depth(s.liquid), extra)

    def _commit(self, q: np.ndarray, live_rate: float | None = None) -> EventRecord:
        """Complete the pending record with the rates of the pattern it left; notify.
        ``live_rate``: as for :meth:`rate_nd`."""
        s = self.state
        record = s.pending._replace(rate_nd=self.rate_nd(q, live_rate))
        s.rows.append(record)
        s.pending = None
        net = self.network
        if s.breakthrough is None and record.invaded_pore >= 0 \
                and record.invaded_pore // net.nx == net.ny - 1:
            s.breakthrough = {"saturation": record.saturation, "time_nd": record.time_nd,
                              "rate_nd": record.rate_nd}
        for obs in self.observers:
            obs.on_record(self, record)
        return record

    def _stop_reason(self, record: EventRecord) -> str | None:
        s, stop = self.state, self.scene["stop"]
        if s.failure is not None:
            return "failed"
        if stop["at"] == "breakthrough" and s.breakthrough is not None:
            return "breakthrough"
        if not self._live_clusters():
            return "dry"
        if stop["at"] == "saturation" and record.saturation <= stop["saturation"]:
            return "saturation"
        if s.stop_requested is not None:
            return s.stop_requested
        return None

    def request_stop(self, reason: str = "interrupted") -> None:
        """Stop right after the next recorded event (safe to call from a signal handler)."""
        self.state.stop_requested = reason

    # -------------------------------------------------------------- resume
    def checkpoint(self) -> dict[str, np.ndarray]:
        """What a result file does not hold of the state after the last recorded event,
        as named arrays: per-cluster deficits and counts, time, the curvature warm start,
        the cluster boxes, the interface in its kept order, the pending snapshot
        saturations, and the vapour solver's and the coupling's own state. With the
        result's series, snapshots, radii and pattern it is the whole :class:`RunState`
        (see :meth:`restore`)."""
        from .result import nest

        s = self.state
        out = {"deficit": s.deficit.copy(), "n_pores": s.n_pores.copy(),
               "alive": s.alive.copy(), "time": np.float64(s.time),
               "evaporated": np.float64(s.evaporated),
               "curvature_guess": s.curvature_guess.copy(), "cluster_box": self._box.copy(),
               "snapshot_pending": np.array(self.observers[0].pending, dtype=float),
               "seconds": np.array([s.vapour_seconds, s.mechanics_seconds,
                                    s.earlier_wall_s + self._wall()]),
               **nest("interface", self.interface.checkpoint()),
               **nest("vapour", self.vapour.checkpoint())}
        if self.coupling is not None:
            out.update(nest("coupling", self.coupling.checkpoint()))
        return out

    def restore(self, result: "Result", state: dict[str, np.ndarray]) -> None:
        """Set the run to the state after the last event of the partial ``result``, whose
        :meth:`checkpoint` is ``state``; :meth:`run` then continues it to the result an
        uninterrupted run gives (bit for bit, except ``/timing``)."""
        s = self.state
        series = result.series
        s.rows = [EventRecord(float(t), float(sat), float(e), int(p), int(c)) for t, sat, e, p, c
                  in zip(*(series[name].tolist() for name in EventRecord._fields))]
        s.liquid = np.array(result.final["liquid"], dtype=bool)
        s.cluster = np.array(result.final["cluster"], dtype=np.int64)
        s.throat_radius_vertical = np.array(result.network["throat_radius_vertical"])
        s.throat_radius_horizontal = np.array(result.network["throat_radius_horizontal"])
        s.deficit, s.n_pores = np.array(state["deficit"]), np.array(state["n_pores"])
        s.alive = np.array(state["alive"])
        s.time, s.evaporated = float(state["time"]), float(state["evaporated"])
        s.curvature_guess = np.array(state["curvature_guess"])
        s.snapshots = list(result.snapshots)
        s.breakthrough = dict(result.breakthrough) if result.breakthrough is not None else None
        s.vapour_seconds, s.mechanics_seconds, s.earlier_wall_s = \
            (float(v) for v in state["seconds"])
        self.observers[0].pending = state["snapshot_pending"].tolist()
        from .result import part

        self.sync()
        self._box = np.array(state["cluster_box"])
        self.interface.restore(part("interface", state))
        with one_blas_thread():  # the factor and the update rebuilt as the run computes them
            self.vapour.restore(part("vapour", state))
            if self.coupling is not None:
                self.coupling.restore(part("coupling", state))

    def _wall(self) -> float:
        """Wall time of this segment of the run so far, s."""
        end = self.state.finished if self.state.finished is not None else _time.perf_counter()
        return end - self.state.started if self.state.started is not None else 0.0

    # --------------------------------------------------------------- the loop
    def run(self) -> "Result":
        """Dry until the scene's stop condition (or a requested stop); return the result.

        A coupling failure (:class:`NetmodelError` from stage v) is recorded with its
        event, the run stops with ``stop_reason = "failed"`` and the error is raised again;
        :meth:`result` then returns the consistent partial result.
        """
        s = self.state
        s.started = _time.perf_counter()
        resumed = bool(s.rows)  # restored: its last event is recorded, its rates known
        if not resumed:
            s.pending = EventRecord(0.0, self.saturation(), float("nan"), -1,
                                    int(s.alive.sum()))
        try:
            with one_blas_thread():
                self._loop(resumed)
        except BaseException:  # a failure (or a bug): the state may be mid-event
            s.stop_reason = "failed"
            raise
        finally:
            s.finished = _time.perf_counter()
        if s.failure is not None:
            raise NetmodelError(s.failure)
        return self.result()

    def _loop(self, resumed: bool) -> None:
        """Stages (i)-(v) until a stop reason (see :meth:`run`)."""
        s = self.state
        following = None  #: the next event's pattern, where the last event built it
        while True:
            pattern = following if following is not None else self.pattern()
            following = None
            q = self.rates(*pattern)                                # (i)
            live = self._live_rate_of(q)  # for the record and the time step: one sum
            record = s.rows[-1] if resumed else self._commit(q, live)
            resumed = False
            reason = self._stop_reason(record)
            if reason is not None:
                s.stop_reason = reason
                break
            if self.quasi_static is not None:  # grains follow the suction to the event
                pattern = self.quasi_static.settle(self, pattern, q)
            self._saturation_now, self._live_rate = record.saturation, live
            try:
                step = self.advance(pattern, q)                     # (ii)
            finally:
                self._saturation_now = self._live_rate = None
            self.invade(step.cluster, step.pore)                    # (iii)
            s.pending = EventRecord(s.time / self.t0, self.saturation(), float("nan"),
                                    step.pore, self._live_clusters())
            if self.coupling is not None:
                emptied = self.pattern()
                try:
                    self.deform(self.pressures(*emptied))           # (iv), (v)
                except NetmodelError as exc:
                    s.failure = str(exc)
                else:  # the grains moved the radii only: the same menisci and owners
                    following = self._with_radii(emptied)

    def result(self) -> "Result":
        """The run's result: the state after its last recorded event.

        ``complete`` is true when the run reached its stop condition (breakthrough,
        saturation, dry); an interrupted or failed run gives ``complete = false`` and
        ``stop_reason`` ``interrupted`` or ``failed``.
        """
        from .result import Record, Result
        from .scene import Scene

        s = self.state
        cols = list(zip(*s.rows)) if s.rows else [()] * len(EventRecord._fields)
        types = (float, float, float, np.int64, np.int64)
        series = Record({name: np.array(col, dtype=t)
                         for name, col, t in zip(EventRecord._fields, cols, types)})
        wall = s.earlier_wall_s + self._wall()
        timing = Record(wall_time_s=wall, vapour_solve_s=s.vapour_seconds,
                        events=float(s.events),
                        events_per_s=s.events / wall if wall > 0 else 0.0,
                        vapour_backend=self.vapour.backend_name,
                        vapour_cholmod=getattr(self.vapour, "cholmod_route", "-"),
                        vapour_factorisations=int(self.vapour.factorisations),
                        vapour_refactor_every=int(self.vapour.refactor_every),
                        vapour_solves=int(self.vapour.solves),
                        event_kernels="numpy" if compiled.events is None else "compiled")
        complete = s.stop_reason not in ("interrupted", "failed")
        result = Result(
            scene=Scene(self.scene), run_mode="drying", complete=complete,
            stop_reason=s.stop_reason, series=series,
            breakthrough=Record(s.breakthrough) if s.breakthrough is not None else None,
            snapshots=list(s.snapshots),
            network=Record(throat_radius_initial_vertical=self.throat_radius_initial_vertical,
                           throat_radius_initial_horizontal=self.throat_radius_initial_horizontal,
                           throat_radius_vertical=s.throat_radius_vertical.copy(),
                           throat_radius_horizontal=s.throat_radius_horizontal.copy()),
            final=Record(liquid=s.liquid.copy(), cluster=s.cluster.copy()), timing=timing)
        if self.coupling is not None:
            result.series.update(self.coupling.series(len(s.rows)))
            result.mechanics = Record(self.coupling.fields())
            result.mechanics_flags = Record(self.coupling.flags())
            result.timing["mechanics_solve_s"] = s.mechanics_seconds
            result.timing["mechanics_kernels"] = compiled.kernels_name(self.kernels)
        if s.stop_reason == "interrupted":  # stopped after a recorded event: resumable
            result.resume_state = self.checkpoint()
        return result

