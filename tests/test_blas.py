"""The engine runs with one BLAS thread and gives the caller's setting back afterwards."""

from __future__ import annotations

import pytest

from netmodel.drying import DryingModel

from conftest import small_scene

threadpoolctl = pytest.importorskip("threadpoolctl")


def _blas_threads() -> set[int]:
    return {i["num_threads"] for i in threadpoolctl.threadpool_info() if i["user_api"] == "blas"}


def test_run_limits_blas_to_one_thread_and_restores_it():
    import numpy  # noqa: F401  (loads the BLAS library threadpoolctl inspects)

    with threadpoolctl.threadpool_limits(limits=2, user_api="blas"):
        before = _blas_threads()
        seen: list[set[int]] = []

        class Watch:
            def on_advance(self, *a):
                pass

            def on_record(self, m, record):
                seen.append(_blas_threads())

        model = DryingModel(small_scene(nx=6, ny=6, rows=6, seed=1))
        model.observers.append(Watch())
        model.run()
        after = _blas_threads()
    if not before:
        pytest.skip("no BLAS library visible to threadpoolctl")
    assert seen and all(s == {1} for s in seen)  # every event ran on one thread
    assert after == before  # the caller's limit is back
