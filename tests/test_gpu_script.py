"""benchmarks/gpu.py (the GPU benchmark for a short lease) in its CPU smoke mode: no GPU, no timings checked."""

from __future__ import annotations

import importlib.util
import json
import os

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


@pytest.fixture(scope="module")
def gpu():
    spec = importlib.util.spec_from_file_location("jaxtyre_bench_gpu", os.path.join(ROOT, "benchmarks", "gpu.py"))
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_population_plan(gpu):
    plan = lambda *a: gpu.plan_pops(gpu.parse(list(a)))  # noqa: E731
    assert plan() == [1024, 4096, 16384, 65536, 100000]
    assert plan("--max-population", "20000") == [1024, 4096, 16384, 20000]
    assert plan("--quick", "--max-population", "512") == [16, 64, 256, 512]
    assert plan("--pops", "64", "8", "64") == [8, 64]
    a = gpu.parse(["--quick"])
    assert (a.fit_population, a.fit_generations, a.fit_refine_steps) == (16, 2, 2)
    a = gpu.parse([])
    assert (a.fit_population, a.fit_generations, a.fit_refine_steps, a.budget_s) == (4096, 40, 30, 300.0)


def test_cpu_smoke_writes_the_json(gpu, tmp_path, monkeypatch, capsys):
    """One tiny population on a short test, float64 only: the worker's events land in the JSON (and $OUT)."""
    out = tmp_path / "OUT"
    out.mkdir()
    monkeypatch.setenv("OUT", str(out))
    monkeypatch.delenv("JAXTYRE_FLOAT32", raising=False)
    path = tmp_path / "gpu.json"
    rc = gpu.main(["--pops", "4", "--duration", "0.15", "--repeats", "1", "--budget-s", "120", "--skip-fit",
                   "--skip-float32", "--out", str(path)])
    assert rc == 0
    doc = json.loads(path.read_text())
    assert doc["complete"] is True
    assert json.loads((out / "gpu.json").read_text())["complete"] is True
    assert (out / "gpu.log").exists() and (tmp_path / "gpu.log").exists()
    for key in ("host", "settings", "float64", "fit", "float32", "summary", "wall_s"):
        assert key in doc, key
    f64 = doc["float64"]
    assert f64["status"] == "done" and f64["rc"] == 0
    assert {"jax", "jaxlib", "default_backend", "devices", "x64"} <= set(f64["env"])
    assert f64["env"]["x64"] is True
    assert len(f64["reference"]["peaks"]) == 3
    (row,) = f64["rows"]
    for key in ("population", "compile_s", "wall_s", "sims_per_s", "ok_fraction", "peaks_member0",
                "peak_force_rel_err", "memory"):
        assert key in row, key
    assert row["population"] == 4 and row["ok_fraction"] == 1.0
    assert row["peak_force_rel_err"] < 1e-3  # the fixed-step path against the rtol 1e-10 reference
    assert f64["stop"]["reason"] == "done"
    assert doc["fit"]["status"] == "skipped" and doc["float32"]["status"] == "skipped"
    assert doc["summary"]["max_population_done"] == 4
    assert "| 4 |" in capsys.readouterr().out
