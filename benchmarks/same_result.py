"""Are two result files the same, dataset by dataset, bit for bit (``/timing`` apart)?

    python benchmarks/same_result.py A.h5 B.h5

The check behind the "identical files" of the speed tables: a change that only makes the
engine faster must leave every series, field and mechanics dataset as it was. Floating
point datasets are compared byte for byte (so a nan equals a nan and -0.0 differs from
0.0), the others by value. Attributes are not compared (``/timing``'s wall times and
solver names are attributes; a dataset under ``/timing`` would be left out too). Prints
"same (N datasets)" and exits 0, or lists what differs and exits 1.
"""

from __future__ import annotations

import argparse
import sys

import h5py
import numpy as np


def datasets(path: str) -> dict[str, np.ndarray]:
    """Every dataset of the file at ``path`` but those under /timing, by name."""
    out: dict[str, np.ndarray] = {}
    with h5py.File(path, "r") as h5:
        def visit(name, obj):
            if isinstance(obj, h5py.Dataset) and not name.startswith("timing"):
                out[name] = np.asarray(obj[()])
        h5.visititems(visit)
    return out


def differences(a: dict[str, np.ndarray], b: dict[str, np.ndarray]) -> list[str]:
    """One line per dataset that is missing from one side or differs."""
    lines = [f"only in the first: {name}" for name in sorted(a.keys() - b.keys())]
    lines += [f"only in the second: {name}" for name in sorted(b.keys() - a.keys())]
    for name in sorted(a.keys() & b.keys()):
        x, y = a[name], b[name]
        if x.shape != y.shape or x.dtype != y.dtype:
            lines.append(f"{name}: shape/dtype {x.shape} {x.dtype} against {y.shape} {y.dtype}")
        elif x.dtype.kind == "f" and x.tobytes() != y.tobytes():
            bits = f"u{x.dtype.itemsize}"  # each value's bits: -0.0 and 0.0 differ
            moved = np.count_nonzero(np.ascontiguousarray(x).view(bits)
                                     != np.ascontiguousarray(y).view(bits))
            lines.append(f"{name}: {int(moved)} values differ")
        elif x.dtype.kind != "f" and not np.array_equal(x, y):
            lines.append(f"{name}: values differ")
    return lines


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("first")
    ap.add_argument("second")
    args = ap.parse_args()
    a, b = datasets(args.first), datasets(args.second)
    lines = differences(a, b)
    if lines:
        print("\n".join(lines))
        sys.exit(1)
    print(f"same ({len(a)} datasets)")


if __name__ == "__main__":
    main()
