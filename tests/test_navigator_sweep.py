"""The navigator sweep runs its seeds as batched core runs and judges them as per-seed episodes would."""

from __future__ import annotations

import pytest

from formation_env.episode import run_episode
from formation_env.errors import ConfigError
from formation_env.policies.navigator.evaluation import judge, sweep


def test_batched_sweep_equals_per_seed_episodes() -> None:
    # random-family worlds differ in their obstacle, so a batch mixes geometries; the outcome (success,
    # cause with its time, event times) must be what one run_episode per seed gives
    scenario = "fujimori2018_large_obstacle_random"
    seeds = [0, 3, 4]
    reference = [judge(run_episode(scenario, "navigator", leader_policy="navigator-leader", seed=s)) for s in seeds]
    batched = sweep(scenario, seeds, batch=2).outcomes
    assert [(o.success, o.cause, o.events, o.final_pair_error) for o in batched] == [
        (o.success, o.cause, o.events, o.final_pair_error) for o in reference]
    assert any(o.events for o in reference)  # the comparison covers Form Change events


@pytest.mark.parametrize("field, value", [("batch", 0), ("workers", -1), ("batch", 2.5), ("workers", True)])
def test_sweep_refuses_bad_batch_or_workers(field: str, value: object) -> None:
    with pytest.raises(ConfigError, match=f"sweep {field} must be a positive integer, got {value!r}"):
        sweep("fujimori2018_large_obstacle", [0], **{field: value})



def test_cli_jitter_flag_becomes_start_jitter(monkeypatch: pytest.MonkeyPatch) -> None:
    # --jitter POSITION HEADING is passed to the sweep as scenario.start_jitter (position m, heading deg)
    from formation_env.policies.navigator import evaluation

    seen: dict[str, object] = {}

    def fake_sweep(scenario: object, seeds: list[int], **kwargs: object) -> evaluation.Sweep:
        seen.update(kwargs)
        return evaluation.Sweep("fake", [], [])

    monkeypatch.setattr(evaluation, "sweep", fake_sweep)
    evaluation.main(["--seeds", "0-1", "--jitter", "0.05", "5"])
    assert seen["start_jitter"] == {"position": 0.05, "heading_deg": 5.0}
    seen.clear()
    evaluation.main(["--seeds", "0-1"])
    assert "start_jitter" not in seen  # no flag, no jitter: the scenario's own start_jitter stays


def test_cli_jitter_refuses_a_negative_value() -> None:
    from formation_env.policies.navigator.evaluation import main

    with pytest.raises(ConfigError, match=r"scenario.start_jitter values must be >= 0, got -0.05, 5.0"):
        main(["--seeds", "0", "--jitter", "-0.05", "5"])
