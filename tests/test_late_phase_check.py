"""baselines/late_phase_check.py: the late-phase worlds of the r8 config, run with the shipped Fujimori model."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

from formation_env.errors import ConfigError

BASELINES = Path(__file__).resolve().parents[1] / "baselines"
if str(BASELINES) not in sys.path:
    sys.path.insert(0, str(BASELINES))

import late_phase_check  # noqa: E402
import rl_common  # noqa: E402

CONFIG = BASELINES / "configs" / "fujimori_ppo_stage3_r8.yaml"
MODEL = str(BASELINES / "models" / "fujimori_ppo_stage2.zip")


def test_late_phase_worlds_start_displaced_and_the_errors_are_read_at_the_given_times():
    cfg = rl_common.load_config(CONFIG)
    res = late_phase_check.run(cfg, 3, MODEL, 2, 7, (0.0, 1.0))
    assert sorted(res) == ["collided", "e_0s", "e_1s"]
    assert res["e_0s"].shape == (2,) and res["collided"].dtype == bool
    # the 0.4 m jitter puts the formation well off its pair distances at the start
    assert (res["e_0s"] > 0.1).all()
    # the same reset seed gives the same worlds for every model (here: the same model twice)
    again = late_phase_check.run(cfg, 3, MODEL, 2, 7, (0.0, 1.0))
    np.testing.assert_array_equal(res["e_1s"], again["e_1s"])


def test_late_phase_check_refuses_a_variant_the_config_lacks_and_times_past_the_episode():
    cfg = rl_common.load_config(CONFIG)
    with pytest.raises(ConfigError, match=r"--variant must be in \[0, 3\] for this config, got 4"):
        late_phase_check.run(cfg, 4, MODEL, 1, 0, (0.0,))
    with pytest.raises(ConfigError, match=r"the last time 40.0 s must end before the episode \(300 steps\)"):
        late_phase_check.run(cfg, 3, MODEL, 1, 0, (0.0, 40.0))
