"""The liquid-air interface kept up to date event by event (no O(lattice) work per event).

Throats are numbered by :class:`netmodel.network.Topology`. :class:`Interface` holds the menisci of the current occupancy as compact arrays with an
O(1) add / remove (swap with the last); emptying a pore changes only its <= 4 throats.
"""

from __future__ import annotations

import numpy as np

from . import compiled
from .network import BL, WALL, Topology
from .vapour import Menisci

class Interface:
    """The menisci of the current occupancy: compact arrays, O(1) updates.

    Arrays (first ``count`` entries valid): ``throat``, ``liquid_pore``, ``air_pore``
    (-1 for a top-face meniscus), ``bl_column`` (-1 otherwise); ``slot[t]`` is the
    position of throat t, or -1 if it carries no meniscus.
    """

    def __init__(self, topology: Topology, liquid: np.ndarray):
        self.topology = topo = topology
        self.slot = np.full(topo.n_throats, -1, dtype=np.int64)
        # every liquid pore's throats to the boundary layer or to an air pore, pore by pore
        # and in each pore's throat order (up, down, left, right), as one pass of _add
        # over them would place them
        flat = np.asarray(liquid, dtype=bool).ravel()
        pores = np.flatnonzero(flat)
        other = topo.pore_other[pores]
        to_bl = other == BL
        kept, side = np.nonzero(to_bl | ((other >= 0) & ~flat[np.maximum(other, 0)]))
        count, size = kept.size, max(16, 2 * topo.nx)
        while size < count:  # the capacity the _add calls would have grown to
            size *= 2
        for name in self._ARRAYS:
            setattr(self, name, np.empty(size, dtype=np.int64))
        bl, pore = to_bl[kept, side], pores[kept]
        self.throat[:count] = topo.pore_throat[pore, side]
        self.liquid_pore[:count] = pore
        self.air_pore[:count] = np.where(bl, -1, other[kept, side])
        self.bl_column[:count] = np.where(bl, pore % topo.nx, -1)
        self.slot[self.throat[:count]] = np.arange(count)
        self.count = count

    def _grow(self) -> None:
        k = self.count
        for name in self._ARRAYS:
            old = getattr(self, name)
            grown = np.empty(2 * len(old), dtype=np.int64)
            grown[:k] = old[:k]
            setattr(self, name, grown)

    def _add(self, t, liquid_pore, air_pore, bl_column) -> None:
        k = self.count
        if k == len(self.throat):
            self._grow()
        self.throat[k], self.liquid_pore[k] = t, liquid_pore
        self.air_pore[k], self.bl_column[k] = air_pore, bl_column
        self.slot[t] = k
        self.count = k + 1

    def _remove(self, t) -> None:
        k, last = self.slot[t], self.count - 1
        if k != last:
            moved = self.throat[last]
            for arr in (self.throat, self.liquid_pore, self.air_pore, self.bl_column):
                arr[k] = arr[last]
            self.slot[moved] = k
        self.slot[t] = -1
        self.count = last

    def empty(self, pore: int, liquid_flat: np.ndarray) -> None:
        """Pore ``pore`` just emptied (``liquid_flat`` already says so): its menisci to air
        and the boundary layer go, its throats to liquid neighbours become menisci."""
        topo = self.topology
        fast = compiled.events
        if fast is not None:  # the same updates in the same order, compiled
            if self.count + 4 > len(self.throat):
                self._grow()
            self.count = fast.interface_empty(pore, liquid_flat,
                                              topo.pore_throat, topo.pore_other, self.slot,
                                              self.throat, self.liquid_pore, self.air_pore,
                                              self.bl_column, self.count, BL, WALL)
            return
        for t, o in zip(topo.pore_throat[pore].tolist(), topo.pore_other[pore].tolist()):
            if t < 0 or o == WALL:
                continue
            if o == BL or not liquid_flat[o]:
                self._remove(t)
            else:
                self._add(t, o, pore, -1)

    _ARRAYS = ("throat", "liquid_pore", "air_pore", "bl_column")

    def checkpoint(self) -> dict[str, np.ndarray]:
        """The menisci in their kept order (the order fixes the summation order of the
        per-cluster rates, so a resumed run needs it to stay bitwise equal)."""
        return {name: getattr(self, name)[:self.count].copy() for name in self._ARRAYS}

    def restore(self, state: dict[str, np.ndarray]) -> None:
        """Set the menisci to those of :meth:`checkpoint`, in the same order."""
        self.slot[:] = -1
        self.count = 0
        for t, lp, ap, bl in zip(*(state[name].tolist() for name in self._ARRAYS)):
            self._add(t, lp, ap, bl)

    def menisci(self, radius: np.ndarray) -> Menisci:
        """The current menisci (copies), with radii from the per-throat ``radius`` (m)."""
        k = self.count
        t = self.throat[:k].copy()
        return Menisci(self.liquid_pore[:k].copy(), self.air_pore[:k].copy(),
                       self.bl_column[:k].copy(), radius[t], self.topology.key[t], t)

    def owned_menisci(self, radius: np.ndarray,
                      cluster_flat: np.ndarray) -> tuple[Menisci, np.ndarray]:
        """(:meth:`menisci`, each meniscus's owner ``cluster_flat[liquid_pore]``): compiled,
        all seven arrays in one pass (the same values), and each meniscus's vapour unknown
        in front (``Menisci.front``)."""
        fast = compiled.events
        if fast is None:
            m = self.menisci(radius)
            return m, cluster_flat[m.liquid_pore]
        *arrays, owner, front = fast.menisci_arrays(self.count, self.throat, self.liquid_pore,
                                                    self.air_pore, self.bl_column, radius,
                                                    self.topology.key, cluster_flat)
        return Menisci(*arrays, front=front), owner
