"""Faults: `fit` killed (SIGKILL) and resumed, two commands on one --out, an output that
cannot be written (no folder, no permission, a full disk).

The fits are tiny (RRT7, 3 free couplings, population 8, 6 generations, no refinement,
0.2 s at 1 kHz) on a synthetic measurement made here with altered couplings; every
subprocess shares one compilation cache, so only the first compiles.
"""

import errno
import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from jaxtyre.cli import EXIT_BAD_INPUT, EXIT_OK, EXIT_OUTPUT_FAILED, main
from jaxtyre.io.results import FolderLock
from helpers import synthetic_rrt7_test

GENERATIONS = 16  # slack after the last kill target (5): a fast machine must not finish the search first
FIT = ["--model", "rrt7", "--free", "k_x,k_vr,c_z", "--population", "8", "--generations", str(GENERATIONS),
       "--refine-steps", "0", "--duration", "0.2", "--t-obstacle", "0.1", "--sample-rate", "1000",
       "--no-progress"]
SUB = ["--cpu-devices", "1"]  # a subprocess's own JAX; in this process the backend has started
SIM = ["--model", "rrt7", "--duration", "0.2", "--t-obstacle", "0.1", "--sample-rate", "1000"]


@pytest.fixture(scope="module")
def env(tmp_path_factory):
    d = tmp_path_factory.mktemp("faults")
    cache = d / "xla"
    cache.mkdir()
    return {"dir": d, "measured": synthetic_rrt7_test(d), "env": dict(os.environ, JAXTYRE_CACHE_DIR=str(cache))}


def _fit_cmd(env, out, *extra):
    return [sys.executable, "-m", "jaxtyre.cli", "fit", "--measured", env["measured"], *FIT, *SUB, "--out", str(out),
            *extra]


def _generations_done(checkpoint) -> int:
    try:
        with np.load(checkpoint) as z:
            return int(z["history"].shape[0])
    except (OSError, ValueError, KeyError):  # not there yet
        return 0


def _leftovers(folder):
    """Temporaries and locks left in `folder` (hidden files)."""
    return sorted(n for n in os.listdir(folder) if n.startswith("."))


@pytest.fixture(scope="module")
def reference(env):
    out = env["dir"] / "uninterrupted"
    r = subprocess.run(_fit_cmd(env, out), env=env["env"], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]
    return out


def test_kill_9_at_three_generations_then_resume_gives_the_same_fitted_toml(env, reference):
    """SIGKILL after generation 1, 3 and 5 (three runs at once), then `--resume` each:
    fitted.toml byte for byte the uninterrupted run's; no temporary or lock left."""
    targets = (1, 3, 5)
    outs = {g: env["dir"] / f"killed_{g}" for g in targets}
    procs = {g: subprocess.Popen(_fit_cmd(env, outs[g]), env=env["env"], stdout=subprocess.DEVNULL,
                                 stderr=subprocess.DEVNULL) for g in targets}
    killed_at = {}
    deadline = time.monotonic() + 240
    while len(killed_at) < len(targets) and time.monotonic() < deadline:
        for g, p in procs.items():
            if g not in killed_at and _generations_done(outs[g] / "checkpoint.npz") >= g:
                p.send_signal(signal.SIGKILL)
                p.wait()
                killed_at[g] = _generations_done(outs[g] / "checkpoint.npz")
        time.sleep(0.002)
    for p in procs.values():
        if p.poll() is None:
            p.kill()
            p.wait()
    assert set(killed_at) == set(targets), "a run never reached its generation"
    for g, p in procs.items():
        assert p.returncode == -signal.SIGKILL, (g, p.returncode)
        assert g <= killed_at[g] < GENERATIONS, (g, killed_at[g])  # killed inside the search
        assert not (outs[g] / "fitted.toml").exists()
    resumed = {g: subprocess.Popen(_fit_cmd(env, outs[g], "--resume"), env=env["env"], stdout=subprocess.PIPE,
                                   stderr=subprocess.PIPE, text=True) for g in targets}
    want = (reference / "fitted.toml").read_bytes()
    for g, p in resumed.items():
        _, err = p.communicate(timeout=300)
        assert p.returncode == 0, err[-2000:]
        assert (outs[g] / "fitted.toml").read_bytes() == want, f"killed after generation {killed_at[g]}"
        hist = np.loadtxt(outs[g] / "history.csv", delimiter=",", skiprows=1)
        np.testing.assert_array_equal(hist[:, :5], np.loadtxt(reference / "history.csv", delimiter=",",
                                                               skiprows=1)[:, :5])
        assert _leftovers(outs[g]) == []
    print(f"killed after generations {killed_at}; resumed bitwise")


def test_fit_refuses_an_out_folder_in_use_and_leaves_it_alone(env, tmp_path, capsys):
    """A second process on a locked --out (its checkpoint would be shared): exit 2, one line
    naming the folder and the holder's pid; the holder's files untouched."""
    out = tmp_path / "busy"
    out.mkdir()
    (out / "checkpoint.npz").write_bytes(b"the holder's checkpoint")
    lock = FolderLock(str(out)).acquire()  # held by this (the test's) process
    try:
        r = subprocess.run(_fit_cmd(env, out, "--resume"), env=env["env"], capture_output=True, text=True,
                           timeout=300)
    finally:
        lock.release()
    assert r.returncode == EXIT_BAD_INPUT
    err = r.stderr.strip().splitlines()
    assert err == [f"jaxtyre fit: error: --out {out} is in use by another jaxtyre process (pid {os.getpid()})"]
    assert (out / "checkpoint.npz").read_bytes() == b"the holder's checkpoint"
    assert sorted(os.listdir(out)) == ["checkpoint.npz"]


def _check_simulate_folder(out):
    """Every file complete and parseable, and all from one run (the summary's peak is the trace's)."""
    names = sorted(os.listdir(out))
    assert names == ["summary.json", "trace.csv", "trace.png"], names
    s = json.loads((out / "summary.json").read_text())
    with open(out / "trace.csv") as fh:
        header = fh.readline().strip().split(",")
        rows = [line.split(",") for line in fh.read().splitlines()]
    assert {len(r) for r in rows} == {len(header)}
    data = np.array(rows, dtype=float)
    assert data.shape[0] == 201 and np.all(np.isfinite(data))
    assert s["features"]["Fz_max_N"] == pytest.approx(data[:, header.index("Fz_N")].max(), rel=1e-9)
    png = (out / "trace.png").read_bytes()
    assert png.startswith(b"\x89PNG\r\n\x1a\n") and png.endswith(b"IEND\xaeB`\x82")


def test_two_simulates_on_one_out_never_mix(env, tmp_path):
    """Two `simulate`s (different speeds) into one --out at once: each ends 0 or is refused
    with exit 2 while the other writes; the folder holds one complete run."""
    out = tmp_path / "shared"
    cmds = [[sys.executable, "-m", "jaxtyre.cli", "simulate", *SIM, "--speed", str(v), "--out", str(out)]
            for v in (10, 20)]
    procs = [subprocess.Popen(c, env=env["env"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
             for c in cmds]
    results = [(p, *p.communicate(timeout=300)) for p in procs]
    codes = [p.returncode for p, _, _ in results]
    assert EXIT_OK in codes and set(codes) <= {EXIT_OK, EXIT_BAD_INPUT}, [e[-1000:] for _, _, e in results]
    for p, _, err in results:
        if p.returncode == EXIT_BAD_INPUT:
            assert len(err.strip().splitlines()) == 1 and "is in use by another jaxtyre process" in err
    _check_simulate_folder(out)
    print("exit statuses", codes)


def test_out_under_a_regular_file_exits_4(env, tmp_path, capsys):
    blocker = tmp_path / "a_file"
    blocker.write_text("not a folder\n")
    out = blocker / "out"
    assert main(["simulate", *SIM, "--out", str(out)]) == EXIT_OUTPUT_FAILED
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"jaxtyre simulate: error: cannot write --out {out}: Not a directory"]
    assert blocker.read_text() == "not a folder\n" and sorted(os.listdir(tmp_path)) == ["a_file"]


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into a 0o500 folder anyway (the regular-file parent "
                                              "case covers an unwritable --out)")
def test_read_only_out_exits_4(env, tmp_path, capsys):
    out = tmp_path / "ro"
    out.mkdir()
    out.chmod(0o500)
    try:
        assert main(["simulate", *SIM, "--out", str(out)]) == EXIT_OUTPUT_FAILED
    finally:
        out.chmod(0o700)
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"jaxtyre simulate: error: cannot write --out {out}: Permission denied"]
    assert os.listdir(out) == []


def _disk_full_at(monkeypatch, name, after=0):
    """`os.replace` onto a file called `name` fails with ENOSPC (after `after` successes)."""
    real = os.replace
    calls = {"n": 0}

    def replace(src, dst, *a, **k):
        if os.path.basename(os.fspath(dst)) == name:
            calls["n"] += 1
            if calls["n"] > after:
                raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        return real(src, dst, *a, **k)

    monkeypatch.setattr(os, "replace", replace)


def test_disk_full_while_simulate_writes(env, tmp_path, capsys, monkeypatch):
    """ENOSPC at the second file (trace.png): exit 4, one line; the trace.csv already renamed
    and the previous run's files are removed (no mix), no temporary is left."""
    out = tmp_path / "full"
    assert main(["simulate", *SIM, "--speed", "20", "--out", str(out)]) == EXIT_OK  # an earlier run's results
    capsys.readouterr()
    _disk_full_at(monkeypatch, "trace.png")
    assert main(["simulate", *SIM, "--out", str(out)]) == EXIT_OUTPUT_FAILED
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"jaxtyre simulate: error: cannot write --out {out}: No space left on device"]
    assert os.listdir(out) == []


def test_disk_full_while_fit_checkpoints(env, tmp_path, capsys, monkeypatch):
    """ENOSPC at the third checkpoint: exit 4, one line; the second checkpoint stays whole
    (and resumes), no temporary, no result file."""
    out = tmp_path / "fitfull"
    _disk_full_at(monkeypatch, "checkpoint.npz", after=2)
    assert main(["fit", "--measured", env["measured"], *FIT, "--out", str(out)]) == EXIT_OUTPUT_FAILED
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"jaxtyre fit: error: cannot write --out {out}: No space left on device"]
    assert sorted(os.listdir(out)) == ["checkpoint.npz"]
    assert _generations_done(out / "checkpoint.npz") == 2
