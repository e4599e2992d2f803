"""Until the liquid first splits, drying is invasion percolation from the open face.

With one cluster, every event empties the pore behind the largest interface throat, which
is invasion percolation (IP) with entry pressure 2 gamma / r from the top face. The peer is
OpenPNM's InvasionPercolation on a cubic network with the same throat sizes, plus one row of
inlet pores standing for the boundary-layer cells above the top throats.
"""

import numpy as np
import pytest

from netmodel.drying import DryingModel

from conftest import small_scene

op = pytest.importorskip("openpnm")


def openpnm_sequence(r_v, r_h, gamma):
    ny, nx = r_v.shape
    pn = op.network.Cubic(shape=[nx, ny + 1, 1], spacing=1.0)
    xy = np.rint(pn["pore.coords"][:, :2] - 0.5).astype(int)  # (column i, row y)
    conns = pn["throat.conns"]
    a, b = xy[conns[:, 0]], xy[conns[:, 1]]
    radius = np.full(pn.Nt, np.nan)
    vertical = a[:, 0] == b[:, 0]
    y_low = np.minimum(a[:, 1], b[:, 1])
    # row y = 0 are inlets; pore (i, j) is row y = j + 1
    radius[vertical] = r_v[y_low[vertical], a[vertical, 0]]
    horiz = ~vertical & (a[:, 1] >= 1)
    radius[horiz] = r_h[a[horiz, 1] - 1, np.minimum(a[horiz, 0], b[horiz, 0])]
    inlet_links = ~vertical & (a[:, 1] == 0)
    radius[inlet_links] = 1e-12  # never chosen: both ends are inlets anyway
    assert not np.isnan(radius).any()
    phase = op.phase.Phase(network=pn)
    phase["throat.entry_pressure"] = 2 * gamma / radius
    ip = op.algorithms.InvasionPercolation(network=pn, phase=phase)
    inlets = np.nonzero(xy[:, 1] == 0)[0]
    ip.set_inlet_BC(pores=inlets)
    ip.run()
    seq = ip["pore.invasion_sequence"]
    order = np.argsort(seq, kind="stable")
    order = order[~np.isin(order, inlets)]
    return [int((xy[p, 1] - 1) * nx + xy[p, 0]) for p in order]


@pytest.mark.parametrize("seed, lam", [(0, 0.1), (1, 0.5), (5, 0.9)])
def test_invasion_order_equals_openpnm_ip_until_first_split(seed, lam):
    scene = small_scene(nx=16, ny=16, rows=8, seed=seed, lam=lam)
    model = DryingModel(scene)
    res = model.run()
    s = res.series
    split = int(np.argmax(s["cluster_count"] > 1))
    assert split > 0, "the liquid never split"
    ours = list(s["invaded_pore"][1 : split + 1])
    ref = openpnm_sequence(model.throat_radius_initial_vertical,
                           model.throat_radius_initial_horizontal,
                           scene["fluid"]["surface_tension"])
    assert len(ours) >= 5  # a comparison over a handful of events at least
    assert ours == ref[: len(ours)]
