"""Held-out evaluation worlds, config checks, 95 % intervals and the shipped models (baselines/)."""

from __future__ import annotations

import csv
import importlib
import json
import sys
from pathlib import Path

import numpy as np
import pytest

import formation_env
from formation_env.errors import ConfigError

ROOT = Path(__file__).resolve().parents[1]
BASELINES = ROOT / "baselines"
sys.path.insert(0, str(BASELINES))
rl_common = importlib.import_module("rl_common")
evaluate = importlib.import_module("evaluate")
train = importlib.import_module("train")

LISS_CFG = BASELINES / "configs" / "lissajous_ppo.yaml"
FUJI_CFG = BASELINES / "configs" / "fujimori_ppo.yaml"
MODELS = BASELINES / "models"


def test_train_and_evaluate_share_rl_common_and_import_neither_other():
    import ast

    for name, other in (("train", "evaluate"), ("evaluate", "train")):
        tree = ast.parse((BASELINES / f"{name}.py").read_text())
        imported = {a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names}
        imported |= {n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom) and n.module}
        assert other not in imported and "rl_common" in imported, (name, sorted(imported))


# --------------------------------------------------------------------------------------------
# config checks
# --------------------------------------------------------------------------------------------
def test_validation_and_test_seeds_must_be_disjoint():
    disjoint = r"eval.seeds \(validation\) and config.eval.test_seeds must be disjoint.*\[7\]"
    with pytest.raises(ConfigError, match=disjoint):
        rl_common.load_config({"eval": {"seeds": [7, 8], "test_seeds": [1, 7]}})
    with pytest.raises(ConfigError, match=r"config.eval.test_seeds must be a list of integers >= 0, got \[-3\]"):
        rl_common.load_config({"eval": {"test_seeds": [-3]}})
    with pytest.raises(ConfigError, match=r"config.eval.worlds must be a non-empty list of override mappings, got \["):
        rl_common.load_config({"eval": {"worlds": []}})
    with pytest.raises(ConfigError, match=r"unknown config.eval key\(s\) \['wrold'\]"):
        rl_common.load_config({"eval": {"wrold": [{}]}})


def test_target_reward_values_are_checked():
    with pytest.raises(ConfigError, match=r"config.target_reward.weight must be a finite number >= 0, got -1"):
        rl_common.load_config({"target_reward": {"weight": -1}})
    with pytest.raises(ConfigError, match=r"config.target_reward.scale must be a finite number > 0 \[m\], got 0"):
        rl_common.load_config({"target_reward": {"weight": 1.0, "scale": 0}})
    with pytest.raises(ConfigError, match=r"unknown config.target_reward key\(s\) \['wieght'\]"):
        rl_common.load_config({"target_reward": {"wieght": 1.0}})
    with pytest.raises(ConfigError, match=r"target_reward needs view 'native', got view 'supersuit'"):
        rl_common.load_config({"view": "supersuit", "learning_agents": "all", "target_reward": {"weight": 1.0}})


def test_a_held_out_world_faster_than_the_robots_is_refused():
    cfg = rl_common.load_config(LISS_CFG)
    assert max(rl_common.check_eval_worlds(cfg)) < 1.0  # the shipped worlds stay below MiR200's 1 m/s
    fast = rl_common.load_config(LISS_CFG, eval={"worlds": [{}, {"task": {"trajectory": {"omega": 0.06}}}]})
    with pytest.raises(ConfigError, match=r"config.eval.worlds\[1\]: .* m/s; it must stay <= the followers' v_max 1.0"):
        rl_common.check_eval_worlds(fast)
    bad = rl_common.load_config(LISS_CFG, eval={"worlds": [{"task": {"trajectory": {"omega": -1}}}]})
    with pytest.raises(ConfigError, match=r"config.eval.worlds\[0\]: .*omega"):
        rl_common.check_eval_worlds(bad)


def test_seed_ranges_must_run_forwards():
    assert rl_common.parse_seeds(["3-5", "9"]) == [3, 4, 5, 9]
    with pytest.raises(ConfigError, match=r"seeds: range '5-3' runs backwards"):
        rl_common.parse_seeds(["5-3"])
    with pytest.raises(ConfigError, match=r"seeds: 'x' is not an integer"):
        rl_common.parse_seeds(["x"])


# --------------------------------------------------------------------------------------------
# held-out worlds
# --------------------------------------------------------------------------------------------
def test_shipped_configs_state_disjoint_seeds_and_cycle_their_worlds():
    for path in (LISS_CFG, FUJI_CFG):
        cfg = rl_common.load_config(path)
        val, test = cfg["eval"]["seeds"], cfg["eval"]["test_seeds"]
        assert len(test) >= 10 and not set(val) & set(test)
        assert len(cfg["eval"]["worlds"]) >= 2
    fuji = rl_common.load_config(FUJI_CFG)
    assert rl_common.held_out_world(fuji, 100)[0] == "fujimori2018_large_obstacle"
    assert rl_common.held_out_world(fuji, 101)[0] == "fujimori2018_large_obstacle_random"
    liss = rl_common.load_config(LISS_CFG)
    scen, ov = rl_common.held_out_world(liss, 103)
    assert scen == "recker2020_lissajous6" and ov["task"]["trajectory"] == {"omega": 0.033}
    assert ov["odometry"]["pose_source"] == "ekf" and ov["start_jitter"]["position"] == 0.1


def test_held_out_episodes_differ_in_start_poses_and_the_scripted_row_is_run_episode():
    """Two test seeds of the same world start from different poses (jitter), and an evaluator row is
    ``run_episode`` of that seed's world (so the seed, not a global RNG, draws the world)."""
    cfg = rl_common.load_config(LISS_CFG)
    starts = []
    for seed in (100, 104):  # both world 0
        scen, ov = rl_common.held_out_world(cfg, seed)
        res = formation_env.run_episode(scen, "cartesian", seed=seed, **{**ov, "max_cycles": 3})
        starts.append(res.log.true_pose[0])
    assert np.abs(starts[0] - starts[1]).max() > 1e-3
    rows = evaluate.evaluate(cfg, [], ["cartesian"], [104], {"max_cycles": 3}, log=False, progress=False)
    scen, ov = rl_common.held_out_world(cfg, 104)
    ref = formation_env.run_episode(scen, "cartesian", seed=104, **{**ov, "max_cycles": 3})
    assert rows[0]["mde_mm"] == pytest.approx(1000 * ref.metrics["mde"], rel=1e-12)


# --------------------------------------------------------------------------------------------
# intervals
# --------------------------------------------------------------------------------------------
def test_summary_interval_is_over_training_seeds_when_a_method_has_several_models():
    rows = [
        {"method": "PPO", "model": m, "seed": s, "mde_mm": v, "max_mm": 2 * v, "collisions": 0, "success": True,
         "return": -v, "time_s": 1.0}
        for m, vals in (("a", (10.0, 12.0)), ("b", (20.0, 22.0)), ("c", (30.0, 32.0)))
        for s, v in zip((1, 2), vals)
    ]
    (s,) = rl_common.summarise(rows)
    assert s["models"] == 3 and s["episodes"] == 6
    assert s["mde_mm"] == pytest.approx(21.0)
    # t(0.975, 2) * std([11, 21, 31], ddof=1) / sqrt(3) = 4.303 * 10 / 1.732
    assert s["mde_mm_ci95"] == pytest.approx(4.302653 * 10.0 / np.sqrt(3), rel=1e-5)
    lo, hi = rl_common.wilson95(6, 6)
    assert s["success_lo"] == pytest.approx(0.6097, abs=1e-3) and lo == s["success_lo"] and hi == 1.0


# --------------------------------------------------------------------------------------------
# training-only reward term
# --------------------------------------------------------------------------------------------
def test_target_error_is_zero_in_formation_and_grows_with_start_offsets():
    from target_reward import target_error

    from formation_env.wrappers import FormationVecEnv, formation_policy_kwargs

    obs_opts = {"include_pose": False, "include_goal": False, "include_leader_broadcast": True, "position_scale": 4.0}
    feats = formation_policy_kwargs("recker2020_lissajous6", observation=obs_opts)["features_extractor_kwargs"]
    args = (feats["reference_start"], feats["leader_start"], feats["position_scale"])
    errs = []
    for jitter in (0.0, 0.4):
        env = FormationVecEnv("recker2020_lissajous6", num_worlds=2, observation=obs_opts, max_cycles=5,
                              start_jitter={"position": jitter, "heading_deg": 0.0})
        env.seed(0)
        errs.append(target_error(env.reset().astype(np.float64), *args))
        env.close()
    assert errs[0].max() < 1e-3  # the followers start on their formation slots
    assert errs[1].mean() > 0.1 and errs[1].max() <= 0.4 * np.sqrt(2) * 2 + 1e-6  # both ends jitter


# --------------------------------------------------------------------------------------------
# shipped models
# --------------------------------------------------------------------------------------------
@pytest.mark.parametrize("name", ["lissajous_ppo", "fujimori_ppo", "fujimori_ppo_stage1"])
def test_shipped_model_has_its_provenance(name):
    meta = json.loads((MODELS / f"{name}.json").read_text())
    assert (MODELS / f"{name}.zip").is_file()
    for key in ("commit", "versions", "config", "seed", "timesteps", "learn_wall_s"):
        assert key in meta, key
    assert meta["config"]["name"] == name
    cfg = rl_common.load_config(BASELINES / "configs" / f"{name}.yaml")
    # the config it was trained with (keys added to the defaults since then read as their defaults)
    assert rl_common.load_config(meta["config"])["eval"] == cfg["eval"]


def test_stage3_configs_start_from_the_kept_stage2_model():
    """The stage-3 runs warm-start from fujimori_ppo_stage2.zip, which keeps its provenance (stage 2's run)."""
    meta = json.loads((MODELS / "fujimori_ppo_stage2.json").read_text())
    assert meta["model"] == "fujimori_ppo_stage2.zip" and (MODELS / meta["model"]).is_file()
    assert meta["config"]["name"] == "fujimori_ppo" and meta["commit"] and meta["versions"]["stable_baselines3"]
    for name in ("fujimori_ppo_stage3", "fujimori_ppo_stage3_r6"):
        cfg = rl_common.load_config(BASELINES / "configs" / f"{name}.yaml")
        assert rl_common.init_model_path(cfg).resolve() == (MODELS / meta["model"]).resolve()
        assert cfg["formation_bonus"]["weight"] > 0 and cfg["eval"]["select"] == "formation_success"


def test_evaluate_cli_on_the_shipped_fujimori_model(tmp_path):
    """The shipped Fujimori model runs from its config (warm-start and selection keys included) on short episodes."""
    code = evaluate.main(["--config", str(FUJI_CFG), "--model", f"PPO={MODELS / 'fujimori_ppo.zip'}",
                          "--seeds", "100-101", "--max-cycles", "20", "--out", str(tmp_path), "--name", "fuji",
                          "--no-progress"])
    episodes = list(csv.DictReader((tmp_path / "fuji_episodes.csv").open()))
    assert code == 0 and [int(r["seed"]) for r in episodes] == [100, 101]
    assert all(0 < int(r["steps"]) <= 20 for r in episodes)


def test_evaluate_cli_on_the_shipped_lissajous_model(tmp_path):
    code = evaluate.main(["--config", str(LISS_CFG), "--model", f"PPO={MODELS / 'lissajous_ppo.zip'}",
                          "--scripted", "cartesian", "--seeds", "100-101", "--max-cycles", "30",
                          "--out", str(tmp_path), "--name", "shipped", "--no-progress"])
    assert code == 0
    table = list(csv.DictReader((tmp_path / "shipped_table.csv").open()))
    assert [r["method"] for r in table] == ["PPO", "cartesian"]
    for col in ("method", "episodes", "mde_mm", "mde_mm_std", "max_mm", "collisions", "success", "return",
                "mde_mm_ci95"):
        assert col in table[0], col
    assert all(float(r["mde_mm"]) > 0 and int(r["episodes"]) == 2 for r in table)
    episodes = list(csv.DictReader((tmp_path / "shipped_episodes.csv").open()))
    assert [int(r["steps"]) for r in episodes] == [30] * 4
    # a second call pools the first one's episodes (e.g. training seeds evaluated separately)
    code = evaluate.main(["--config", str(LISS_CFG), "--scripted", "l-psi", "--seeds", "100-101", "--max-cycles", "30",
                          "--add-episodes", str(tmp_path / "shipped_episodes.csv"), "--out", str(tmp_path),
                          "--name", "pooled", "--no-progress"])
    pooled = list(csv.DictReader((tmp_path / "pooled_table.csv").open()))
    assert code == 0 and [r["method"] for r in pooled] == ["PPO", "cartesian", "l-psi"]
    assert [r["mde_mm"] for r in pooled[:2]] == [r["mde_mm"] for r in table]
    with pytest.raises(ConfigError, match=r"--add-episodes: '.*nothing.csv' does not exist"):
        evaluate.main(["--config", str(LISS_CFG), "--seeds", "100", "--add-episodes", str(tmp_path / "nothing.csv"),
                       "--out", str(tmp_path), "--no-progress"])


@pytest.mark.slow
def test_lissajous_retrain_improves_its_validation_curve(tmp_path):
    """Retrain seed 0 of the shipped Lissajous config (1 M steps: about 6 min of CPU on one free core)
    and check the direction of its validation curve: the last validation MDE is at least 20 % below
    the first one (at 500 k steps) and the final policy does not collide.

    A 200 k-step version does not show the direction (its 300-step validation MDE went 481 -> 555 mm:
    the policy only starts to track after ~500 k steps), so the test runs the shipped schedule. The
    run is the one behind ``baselines/models/lissajous_ppo.zip`` (same config and seed; evaluations
    do not change training), whose curve was 99.2 mm at 500 k and 27.7 mm at 1 M steps.
    """
    cfg = rl_common.load_config(LISS_CFG, checkpoint_every=0, wall_budget_s=0)
    summary = train.train(cfg, tmp_path, progress_bar=False)
    curve = list(csv.DictReader((tmp_path / "lissajous_ppo" / "seed_0" / "eval_curve.csv").open()))
    mde = [float(r["mde_mm"]) for r in curve]
    assert summary["timesteps"] >= 1_000_000 and len(mde) >= 2
    assert mde[-1] < 0.8 * mde[0], mde
    assert float(curve[-1]["collisions"]) == 0.0


@pytest.mark.parametrize("final, collisions, reached, expected", [
    (0.05, 0, True, (True, True)),
    (0.35, 0, True, (True, False)),  # survived, but the formation is not back: no success by the navigator's rule
    (0.05, 1, True, (False, False)),
    (0.05, 0, False, (False, False)),
])
def test_formation_success_needs_the_formation_back(final, collisions, reached, expected):
    summary = {"returns": {"follower_0": 1.0}, "seed": 3, "mde": 0.1, "max": 0.4, "collisions": collisions,
               "goal_reached": reached, "final_pair_error": final, "steps": 10, "episode_time": 1.0}
    row = rl_common.episode_row("m", summary, ["follower_0"], has_goal=True)
    assert (row["success"], row["formation_success"]) == expected
    assert row["final_pair_mm"] == pytest.approx(1000.0 * final)
    table = rl_common.summarise([row, dict(row, formation_success=not row["formation_success"])])[0]
    assert table["formation_success"] == pytest.approx(0.5)


def test_summary_of_rows_without_the_formation_column_reports_no_rate():
    rows = [{"method": "m", "model": "", "mde_mm": 1.0, "max_mm": 2.0, "collisions": 0, "success": True,
             "return": 0.0, "time_s": 1.0}]
    table = rl_common.summarise(rows)[0]
    assert np.isnan(table["formation_success"]) and np.isnan(table["formation_success_lo"])
