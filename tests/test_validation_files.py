"""File and command-line gaps of issue 13: report path traversal, bench figure stems, ``--out ""``,
temp clean-up of live writers, seed and grid limits, one-line errors, atomic writes of the baselines."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml
from _cli_helpers import run_main

from formation_env import bench
from formation_env.errors import ConfigError
from formation_env.report import write_report

ROOT = Path(__file__).resolve().parents[1]
LISS = "recker2020_lissajous6"
FUJI = "fujimori2018_large_obstacle"


# ------------------------------------------------------------------------------------------------
# (7) reports read only files inside the run folder
# ------------------------------------------------------------------------------------------------
def _fake_run(folder: Path, files: dict) -> None:
    folder.mkdir(parents=True)
    metrics = {"scenario": LISS, "mde": 0.01, "mde_sq": 1e-4, "max": 0.02, "collisions": 0, "robot_collisions": 0,
               "obstacle_collisions": 0, "min_clearance": 0.5, "goal_reached": None, "episode_time": 1.0, "steps": 10}
    (folder / "metrics.json").write_text(json.dumps(metrics))
    (folder / "run.json").write_text(json.dumps({"kind": "run", "policy": "cartesian", "seed": 0, "files": files}))


@pytest.mark.parametrize("name", ["../secret.png", "ABSOLUTE", "link.png", "sub/../../secret.png"])
def test_report_refuses_files_outside_the_run_folder(tmp_path, name):
    secret = tmp_path / "secret.png"
    secret.write_bytes(b"\x89PNG top secret")
    run = tmp_path / "run"
    if name == "ABSOLUTE":
        name = str(secret)
    _fake_run(run, {"metrics": "metrics.json", "trajectories": name})
    (run / "link.png").symlink_to(secret)
    with pytest.raises(ConfigError, match=r"run\.json files\.trajectories = .* points outside the run folder"):
        write_report(run)
    assert not (run / "report.html").exists()


def test_report_of_a_clean_run_folder_still_embeds_its_files(tmp_path):
    run = tmp_path / "run"
    _fake_run(run, {"metrics": "metrics.json", "trajectories": "sub/traj.png"})
    (run / "sub").mkdir()
    (run / "sub" / "traj.png").write_bytes(b"\x89PNG inside")
    text = write_report(run).read_text()
    assert "data:image/png;base64," in text


def test_bench_manifest_cell_keys_must_be_plain_stems(tmp_path):
    (tmp_path / "bench.json").write_text(json.dumps({"kind": "bench", "cells": ["../../etc/passwd"]}))
    with pytest.raises(ConfigError, match=r"lists a cell key '\.\./\.\./etc/passwd' that is not a plain file stem"):
        bench.load_bench(tmp_path)


# ------------------------------------------------------------------------------------------------
# (10) bench: figure stems, --out "", temp clean-up
# ------------------------------------------------------------------------------------------------
def test_scenarios_with_the_same_file_stem_get_their_own_figures(tmp_path):
    data = yaml.safe_load((ROOT / "formation_env" / "scenarios" / f"{FUJI}.yaml").read_text())
    paths = []
    for k, sub in enumerate(("a", "b")):
        (tmp_path / sub).mkdir()
        p = tmp_path / sub / "x.yaml"
        p.write_text(yaml.safe_dump({**data, "description": f"copy {k}"}))
        paths.append(str(p))
    res = bench.run_bench(tmp_path / "out", paths, ["cartesian"], [0], overrides={"max_cycles": 3},
                          backend="serial", progress=False)
    figs = sorted(p.name for p in (tmp_path / "out" / "figures").iterdir())
    assert len([f for f in figs if f.startswith("matrix_")]) == 2, figs
    assert len([f for f in figs if f.startswith("boxplot_")]) == 2, figs
    assert len(res.records) == 2
    html = write_report(tmp_path / "out").read_text()
    assert html.count("<figure>") == 5  # heatmap + a matrix and a box plot per scenario
    stems = bench.figure_stems(paths)
    assert len(set(stems.values())) == 2 and all(v.startswith("x-") for v in stems.values())
    assert bench.figure_stems([LISS, FUJI]) == {LISS: LISS, FUJI: FUJI}  # unique slugs stay as they were


@pytest.mark.parametrize("command", ["bench", "run"])
def test_empty_out_is_refused_not_replaced(tmp_path, monkeypatch, command):
    monkeypatch.chdir(tmp_path)
    argv = (["bench", "--scenarios", LISS, "--policies", "cartesian", "--seeds", "1"] if command == "bench"
            else ["run", LISS, "--policy", "cartesian", "--video", "none"])
    code, _, err = run_main(*argv, "--max-cycles", "3", "--out", "")
    assert code == 2 and "must not be empty" in err and err.count("\n") == 1, err
    assert list(tmp_path.iterdir()) == []
    with pytest.raises(ConfigError, match=r"output directory must not be empty"):
        bench.check_output_dir("")


def test_stale_temp_cleanup_keeps_files_of_live_writers(tmp_path):
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    live_pid = os.getppid()  # our parent process runs while this test does
    gone = tmp_path / f".results.tmp-{dead.pid}-0123abcd.csv"
    alive = tmp_path / f".results.tmp-{live_pid}-4567cdef.csv"
    mine = tmp_path / f".summary.tmp-{os.getpid()}-89abcdef.md"
    other = tmp_path / "results.csv"
    for p in (gone, alive, mine, other):
        p.write_text("x")
    bench._remove_stale_temps(tmp_path)
    assert not gone.exists()
    assert alive.exists() and mine.exists() and other.exists()


# ------------------------------------------------------------------------------------------------
# (9) seeds and grids: documented limits, refused at once
# ------------------------------------------------------------------------------------------------
def test_huge_seed_ranges_are_refused_at_once():
    t0 = time.perf_counter()
    with pytest.raises(ConfigError, match=r"--seeds '0-9999999999' gives 10000000000 seeds; at most 100000"):
        bench.parse_seeds("0-9999999999")
    with pytest.raises(ConfigError, match=r"at most 100000 per bench"):
        bench.parse_seeds("10000000000")
    with pytest.raises(ConfigError, match=r"seeds must be <= 9223372036854775807"):
        bench.parse_seeds(f"{2**63}-{2**63 + 1}")
    with pytest.raises(ConfigError, match=r"seeds must be integers in \[0, 9223372036854775807\]"):
        bench.parse_seeds([0, 2**64])
    assert time.perf_counter() - t0 < 2.0
    assert bench.parse_seeds("5-7") == [5, 6, 7]


def test_huge_seed_range_through_the_cli_is_one_line(tmp_path):
    code, _, err = run_main("bench", "--scenarios", LISS, "--policies", "cartesian", "--seeds", "0-9999999999",
                            "--out", str(tmp_path / "o"))
    assert code == 2 and "at most 100000" in err and err.count("\n") == 1, err


def test_grid_and_worker_limits():
    with pytest.raises(ConfigError, match=r"the grid has 1 x 2 x 60000 cells; at most 100000"):
        bench.make_cells([LISS], ["cartesian", "l-psi"], list(range(60_000)))
    with pytest.raises(ConfigError, match=r"workers must be an integer in \[1, 256\], got 100000"):
        bench.run_bench("unused", [LISS], ["cartesian"], [0], workers=100_000)


def test_env_seed_limit():
    import formation_env

    env = formation_env.parallel_env(FUJI)
    with pytest.raises(ValueError, match=r"seed must be a non-negative int <= 9223372036854775807"):
        env.reset(seed=2**70)


# ------------------------------------------------------------------------------------------------
# (4), (8) bad values through the CLI: one line, exit 2
# ------------------------------------------------------------------------------------------------
@pytest.mark.parametrize(("setting", "needle"), [
    ("noise_scale=1e160", "scenario.noise_scale must be in [0, 100], got 1e+160"),
    ("noise_scale=30", "noise_scale must be <= 20"),
    ("task.trajectory.omega=.nan", "scenario.task.trajectory.omega must be a finite number, got nan"),
    ("description=" + "[" * 5000 + "]" * 5000, "nests too deeply"),
])
def test_bad_values_through_the_cli_are_one_line(tmp_path, setting, needle):
    code, _, err = run_main("run", LISS, "--policy", "cartesian", "--video", "none", "--max-cycles", "3",
                            "--set", setting, "--out", str(tmp_path / "o"))
    assert code == 2 and needle in err and err.count("\n") == 1, err


def test_latin1_scenario_through_the_cli_is_one_line(tmp_path):
    path = tmp_path / "latin.yaml"
    path.write_bytes("name: caf\xe9\n".encode("latin-1"))
    code, _, err = run_main("run", str(path), "--policy", "cartesian", "--out", str(tmp_path / "o"))
    assert code == 2 and "is not valid UTF-8 text" in err and err.count("\n") == 1, err


# ------------------------------------------------------------------------------------------------
# (10) atomic writes of baselines/train.py and baselines/evaluate.py
# ------------------------------------------------------------------------------------------------
def _baselines():
    sys.path.insert(0, str(ROOT / "baselines"))
    import evaluate
    import train

    return train, evaluate


def test_evaluate_csv_failure_mid_write_leaves_no_half_file(tmp_path):
    pytest.importorskip("stable_baselines3")
    _, evaluate = _baselines()
    target = tmp_path / "eval_episodes.csv"
    target.write_text("old,complete\n1,2\n")
    rows = [{"a": 1, "b": 2}, {"a": 3, "c": 4}]  # the second row has a key the header lacks: DictWriter raises
    with pytest.raises(ValueError, match="fields not in fieldnames"):
        evaluate.write_csv(target, rows)
    assert target.read_text() == "old,complete\n1,2\n"  # the previous file is intact
    assert sorted(p.name for p in tmp_path.iterdir()) == ["eval_episodes.csv"]  # and no temp file is left


def test_train_writes_every_output_by_rename(tmp_path, monkeypatch):
    pytest.importorskip("stable_baselines3")
    train, _ = _baselines()
    renamed: list[str] = []
    real_replace = os.replace

    def spy(src, dst, *args, **kwargs):
        renamed.append(Path(dst).name)
        return real_replace(src, dst, *args, **kwargs)

    monkeypatch.setattr(os, "replace", spy)
    cfg = {
        "name": "tiny", "scenario": LISS, "overrides": {"max_cycles": 20}, "num_worlds": 1, "total_steps": 200,
        "seed": 1, "algo_kwargs": {"n_steps": 20, "batch_size": 40, "n_epochs": 1,
                                    "policy_kwargs": {"net_arch": [8]}},
        "eval": {"every_steps": 200, "seeds": [11], "overrides": {"max_cycles": 10}}, "checkpoint_every": 0,
        "observation": {"include_pose": False, "include_goal": False, "include_leader_broadcast": True,
                        "position_scale": 4.0},
    }
    path = tmp_path / "tiny.yaml"
    path.write_text(yaml.safe_dump(cfg))
    assert train.main([str(path), "--out", str(tmp_path / "runs"), "--no-progress"]) == 0
    for name in ("config.yaml", "eval_curve.csv", "best_model.zip", "final_model.zip", "summary.json"):
        assert name in renamed, (name, renamed)
    run = tmp_path / "runs" / "tiny" / "seed_1"
    assert not [p.name for p in run.iterdir() if ".tmp-" in p.name]
