"""Robot models: body footprint, hardware limits, drive geometry and sonar layout.

Sources (see ``shared/docs/seed_facts.md`` §0.1, §1.7, §3.2):

* **Pioneer-1** — 7 sonars at 90, 30, 15, 0, -15, -30, -90 deg (Fujimori Table I, ARIA
  ``psos1x``), positions from ARIA; body 0.45 m long (paper) x 0.40 m wide (ARIA); hardware limits
  0.4 m/s and 100 deg/s (1.75 rad/s), acceleration 0.3 m/s^2 and 1.74 rad/s^2 (MobileSim);
  sonar range 0.10-3.5 m. Wheel radius 0.0625 m and track 0.33 m are approximations
  (the manuals were not available).
* **Pioneer-2** (DX) — 8 sonars at 90, 50, 30, 10, -10, -30, -50, -90 deg (Table I, ARIA ``p2dx``),
  body 0.44 x 0.38 m with its centre 0.04 m behind the axle (Stage ``pioneer2dx``; the paper says
  "almost the same" size as the Pioneer-1 — ARIA's 0.511 m bumper-to-bumper length would make the
  paper's 0.6 m Triangle overlap at the start);
  0.75 m/s, 1.74 rad/s (MobileSim p2de); sonar 0.10-5.0 m; wheel radius 0.0955 m, track 0.33 m.
* **MiR200** — footprint x in [-0.454, 0.506] m, y in [-0.32, 0.32] m (move_base footprint),
  1.0 m/s, 1.5 rad/s, 2.0 m/s^2, 2.5 rad/s^2, wheel radius 0.0625 m, track 0.445208 m (MiR sim).
  The real MiR200 navigates with laser scanners; for this environment it carries a Pioneer-2-like
  ring of 8 ultrasonic transducers on its front edge (a documented simplification, range 0.1-5 m).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class RobotModel:
    """Static description of one robot type (SI units).

    Attributes:
        name: model name.
        half_length, half_width: body rectangle half sizes [m].
        center_offset: body centre ahead of the pose point (axle centre) [m].
        v_max, omega_max: hardware speed limits [m/s], [rad/s].
        accel_max, alpha_max: hardware acceleration limits [m/s^2], [rad/s^2].
        wheel_radius, track_width: differential-drive geometry [m].
        sonar_angles: mounting angles [rad], index 0 = leftmost (+90 deg).
        sonar_positions: (S, 2) transducer positions in the body frame [m].
        range_min, range_max: sonar range limits [m].
    """

    name: str
    half_length: float
    half_width: float
    center_offset: float
    v_max: float
    omega_max: float
    accel_max: float
    alpha_max: float
    wheel_radius: float
    track_width: float
    sonar_angles: np.ndarray
    sonar_positions: np.ndarray
    range_min: float
    range_max: float

    @property
    def n_sonars(self) -> int:
        return len(self.sonar_angles)

    @property
    def radius(self) -> float:
        """Radius of the disc around the pose point that contains the whole body [m]."""
        return float(np.hypot(abs(self.center_offset) + self.half_length, self.half_width))


def _mirrored(left: list[tuple[float, float, float]]) -> tuple[np.ndarray, np.ndarray]:
    """Sonar layout from the left half (x mm, y mm, angle deg), mirrored to the right.

    A transducer at 0 deg (on the axis) is not mirrored.
    """
    right = [(x, -y, -a) for (x, y, a) in reversed(left) if a != 0.0]
    rows = list(left) + right
    xy = np.array([[x / 1000.0, y / 1000.0] for x, y, _ in rows])
    ang = np.deg2rad(np.array([a for _, _, a in rows]))
    return ang, xy


_P1_ANGLES, _P1_XY = _mirrored([(100, 100, 90), (120, 80, 30), (130, 40, 15), (130, 0, 0)])
_P2_ANGLES, _P2_XY = _mirrored([(69, 136, 90), (114, 119, 50), (148, 78, 30), (166, 27, 10)])
_MIR_ANGLES, _MIR_XY = _mirrored(
    [(420, 300, 90), (480, 250, 50), (500, 150, 30), (506, 50, 10)]
)

ROBOT_MODELS: dict[str, RobotModel] = {
    "pioneer1": RobotModel(
        name="pioneer1", half_length=0.225, half_width=0.20, center_offset=0.0,
        v_max=0.4, omega_max=1.75, accel_max=0.3, alpha_max=1.74,
        wheel_radius=0.0625, track_width=0.33,
        sonar_angles=_P1_ANGLES, sonar_positions=_P1_XY, range_min=0.10, range_max=3.5,
    ),
    "pioneer2": RobotModel(
        name="pioneer2", half_length=0.22, half_width=0.19, center_offset=-0.04,
        v_max=0.75, omega_max=1.74, accel_max=0.3, alpha_max=1.74,
        wheel_radius=0.0955, track_width=0.33,
        sonar_angles=_P2_ANGLES, sonar_positions=_P2_XY, range_min=0.10, range_max=5.0,
    ),
    "mir200": RobotModel(
        name="mir200", half_length=0.48, half_width=0.32, center_offset=0.026,
        v_max=1.0, omega_max=1.5, accel_max=2.0, alpha_max=2.5,
        wheel_radius=0.0625, track_width=0.445208,
        sonar_angles=_MIR_ANGLES, sonar_positions=_MIR_XY, range_min=0.10, range_max=5.0,
    ),
}

MAX_SONARS = max(m.n_sonars for m in ROBOT_MODELS.values())


def list_robot_models() -> dict[str, RobotModel]:
    """The available robot models by name."""
    return dict(ROBOT_MODELS)
