"""The formation-env command line end to end on tiny settings: list, run, train, evaluate, report, bad arguments."""

from __future__ import annotations

import csv
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml
from _cli_helpers import run_main

import formation_env
from formation_env import bench
from formation_env.policies import list_policies

ROOT = Path(__file__).resolve().parents[1]
LISS = "recker2020_lissajous6"
FUJI = "fujimori2018_large_obstacle"


def cli(*args: str, env: dict | None = None) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "formation_env.cli", *args], cwd=ROOT, capture_output=True,
                          text=True, timeout=300, env=None if env is None else {**os.environ, **env})


def files_in(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir()) if folder.exists() else []


# ----------------------------------------------------------------------------------------------
# list
# ----------------------------------------------------------------------------------------------
def test_list_prints_scenarios_policies_and_robot_models():
    r = cli("list")
    assert r.returncode == 0, r.stderr
    for name in [*formation_env.list_scenarios(), *list_policies(), *formation_env.list_robot_models()]:
        assert f"  {name} " in r.stdout, name
    for name in ("navigator", "navigator-previous", "l-psi", "cartesian"):
        assert name in list_policies()
    assert "trained Stable-Baselines3 model" in r.stdout


def test_list_json_and_finds_trained_runs(tmp_path):
    run = tmp_path / "runs" / "exp" / "seed_0"
    run.mkdir(parents=True)
    (run / "config.yaml").write_text("name: exp\n")
    (run / "final_model.zip").write_bytes(b"PK")
    code, out, _ = run_main("list", "--json", "--runs", str(tmp_path / "runs"))
    assert code == 0
    data = json.loads(out)
    assert sorted(data["scenarios"]) == formation_env.list_scenarios()
    assert data["policies"] == list_policies()
    assert data["robot_models"]["pioneer1"]["sonars"] == 7 and data["robot_models"]["mir200"]["v_max"] == 1.0
    assert data["trained_models"] == [{"path": str(run), "models": "final_model.zip"}]


@pytest.mark.skipif(shutil.which("formation-env") is None, reason="console script not installed")
def test_console_script_entry_point():
    r = subprocess.run(["formation-env", "--version"], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0 and r.stdout.strip() == f"formation-env {formation_env.__version__}"


# ----------------------------------------------------------------------------------------------
# run
# ----------------------------------------------------------------------------------------------
def test_run_writes_metrics_plot_gif_and_log(tmp_path):
    out = tmp_path / "run"
    r = cli("run", FUJI, "--policy", "navigator", "--seed", "2", "--max-cycles", "12", "--out", str(out),
            "--set", "noise_scale=0.5", "--frame-every", "4", "--report")
    assert r.returncode == 0, r.stderr
    assert files_in(out) == ["episode.gif", "log.csv", "metrics.json", "report.html", "run.json", "trajectories.png"]
    ref = formation_env.run_episode(FUJI, "navigator", seed=2, max_cycles=12, noise_scale=0.5)
    m = json.loads((out / "metrics.json").read_text())
    assert m["mde"] == ref.metrics["mde"] and m["max"] == ref.metrics["max"] and m["steps"] == 12
    assert m["overrides"] == {"noise_scale": 0.5, "max_cycles": 12}
    assert "MDE" in r.stdout and f"{1000 * ref.metrics['mde']:.1f} mm" in r.stdout
    rows = list(csv.DictReader((out / "log.csv").open()))
    n = len(ref.log.agents)
    assert len(rows) == 13 * n
    assert list(rows[0])[:6] == ["step", "time", "agent", "x", "y", "theta"]
    last = rows[-1]
    assert last["agent"] == ref.log.agents[-1] and int(last["step"]) == 12
    np.testing.assert_allclose([float(last["x"]), float(last["y"])], ref.log.true_pose[12, -1, :2])
    assert float(last["v"]) == pytest.approx(ref.log.commands[11, -1, 0])
    assert any(k.startswith("sonar_") for k in rows[0]) and "status_mode" in rows[-1]
    assert rows[0]["v"] == ""  # no command before the first step
    assert (out / "trajectories.png").read_bytes()[:4] == b"\x89PNG"
    from PIL import Image

    with Image.open(out / "episode.gif") as gif:
        assert gif.n_frames == 4  # reset frame + steps 4, 8, 12
    manifest = json.loads((out / "run.json").read_text())
    assert manifest["kind"] == "run" and manifest["files"]["video"] == "episode.gif"
    page = (out / "report.html").read_text()
    assert "data:image/png;base64," in page and "data:image/gif;base64," in page
    assert "https://" not in page and "http://" not in page
    assert f"{1000 * ref.metrics['mde']:.1f}" in page
    assert not [p for p in out.iterdir() if ".tmp-" in p.name]


def test_run_no_video_markdown_report_with_relative_links(tmp_path):
    out = tmp_path / "r"
    code, stdout, err = run_main("run", LISS, "--policy", "l-psi", "--max-cycles", "5", "--video", "none",
                                 "--out", str(out))
    assert code == 0, err
    assert "episode.gif" not in files_in(out)
    code, stdout, err = run_main("report", str(out), "--format", "md", "--out", str(tmp_path / "rep" / "r.md"))
    assert code == 0, err
    md = (tmp_path / "rep" / "r.md").read_text()
    assert "![" in md and "](../r/trajectories.png)" in md and "(../r/log.csv)" in md
    code, _, err = run_main("report", str(out), "--links")
    html = (out / "report.html").read_text()
    assert code == 0 and 'src="trajectories.png"' in html and "base64" not in html


def test_run_parquet_log_or_clear_error(tmp_path):
    out = tmp_path / "p"
    code, _, err = run_main("run", LISS, "--policy", "cartesian", "--max-cycles", "4", "--video", "none",
                            "--format", "parquet", "--out", str(out))
    try:
        import pyarrow.parquet as pq
    except ImportError:
        assert code == 2 and "pyarrow" in err and err.count("\n") == 1
        assert files_in(out) == []
        return
    assert code == 0, err
    table = pq.read_table(out / "log.parquet")
    assert table.num_rows == 5 * 6 and table.column_names[:3] == ["step", "time", "agent"]


@pytest.mark.parametrize(("argv", "needle"), [
    (["run", "no_such_scenario", "--policy", "cartesian"], "unknown scenario 'no_such_scenario'"),
    (["run", "recker2020_lissajus6", "--policy", "cartesian"], "did you mean 'recker2020_lissajous6'"),
    (["run", LISS, "--policy", "cartesain"], "did you mean 'cartesian'"),
    (["run", LISS, "--policy", "runs/nothing/here.zip"], "no such trained model"),
    (["run", LISS, "--policy", "cartesian", "--seed", "-1"], "--seed"),
    (["run", LISS, "--policy", "cartesian", "--seed", "abc"], "invalid int value: 'abc'"),
    (["run", LISS], "--policy"),
    (["run", LISS, "--policy", "cartesian", "--max-cycles", "0"], "--max-cycles"),
    (["run", LISS, "--policy", "cartesian", "--set", "max_cycle=3"], "did you mean 'max_cycles'"),
    (["run", LISS, "--policy", "cartesian", "--set", "dt=-1"], "scenario.dt"),
    (["run", LISS, "--policy", "cartesian", "--leader-policy", "nobody"], "unknown leader policy 'nobody'"),
    (["run", LISS, "--policy", "cartesian", "--fps", "0"], "--fps"),
    (["run", LISS, "--policy", "cartesian", "--video", "avi"], "invalid choice: 'avi'"),
    (["frobnicate"], "invalid choice: 'frobnicate'"),
    (["report", "."], "not a run or bench folder"),
])
def test_bad_arguments_give_one_line_and_exit_2(tmp_path, argv, needle):
    out = tmp_path / "out"
    argv = [*argv, "--out", str(out)] if argv[0] == "run" else argv
    code, _, err = run_main(*argv)
    assert code == 2, err
    assert needle in err, err
    assert err.count("\n") == 1 and err.startswith("formation-env"), err
    assert files_in(out) == []


def test_unwritable_output_is_one_line_and_leaves_nothing(tmp_path):
    blocker = tmp_path / "a_file"
    blocker.write_text("")
    r = cli("run", LISS, "--policy", "cartesian", "--max-cycles", "3", "--out", str(blocker / "run"))
    assert r.returncode == 2
    assert r.stderr.strip().endswith("is not writable: Not a directory") and r.stderr.count("\n") == 1
    assert files_in(tmp_path) == ["a_file"]


def test_failure_mid_write_leaves_no_half_written_files(tmp_path, monkeypatch):
    import formation_env.render as render

    def broken(*args, **kwargs):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(render, "plot_trajectories", broken)
    out = tmp_path / "o"
    code, _, err = run_main("run", LISS, "--policy", "cartesian", "--max-cycles", "3", "--video", "none",
                            "--out", str(out))
    assert code == 2 and "No space left on device" in err and err.count("\n") == 1
    # the files finished before the failure are whole; no temp file and no run.json (written last)
    assert files_in(out) == ["log.csv", "metrics.json"]
    json.loads((out / "metrics.json").read_text())


# ----------------------------------------------------------------------------------------------
# train / evaluate / trained models as policies
# ----------------------------------------------------------------------------------------------
def test_train_and_evaluate_without_baselines_say_so(tmp_path):
    env = {"FORMATION_ENV_BASELINES": str(tmp_path / "nowhere")}
    cfg = tmp_path / "c.yaml"
    cfg.write_text("name: x\n")
    for argv in (["train", str(cfg)], ["evaluate", str(tmp_path)]):
        r = cli(*argv, env=env)
        assert r.returncode == 2
        assert "the baselines are not available" in r.stderr and r.stderr.count("\n") == 1, r.stderr


@pytest.fixture(scope="module")
def trained_run(tmp_path_factory) -> Path:
    """A run folder of `formation-env train` on a tiny budget (about 3 s)."""
    pytest.importorskip("stable_baselines3")
    if not (ROOT / "baselines" / "train.py").is_file():
        pytest.skip("baselines/train.py not in this checkout")
    tmp = tmp_path_factory.mktemp("train")
    cfg = {"name": "tiny", "scenario": LISS, "overrides": {"max_cycles": 12}, "num_worlds": 1, "total_steps": 40,
           "seed": 1, "observation": {"include_pose": False},
           "algo_kwargs": {"n_steps": 8, "batch_size": 40, "n_epochs": 1, "policy_kwargs": {"net_arch": [8]}},
           "eval": {"every_steps": 0, "seeds": [5], "overrides": {"max_cycles": 8}}}
    path = tmp / "tiny.yaml"
    path.write_text(yaml.safe_dump(cfg))
    r = cli("train", str(path), "--out", str(tmp / "runs"), "--no-progress", "--set", "seed=2")
    assert r.returncode == 0, r.stderr
    run = tmp / "runs" / "tiny" / "seed_2"
    assert f"run folder: {run}" in r.stdout
    for name in ("config.yaml", "final_model.zip", "best_model.zip", "summary.json"):
        assert (run / name).is_file(), name
    return run


def test_train_bad_config_is_one_line(tmp_path):
    if not (ROOT / "baselines" / "train.py").is_file():
        pytest.skip("baselines/train.py not in this checkout")
    cfg = tmp_path / "bad.yaml"
    cfg.write_text("algo: dqn\n")
    code, _, err = run_main("train", str(cfg), "--out", str(tmp_path / "runs"))
    assert code == 2 and "config.algo" in err and err.count("\n") == 1
    assert not (tmp_path / "runs").exists()


def test_evaluate_run_folder(trained_run, tmp_path):
    r = cli("evaluate", str(trained_run), "--seeds", "100-101", "--scripted", "cartesian", "--max-cycles", "6",
            "--out", str(tmp_path / "ev"), "--quiet")
    assert r.returncode == 0, r.stderr
    rows = list(csv.DictReader((tmp_path / "ev" / "eval_episodes.csv").open()))
    assert [(x["method"], x["seed"]) for x in rows] == [("PPO best_model", "100"), ("PPO best_model", "101"),
                                                       ("cartesian", "100"), ("cartesian", "101")]
    assert all(int(x["steps"]) == 6 for x in rows)
    table = (tmp_path / "ev" / "eval_table.md").read_text()
    assert "| PPO best_model | 2 |" in table and table in r.stdout + "\n"
    # the scripted row is run_episode's episode
    ref = formation_env.run_episode(LISS, "cartesian", seed=100, max_cycles=6, observation={"include_pose": False})
    assert float(rows[2]["mde_mm"]) == pytest.approx(1000 * ref.metrics["mde"], rel=1e-9)
    code, _, err = run_main("evaluate", str(trained_run), "--model", "nothing")
    assert code == 2 and "nothing" in err and err.count("\n") == 1
    code, _, err = run_main("evaluate", str(trained_run), "--seeds", "3-1")
    assert code == 2 and "seeds" in err


def test_trained_model_as_policy_in_run_and_bench(trained_run, tmp_path):
    sys.path.insert(0, str(ROOT / "baselines"))
    import evaluate as ev

    # bench.run_policy_episode with a model == baselines/evaluate.run_model_episode (same seeding)
    spec = bench.resolve_policy(str(trained_run))
    assert spec.is_model and spec.model_path.endswith("best_model.zip")
    res = bench.run_policy_episode(LISS, spec, 7, overrides={"max_cycles": 9})
    model, _ = bench._load_model(spec)
    ref = ev.run_model_episode(model, LISS, 7, "followers", max_cycles=9, observation={"include_pose": False})
    assert res.metrics["mde"] == ref["mde"] and res.metrics["max"] == ref["max"]
    assert res.metrics["returns"] == ref["returns"]
    assert res.log.true_pose.shape == (10, 6, 3) and res.metrics["policies"]["follower_0"].startswith("model:")

    out = tmp_path / "run"
    code, _, err = run_main("run", LISS, "--policy", str(trained_run / "final_model.zip"), "--max-cycles", "5",
                            "--video", "none", "--out", str(out))
    assert code == 0, err
    assert json.loads((out / "metrics.json").read_text())["steps"] == 5
    b = tmp_path / "bench"
    code, stdout, err = run_main("bench", "--scenarios", LISS, "--policies", f"cartesian,{trained_run}", "--seeds",
                                 "2", "--max-cycles", "5", "--workers", "1", "--out", str(b), "--no-progress",
                                 "--no-figures")
    assert code == 0, err
    assert "4 cells: 4 ran" in stdout and str(trained_run) in stdout
    # a model whose observation layout does not fit the scenario: one clear line
    code, _, err = run_main("run", LISS, "--policy", str(trained_run), "--max-cycles", "3", "--video", "none",
                            "--set", "observation.include_goal=true", "--out", str(tmp_path / "x"))
    assert code == 2 and "expects observations of shape" in err and err.count("\n") == 1


def test_run_progress_bar_counts_the_episode_steps(tmp_path, capsys):
    from formation_env.bench import run_single

    run_single(LISS, "cartesian", tmp_path / "o", overrides={"max_cycles": 12}, video="gif", progress=True)
    err = capsys.readouterr().err
    assert "12/12" in err and "13/12" not in err  # one tick per step, no overshoot
    assert "writing the gif (13 frames)" in err
