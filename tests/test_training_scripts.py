"""baselines/train.py, evaluate.py and bench_training.py on tiny budgets."""

from __future__ import annotations

import csv
import importlib
import json
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

import formation_env
from formation_env.errors import ConfigError

BASELINES = Path(__file__).resolve().parents[1] / "baselines"
sys.path.insert(0, str(BASELINES))
train = importlib.import_module("train")
evaluate = importlib.import_module("evaluate")
rl_common = importlib.import_module("rl_common")

LISSAJOUS = "recker2020_lissajous6"
OBS = {"include_pose": False, "include_goal": False, "include_leader_broadcast": True, "position_scale": 4.0}


def _tiny_config(tmp_path: Path, **changes) -> Path:
    cfg = {
        "name": "tiny",
        "scenario": LISSAJOUS,
        "observation": OBS,
        "reward": {"pairs": "all", "w_shaping": 5.0},
        "overrides": {"max_cycles": 30},
        "train_variants": [{}, {"task": {"trajectory": {"amplitude": [3.0, -3.0]}}}],
        "num_worlds": 1,
        "total_steps": 400,
        "seed": 3,
        "algo_kwargs": {
            "n_steps": 20,
            "batch_size": 40,
            "n_epochs": 1,
            "policy_kwargs": {"net_arch": [16, 16]},
        },
        "eval": {"every_steps": 200, "seeds": [11], "overrides": {"max_cycles": 20}},
        "checkpoint_every": 200,
    }
    cfg.update(changes)
    path = tmp_path / "tiny.yaml"
    path.write_text(yaml.safe_dump(cfg))
    return path


def _params(path: Path) -> list[np.ndarray]:
    from stable_baselines3 import PPO

    model = PPO.load(str(path), device="cpu")
    return [p.detach().numpy().copy() for p in model.policy.parameters()]


def test_train_writes_every_artifact_and_same_seed_gives_the_same_model(tmp_path):
    cfg_path = _tiny_config(tmp_path)
    assert train.main([str(cfg_path), "--out", str(tmp_path / "a"), "--no-progress"]) == 0
    run = tmp_path / "a" / "tiny" / "seed_3"
    for name in ("config.yaml", "final_model.zip", "best_model.zip", "summary.json", "eval_curve.csv"):
        assert (run / name).is_file(), name
    assert sorted(p.name for p in (run / "checkpoints").iterdir()) == [
        "model_200_steps.zip",
        "model_400_steps.zip",
    ]
    assert any((run / "tb").rglob("events.out.tfevents*"))
    curve = list(csv.DictReader((run / "eval_curve.csv").open()))
    assert [int(r["timesteps"]) for r in curve] == [200, 400, 400]
    assert all(float(r["mde_mm"]) > 0 for r in curve)
    summary = json.loads((run / "summary.json").read_text())
    assert summary["timesteps"] == 400 and summary["num_envs"] == 10
    # same seed => same result
    assert train.main([str(cfg_path), "--out", str(tmp_path / "b"), "--no-progress"]) == 0
    for p, q in zip(
        _params(run / "final_model.zip"), _params(tmp_path / "b" / "tiny" / "seed_3" / "final_model.zip")
    ):
        np.testing.assert_array_equal(p, q)


def test_train_config_validation_names_the_field():
    with pytest.raises(ConfigError, match="unknown training config key"):
        train.load_config({"nmae": "x"})
    with pytest.raises(ConfigError, match="config.algo"):
        train.load_config({"algo": "dqn"})
    with pytest.raises(ConfigError, match="num_worlds"):
        train.load_config({"num_worlds": 0})
    with pytest.raises(ConfigError, match="learning_agents: all"):
        train.load_config({"view": "supersuit"})
    with pytest.raises(ConfigError, match="eval.seeds"):
        train.load_config({"eval": {"seeds": [-1]}})
    cfg = train.load_config({"eval": {"every_steps": 5}})
    assert cfg["eval"]["seeds"] == [1000] and cfg["algo"] == "ppo"


def test_set_overrides_parse_dotted_keys():
    assert train._parse_set(["algo_kwargs.learning_rate=1e-4", "seed=4", "name=x"]) == {
        "algo_kwargs": {"learning_rate": 1e-4},
        "seed": 4,
        "name": "x",
    }
    assert train._parse_set(["algo_kwargs.gamma=0.9"]) == {"algo_kwargs": {"gamma": 0.9}}


def test_repeated_set_options_are_all_kept():
    """`--set a=1 --set b=2` keeps both (argparse's default would keep only the last)."""
    args = train.parser().parse_args(["c.yaml", "--set", "wall_budget_s=1500", "--set", "total_steps=3", "seed=1"])
    assert train._parse_set(args.set) == {"wall_budget_s": 1500, "total_steps": 3, "seed": 1}


def test_scripted_rows_of_the_evaluator_equal_run_episode():
    summary = rl_common.run_model_episode(None, LISSAJOUS, 7, [], policies="l-psi", max_cycles=60)
    ref = formation_env.run_episode(LISSAJOUS, "l-psi", seed=7, max_cycles=60)
    assert summary["mde"] == ref.metrics["mde"] and summary["max"] == ref.metrics["max"]
    assert summary["returns"] == ref.metrics["returns"]


def test_model_episode_feeds_the_shared_policy_every_learner():
    class Probe:
        def __init__(self):
            self.calls = []

        def predict(self, obs, deterministic=True):
            self.calls.append(obs.shape)
            return np.tile([[0.2, 0.0]], (obs.shape[0], 1)), None

    probe = Probe()
    s = rl_common.run_model_episode(probe, LISSAJOUS, 1, "followers", max_cycles=15, observation=OBS)
    assert probe.calls == [(5, 39)] * 15 and s["steps"] == 15


def test_evaluate_cli_on_a_tiny_budget(tmp_path):
    cfg_path = _tiny_config(tmp_path, total_steps=200, eval={"every_steps": 0, "seeds": [11]})
    assert train.main([str(cfg_path), "--out", str(tmp_path / "r"), "--no-progress"]) == 0
    run = tmp_path / "r" / "tiny" / "seed_3"
    out = tmp_path / "eval"
    code = evaluate.main(
        [
            "--config",
            str(cfg_path),
            "--model",
            f"PPO tiny={run / 'final_model.zip'}",
            "--scripted",
            "cartesian",
            "l-psi",
            "--seeds",
            "5-6",
            "--max-cycles",
            "25",
            "--out",
            str(out),
            "--name",
            "t",
            "--curves",
            f"tiny={run / 'eval_curve.csv'}",
        ]
    )
    assert code == 0
    rows = list(csv.DictReader((out / "t_episodes.csv").open()))
    assert [(r["method"], r["seed"]) for r in rows] == [
        ("PPO tiny", "5"),
        ("PPO tiny", "6"),
        ("cartesian", "5"),
        ("cartesian", "6"),
        ("l-psi", "5"),
        ("l-psi", "6"),
    ]
    table = list(csv.DictReader((out / "t_table.csv").open()))
    assert [r["method"] for r in table] == ["PPO tiny", "cartesian", "l-psi"]
    ref = formation_env.run_episode(
        LISSAJOUS,
        "cartesian",
        seed=5,
        max_cycles=25,
        observation=OBS,
        reward={"pairs": "all", "w_shaping": 5.0},
    )
    assert float(rows[2]["mde_mm"]) == pytest.approx(1000 * ref.metrics["mde"], rel=1e-12)
    assert "| cartesian | 2 |" in (out / "t_table.md").read_text()
    assert (out / "t_curves.png").stat().st_size > 1000


def test_summarise_statistics():
    rows = [
        {"method": "a", "mde_mm": 1.0, "max_mm": 4.0, "collisions": 0, "success": True, "return": -1.0},
        {"method": "a", "mde_mm": 3.0, "max_mm": 6.0, "collisions": 2, "success": False, "return": -3.0},
    ]
    (s,) = rl_common.summarise(rows)
    assert s["mde_mm"] == 2.0 and s["mde_mm_std"] == 1.0 and s["collisions"] == 1.0 and s["success"] == 0.5
    assert rl_common.parse_seeds(["3-5", "9"]) == [3, 4, 5, 9]


def test_bench_training_runs_on_a_tiny_budget(tmp_path, capsys):
    bench = importlib.import_module("bench_training")
    assert (
        bench.main(
            [
                "--steps",
                "256",
                "--worlds",
                "2",
                "--max-cycles",
                "20",
                "--n-steps",
                "16",
                "--views",
                "native",
                "supersuit",
                "follower-dummy",
                "--out",
                str(tmp_path),
            ]
        )
        == 0
    )
    out = capsys.readouterr().out
    for view in ("native", "supersuit", "follower-dummy"):
        assert view in out
    rows = list(csv.DictReader((tmp_path / "bench_training.csv").open()))
    assert [r["view"] for r in rows] == ["native", "supersuit", "follower-dummy"]
    assert [int(r["num_envs"]) for r in rows] == [10, 12, 2]
    assert all(float(r["ppo_steps_per_s"]) > 0 for r in rows)


def test_sac_option_and_formation_features_train_and_reload(tmp_path):
    from stable_baselines3 import SAC

    cfg_path = _tiny_config(
        tmp_path,
        algo="sac",
        policy_features="formation",
        total_steps=300,
        train_variants=[{}],
        algo_kwargs={
            "learning_starts": 100,
            "batch_size": 32,
            "buffer_size": 2000,
            "policy_kwargs": {"net_arch": [16, 16]},
        },
        eval={"every_steps": 0, "seeds": [2]},
        checkpoint_every=0,
    )
    assert train.main([str(cfg_path), "--out", str(tmp_path), "--no-progress"]) == 0
    model = SAC.load(str(tmp_path / "tiny" / "seed_3" / "final_model.zip"), device="cpu")
    assert type(model.policy.actor.features_extractor).__name__ == "FormationFeaturesExtractor"
    s = rl_common.run_model_episode(model, LISSAJOUS, 0, "followers", max_cycles=10, observation=OBS)
    assert s["steps"] == 10


def test_packaged_configs_load():
    for path in sorted((BASELINES / "configs").glob("*.yaml")):
        cfg = train.load_config(path)
        assert cfg["name"] == path.stem


def test_stop_after_steps_stops_early_but_keeps_the_schedule(tmp_path):
    cfg_path = _tiny_config(
        tmp_path,
        eval={"every_steps": 0, "seeds": []},
        checkpoint_every=0,
        lr_schedule="linear",
        stop_after_steps=210,
    )
    assert train.main([str(cfg_path), "--out", str(tmp_path), "--no-progress"]) == 0
    summary = json.loads((tmp_path / "tiny" / "seed_3" / "summary.json").read_text())
    assert summary["timesteps"] == 210 and summary["stopped_by_budget"] is False


def test_training_bar_counts_the_steps_learn_really_runs_and_shows_evaluations(tmp_path, monkeypatch):
    """total_steps 450 with 10 rows x 20-step rollouts runs 600 steps: the bar's total is 600 (not
    450, and no overshoot past it), it ends at 600 and names each evaluation."""
    seen = {}

    class Spy(train.Progress):
        def __init__(self, total, enabled=True, desc="", unit="it"):
            super().__init__(total, False, desc, unit)
            self.labels = []
            seen["bar"] = self

        def update(self, label="", n=1):
            super().update(label, n)
            if label:
                self.labels.append(label)

    monkeypatch.setattr(train, "Progress", Spy)
    cfg_path = _tiny_config(tmp_path, total_steps=450, checkpoint_every=0)
    assert train.main([str(cfg_path), "--out", str(tmp_path)]) == 0
    bar = seen["bar"]
    summary = json.loads((tmp_path / "tiny" / "seed_3" / "summary.json").read_text())
    assert summary["timesteps"] == 600 and bar.total == 600 and bar.done == 600
    assert sum(lbl.startswith("evaluating (1 episodes)") for lbl in bar.labels) == 4  # 200, 400, 600, final
    assert any(lbl.startswith("eval MDE ") for lbl in bar.labels)


def test_frame_stack_and_select_options_are_validated():
    with pytest.raises(ConfigError, match=r"config.frame_stack must be an integer >= 1, got 0"):
        train.load_config({"frame_stack": 0})
    with pytest.raises(ConfigError, match=r"config.frame_stack must be an integer >= 1, got 'four'"):
        train.load_config({"frame_stack": "four"})
    with pytest.raises(ConfigError,
                       match=r"config.eval.select must be one of "
                             r"\['mde', 'success', 'formation_success'\], got 'return'"):
        train.load_config({"eval": {"select": "return"}})
    with pytest.raises(ConfigError, match=r"frame_stack must be an integer >= 1, got 0"):
        rl_common.run_model_episode(object(), LISSAJOUS, 0, "followers", frame_stack=0, max_cycles=2)
    with pytest.raises(ConfigError, match=r"eval.select must be one of"):
        rl_common.selection_key({"mde_mm": 1.0, "success": 1.0}, "best")


def test_selection_key_ranks_success_before_mde():
    early_crash = {"mde_mm": 20.0, "success": 0.0}
    survives = {"mde_mm": 60.0, "success": 0.5}
    assert rl_common.selection_key(early_crash, "mde") < rl_common.selection_key(survives, "mde")
    assert rl_common.selection_key(survives, "success") < rl_common.selection_key(early_crash, "success")
    assert rl_common.selection_key({"mde_mm": 50.0, "success": 0.5}, "success") < rl_common.selection_key(
        survives, "success")


def test_frame_stack_model_stacks_like_sb3_vec_frame_stack():
    """The evaluation stack equals SB3's VecFrameStack stack (the training one) on the same observations."""
    from gymnasium import spaces
    from stable_baselines3.common.vec_env.stacked_observations import StackedObservations

    class Probe:
        def __init__(self):
            self.seen = []

        def predict(self, obs, deterministic=True):
            self.seen.append(obs.copy())
            return np.zeros((obs.shape[0], 2)), None

    rng = np.random.default_rng(0)
    frames = rng.uniform(-1, 1, size=(6, 3, 4)).astype(np.float32)  # 6 steps, 3 agents, D = 4
    ref = StackedObservations(3, 3, spaces.Box(-1.0, 1.0, (4,), np.float32))
    probe = Probe()
    model = rl_common.FrameStackModel(probe, 3)
    expected = [ref.reset(frames[0]).copy()]
    for t in range(1, 6):
        expected.append(ref.update(frames[t], np.zeros(3, bool), [{}] * 3)[0].copy())
    for t in range(6):
        model.predict(frames[t])
    for got, want in zip(probe.seen, expected):
        np.testing.assert_array_equal(got, want)
    assert probe.seen[0].shape == (3, 12) and not probe.seen[0][:, :8].any()
    with pytest.raises(ConfigError, match="do not fit the stack"):
        model.predict(frames[0][:2])


def test_frame_stacked_policy_trains_and_evaluates(tmp_path):
    """frame_stack 2: the trained policy takes 2 x 39 inputs, and evaluate.py feeds it stacked observations."""
    cfg_path = _tiny_config(tmp_path, frame_stack=2, total_steps=200, train_variants=[{}], checkpoint_every=0,
                            eval={"every_steps": 0, "seeds": [2], "select": "success"})
    assert train.main([str(cfg_path), "--out", str(tmp_path), "--no-progress"]) == 0
    run = tmp_path / "tiny" / "seed_3"
    from stable_baselines3 import PPO

    model = PPO.load(str(run / "best_model.zip"), device="cpu")
    assert model.observation_space.shape == (78,)
    summary = json.loads((run / "summary.json").read_text())
    assert summary["select"] == "success" and summary["best_success"] in (0.0, 1.0)
    out = tmp_path / "ev"
    assert evaluate.main(["--config", str(cfg_path), "--model", f"PPO={run / 'best_model.zip'}", "--seeds", "5",
                          "--max-cycles", "10", "--out", str(out), "--name", "fs", "--no-progress"]) == 0
    rows = list(csv.DictReader((out / "fs_episodes.csv").open()))
    assert len(rows) == 1 and int(rows[0]["steps"]) == 10
    with pytest.raises(ValueError):  # the unstacked observation does not fit the stacked policy
        rl_common.run_model_episode(model, LISSAJOUS, 0, "followers", max_cycles=3, observation=OBS)


def test_init_model_warm_starts_from_the_saved_policy(tmp_path):
    with pytest.raises(ConfigError, match=r"config.init_model must be null or the path of a saved model file, got 'no"):
        train.load_config({"init_model": "nowhere.zip"})
    with pytest.raises(ConfigError, match=r"config.init_model must be null or the path .*got 3"):
        train.load_config({"init_model": 3})
    cfg_path = _tiny_config(tmp_path, total_steps=200, train_variants=[{}], checkpoint_every=0,
                            eval={"every_steps": 0, "seeds": []})
    assert train.main([str(cfg_path), "--out", str(tmp_path), "--no-progress"]) == 0
    saved = tmp_path / "tiny" / "seed_3" / "final_model.zip"
    cfg = train.load_config(cfg_path, init_model=str(saved), seed=5)
    model = train.build_model(cfg, train.build_train_env(cfg, 5), 5, None)
    from stable_baselines3 import PPO

    ref = PPO.load(str(saved), device="cpu").policy.state_dict()
    got = model.policy.state_dict()
    assert set(got) == set(ref)
    for k in ref:
        if k != "log_std":  # the exploration noise restarts from log_std_init
            np.testing.assert_array_equal(got[k].numpy(), ref[k].numpy())
    np.testing.assert_array_equal(got["log_std"].numpy(), 0.0)  # PPO's default log_std_init
    fresh = train.load_config(cfg_path, seed=5)
    other = train.build_model(fresh, train.build_train_env(fresh, 5), 5, None)
    assert any(not np.array_equal(p.detach().numpy(), q) for p, q in zip(other.policy.parameters(), _params(saved)))
    stacked = train.load_config(cfg_path, init_model=str(saved), frame_stack=2)
    with pytest.raises(ConfigError, match="does not fit this config's policy"):
        train.build_model(stacked, train.build_train_env(stacked, 0), 0, None)
