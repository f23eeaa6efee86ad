"""Recker et al. (2020) findings, reproduced in the full env (run_episode on the packaged scenarios).

Paper facts asserted (CIRPe 2020, Fig. 5-7, Sec. 4):
* with good pose estimates both laws keep all six robots in formation on the Lissajous; the
  paper's Fig. 5 MAX entries are all below 100 mm (its colour scale tops at 100 mm, peak 90.5 mm),
  so we require MAX < 100 mm with ground-truth poses;
* Cartesian control has the smaller mean MDE (paper: about half of l-psi's);
* target states from the desired leader trajectory (II) are not worse than from the leader's
  estimated pose (I); removing the input filter (III) makes Cartesian control worse;
* odometry-only estimates drift, the drift grows with distance and exceeds the EKF's.

The default tier runs a 30 s slice (fast); full-period runs (4189 steps each) are ``slow``.
"""

from __future__ import annotations

import numpy as np
import pytest

import formation_env

SCEN = "recker2020_lissajous6"


def _run(law: str, params: dict | None = None, seed: int = 0, **overrides):
    return formation_env.run_episode(SCEN, law, seed=seed, policy_params={law: params or {}}, **overrides)


def _offdiag_mean(m) -> float:
    m = np.asarray(m)
    return float(m[~np.eye(m.shape[0], dtype=bool)].mean())


def _pooled_rms(result) -> float:
    pe = result.log.pair_error
    iu = np.triu_indices(pe.shape[1], 1)
    return float(np.sqrt(np.mean(pe[:, iu[0], iu[1]] ** 2)))


@pytest.mark.parametrize("law", ["l-psi", "cartesian"])
def test_short_lissajous_slice_in_formation(law):
    r = _run(law, pose_source="ground_truth", max_cycles=600)
    m = r.metrics
    assert m["robot_collisions"] == 0
    assert m["max"] < 0.1
    assert np.all(np.isfinite(r.log.pair_error))
    assert r.log.status[-1]["follower_0"]["mode"] == "track"


JITTER = {"position": 0.02, "heading_deg": 1.0}  # the reproduction's per-seed worlds


@pytest.mark.slow
@pytest.mark.parametrize("source", ["ground_truth", "ekf"])
def test_full_lissajous_fig5_fig6_over_seeds(source):
    """Paper configuration, one period, seeds 0-2 with start jitter.

    Measured over 10 seeds (docs/policies_recker.md): ground truth MAX peak l-psi 84.2 +- 0.2 mm,
    Cartesian 45.3 +- 4.1 mm, MDE ratio 0.71; EKF MDE ratio 0.85 +- 0.03, no collision.
    """
    for seed in range(3):
        lp = _run("l-psi", seed=seed, pose_source=source, start_jitter=JITTER).metrics
        ca = _run("cartesian", seed=seed, pose_source=source, start_jitter=JITTER).metrics
        for m in (lp, ca):
            assert m["robot_collisions"] == 0
        ratio = _offdiag_mean(ca["mde_matrix"]) / _offdiag_mean(lp["mde_matrix"])
        if source == "ground_truth":
            assert np.max(lp["max_matrix"]) < 0.1 and np.max(ca["max_matrix"]) < 0.1  # Fig. 5 scale
            assert ratio < 0.8
        else:
            assert ratio < 0.95


@pytest.mark.slow
def test_fig7_reference_and_input_filter_under_ekf():
    """Fig. 7, Cartesian, EKF, first 70 s, seeds 0-2: II better than I, III (no filter) worst.

    Measured over 10 seeds (baselines/reproduce_recker2020.py): pooled RMS I 15.3 +- 1.8 mm,
    II 11.2 +- 2.6 mm, III 27.4 +- 2.4 mm.
    """
    rms = {}
    for case, params in {
        "I": {"source": "actual"},
        "II": {"source": "reference"},
        "III": {"source": "actual", "filter_window_s": 0.0},
    }.items():
        vals = []
        for seed in range(3):
            r = _run("cartesian", params, seed=seed, pose_source="ekf", max_cycles=1400, start_jitter=JITTER)
            vals.append(_pooled_rms(r))
        rms[case] = float(np.mean(vals))
    assert rms["II"] < rms["I"]
    assert rms["III"] > 1.3 * rms["I"]


@pytest.mark.slow
def test_odometry_drift_grows_and_exceeds_ekf():
    def drift(source):
        r = _run("cartesian", seed=0, pose_source=source)
        pe = np.abs(r.log.pair_error)
        iu = np.triu_indices(pe.shape[1], 1)
        mean_abs = pe[:, iu[0], iu[1]].mean(axis=1)
        q = len(mean_abs) // 4
        return mean_abs[:q].mean(), mean_abs[-q:].mean()

    odo_first, odo_last = drift("odometry")
    _, ekf_last = drift("ekf")
    assert odo_last > 3.0 * odo_first
    assert odo_last > ekf_last


@pytest.mark.slow
@pytest.mark.parametrize("law", ["l-psi", "cartesian"])
def test_env_convergence_from_perturbed_starts(law):
    """Start poses jittered by up to 0.3 m / 10 deg, 5 seeds, ground truth; checked after 30 s.

    Cartesian: every pair error below 0.1 m. l-psi: its controlled outputs (l, psi of the offset
    point) within 0.1 m / 0.1 rad of their targets for every follower (no feed-forward of the
    moving targets: the unperturbed run already tracks l with errors of several cm). (l-psi leaves the heading
    as internal dynamics: from such starts a follower can settle with its offset point on target
    but its heading turned, so the *centre* pair error is not guaranteed; see docs/policies_recker.md.)
    """
    for seed in range(5):
        r = _run(
            law,
            seed=seed,
            pose_source="ground_truth",
            max_cycles=1000,
            start_jitter={"position": 0.3, "heading_deg": 10.0},
        )
        pe = np.abs(r.log.pair_error)
        k0 = int(30.0 / r.log.dt)
        assert pe[0].max() > 0.05
        if law == "cartesian":
            assert pe[k0:].max() < 0.1
        else:
            for st in r.log.status[k0:]:
                for agent, s in st.items():
                    if agent.startswith("follower"):
                        assert abs(s["l"] - s["l_ref"]) < 0.1
                        assert abs(np.angle(np.exp(1j * (s["psi"] - s["psi_ref"])))) < 0.1
