"""The Ray backend of `formation-env bench` (a local one-node Ray instance) and RLlib on the PettingZoo env.

Ray 2.61 removed ``ray.init(local_mode=True)``; "local" here is the single-node instance that
``ray.init()`` starts on this machine. Skipped where Ray (or RLlib) is not installed.
"""

from __future__ import annotations

import csv
import importlib.util
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import formation_env
from formation_env import bench

ROOT = Path(__file__).resolve().parents[1]
LISS = "recker2020_lissajous6"


def cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "formation_env.cli", *args], cwd=ROOT, capture_output=True,
                          text=True, timeout=300)


def test_ray_backend_without_ray_names_the_install(tmp_path):
    code = ("import sys; sys.modules['ray'] = None\n"
            "from formation_env.cli import main\n"
            f"sys.exit(main(['bench', '--scenarios', '{LISS}', '--policies', 'cartesian', '--seeds', '1',"
            f" '--max-cycles', '3', '--backend', 'ray', '--out', r'{tmp_path / 'b'}', '--no-progress']))")
    r = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert r.returncode == 2
    assert 'pip install "ray[default]"' in r.stderr and r.stderr.count("\n") == 1, r.stderr
    assert not (tmp_path / "b").exists()  # checked before anything is written


def test_ray_backend_runs_the_same_cells_and_resumes(tmp_path):
    pytest.importorskip("ray")
    out = tmp_path / "ray"
    args = ["bench", "--scenarios", LISS, "--policies", "cartesian,l-psi", "--seeds", "2", "--max-cycles", "6",
            "--backend", "ray", "--workers", "2", "--out", str(out), "--no-figures"]
    r = cli(*args)
    assert r.returncode == 0, r.stderr
    assert "4 cells: 4 ran, 0 skipped" in r.stdout
    assert "4/4" in r.stderr and "Started a local Ray instance" not in r.stderr  # nothing prints into the bar
    args.append("--no-progress")
    rows = list(csv.DictReader((out / "results.csv").open()))
    serial = bench.run_bench(tmp_path / "serial", [LISS], ["cartesian", "l-psi"], [0, 1], overrides={"max_cycles": 6},
                             backend="serial", progress=False, figures=False)
    assert [(x["policy"], int(x["seed"])) for x in rows] == [(s["policy"], s["seed"]) for s in serial.records]
    np.testing.assert_allclose([float(x["mde_mm"]) for x in rows], [s["mde_mm"] for s in serial.records], rtol=1e-12)
    np.testing.assert_allclose([float(x["max_mm"]) for x in rows], [s["max_mm"] for s in serial.records], rtol=1e-12)
    assert [x["key"] for x in rows] == [s["key"] for s in serial.records]
    # rerun: nothing to do, so Ray is not even started
    r2 = cli(*args)
    assert r2.returncode == 0, r2.stderr
    assert "4 cells: 0 ran, 4 skipped" in r2.stdout
    assert "Started a local Ray instance" not in r2.stderr


def _example():
    spec = importlib.util.spec_from_file_location("rllib_pettingzoo", ROOT / "examples" / "rllib_pettingzoo.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _require_rllib(ex) -> None:
    try:
        ex.require_rllib()
    except ImportError as exc:
        pytest.skip(f"RLlib not installed here: {exc}")


def test_rllib_example_reports_a_missing_dependency_with_the_install_command(monkeypatch):
    import builtins

    real_import = builtins.__import__

    def no_tree(name, *args, **kwargs):
        if name == "tree" or name.startswith("ray.rllib"):
            raise ModuleNotFoundError(f"No module named {name!r}", name="tree")
        return real_import(name, *args, **kwargs)

    ex = _example()
    monkeypatch.setattr(builtins, "__import__", no_tree)
    with pytest.raises(formation_env.DependencyNotInstalled, match=r"'tree' \(the 'dm-tree' package\).*\.\[rllib\]"):
        ex.require_rllib()


def test_rllib_pettingzoo_wrapper_steps_the_env():
    ex = _example()
    _require_rllib(ex)
    env = ex.env_creator({"scenario": LISS, "max_cycles": 4})
    obs, infos = env.reset(seed=0)
    agents = {"leader_0", *(f"follower_{i}" for i in range(5))}
    assert set(obs) == agents and set(env.observation_space.spaces) == agents
    assert {ex.policy_mapping_fn(a) for a in agents} == {"leader", "follower"}
    for k in range(4):
        obs, rew, term, trunc, infos = env.step({a: np.zeros(2, dtype=np.float32) for a in agents})
        assert set(rew) == agents and all(math.isfinite(v) for v in rew.values())
        assert trunc["__all__"] == (k == 3)
    env.close()


@pytest.mark.slow
def test_rllib_ppo_trains_on_the_pettingzoo_env():
    ex = _example()
    _require_rllib(ex)
    history = ex.train(iterations=2, scenario=LISS, max_cycles=20, batch=80, minibatch=40, epochs=1)
    assert [h["iteration"] for h in history] == [1, 2]
    assert history[0]["env_steps"] >= 80 and history[1]["env_steps"] > history[0]["env_steps"]
    assert history[-1]["episodes"] >= 4 and math.isfinite(history[-1]["episode_return_mean"])
