"""The layout's rules (docs/architecture.md), each checked on the source, and a model added from outside.

- the import graph of jaxtyre's modules, in-function imports included, has no cycle;
- no module outside `models/X/` imports a private name of `models/X/`;
- no library code branches on a model's name or probes a model with `hasattr`;
- every model lives in its package under `models/`;
- `import jaxtyre` changes no environment variable and reads no file;
- a test-only toy model (`tests/toy_model.py`) registers through the registry and runs through
  `jt.build`, `jt.jacobian`, `jt.fit` and `jaxtyre simulate` with no other file changed.
"""

from __future__ import annotations

import ast
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
PKG = ROOT / "jaxtyre"


def _modules() -> dict[str, Path]:
    out = {}
    for p in PKG.rglob("*.py"):
        parts = p.relative_to(ROOT).with_suffix("").parts
        name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
        out[name] = p
    return out


MODULES = _modules()


def _imports(name: str, path: Path):
    """(imported module, [names]) for every import in the file, in-function ones included."""
    tree = ast.parse(path.read_text())
    pkg = name if path.name == "__init__.py" else name.rsplit(".", 1)[0]
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                if a.name.startswith("jaxtyre"):
                    yield a.name, []
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = pkg.split(".")
                base = base[:len(base) - (node.level - 1)]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            if not mod.startswith("jaxtyre"):
                continue
            plain = []
            for a in node.names:
                if f"{mod}.{a.name}" in MODULES:
                    yield f"{mod}.{a.name}", []
                else:
                    plain.append(a.name)
            if plain:
                yield mod, plain


def _owner(mod: str) -> str:
    """The module itself, or its nearest enclosing module that exists."""
    while mod not in MODULES and "." in mod:
        mod = mod.rsplit(".", 1)[0]
    return mod


def test_the_import_graph_has_no_cycle():
    graph = {m: {_owner(t) for t, _ in _imports(m, p)} - {m} for m, p in MODULES.items()}
    state, stack, cycles = {}, [], []

    def visit(m):
        state[m] = 1
        stack.append(m)
        for t in sorted(graph[m]):
            if state.get(t) == 1:
                cycles.append(stack[stack.index(t):] + [t])
            elif t not in state:
                visit(t)
        stack.pop()
        state[m] = 2

    for m in sorted(graph):
        if m not in state:
            visit(m)
    assert not cycles, "import cycles: " + "; ".join(" -> ".join(c) for c in cycles)


def _model_package(mod: str):
    parts = mod.split(".")
    return ".".join(parts[:3]) if len(parts) >= 3 and parts[:2] == ["jaxtyre", "models"] else None


def test_no_private_name_crosses_a_model_package():
    bad = []
    for m, p in MODULES.items():
        for target, names in _imports(m, p):
            owner = _model_package(target)
            if owner is None or _model_package(m) == owner:
                continue
            private = [n for n in names if n.startswith("_")] + ([target] if target.rsplit(".", 1)[-1].startswith("_")
                                                                 and target.rsplit(".", 1)[-1] != "__init__" else [])
            bad += [f"{m} imports {target}.{n}" for n in private]
    assert not bad, bad


def _library_modules():
    """jaxtyre's modules that must not know which model they hold: all but the models' own
    packages and the studies of named models (`jaxtyre.experiments`)."""
    for m, p in MODULES.items():
        if m.startswith(("jaxtyre.models.", "jaxtyre.experiments")) or m == "jaxtyre.models":
            continue
        yield m, p


def test_no_library_code_branches_on_a_model_name_or_probes_a_model():
    from jaxtyre.models import MODELS

    names = set(MODELS)
    bad = []
    for m, p in _library_modules():
        for node in ast.walk(ast.parse(p.read_text())):
            if isinstance(node, ast.Call) and getattr(node.func, "id", None) in ("hasattr", "getattr") and node.args:
                if "model" in ast.unparse(node.args[0]):
                    bad.append(f"{m}:{node.lineno}: {ast.unparse(node)}")
            if isinstance(node, ast.Compare):
                for operand in [node.left, *node.comparators]:
                    for c in ast.walk(operand):
                        if isinstance(c, ast.Constant) and c.value in names:
                            bad.append(f"{m}:{node.lineno}: {ast.unparse(node)}")
    assert not bad, bad


def test_every_model_lives_in_its_package():
    models = PKG / "models"
    assert sorted(p.name for p in models.iterdir() if p.suffix == ".py") == ["__init__.py"]
    for m, p in MODULES.items():
        for node in ast.walk(ast.parse(p.read_text())):
            if isinstance(node, ast.ClassDef) and any("AbstractTyreModel" in ast.unparse(b) for b in node.bases):
                assert _model_package(m) is not None and m.count(".") >= 3, f"{m} defines model {node.name}"


_QUIET = r"""
import builtins, json, os
import jax  # jax sets its own variables at import; what jaxtyre changes is measured from here
before = dict(os.environ)
opened = []
_open = builtins.open
def spy(file, *a, **k):
    opened.append(str(file))
    return _open(file, *a, **k)
builtins.open = spy
import jaxtyre as jt
jt.Scenario, jt.build, jt.TYRE_NAMES  # the names load their modules
builtins.open = _open
changed = sorted(k for k in set(before) | set(os.environ) if before.get(k) != os.environ.get(k))
print(json.dumps({"changed": changed, "opened": [f for f in opened if not f.endswith((".py", ".pyc", ".so"))],
                  "x64": bool(jax.config.jax_enable_x64)}))
"""


def test_import_is_quiet():
    env = {k: v for k, v in os.environ.items() if k not in ("EQX_ON_ERROR", "XLA_FLAGS")}
    out = subprocess.run([sys.executable, "-c", _QUIET], capture_output=True, text=True, timeout=300, env=env, cwd=ROOT)
    assert out.returncode == 0, out.stderr
    got = json.loads(out.stdout.strip().splitlines()[-1])
    assert got["changed"] == [] and got["x64"] is True
    assert not [f for f in got["opened"] if f.endswith((".tir", ".toml", ".json", ".csv"))], got["opened"]


# ----------------------------------------------------------------------------- a model from outside


@pytest.fixture(scope="module")
def toy():
    import jaxtyre.models as registry
    from toy_model import ToyModel

    registry.register("toy", ToyModel)
    yield ToyModel
    registry.MODELS.pop("toy")


def test_toy_model_builds_and_solves_with_its_closed_form(toy):
    import jaxtyre as jt

    scn = jt.Scenario(model="toy", road="step", road_options=(("height", 0.01),), speed_kmh=3.6, load=4000.0,
                      duration=1.0, t_obstacle=0.2)
    b = jt.build(scn)
    tr = b()
    assert bool(tr.ok)
    fz = np.asarray(tr.Fz)
    p = b.params
    k_series = float(p.k * p.k_c / (p.k + p.k_c))
    assert abs(fz[0] - 4000.0) < 1e-6  # static: the sidewall carries the load
    # long after the 10 mm step (m/s, damped): the series springs' static rise
    assert fz[-1] - 4000.0 == pytest.approx(0.01 * k_series, rel=1e-3)
    v = jax_vmap_peaks(b)
    assert v.shape == (2,) and np.all(np.isfinite(v))


def jax_vmap_peaks(b):
    import jax
    import jax.numpy as jnp

    return np.asarray(jax.vmap(lambda s: b(speed_kmh=s).Fz.max())(jnp.array([3.6, 7.2])))


def test_toy_model_jacobian_matches_finite_differences(toy):
    import jaxtyre as jt

    b = jt.build(jt.Scenario(model="toy", road="cleat", speed_kmh=10.0, load=4000.0, duration=0.3))
    J = jt.jacobian(b, ["k", "c"])
    from jaxtyre.jacobian import feature_function

    f = feature_function(b, ["k", "c"])
    x = np.log([float(b.params.k), float(b.params.c)])
    h = 1e-5
    fd = np.stack([(np.asarray(f(x + h * e)) - np.asarray(f(x - h * e))) / (2 * h) for e in np.eye(2)], axis=1)
    scale = np.abs(fd).max()
    assert np.abs(np.asarray(J.matrix) - fd).max() < 1e-4 * scale


def test_toy_model_fit_finds_a_hidden_stiffness(toy):
    import jaxtyre as jt

    b = jt.build(jt.Scenario(model="toy", road="cleat", speed_kmh=10.0, load=4000.0, duration=0.3))
    truth = b.params.replace(k=2.6e5)
    tr = b(truth)
    m = jt.Measurement(np.asarray(tr.t), np.asarray(tr.Fx), np.asarray(tr.Fz), name="hidden")
    r = jt.fit(b, [m], free=["k"], population=8, generations=12, refine_steps=0, seed=0)
    assert r.free == ("k",)
    assert float(r.params.k) == pytest.approx(2.6e5, rel=0.02)


def test_toy_model_through_the_command_line(toy, tmp_path):
    from jaxtyre.cli import main

    out = tmp_path / "toy"
    assert main(["simulate", "--model", "toy", "--road", "cleat", "--speed", "10", "--duration", "0.2",
                 "--out", str(out)]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["model"] == "toy" and summary["ok"] is True
    assert (out / "trace.csv").exists()
