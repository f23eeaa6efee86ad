"""BenchMARL tier: runs where BenchMARL is installed (its own venv, docs/rl.md), skips otherwise.

    /path/to/venv-benchmarl/bin/python -m pytest -q tests/test_benchmarl.py tests/test_torchrl.py
"""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import pytest

pytest.importorskip("benchmarl")
from torchrl.envs.utils import check_env_specs  # noqa: E402

import formation_env  # noqa: E402
from formation_env.benchmarl import FormationTask  # noqa: E402
from formation_env.errors import ConfigError  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def _example():
    spec = importlib.util.spec_from_file_location("benchmarl_mappo", ROOT / "examples" / "benchmarl_mappo.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules["benchmarl_mappo"] = mod  # BenchMARL pickles the experiment's callbacks
    spec.loader.exec_module(mod)
    return mod


def test_every_packaged_scenario_is_a_task_whose_env_passes_check_env_specs():
    assert {t.name.lower() for t in FormationTask} == set(formation_env.list_scenarios())
    for member in FormationTask:
        task = member.get_task(config={"max_cycles": 12})
        env = task.get_env_fun(num_envs=2, continuous_actions=True, seed=0, device="cpu")()
        check_env_specs(env, seed=0)
        assert task.max_steps(env) == 12 and set(task.group_map(env)) == {"leader", "followers"}
        assert "info" not in task.observation_spec(env)["followers"].keys()
        assert "observation" not in task.info_spec(env)["followers"].keys()


def test_task_config_errors_name_the_key():
    with pytest.raises(ConfigError, match="unknown key 'frames'"):
        FormationTask.RANDOM.get_task(config={"frames": 3})
    task = FormationTask.RANDOM.get_task()
    with pytest.raises(ConfigError, match="continuous actions only"):
        task.get_env_fun(num_envs=1, continuous_actions=False, seed=0, device="cpu")


def test_mappo_trains_two_iterations_on_the_lissajous_task(tmp_path):
    ex = _example()
    exp = ex.build_experiment("recker2020_lissajous6", "mappo", iterations=2, worlds=4, max_cycles=20,
                              seed=0, out=tmp_path, hidden=16)
    exp.run()
    hist = exp.callbacks[0].history
    assert exp.n_iters_performed == 2 and exp.total_frames == 2 * 4 * 20
    assert [h["iteration"] for h in hist] == [1, 2] and all(h["episodes"] == 4 for h in hist)
    assert all(h["mean_return"] < 0 for h in hist)  # formation error costs: returns are negative
