"""Dead reckoning of every robot: wheel odometry, IMU and a 2-D EKF, batched over B worlds x N robots.

Recker et al. 2020 (Sec. 3.3) estimate each MiR200's pose by integrating wheel odometry and by
fusing it with an IMU in a Kalman filter (ROS ``robot_localization``). Odometry alone drifts so far
that robots collide after about 3/4 of the Lissajous; with fusion, robots 1 and 2 still drift 78 mm
apart over a 45.6 m path. The public code gives no error magnitudes (seed_facts.md Sec. 1.6), so the
model and its defaults below are engineering choices (seed_facts.md Sec. 5) tuned to those two facts.

Truth and sensor model (one call of :func:`step_estimator` = one control step of length dt):

* Systematic errors, drawn per robot per episode in :func:`init_estimator`: each wheel's true radius
  is ``r_nominal * (1 + radius_error_std * n)`` and the true track width ``b_nominal * (1 +
  track_error_std * n)`` (n standard normal, scale factors clipped to [0.5, 1.5]).
* Encoders: the wheels turn at the speeds that produce the executed (v, omega) with the *true*
  radii and track. Each measured wheel speed is ``phi * (1 + s * n1) + wheel_noise_abs * n2`` with
  ``s = sqrt(wheel_noise_rel**2 + (slip_std * kappa)**2)``. The slip intensity
  ``kappa = min(1, |omega| / slip_omega_ref + |dv/dt| / slip_accel_ref)`` is 0 when driving straight
  at constant speed and 1 in hard turns or hard acceleration. All noises are white per step: they are
  per-sample standard deviations at the step's dt.
* Odometry converts the measured wheel speeds with the *nominal* radius/track into a measured
  (v, omega) and integrates it along the exact arc (``odom_pose``).
* Gyro: ``omega_true + bias + n * gyro_noise_std / sqrt(dt)``; ``gyro_noise_std`` is a white-noise
  density [rad/s/sqrt(Hz)] (angle random walk [rad/sqrt(s)]), so the drift it causes does not depend
  on dt. The bias starts at ``gyro_bias_std * n`` (the residual left after the usual standstill
  calibration at power-up) and random-walks with ``gyro_bias_walk`` [rad/s/sqrt(s)].
* Accelerometer (body frame, gravity removed): ``(dv/dt, v * omega) + accel_noise_std * n`` with
  dv/dt the jump between the previous and the current executed speed divided by dt.

EKF (the 2-D spirit of ``robot_localization``; state K = 7: x, y, theta, v, omega, a, gyro bias):
constant-acceleration unicycle model. Each step first updates (v, omega, a, bias) with the wheel
(v, omega), the gyro and the accelerometer (x: a, y: v * omega), then moves the pose along the exact
arc of the updated (v, omega) -- the measurements describe the motion of the step just simulated,
so a noiseless filter reproduces the true pose exactly. Covariance update in Joseph form, then
``P <- F P F^T + diag(ekf_process_noise) * dt`` with F the arc Jacobian plus ``v += a dt`` (the stored
mean and covariance are therefore the prior of the next step; ``(v, omega)`` in ``ekf_mean`` are
already advanced by ``a dt``). The measurement variances come from the same noise parameters as the
simulated sensors (wheel white noise + slip + a white stand-in for the systematic radius/track
errors; gyro; accelerometer) plus a 1e-12 floor, so ``params.scaled(0)`` gives an exact filter.
``ekf_process_noise`` is filter tuning and is *not* scaled by :meth:`OdometryParams.scaled`.

Defaults (seed_facts Sec. 5): wheel noise 1 % per sample + 0.005 rad/s, radius error 0.1 % per
wheel, track error 0.5 %, slip 2 % at full intensity (|omega| >= 0.5 rad/s or |dv/dt| >= 1 m/s^2),
gyro 1.0e-4 rad/s/sqrt(Hz) with 1e-5 rad/s residual bias and 2e-7 rad/s/sqrt(s) bias walk,
accelerometer 0.02 m/s^2; EKF process noise = robot_localization's ekf.yaml values for
(x, y, yaw, vx, vyaw, ax) and 1e-12 for the bias.
The proposal's gyro figure of ~0.005 rad/s/sqrt(Hz) is not used: that angle random walk alone gives
a heading error of ~0.07 rad and a lateral drift of ~1.8 m over 45.6 m, twenty times the paper's
78 mm. 1e-4 rad/s/sqrt(Hz) (0.006 deg/s/sqrt(Hz)) is a good MEMS gyro. A residual bias above ~2e-5 rad/s
likewise breaks the 78 mm figure: the filter cannot observe the bias against wheel odometry
without taking on the odometry's own systematic drift.

Tuning result (MiR200: r = 0.0625 m, b = 0.445208 m, dt = 0.05 s, 45.6 m, 3 robots x 16 seeds, see
the report in the test file's ``test_drift_figures`` and the lead's notes): see ``DRIFT_TABLE`` below.

Units: metres, radians, seconds throughout.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields, replace

import numpy as np

from formation_env.errors import ConfigError

POSE_SOURCES: tuple[str, ...] = ("ground_truth", "odometry", "ekf")
EKF_STATE: tuple[str, ...] = ("x", "y", "theta", "v", "omega", "a", "gyro_bias")
EKF_MEASUREMENTS: tuple[str, ...] = ("wheel_v", "wheel_omega", "gyro", "accel_x", "accel_y")
K_STATE = len(EKF_STATE)
N_NOISE_INIT = 4  # standard normals per robot drawn by init_estimator
N_NOISE_STEP = 8  # standard normals per robot drawn by every step_estimator call

_R_FLOOR = 1e-12  # measurement-variance floor of the EKF
_P_FLOOR = 1e-14  # initial bias-variance floor of the EKF
_TWO_PI = 2.0 * np.pi

# Measured with tools in tests/test_odometry.py::_drive (see the report); filled in after tuning.
DRIFT_TABLE: str = ""

# scalar noise magnitudes multiplied by OdometryParams.scaled
_NOISE_FIELDS = (
    "wheel_noise_rel",
    "wheel_noise_abs",
    "radius_error_std",
    "track_error_std",
    "slip_std",
    "gyro_noise_std",
    "gyro_bias_std",
    "gyro_bias_walk",
    "accel_noise_std",
)


def pose_source_codes(names: object, n: int | None = None) -> np.ndarray:
    """Map pose-source names (one string for all robots, or a sequence) to integer codes.

    Args:
        names: ``"ekf"`` or e.g. ``["ground_truth", "ekf", "odometry"]``.
        n: number of robots when ``names`` is a single string.

    Returns:
        (N,) int64 codes into :data:`POSE_SOURCES`.
    """
    items = [names] * (1 if n is None else n) if isinstance(names, str) else list(names)  # type: ignore[call-overload]
    out = []
    for item in items:
        if item not in POSE_SOURCES:
            raise ConfigError(f"odometry.pose_source: {item!r} is not one of {POSE_SOURCES}")
        out.append(POSE_SOURCES.index(item))
    return np.asarray(out, dtype=np.int64)


def _check_scalar(name: str, value: object, lo: float = 0.0, hi: float = np.inf) -> float:
    try:
        x = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise ConfigError(f"odometry.{name}: {value!r} is not a number") from None
    if not (np.isfinite(x) and lo <= x <= hi):
        raise ConfigError(f"odometry.{name}: {value!r} must be finite and in [{lo}, {hi}]")
    return x


@dataclass(frozen=True, eq=False)
class OdometryParams:
    """Sensor-error model and EKF tuning for N robots (see the module docstring for the model).

    Attributes:
        wheel_radius: (N,) nominal wheel radius [m] (> 0).
        track_width: (N,) nominal wheel separation [m] (> 0).
        pose_source: (N,) int code into :data:`POSE_SOURCES` (use :func:`pose_source_codes`).
        wheel_noise_rel: white noise on each wheel speed, fraction of that wheel's speed, per sample.
        wheel_noise_abs: absolute white noise on each wheel speed [rad/s], per sample.
        radius_error_std: systematic per-wheel radius error (fraction), drawn per robot per episode.
        track_error_std: systematic track-width error (fraction), drawn per robot per episode.
        slip_std: multiplicative wheel-speed slip std at full slip intensity (fraction).
        slip_omega_ref: turn rate giving full slip intensity [rad/s] (> 0).
        slip_accel_ref: linear acceleration giving full slip intensity [m/s^2] (> 0).
        gyro_noise_std: gyro white-noise *density* [rad/s/sqrt(Hz)]; per-sample std is this / sqrt(dt).
        gyro_bias_std: initial (post-calibration) gyro bias std [rad/s].
        gyro_bias_walk: gyro bias random walk [rad/s/sqrt(s)].
        accel_noise_std: accelerometer white noise per sample [m/s^2].
        ekf_process_noise: (7,) EKF process-noise variances per second for
            (x, y, theta, v, omega, a, gyro_bias), i.e. Q = diag(.) * dt each step.
        ekf_initial_cov: (6,) initial EKF variances of (x, y, theta, v, omega, a); the bias starts
            with ``gyro_bias_std**2``.
        ekf_use_accel: fuse the accelerometer (else its measurements get a 1e12 variance).
    """

    wheel_radius: np.ndarray
    track_width: np.ndarray
    pose_source: np.ndarray
    wheel_noise_rel: float = 0.01
    wheel_noise_abs: float = 0.005
    radius_error_std: float = 0.001
    track_error_std: float = 0.005
    slip_std: float = 0.02
    slip_omega_ref: float = 0.5
    slip_accel_ref: float = 1.0
    gyro_noise_std: float = 1.0e-4
    gyro_bias_std: float = 1.0e-5
    gyro_bias_walk: float = 2.0e-7
    accel_noise_std: float = 0.02
    ekf_process_noise: tuple[float, ...] = (0.05, 0.05, 0.06, 0.025, 0.02, 0.01, 1e-12)
    ekf_initial_cov: tuple[float, ...] = (1e-9, 1e-9, 1e-9, 1.0, 1.0, 10.0)
    ekf_use_accel: bool = True
    _cache: dict = field(default_factory=dict, init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        arrays = {}
        for name in ("wheel_radius", "track_width"):
            try:
                a = np.array(getattr(self, name), dtype=np.float64).reshape(-1)
            except (TypeError, ValueError):
                raise ConfigError(f"odometry.{name}: {getattr(self, name)!r} is not numeric") from None
            if a.size == 0 or not np.all(np.isfinite(a)) or np.any(a <= 0.0):
                raise ConfigError(f"odometry.{name}: {a.tolist()} must be a non-empty array of finite values > 0")
            arrays[name] = a
        n = arrays["wheel_radius"].size
        if arrays["track_width"].size != n:
            raise ConfigError(
                f"odometry.track_width: {arrays['track_width'].size} values, expected one per robot ({n})"
            )
        src = np.array(self.pose_source).reshape(-1)
        if src.dtype.kind in "US":
            src = pose_source_codes(src.tolist())
        if src.size != n or src.dtype.kind not in "iub" or np.any((src < 0) | (src >= len(POSE_SOURCES))):
            raise ConfigError(
                f"odometry.pose_source: {np.asarray(self.pose_source).tolist()} must be {n} integer codes "
                f"in [0, {len(POSE_SOURCES) - 1}] ({POSE_SOURCES})"
            )
        for name, a in arrays.items():
            a.setflags(write=False)
            set_(self, name, a)
        src = src.astype(np.int64)
        src.setflags(write=False)
        set_(self, "pose_source", src)
        limits = {"radius_error_std": 0.1, "track_error_std": 0.1, "slip_std": 0.5, "wheel_noise_rel": 0.5}
        for name in _NOISE_FIELDS:
            set_(self, name, _check_scalar(name, getattr(self, name), 0.0, limits.get(name, np.inf)))
        for name in ("slip_omega_ref", "slip_accel_ref"):
            v = _check_scalar(name, getattr(self, name))
            if v <= 0.0:
                raise ConfigError(f"odometry.{name}: {v!r} must be > 0")
            set_(self, name, v)
        for name, length, positive in (("ekf_process_noise", K_STATE, False), ("ekf_initial_cov", 6, True)):
            value = getattr(self, name)
            try:
                t = tuple(float(x) for x in value)
            except (TypeError, ValueError):
                raise ConfigError(f"odometry.{name}: {value!r} is not a sequence of numbers") from None
            if len(t) != length or not all(np.isfinite(x) and (x > 0.0 if positive else x >= 0.0) for x in t):
                raise ConfigError(
                    f"odometry.{name}: {value!r} must be {length} finite values {'> 0' if positive else '>= 0'}"
                )
            set_(self, name, t)
        if not isinstance(self.ekf_use_accel, (bool, np.bool_)):
            raise ConfigError(f"odometry.ekf_use_accel: {self.ekf_use_accel!r} must be a bool")
        set_(self, "ekf_use_accel", bool(self.ekf_use_accel))
        set_(self, "_cache", {})

    @property
    def n_robots(self) -> int:
        """Number of robots N."""
        return int(self.wheel_radius.size)

    def scaled(self, factor: float) -> OdometryParams:
        """A copy with every simulated noise and systematic-error magnitude multiplied by ``factor``.

        ``factor = 0`` gives noiseless sensors (and, through the derived measurement variances, an
        exact EKF). The EKF process noise and initial covariance are filter tuning and unchanged.
        """
        f = _check_scalar("scaled.factor", factor)
        return replace(self, **{name: getattr(self, name) * f for name in _NOISE_FIELDS})

    def _constants(self, dt: float) -> dict[str, np.ndarray]:
        """Per-dt constant arrays (cached)."""
        c = self._cache.get(dt)
        if c is not None:
            return c
        r, b = self.wheel_radius, self.track_width
        n = r.size
        a_nom = np.empty((n, 2, 2))  # (v, omega) = a_nom @ (phi_left, phi_right)
        a_nom[:, 0, 0] = a_nom[:, 0, 1] = 0.5 * r
        a_nom[:, 1, 0] = -r / b
        a_nom[:, 1, 1] = r / b
        rho2 = self.radius_error_std**2
        abs2 = self.wheel_noise_abs**2
        # measurement variance = base + s2q * (s^2 + rho^2) * q + w5 * omega^2, q = v^2 + b^2 omega^2 / 4
        base = np.empty((n, 5))
        base[:, 0] = 0.5 * r * r * abs2
        base[:, 1] = 2.0 * r * r * abs2 / (b * b)
        base[:, 2] = self.gyro_noise_std**2 / dt
        base[:, 3] = base[:, 4] = self.accel_noise_std**2 if self.ekf_use_accel else 1e12
        base += _R_FLOOR
        s2q = np.zeros((n, 5))
        s2q[:, 0] = 0.5
        s2q[:, 1] = 2.0 / (b * b)
        om2 = np.zeros((n, 5))
        om2[:, 1] = self.track_error_std**2
        h0 = np.zeros((5, K_STATE))  # linear part of the measurement Jacobian
        h0[0, 3] = h0[1, 4] = h0[2, 4] = h0[2, 6] = h0[3, 5] = 1.0
        f0 = np.eye(K_STATE)  # transition Jacobian without the pose block
        f0[2, 4] = dt
        f0[3, 5] = dt
        c = {
            "a_nom_t": np.ascontiguousarray(np.swapaxes(a_nom, -1, -2)),
            "quarter_b2": 0.25 * b * b,
            "r_base": base,
            "r_s2q": s2q,
            "r_om2": om2,
            "h0": h0,
            "h0_t": np.ascontiguousarray(h0.T),
            "f0": f0,
            "q_dt": np.diag(np.asarray(self.ekf_process_noise) * dt),
            "eye": np.eye(K_STATE),
            "gt": (self.pose_source == 0)[:, None],
            "odom": (self.pose_source == 1)[:, None],
            "sigma": np.array([self.gyro_noise_std / np.sqrt(dt), self.accel_noise_std, self.accel_noise_std]),
            "walk": self.gyro_bias_walk * np.sqrt(dt),
            "slip": np.array([1.0 / self.slip_omega_ref, 1.0 / (self.slip_accel_ref * dt)]),
            "off4": np.array([0.0, -0.5 * np.pi, 0.5 * np.pi, 0.0]),
            "jcol": np.array([1.0, 0.0, 0.5 * dt]),
        }
        if len(self._cache) > 8:
            self._cache.clear()
        self._cache[dt] = c
        return c


@dataclass(frozen=True, eq=False)
class EstimatorState:
    """Estimator state of B worlds x N robots; every field has leading dims (B, N).

    Attributes:
        odom_pose: (B, N, 3) pure wheel-odometry pose (x, y, theta) [m, m, rad].
        ekf_mean: (B, N, 7) EKF prior for the next step, order :data:`EKF_STATE`.
        ekf_cov: (B, N, 7, 7) its covariance.
        gyro_bias: (B, N) true (hidden) gyro bias [rad/s].
        wheel_scale: (B, N, 2) true / nominal radius of the left and right wheel.
        track_scale: (B, N) true / nominal track width.
        estimate: (B, N, 3) the pose each robot believes (per ``pose_source``) [m, m, rad].
        velocity_estimate: (B, N, 2) measured (v, omega) reported to the robot [m/s, rad/s]:
            wheel odometry, or the truth for the ``ground_truth`` source.
        imu: (B, N, 3) last gyro omega [rad/s], accel x, accel y [m/s^2] (body frame).
        wheel_map: (B, N, 2, 2) derived from wheel_scale/track_scale: true wheel speeds
            (left, right) [rad/s] = ``(v, omega) @ wheel_map``.
    """

    odom_pose: np.ndarray
    ekf_mean: np.ndarray
    ekf_cov: np.ndarray
    gyro_bias: np.ndarray
    wheel_scale: np.ndarray
    track_scale: np.ndarray
    estimate: np.ndarray
    velocity_estimate: np.ndarray
    imu: np.ndarray
    wheel_map: np.ndarray

    def select(self, mask: np.ndarray, other: EstimatorState) -> EstimatorState:
        """Per-world merge: rows where ``mask`` (B,) is True come from ``other``, the rest from self."""
        mask = np.asarray(mask, dtype=bool)
        out = {}
        for f in fields(self):
            a = getattr(self, f.name)
            m = mask.reshape(mask.shape + (1,) * (a.ndim - 1))
            out[f.name] = np.where(m, getattr(other, f.name), a)
        return EstimatorState(**out)


def _wheel_map(params: OdometryParams, wheel_scale: np.ndarray, track_scale: np.ndarray) -> np.ndarray:
    """(B,N,2,2) matrix M with true wheel speeds = (v, omega) @ M."""
    radius = params.wheel_radius[:, None] * wheel_scale  # (B,N,2) true radii
    half_track = 0.5 * params.track_width * track_scale  # (B,N)
    m = np.empty(wheel_scale.shape[:-1] + (2, 2))
    m[..., 0, :] = 1.0 / radius
    m[..., 1, 0] = -half_track / radius[..., 0]
    m[..., 1, 1] = half_track / radius[..., 1]
    return m


def init_estimator(params: OdometryParams, true_pose: np.ndarray, rng: np.random.Generator) -> EstimatorState:
    """Start every estimator at the true pose; draw the systematic errors and the gyro bias.

    Args:
        params: error model of the N robots.
        true_pose: (B, N, 3) start poses (x, y, theta) [m, m, rad].
        rng: source of the B * N * 4 standard normals drawn here.

    Returns:
        The initial :class:`EstimatorState` (robots at rest, exact start pose).
    """
    pose = np.asarray(true_pose, dtype=np.float64)
    n = params.n_robots
    if pose.ndim != 3 or pose.shape[1:] != (n, 3):
        raise ConfigError(f"init_estimator.true_pose: shape {pose.shape}, expected (B, {n}, 3)")
    if not np.all(np.isfinite(pose)):
        raise ConfigError("init_estimator.true_pose: contains NaN or inf")
    b = pose.shape[0]
    noise = rng.standard_normal((b, n, N_NOISE_INIT))
    wheel_scale = np.clip(1.0 + params.radius_error_std * noise[..., 0:2], 0.5, 1.5)
    track_scale = np.clip(1.0 + params.track_error_std * noise[..., 2], 0.5, 1.5)
    gyro_bias = params.gyro_bias_std * noise[..., 3]
    mean = np.zeros((b, n, K_STATE))
    mean[..., :3] = pose
    p0 = np.diag(np.array(params.ekf_initial_cov + (max(params.gyro_bias_std**2, _P_FLOOR),)))
    cov = np.broadcast_to(p0, (b, n, K_STATE, K_STATE)).copy()
    return EstimatorState(
        odom_pose=pose.copy(),
        ekf_mean=mean,
        ekf_cov=cov,
        gyro_bias=gyro_bias,
        wheel_scale=wheel_scale,
        track_scale=track_scale,
        estimate=pose.copy(),
        velocity_estimate=np.zeros((b, n, 2)),
        imu=np.zeros((b, n, 3)),
        wheel_map=_wheel_map(params, wheel_scale, track_scale),
    )


def step_estimator(
    params: OdometryParams,
    state: EstimatorState,
    true_velocity: np.ndarray,
    prev_true_velocity: np.ndarray,
    true_pose: np.ndarray,
    dt: float,
    rng: np.random.Generator,
) -> EstimatorState:
    """Advance every robot's sensors, odometry and EKF by one step (see the module docstring).

    Args:
        params: error model of the N robots.
        state: estimator state before the step.
        true_velocity: (B, N, 2) (v [m/s], omega [rad/s]) executed during the step (constant over it).
        prev_true_velocity: (B, N, 2) the one executed the step before (for the accelerometer).
        true_pose: (B, N, 3) true pose after the step (used by the ``ground_truth`` source).
        dt: step length [s] (> 0).
        rng: source of exactly B * N * 8 standard normals per call.

    Returns:
        The new :class:`EstimatorState`.
    """
    if not dt > 0.0:
        raise ConfigError(f"step_estimator.dt: {dt!r} must be > 0")
    u = true_velocity
    if u.shape != state.velocity_estimate.shape:
        raise ConfigError(f"step_estimator.true_velocity: shape {u.shape}, expected {state.velocity_estimate.shape}")
    c = params._constants(dt)
    noise = rng.standard_normal(u.shape[:-1] + (N_NOISE_STEP,))
    v = u[..., 0]
    w = u[..., 1]

    # --- encoders -> measured (v, omega) with nominal geometry
    acc = u[..., 0] - prev_true_velocity[..., 0]
    acc *= 1.0 / dt
    kappa = np.abs(w) * c["slip"][0]
    kappa += np.abs(acc) * c["slip"][1]
    np.minimum(kappa, 1.0, out=kappa)
    kappa *= params.slip_std
    s2 = kappa * kappa
    s2 += params.wheel_noise_rel**2
    phi = (u[..., None, :] @ state.wheel_map)[..., 0, :]
    phi *= 1.0 + np.sqrt(s2)[..., None] * noise[..., 0:2]
    phi += params.wheel_noise_abs * noise[..., 2:4]
    meas = (phi[..., None, :] @ c["a_nom_t"])[..., 0, :]

    # --- IMU
    bias = state.gyro_bias + c["walk"] * noise[..., 4]
    imu = np.empty(u.shape[:-1] + (3,))
    imu[..., 0] = w + bias
    imu[..., 1] = acc
    imu[..., 2] = v * w
    imu += c["sigma"] * noise[..., 5:8]

    # --- EKF update of (v, omega, a, bias) with z = (wheel v, wheel omega, gyro, accel x, accel y)
    x = state.ekf_mean
    p = state.ekf_cov
    z = np.concatenate((meas, imu), axis=-1)
    y = z - x @ c["h0_t"]
    y[..., 4] -= x[..., 3] * x[..., 4]
    h = np.broadcast_to(c["h0"], p.shape[:-2] + c["h0"].shape).copy()
    h[..., 4, 3:5] = x[..., 4:2:-1]
    m2 = meas * meas
    r = c["r_base"] + (s2 + params.radius_error_std**2)[..., None] * (m2[..., 0] + c["quarter_b2"] * m2[..., 1])[
        ..., None
    ] * c["r_s2q"] + m2[..., 1:2] * c["r_om2"]
    # second-order term of the nonlinear v * omega measurement (keeps it consistent when R is tiny)
    r[..., 4] += p[..., 3, 3] * p[..., 4, 4] + p[..., 3, 4] * p[..., 3, 4]
    hp = h @ p
    s = hp @ np.swapaxes(h, -1, -2)
    s.reshape(s.shape[:-2] + (25,))[..., ::6] += r
    gain_t = np.linalg.solve(s, hp)  # K^T, (B,N,5,7)
    gain = np.swapaxes(gain_t, -1, -2)
    x = x + (y[..., None, :] @ gain_t)[..., 0, :]
    a_mat = c["eye"] - gain @ h
    p = a_mat @ p @ np.swapaxes(a_mat, -1, -2) + gain @ (r[..., :, None] * gain_t)

    # --- pose propagation along the arc of the updated (v, omega), Jacobian, next-step prediction
    dth = x[..., 4] * dt
    half = 0.5 * dth
    chord = np.divide(np.sin(half), half, out=np.ones_like(half), where=half != 0.0)
    dist = x[..., 3] * dt * chord
    cs = np.cos((x[..., 2] + half)[..., None] + c["off4"])  # cos, sin, -sin, cos of the mid heading
    xn = x.copy()
    xn[..., :2] += dist[..., None] * cs[..., 0:2]
    xn[..., 2] = (x[..., 2] + dth + np.pi) % _TWO_PI - np.pi
    xn[..., 3] += x[..., 5] * dt
    f = np.broadcast_to(c["f0"], p.shape).copy()
    jac = cs[..., 2:4, None] * (dist[..., None] * c["jcol"])[..., None, :]  # theta, -, omega columns
    jac[..., 1] = cs[..., 0:2] * (dt * chord)[..., None]
    jac[..., 2] -= cs[..., 0:2] * (x[..., 3] * dt * dt * half / 6.0)[..., None]
    f[..., 0:2, 2:5] += jac
    p = f @ p @ np.swapaxes(f, -1, -2)
    p += np.swapaxes(p, -1, -2)
    p *= 0.5
    p += c["q_dt"]

    # --- pure odometry
    o = state.odom_pose
    dth_o = meas[..., 1] * dt
    half_o = 0.5 * dth_o
    chord_o = np.divide(np.sin(half_o), half_o, out=np.ones_like(half_o), where=half_o != 0.0)
    cs_o = np.cos((o[..., 2] + half_o)[..., None] + c["off4"][:2])
    odom = np.empty_like(o)
    odom[..., :2] = o[..., :2] + (meas[..., 0] * dt * chord_o)[..., None] * cs_o
    odom[..., 2] = (o[..., 2] + dth_o + np.pi) % _TWO_PI - np.pi

    estimate = np.where(c["gt"], true_pose, np.where(c["odom"], odom, xn[..., :3]))
    return EstimatorState(
        odom_pose=odom,
        ekf_mean=xn,
        ekf_cov=p,
        gyro_bias=bias,
        wheel_scale=state.wheel_scale,
        track_scale=state.track_scale,
        estimate=estimate,
        velocity_estimate=np.where(c["gt"], u, meas),
        imu=imu,
        wheel_map=state.wheel_map,
    )
