"""The command line: bad input is one `error:` line and exit 2; results are atomic."""

import os
import signal
import subprocess
import sys

import h5py
import numpy as np
import pytest

from netmodel import compiled
from netmodel.scene import KEYS, keys_table, resolve_scene, scene_to_toml

from conftest import SMALL_ARGS, assert_error_line, run_cli

SMALL = SMALL_ARGS


def assert_one_error_line(proc, *fragments):
    assert_error_line(proc, 2, *fragments)


@pytest.mark.parametrize("args, fragments", [
    (["--set", "network.nxx=3"], ["network.nxx", "did you mean 'network.nx'"]),
    (["--set", "disorder.lamda=0.1"], ["disorder.lamda", "disorder.lambda"]),
    (["--set", "network.nx=abc"], ["network.nx", "integer"]),
    (["--set", "network.nx=2.5"], ["network.nx", "integer"]),
    (["--set", "disorder.lambda=1"], ["disorder.lambda", "0 <= lambda < 1"]),
    (["--set", "disorder.lambda=-0.1"], ["disorder.lambda", "0 <= lambda < 1"]),
    (["--set", "network.nx=0"], ["network.nx", ">= 1"]),
    (["--set", "fluid.surface_tension=-0.07"], ["fluid.surface_tension", "> 0"]),
    (["--set", "fluid.vapour_diffusivity=0"], ["fluid.vapour_diffusivity", "> 0"]),
    (["--set", "grains.eps0=0"], ["grains.eps0"]),
    (["--set", "mechanics.model=rigd"], ["mechanics.model", "'rigid'"]),
    (["--set", "stop.at=never"], ["stop.at", "breakthrough"]),
    (["--set", "output.snapshots=[0.5, 1.5]"], ["output.snapshots", "0 < S < 1"]),
    (["--set", "network.mean_throat_radius=0.95e-6"], ["mean_throat_radius", "lattice_spacing / 2"]),
    (["--set", "fluid.liquid_density=inf"], ["fluid.liquid_density", "finite"]),
    (["--set", "network.nx"], ["section.key=value"]),
])
def test_bad_overrides(args, fragments, tmp_path):
    proc = run_cli("run", "--out", str(tmp_path / "r.h5"), *args)
    assert_one_error_line(proc, *fragments)
    assert not os.listdir(tmp_path)


@pytest.mark.parametrize("text, fragments", [
    ("[network]\nnx = 10\nmystery = 1\n", ["network.mystery"]),
    ("[netwrk]\nnx = 10\n", ["[netwrk]", "did you mean 'network'"]),
    ("[network]\nnx = '10'\n", ["network.nx", "integer"]),
    ("[network]\nnx = 10\n[disorder]\nlambda = 1.5\n", ["disorder.lambda"]),
    ("[network\nnx = 10\n", ["not valid TOML"]),
    ("network = 3\n", ["[network]", "table"]),
])
def test_bad_scene_files(text, fragments, tmp_path):
    scene = tmp_path / "s.toml"
    scene.write_text(text)
    proc = run_cli("run", str(scene), "--out", str(tmp_path / "r.h5"))
    assert_one_error_line(proc, *fragments)
    assert not (tmp_path / "r.h5").exists()


def test_unreadable_scene_files(tmp_path):
    assert_one_error_line(run_cli("scene", str(tmp_path / "missing.toml")), "does not exist")
    binary = tmp_path / "b.toml"
    binary.write_bytes(b"\xff\xfe\x00[network]")
    assert_one_error_line(run_cli("scene", str(binary)), "cannot be read")
    assert_one_error_line(run_cli("scene", str(tmp_path)), "cannot be read")


def test_output_checks(tmp_path):
    out = tmp_path / "r.h5"
    out.write_bytes(b"precious")
    assert_one_error_line(run_cli("run", "--out", str(out), *SMALL), "exists", "--overwrite")
    assert out.read_bytes() == b"precious"
    assert_one_error_line(run_cli("run", "--out", str(tmp_path / "no" / "r.h5"), *SMALL),
                          "does not exist")
    assert_one_error_line(run_cli("run", "--out", str(tmp_path), *SMALL), "folder")
    assert_one_error_line(run_cli("run", *SMALL), "--out")
    assert_one_error_line(run_cli("frobnicate"), "invalid choice")


def test_run_writes_complete_file_and_summary(tmp_path):
    out = tmp_path / "r.h5"
    proc = run_cli("run", "--out", str(out), *SMALL, "--set", "output.snapshots=[0.8]")
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr == ""  # not a terminal: no progress bar
    summary = proc.stdout.strip().splitlines()
    assert len(summary) == 1
    for word in ("events", "S_BT", "t~_BT", "e~_BT", "wall"):
        assert word in summary[0]
    with h5py.File(out) as h5:
        assert h5.attrs["complete"]
        assert h5.attrs["netmodel_version"]
        scene = h5.attrs["scene"]
        assert "nx = 10" in scene
        n = len(h5["series/time_nd"])
        for name in ("saturation", "rate_nd", "invaded_pore"):
            assert h5["series"][name].shape == (n,)
        assert h5["series/invaded_pore"][0] == -1 and h5["series/saturation"][0] == 1.0
        assert h5["network/throat_radius_initial_vertical"].shape == (10, 10)
        assert h5["network/throat_radius_initial_horizontal"].shape == (10, 9)
        bt = h5["breakthrough"].attrs
        assert bt["saturation"] == h5["series/saturation"][-1]
        kinds = [h5["snapshots"][k].attrs["kind"] for k in sorted(h5["snapshots"], key=int)]
        assert kinds == ["saturation", "breakthrough"]
        assert h5["snapshots/0/liquid"].dtype == bool and h5["snapshots/0/liquid"].shape == (10, 10)
    assert sorted(os.listdir(tmp_path)) == ["r.h5"]
    # --overwrite replaces it
    assert run_cli("run", "--out", str(out), *SMALL, "--overwrite").returncode == 0


def test_scene_command_round_trips(tmp_path):
    proc = run_cli("scene", "--set", "disorder.lambda=0.25", "--set", "mechanics.model=rigid")
    assert proc.returncode == 0
    path = tmp_path / "s.toml"
    path.write_text(proc.stdout)
    again = resolve_scene(path)
    assert again["disorder"]["lambda"] == 0.25
    assert scene_to_toml(again) == proc.stdout
    default = run_cli("scene").stdout
    assert "nx = 100" in default and "rows = 100" in default and "lambda = 0.1" in default


def test_keys_table_lists_every_key():
    proc = run_cli("keys")
    assert proc.returncode == 0
    assert proc.stdout.strip() == keys_table()
    for key in KEYS:
        assert f"`{key.path}`" in proc.stdout


#: the run below signals itself during this event (an event count, not a wall time)
SIGNAL_AT_EVENT = 300
_SELF_SIGNAL = """
import os, sys
from netmodel import cli
from netmodel.drying import DryingModel
real = DryingModel.invade
def invade(self, c, pore):
    real(self, c, pore)
    if len(self.state.rows) == {at}:  # rows: the events so far, this one included
        os.kill(os.getpid(), {sig})
DryingModel.invade = invade
sys.exit(cli.main(sys.argv[1:]))
"""


@pytest.mark.parametrize("sig, code", [(signal.SIGTERM, 143), (signal.SIGINT, 130)])
def test_interrupted_run_leaves_readable_incomplete_file(tmp_path, sig, code):
    """A signal during event 300 stops the run right after that event (the CLI's rule) and
    writes the 300 events, marked incomplete, under the final name only."""
    out = tmp_path / "r.h5"
    # the 100 x 100 default scene dried to the end: thousands of events, far past 300
    proc = subprocess.run([sys.executable, "-c",
                           _SELF_SIGNAL.format(at=SIGNAL_AT_EVENT, sig=int(sig)),
                           "run", "--out", str(out), "--set", "stop.at=saturation"],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == code, proc.stderr
    assert "complete = false" in proc.stderr and "Traceback" not in proc.stderr
    with h5py.File(out) as h5:
        assert not h5.attrs["complete"]
        t = h5["series/time_nd"][()]
        assert len(t) == SIGNAL_AT_EVENT + 1  # row 0 is the initial state
        assert np.all(np.diff(t) >= 0)
        assert len(h5["series/saturation"]) == len(t)
    assert sorted(os.listdir(tmp_path)) == ["r.h5"]


def test_progress_bar_on_a_terminal(tmp_path):
    import pty

    out = tmp_path / "r.h5"
    # the 100 x 100 default scene: several seconds, many redraws of the 0.2 s bar
    cmd = [sys.executable, "-m", "netmodel", "run", "--out", str(out)]
    leader, follower = pty.openpty()
    proc = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                            stderr=follower, text=True)
    os.close(follower)
    chunks = []
    while True:
        try:
            data = os.read(leader, 4096)
        except OSError:
            break
        if not data:
            break
        chunks.append(data.decode(errors="replace"))
    stdout, _ = proc.communicate(timeout=60)
    os.close(leader)
    shown = "".join(chunks)
    assert proc.returncode == 0
    assert "events" in shown and "[#" in shown and "S 0." in shown
    assert "S_BT" in stdout  # the summary line still goes to stdout


def test_a_failing_run_keeps_its_work(tmp_path, monkeypatch):
    """A solver failure mid-run writes the events done so far, marked incomplete."""
    from netmodel import cli
    from netmodel.drying import DryingModel
    from netmodel.errors import NetmodelError

    real = DryingModel.invade

    def failing(self, c, pore):
        if len(self.state.rows) > 5:
            raise NetmodelError("mechanics went wrong")
        return real(self, c, pore)

    monkeypatch.setattr(DryingModel, "invade", failing)
    out = tmp_path / "r.h5"
    assert cli.main(["run", "--out", str(out), *SMALL]) == 1
    with h5py.File(out) as h5:
        assert not h5.attrs["complete"]
        assert len(h5["series/time_nd"]) == 6
    assert sorted(os.listdir(tmp_path)) == ["r.h5"]


_LAZY_PROBE = """
import sys
from netmodel._startup import defer_unused_imports
print(defer_unused_imports())
import scipy.sparse  # noqa: F401  (its import probes numpy's submodules)
print('numpy.f2py.crackfortran' in sys.modules, 'unittest' in sys.modules)
import numpy
numpy.testing.assert_allclose(1.0, 1.0)  # the modules still work where used
from numpy.f2py import crackfortran  # noqa: F401
print(numpy.polynomial.Polynomial([1.0, 2.0])(3.0), 'unittest' in sys.modules)
print(defer_unused_imports())  # loaded now: left alone
"""


def test_numpy_modules_no_run_uses_are_loaded_only_where_used():
    out = subprocess.run([sys.executable, "-c", _LAZY_PROBE], capture_output=True, text=True,
                         check=True).stdout.splitlines()
    assert out == ["['numpy.f2py', 'numpy.testing', 'numpy.polynomial']", "False False",
                   "7.0 True", "[]"]


def test_the_command_line_does_not_load_numpys_fortran_wrapper_generator(tmp_path):
    """python -m netmodel run: SciPy's import no longer runs numpy.f2py (~0.15 s a
    process); -X importtime lists every module the process imported."""
    done = subprocess.run([sys.executable, "-X", "importtime", "-m", "netmodel", "run", "-q",
                           "--out", str(tmp_path / "r.h5"), *SMALL,
                           "--set", "vapour.factorisation=superlu"],  # a run that loads SciPy
                          capture_output=True, text=True, cwd=tmp_path)
    assert done.returncode == 0, done.stderr[-2000:]
    imported = {line.rsplit("|", 1)[-1].strip() for line in done.stderr.splitlines()
                if line.startswith("import time:")}
    assert "scipy.sparse" in imported and "h5py" in imported
    assert not imported & {"numpy.f2py.crackfortran", "numpy.testing._private.utils",
                           "unittest"}



@pytest.mark.skipif(compiled.cholmod is None or compiled.events is None,
                    reason="the kept factor through netmodel._cholmod (built by pip install)")
@pytest.mark.parametrize("model", ["rigid", "paper", "chain_exact"])
def test_a_cholmod_run_does_not_load_scipy(tmp_path, model):
    """These models' drying loops factorise with CHOLMOD through netmodel._cholmod (arrays,
    no matrix object) and solve their chains with netmodel's kernels: SciPy (~0.14 s of a
    process's start-up) is imported only where it runs (SuperLU, scikit-sparse, newton_2d,
    the NumPy chain path)."""
    done = subprocess.run([sys.executable, "-X", "importtime", "-m", "netmodel", "run", "-q",
                           "--out", str(tmp_path / "r.h5"), *SMALL,
                           "--set", f"mechanics.model={model}",
                           "--set", "vapour.factorisation=cholmod"],
                          capture_output=True, text=True, cwd=tmp_path)
    assert done.returncode == 0, done.stderr[-2000:]
    imported = {line.rsplit("|", 1)[-1].strip() for line in done.stderr.splitlines()
                if line.startswith("import time:")}
    assert "h5py" in imported and "netmodel.vapour" in imported
    assert not {name for name in imported if name.split(".")[0] == "scipy"}

_BLAS_THREADS = """
import runpy, sys
sys.argv = ["netmodel", "--version"]
try:
    runpy.run_module("netmodel", run_name="__main__")
except SystemExit:
    pass
import numpy, scipy.linalg  # noqa: E401,F401  (what a run loads next)
from threadpoolctl import threadpool_info
print(sorted({i["num_threads"] for i in threadpool_info() if i["user_api"] == "blas"}))
"""


@pytest.mark.skipif((os.cpu_count() or 1) < 2, reason="BLAS runs one thread on one core anyway")
@pytest.mark.parametrize("given, expected", [(None, "[1]"), ("2", "[2]")])
def test_the_command_line_starts_blas_on_one_thread_unless_told(given, expected):
    """python -m netmodel sets the thread counts before NumPy loads (its OpenBLAS would
    otherwise start a worker per core, which spin at start-up); a value in the
    environment is kept."""
    env = {k: v for k, v in os.environ.items()
           if k not in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")}
    if given is not None:
        env["OPENBLAS_NUM_THREADS"] = given
    out = subprocess.run([sys.executable, "-c", _BLAS_THREADS], env=env, capture_output=True,
                         text=True, check=True).stdout
    assert out.strip().splitlines()[-1] == expected
