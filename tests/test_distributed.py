"""Several processes through `jax.distributed` (gloo CPU collectives): a fit over 2 processes
on 127.0.0.1, one CPU device each, gives process 0 the same fitted.toml, byte for byte, as
one process; `jaxtyre.distributed` reads its settings from flags, the environment or SLURM.
"""

import os
import socket
import subprocess
import sys
import time

import numpy as np
import pytest

from jaxtyre import distributed
from helpers import synthetic_rrt7_test

FIT = ["--model", "rrt7", "--free", "k_x,k_vr,c_z", "--population", "8", "--generations", "3",
       "--refine-steps", "1", "--refine-patience", "0", "--duration", "0.2", "--t-obstacle", "0.1",
       "--sample-rate", "1000", "--no-progress", "--cpu-devices", "1"]


def _gloo_missing():
    """Why this jaxlib cannot run CPU collectives over gloo (None: it can)."""
    import jax
    from jax._src import config as jax_config

    values = getattr(jax_config.cpu_collectives_implementation, "_enum_values", None) or ()
    if values and "gloo" not in values:
        return f"jax_cpu_collectives_implementation accepts {sorted(values)}, not 'gloo' (jax {jax.__version__})"
    from jax._src.lib import _jax

    if not hasattr(_jax, "make_gloo_tcp_collectives"):
        return f"jaxlib {jax.__version__} was built without gloo (no make_gloo_tcp_collectives)"
    return None


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def env(tmp_path_factory):
    d = tmp_path_factory.mktemp("dist")
    meas = synthetic_rrt7_test(d)
    clean = {k: v for k, v in os.environ.items() if not k.startswith(("JAXTYRE_", "SLURM_"))}
    return {"dir": d, "measured": meas, "env": dict(clean, JAXTYRE_CACHE_DIR=str(d / "xla"))}


def _cmd(env, out, *extra):
    return [sys.executable, "-m", "jaxtyre.cli", "fit", "--measured", env["measured"], *FIT, "--out", str(out), *extra]


@pytest.mark.skipif(_gloo_missing() is not None, reason=f"no gloo CPU collectives: {_gloo_missing()}")
def test_two_processes_give_the_one_process_fitted_toml(env):
    one = env["dir"] / "one"
    t = time.perf_counter()
    r = subprocess.run(_cmd(env, one), env=env["env"], capture_output=True, text=True, timeout=300)
    wall_one = time.perf_counter() - t
    assert r.returncode == 0, r.stderr[-2000:]

    two = env["dir"] / "two"  # one --out for both, as on a shared file system: process 0 alone writes it
    port = _free_port()
    t = time.perf_counter()
    p0 = subprocess.Popen(_cmd(env, two, "--coordinator", f"127.0.0.1:{port}", "--num-processes", "2",
                               "--process-id", "0"), env=env["env"], stdout=subprocess.PIPE,
                          stderr=subprocess.PIPE, text=True)
    # process 1 from the environment instead of flags
    env1 = dict(env["env"], JAXTYRE_COORDINATOR=f"127.0.0.1:{port}", JAXTYRE_NUM_PROCESSES="2",
                JAXTYRE_PROCESS_ID="1")
    p1 = subprocess.Popen(_cmd(env, two), env=env1, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    out1, err1 = p1.communicate(timeout=300)
    out0, err0 = p0.communicate(timeout=300)
    wall_two = time.perf_counter() - t
    assert p0.returncode == 0, err0[-2000:]
    assert p1.returncode == 0, err1[-2000:]
    assert "fit rrt7" not in out1 and "fit rrt7" in out0  # process 1 reports nothing, writes nothing
    assert (two / "fitted.toml").read_bytes() == (one / "fitted.toml").read_bytes()
    h1 = np.loadtxt(one / "history.csv", delimiter=",", skiprows=1)
    h2 = np.loadtxt(two / "history.csv", delimiter=",", skiprows=1)
    np.testing.assert_array_equal(h2[:, :5], h1[:, :5])
    import json

    s = json.loads((two / "summary.json").read_text())
    assert (s["devices"], s["processes"]) == (2, 2)
    print(f"wall: 1 process {wall_one:.1f} s, 2 processes {wall_two:.1f} s; fitted.toml identical")


def test_settings_from_flags_environment_and_slurm(monkeypatch):
    for k in list(os.environ):
        if k.startswith(("JAXTYRE_", "SLURM_")):
            monkeypatch.delenv(k)
    assert distributed.settings() is None
    assert distributed.settings("h:1234", 2, 1) == {"coordinator": "h:1234", "num_processes": 2, "process_id": 1}
    assert distributed.settings(num_processes=1) is None
    monkeypatch.setenv("JAXTYRE_COORDINATOR", "10.0.0.1:5000")
    monkeypatch.setenv("JAXTYRE_NUM_PROCESSES", "4")
    monkeypatch.setenv("JAXTYRE_PROCESS_ID", "3")
    assert distributed.settings() == {"coordinator": "10.0.0.1:5000", "num_processes": 4, "process_id": 3}
    assert distributed.settings(process_id=0)["process_id"] == 0  # a flag beats the environment
    for args, word in (((None, 4, 4), "--process-id = 4 must be < --num-processes = 4"),
                       (("nohost", 4, 0), "--coordinator = 'nohost' must be HOST:PORT"),
                       ((None, 0, 0), "--num-processes = 0 must be an integer >= 1")):
        with pytest.raises(ValueError, match=word.replace("(", r"\(")):
            distributed.settings(*args)
    for k in ("JAXTYRE_COORDINATOR", "JAXTYRE_NUM_PROCESSES", "JAXTYRE_PROCESS_ID"):
        monkeypatch.delenv(k)
    slurm = {"SLURM_JOB_ID": "77", "SLURM_STEP_NODELIST": "node[01-02]", "SLURM_NTASKS": "2", "SLURM_PROCID": "1",
             "SLURM_LOCALID": "0"}
    for k, v in slurm.items():
        monkeypatch.setenv(k, v)
    assert distributed.settings() == {"slurm": True}  # jax.distributed.initialize() reads SLURM itself
    monkeypatch.setenv("SLURM_NTASKS", "1")
    assert distributed.settings() is None  # one task: one process
    monkeypatch.delenv("SLURM_STEP_NODELIST")
    monkeypatch.setenv("SLURM_NTASKS", "2")
    assert distributed.settings() is None  # a batch script outside srun


def test_bad_process_flags_exit_2(env, tmp_path):
    r = subprocess.run(_cmd(env, tmp_path / "out", "--num-processes", "2", "--process-id", "2",
                            "--coordinator", "127.0.0.1:1"), env=env["env"], capture_output=True, text=True,
                       timeout=120)
    assert r.returncode == 2
    assert r.stderr.strip().splitlines() == ["jaxtyre fit: error: --process-id = 2 must be < --num-processes = 2"]
    assert not (tmp_path / "out").exists()
