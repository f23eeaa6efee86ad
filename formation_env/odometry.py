"""Dead reckoning of every robot: wheel odometry, IMU and a 2-D EKF, batched over B worlds x N robots.

Recker et al. 2020 (Sec. 3.3) estimate each MiR200's pose by integrating wheel odometry and by
fusing it with an IMU in a Kalman filter (ROS ``robot_localization``). Odometry alone drifts so far
that robots collide after about 3/4 of the Lissajous; with fusion, robots 1 and 2 still drift 78 mm
apart over a 45.6 m path. The public code gives no error magnitudes (seed_facts.md Sec. 1.6), so the
model and its defaults below are engineering choices (seed_facts.md Sec. 5) tuned to those two facts.

TRUTH AND SENSOR MODEL (one call of :func:`step_estimator` = one control step of length dt)

* Systematic errors, drawn per robot per episode in :func:`init_estimator`: each wheel's true radius
  is ``r_nominal * (1 + radius_error_std * n)`` and the true track width is ``b_nominal * (1 +
  track_error_std * n)`` (n standard normal; scale factors clipped to [0.5, 1.5]).
* Encoders: the wheels turn at the speeds that produce the executed (v, omega) with the *true*
  radii and track. Each measured wheel speed is ``phi * (1 + s * n1) + wheel_noise_abs * n2`` with
  ``s = sqrt(wheel_noise_rel**2 + (slip_std * kappa)**2)`` and the slip intensity
  ``kappa = min(1, |omega| / slip_omega_ref + |dv/dt| / slip_accel_ref + |domega/dt| / slip_alpha_ref)``
  (0 when driving straight at constant speed, 1 in hard turns or under hard acceleration; dv, domega
  are the jumps from the previous executed command). All wheel noises are white, per sample (step).
* Odometry converts the measured wheel speeds with the *nominal* radius/track into a measured
  (v, omega) (``velocity_estimate``) and integrates it along the exact arc (``odom_pose``).
* Gyro: ``omega_true + bias + n * gyro_noise_std / sqrt(dt)``. ``gyro_noise_std`` is a white-noise
  *density* [rad/s/sqrt(Hz)] (= angle random walk [rad/sqrt(s)]), so the drift it causes does not
  depend on dt. The bias starts at ``gyro_bias_std * n`` (the residual left after the usual
  standstill calibration at power-up) and random-walks with ``gyro_bias_walk`` [rad/s/sqrt(s)].
* Accelerometer (body frame, gravity removed): ``(dv/dt, v * omega) + accel_noise_std * n`` with
  dv/dt = (v - v_previous) / dt.

Every call draws exactly B * N * 8 standard normals (init: B * N * 4), whatever the data.

EKF (the 2-D spirit of ``robot_localization``). State :data:`EKF_STATE` (K = 6) = (x, y, theta, v,
omega, gyro bias); random-walk velocity model. Each step:

1. Update with z = (left wheel speed, right wheel speed, gyro), h(x) = ((v - b omega / 2) / r,
   (v + b omega / 2) / r, omega + bias) with the nominal r, b, and diagonal R: per wheel, the white
   noise and slip of the step plus white stand-ins for the systematic errors
   (``(radius_error_std * phi)^2 + (track_error_std * (phi_r - phi_l))^2 / 2``); gyro
   density^2 / dt; a 1e-10 floor. ``ekf_wheel_var`` adds robot_localization-style variances to the
   wheel (v, omega). Internally z is mapped to (wheel v, wheel omega, gyro - wheel omega): the
   posterior is the same, but H becomes a selector and the 3x3 innovation covariance stays well
   conditioned with near-zero noise, so its closed-form inverse is safe. The tests check the result
   against a textbook per-robot EKF loop.
2. Optionally (``ekf_use_accel``), a scalar update with the lateral accelerometer, h = v * omega (the
   second-order term ``P_vv P_ww + P_vw^2`` is added to its variance). The longitudinal
   accelerometer is not fused: without an acceleration state it adds nothing the wheel speeds do
   not measure far better. (Turning the lateral update on changes the drift figures below by < 1 %.)
3. Move the pose along the exact arc of the updated (v, omega). The measurements describe the motion
   of the step just simulated, so a noiseless filter reproduces the true pose exactly. Covariance:
   ``P <- G P G^T + (F K) R (F K)^T + diag(ekf_process_noise) dt``, G = F (I - K H). This is the
   Joseph-form update followed by the propagation with the arc Jacobian F (its omega column to first
   order), computed in one product, then symmetrised.

The filter's measurement variances come from the same parameters as the simulated sensors (the
filter is told the step's slip intensity), so ``params.scaled(0)`` gives an exact filter. The EKF
tuning (``ekf_process_noise``, ``ekf_initial_cov``, ``ekf_wheel_var``) is not scaled. ``ekf_mean`` and
``ekf_cov`` after a step are the posterior moved to the end of the step (the covariance includes the
step's process noise, i.e. it is the next step's prior).

DEFAULTS (seed_facts Sec. 5, except the gyro -- see TUNING)
* Wheels: noise 1 % per sample + 0.005 rad/s; radius error 0.2 % per wheel; track error 0.5 %; slip
  2 % at full intensity (|omega| >= 0.5 rad/s, |dv/dt| >= 1 m/s^2 or |domega/dt| >= 2.5 rad/s^2).
* Gyro: 3e-4 rad/s/sqrt(Hz) (0.017 deg/s/sqrt(Hz), a consumer MEMS part); 2e-5 rad/s residual bias;
  bias walk 2e-7 rad/s/sqrt(s).
* Accelerometer: 0.02 m/s^2.
* EKF process noise per second for (x, y, theta, v, omega, bias): robot_localization's ekf.yaml values
  (0.05, 0.05, 0.06, 0.025, 0.02), and 1e-12 for the bias. Initial variances: 1e-9 for the pose
  (the start pose is known), 1 for v and omega, gyro_bias_std^2 for the bias.

TUNING (MiR200: r = 0.0625 m, b = 0.445208 m, dt = 0.05 s, 45.6 m paths; position error, mean over
independently drawn robots: "seed 1" = 16 worlds x 3 robots with seed 1, "seeds 2-6" = 5 seeds x 8 worlds
x 3 robots)
================================  ==========================  ==========================
path (steps)                      odometry final / max [m]    EKF final / max [m]
================================  ==========================  ==========================
circle R 7.26 m, 0.3 m/s (3040)   1.41 / 1.46 (seeds 2-6:     0.064 / 0.071 (seeds 2-6:
                                  1.86 / 1.91)                0.068 / 0.079)
Lissajous A 3 m, w 0.055 (3634)   0.71 / 0.74 (0.84 / 0.88)   0.038 / 0.043 (0.039 / 0.045)
================================  ==========================  ==========================
Seed 1, circle unless stated otherwise: odometry error at 1/4, 1/2 and all of the path: 0.26, 0.85
and 1.41 m (EKF: 0.017, 0.039, 0.064 m). The drift *between* two robots, |e1 - e2|, is 8.4 cm on the
circle and 4.6 cm on the Lissajous (paper: 78 mm); for odometry it is 2.1 m and 0.9 m. The odometry
drift is mostly the differential wheel-radius error (0.33 m without it). The EKF drift comes from the
gyro noise, the residual bias and the gyro/wheel weighting. Without the gyro noise it is 2.6 cm;
without the bias, 4.7 cm; with ``ekf_wheel_var = (0, 1e3)`` (MiR style, heading from the gyro alone),
4.1 cm. The proposal's ~0.005 rad/s/sqrt(Hz) gyro is not used: with it the EKF drifts 1.2 m, almost
as far as odometry. A residual bias of 1e-4 rad/s gives 0.35 m. An uncalibrated bias (1e-3 or more)
is learned against the wheels and brings the wheels' heading drift with it, 1.3 m.

Units: metres, radians, seconds throughout.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields, replace

import numpy as np

from formation_env.errors import ConfigError

POSE_SOURCES: tuple[str, ...] = ("ground_truth", "odometry", "ekf")
EKF_STATE: tuple[str, ...] = ("x", "y", "theta", "v", "omega", "gyro_bias")
K_STATE = len(EKF_STATE)
N_NOISE_INIT = 4  # standard normals per robot drawn by init_estimator
N_NOISE_STEP = 8  # standard normals per robot drawn by every step_estimator call

_R_FLOOR = 1e-10  # measurement-variance floor of the EKF
_P_FLOOR = 1e-12  # initial bias-variance floor of the EKF
_TWO_PI = 2.0 * np.pi
# adjugate of a flattened 3x3 matrix s: adj = s[I0] * s[I2] - s[I1] * s[I3] (rows of this table)
_ADJ_INDEX = np.array(
    [
        [4, 2, 1, 5, 0, 2, 3, 1, 0],
        [5, 1, 2, 3, 2, 0, 4, 0, 1],
        [8, 7, 5, 6, 8, 3, 7, 6, 4],
        [7, 8, 4, 8, 6, 5, 6, 7, 3],
    ]
)
_BIG_BATCH = 64  # above this many robots (B * N), step_estimator works on (B*N,) columns where it pays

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
_UPPER = {"radius_error_std": 0.1, "track_error_std": 0.1, "slip_std": 0.5, "wheel_noise_rel": 0.5}


def pose_source_codes(names: str | list[str] | tuple[str, ...], n: int | None = None) -> np.ndarray:
    """Map pose-source names to integer codes into :data:`POSE_SOURCES`.

    Args:
        names: one name for all robots (then ``n`` robots, default 1) or one name per robot,
            e.g. ``["ground_truth", "ekf", "odometry"]``.
        n: number of robots when ``names`` is a single string.

    Returns:
        (N,) int64 codes.
    """
    items = [names] * (1 if n is None else int(n)) if isinstance(names, str) else list(names)
    out = []
    for item in items:
        if item not in POSE_SOURCES:
            raise ConfigError(f"odometry.pose_source: {item!r} is not one of {POSE_SOURCES}")
        out.append(POSE_SOURCES.index(item))
    return np.asarray(out, dtype=np.int64)


def _check_scalar(name: str, value: object, lo: float = 0.0, hi: float = np.inf) -> float:
    if isinstance(value, (bool, np.bool_)):
        raise ConfigError(f"odometry.{name}: {value!r} is not a number")
    try:
        x = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise ConfigError(f"odometry.{name}: {value!r} is not a number") from None
    if not (np.isfinite(x) and lo <= x <= hi):
        raise ConfigError(f"odometry.{name}: {value!r} must be finite and in [{lo}, {hi}]")
    return x


def _check_tuple(name: str, value: object, length: int, positive: bool) -> tuple[float, ...]:
    try:
        t = tuple(float(x) for x in value)  # type: ignore[attr-defined]
    except (TypeError, ValueError):
        raise ConfigError(f"odometry.{name}: {value!r} is not a sequence of numbers") from None
    ok = all(np.isfinite(x) and (x > 0.0 if positive else x >= 0.0) for x in t)
    if len(t) != length or not ok:
        bound = "> 0" if positive else ">= 0"
        raise ConfigError(f"odometry.{name}: {value!r} must be {length} finite values {bound}")
    return t


@dataclass(frozen=True, eq=False)
class OdometryParams:
    """Sensor-error model and EKF tuning for N robots (model: see the module docstring).

    Attributes:
        wheel_radius: (N,) nominal wheel radius [m] (> 0).
        track_width: (N,) nominal wheel separation [m] (> 0).
        pose_source: (N,) int code into :data:`POSE_SOURCES` (names are accepted and converted).
        wheel_noise_rel: white noise on each wheel speed, fraction of that wheel's speed, per sample.
        wheel_noise_abs: absolute white noise on each wheel speed [rad/s], per sample.
        radius_error_std: systematic per-wheel radius error (fraction), drawn per robot per episode.
        track_error_std: systematic track-width error (fraction), drawn per robot per episode.
        slip_std: multiplicative wheel-speed slip std at full slip intensity (fraction), per sample.
        slip_omega_ref: turn rate of full slip intensity [rad/s] (> 0).
        slip_accel_ref: linear acceleration of full slip intensity [m/s^2] (> 0).
        slip_alpha_ref: angular acceleration of full slip intensity [rad/s^2] (> 0).
        gyro_noise_std: gyro white-noise *density* [rad/s/sqrt(Hz)]; per-sample std = this / sqrt(dt).
        gyro_bias_std: initial (post-calibration) gyro bias std [rad/s].
        gyro_bias_walk: gyro bias random walk [rad/s/sqrt(s)].
        accel_noise_std: accelerometer white noise per sample [m/s^2].
        ekf_process_noise: (6,) EKF process-noise variances per second of
            (x, y, theta, v, omega, gyro_bias): Q = diag(.) * dt each step.
        ekf_initial_cov: (5,) initial EKF variances of (x, y, theta, v, omega); the bias starts
            with ``max(gyro_bias_std**2, 1e-12)``.
        ekf_use_accel: also fuse the lateral accelerometer (h = v * omega).
        ekf_wheel_var: (2,) extra variance the EKF adds to the wheel-odometry (v [m^2/s^2],
            omega [rad^2/s^2]) measurements, like robot_localization's odometry twist covariance
            (the MiR publishes 1e3 for the yaw rate, i.e. heading from the gyro alone). Filter tuning,
            not scaled by :meth:`scaled`.
    """

    wheel_radius: np.ndarray
    track_width: np.ndarray
    pose_source: np.ndarray
    wheel_noise_rel: float = 0.01
    wheel_noise_abs: float = 0.005
    radius_error_std: float = 0.002
    track_error_std: float = 0.005
    slip_std: float = 0.02
    slip_omega_ref: float = 0.5
    slip_accel_ref: float = 1.0
    slip_alpha_ref: float = 2.5
    gyro_noise_std: float = 3.0e-4
    gyro_bias_std: float = 2.0e-5
    gyro_bias_walk: float = 2.0e-7
    accel_noise_std: float = 0.02
    ekf_process_noise: tuple[float, ...] = (0.05, 0.05, 0.06, 0.025, 0.02, 1e-12)
    ekf_initial_cov: tuple[float, ...] = (1e-9, 1e-9, 1e-9, 1.0, 1.0)
    ekf_use_accel: bool = False
    ekf_wheel_var: tuple[float, ...] = (0.0, 0.0)
    _cache: dict = field(default_factory=dict, init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        arrays = {}
        for name in ("wheel_radius", "track_width"):
            value = getattr(self, name)
            try:
                a = np.array(value, dtype=np.float64).reshape(-1)
            except (TypeError, ValueError):
                raise ConfigError(f"odometry.{name}: {value!r} is not numeric") from None
            if a.size == 0 or not np.all(np.isfinite(a)) or np.any(a <= 0.0):
                raise ConfigError(f"odometry.{name}: {a.tolist()} must be one or more finite values > 0")
            arrays[name] = a
        n = arrays["wheel_radius"].size
        if arrays["track_width"].size != n:
            raise ConfigError(
                f"odometry.track_width: {arrays['track_width'].size} values, expected one per robot ({n})"
            )
        src = np.array(self.pose_source).reshape(-1)
        if src.dtype.kind in "US":
            src = pose_source_codes([str(s) for s in src])
        if src.size != n or src.dtype.kind not in "iu" or np.any((src < 0) | (src >= len(POSE_SOURCES))):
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
        for name in _NOISE_FIELDS:
            set_(self, name, _check_scalar(name, getattr(self, name), 0.0, _UPPER.get(name, np.inf)))
        for name in ("slip_omega_ref", "slip_accel_ref", "slip_alpha_ref"):
            v = _check_scalar(name, getattr(self, name))
            if v <= 0.0:
                raise ConfigError(f"odometry.{name}: {v!r} must be > 0")
            set_(self, name, v)
        set_(self, "ekf_process_noise", _check_tuple("ekf_process_noise", self.ekf_process_noise, 6, False))
        set_(self, "ekf_initial_cov", _check_tuple("ekf_initial_cov", self.ekf_initial_cov, 5, True))
        set_(self, "ekf_wheel_var", _check_tuple("ekf_wheel_var", self.ekf_wheel_var, 2, False))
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

        ``factor = 0`` gives noiseless sensors and, through the derived measurement variances, an
        exact EKF. The EKF process noise and initial covariance are filter tuning and stay unchanged.
        """
        f = _check_scalar("scaled.factor", factor)
        return replace(self, **{name: getattr(self, name) * f for name in _NOISE_FIELDS})

    def _constants(self, dt: float) -> dict:
        """Constant arrays for step length ``dt`` (cached per dt)."""
        c = self._cache.get(dt)
        if c is not None:
            return c
        r, b = self.wheel_radius, self.track_width
        n = r.size
        m2 = np.zeros((n, 3, 2))  # (wheel v, wheel omega, -wheel omega) = m2 @ (phi_left, phi_right)
        m2[:, 0, 0] = m2[:, 0, 1] = 0.5 * r
        m2[:, 1, 0] = m2[:, 2, 1] = -r / b
        m2[:, 1, 1] = m2[:, 2, 0] = r / b
        ft0 = np.eye(K_STATE)  # transposed arc Jacobian without the heading-dependent entries
        ft0[4, 2] = dt
        var_g = self.gyro_noise_std**2 / dt
        imu_map = np.zeros((6, 3))  # (v, omega, dv, domega, bias, v omega) -> (omega + bias, dv/dt, v omega)
        imu_map[1, 0] = imu_map[4, 0] = imu_map[5, 2] = 1.0
        imu_map[2, 1] = 1.0 / dt
        # (r_left, r_right) @ r_wheels = flattened m2 diag(r) m2^T; the track term adds to both wheels
        r_wheels = np.einsum("nai,nbi->niab", m2, m2).reshape(n, 2, 9)
        r_map = np.concatenate((r_wheels, r_wheels.sum(axis=1, keepdims=True)), axis=1)  # (n, 3, 9)
        q_map = np.array([[1.0, 0.0, -1.0], [0.0, 1.0, 1.0]])
        q_map[:, 2] *= self.track_error_std / np.sqrt(2.0)
        # constant part of cov(z'): encoder noise floor, gyro, the extra variances of ekf_wheel_var
        wv, ww = self.ekf_wheel_var
        r_const = np.array([[wv, 0.0, 0.0], [0.0, ww, -ww], [0.0, -ww, ww + var_g + _R_FLOOR]]).reshape(1, 9)
        r_const = r_const + (self.wheel_noise_abs**2 + _R_FLOOR) * r_wheels.sum(axis=1, keepdims=True)  # (n,1,9)
        # slip_std * slip intensity = min(|(v, omega, dv, domega, bias, v omega)| @ slip, slip_std)
        slip = np.array([0.0, 1.0 / self.slip_omega_ref, 1.0 / self.slip_accel_ref, 1.0 / self.slip_alpha_ref, 0, 0])
        slip[2:4] /= dt
        slip *= self.slip_std
        c = {
            "m2_t": np.ascontiguousarray(np.swapaxes(m2, -1, -2)),
            # scale of the 8 normals: wheel rel (x s later), wheel abs (2), bias walk, gyro, accel x, y
            "nscale": np.array(
                [1.0, 1.0, self.wheel_noise_abs, self.wheel_noise_abs, self.gyro_bias_walk * np.sqrt(dt)]
                + [np.sqrt(var_g), self.accel_noise_std, self.accel_noise_std]
            ),
            "slip": slip,
            "imu_map": imu_map,
            "q_map": q_map,
            "r_const": r_const,
            "r_map": r_map,
            "r_ay": self.accel_noise_std**2 + _R_FLOOR,
            "eye": np.eye(K_STATE),
            "gt": (self.pose_source == 0)[:, None],
            "robots": np.arange(n),
            "src_index": self.pose_source.copy(),
            "uniform": int(self.pose_source[0]) if np.all(self.pose_source == self.pose_source[0]) else -1,
            "any_gt": bool(np.any(self.pose_source == 0)),
            "q_diag": np.asarray(self.ekf_process_noise) * dt,
            "ft0_flat": ft0.reshape(36),
            "perp": np.array([[-1.0, 1.0], [-0.5 * dt, 0.5 * dt]]),
        }
        # all robots share r and b: the per-robot constant matrices collapse to one 2-D matrix, so
        # their products run as one BLAS call on the flat (B*N, .) arrays
        c["same_geom"] = bool(np.all(r == r[0]) and np.all(b == b[0]))
        c["m2_t0"] = np.ascontiguousarray(c["m2_t"][0])
        c["r_map0"] = np.ascontiguousarray(r_map[0])
        c["r_const0"] = np.ascontiguousarray(r_const[0])
        if len(self._cache) > 8:
            self._cache.clear()
        self._cache[dt] = c
        return c


@dataclass(frozen=True, eq=False)
class EstimatorState:
    """Estimator state of B worlds x N robots; every field has leading dims (B, N).

    Attributes:
        odom_pose: (B, N, 3) pure wheel-odometry pose (x, y, theta) [m, m, rad].
        ekf_mean: (B, N, 6) EKF mean, order :data:`EKF_STATE` [m, m, rad, m/s, rad/s, rad/s].
        ekf_cov: (B, N, 6, 6) its covariance (the prior of the next step).
        gyro_bias: (B, N) true (hidden) gyro bias [rad/s].
        wheel_scale: (B, N, 2) true / nominal radius of the left and right wheel.
        track_scale: (B, N) true / nominal track width.
        estimate: (B, N, 3) the pose each robot believes (per ``pose_source``) [m, m, rad].
        velocity_estimate: (B, N, 2) measured (v, omega) reported to the robot [m/s, rad/s]:
            wheel odometry, or the truth for the ``ground_truth`` source.
        imu: (B, N, 3) last gyro omega [rad/s], accel x, accel y [m/s^2] (body frame).
        wheel_map: (B, N, 2, 2) derived from wheel_scale/track_scale at init: true wheel speeds
            (left, right) [rad/s] = ``(v, omega) @ wheel_map``.

    Treat the arrays as read-only: fields may share memory (``estimate`` can be a view of
    ``odom_pose``). Merge states with :meth:`select` or ``np.where``, never in place.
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
        """Per-world merge: worlds where ``mask`` (B,) is True come from ``other``, the rest from self."""
        mask = np.asarray(mask, dtype=bool)
        out = {}
        for f in fields(self):
            a = getattr(self, f.name)
            out[f.name] = np.where(mask.reshape(mask.shape + (1,) * (a.ndim - 1)), getattr(other, f.name), a)
        return EstimatorState(**out)


def _wheel_map(params: OdometryParams, wheel_scale: np.ndarray, track_scale: np.ndarray) -> np.ndarray:
    """(B,N,2,2) matrix M with true wheel speeds (left, right) = (v, omega) @ M."""
    radius = params.wheel_radius[:, None] * wheel_scale  # (B,N,2) true radii
    half_track = 0.5 * params.track_width * track_scale  # (B,N) true half track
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
        rng: source of the B * N * 4 standard normals drawn here (one call).

    Returns:
        The initial :class:`EstimatorState` (robots at rest, exact start pose).
    """
    pose = np.array(true_pose, dtype=np.float64)
    n = params.n_robots
    if pose.ndim != 3 or pose.shape[1:] != (n, 3):
        raise ConfigError(f"init_estimator.true_pose: shape {pose.shape}, expected (B, {n}, 3)")
    if not np.all(np.isfinite(pose)):
        raise ConfigError("init_estimator.true_pose: contains NaN or inf, expected finite poses")
    b = pose.shape[0]
    noise = rng.standard_normal((b, n, N_NOISE_INIT))
    wheel_scale = np.clip(1.0 + params.radius_error_std * noise[..., 0:2], 0.5, 1.5)
    track_scale = np.clip(1.0 + params.track_error_std * noise[..., 2], 0.5, 1.5)
    gyro_bias = params.gyro_bias_std * noise[..., 3]
    mean = np.zeros((b, n, K_STATE))
    mean[..., :3] = pose
    p0 = np.diag(np.array(params.ekf_initial_cov + (max(params.gyro_bias_std**2, _P_FLOOR),)))
    return EstimatorState(
        odom_pose=pose.copy(),
        ekf_mean=mean,
        ekf_cov=np.broadcast_to(p0, (b, n, K_STATE, K_STATE)).copy(),
        gyro_bias=gyro_bias,
        wheel_scale=wheel_scale,
        track_scale=track_scale,
        estimate=pose.copy(),
        velocity_estimate=np.zeros((b, n, 2)),
        imu=np.zeros((b, n, 3)),
        wheel_map=_wheel_map(params, wheel_scale, track_scale),
    )


def _accel_update(
    x: np.ndarray, p: np.ndarray, gain_t: np.ndarray, rp: np.ndarray, accel_y: np.ndarray, c: dict
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Second, scalar update with the lateral accelerometer, h(x) = v * omega (flat (M, .) arrays).

    Applies the Joseph form of the first update to ``p`` now, so that the accelerometer update sees
    its posterior, and returns a zero gain for the caller's combined Joseph/propagation step.
    """
    eye = c["eye"]
    a = np.broadcast_to(eye, p.shape).copy()
    a[:, :, 3:] -= np.swapaxes(gain_t, -1, -2)
    p = a @ p @ np.swapaxes(a, -1, -2) + np.swapaxes(gain_t, -1, -2) @ rp @ gain_t
    hv = np.zeros(x.shape)
    hv[:, 3:5] = x[:, 4:2:-1]  # dh/dv = omega, dh/domega = v
    ph = (p @ hv[:, :, None])[:, :, 0]
    var = c["r_ay"] + p[:, 3, 3] * p[:, 4, 4] + p[:, 3, 4] ** 2  # + second-order term of v * omega
    kk = ph / ((hv * ph).sum(-1) + var)[:, None]
    x = x + kk * (accel_y - x[:, 3] * x[:, 4])[:, None]
    a = eye - kk[:, :, None] * hv[:, None, :]
    p = a @ p @ np.swapaxes(a, -1, -2) + var[:, None, None] * (kk[:, :, None] * kk[:, None, :])
    return x, p, np.zeros(gain_t.shape), rp


def _per_robot(a: np.ndarray, mat: np.ndarray, mat0: np.ndarray, same: bool, n: int) -> np.ndarray:
    """Flat (M, k) rows times per-robot (n, k, l) constant matrices -> (M, l); M = B * n.

    With ``same`` (all robots share the matrix ``mat0``) this is a single 2-D BLAS product.
    """
    if same:
        return a @ mat0
    m, k = a.shape
    return (a.reshape(m // n, n, 1, k) @ mat).reshape(m, mat.shape[-1])


# flat (row-major) indices into a 6x6 matrix: the (v, omega, bias) block; the heading-dependent
# entries of the transposed arc Jacobian (F^T[2, 0:2], F^T[4, 0:2], F^T[3, 0:2])
_BB_FLAT = np.array([21, 22, 23, 27, 28, 29, 33, 34, 35])
_FT_FLAT = np.array([12, 13, 24, 25, 18, 19])


def step_estimator(
    params: OdometryParams,
    state: EstimatorState,
    true_velocity: np.ndarray,
    prev_true_velocity: np.ndarray,
    true_pose: np.ndarray,
    dt: float,
    rng: np.random.Generator,
) -> EstimatorState:
    """Advance every robot's sensors, odometry and EKF by one step (model: module docstring).

    Args:
        params: error model of the N robots.
        state: estimator state before the step.
        true_velocity: (B, N, 2) (v [m/s], omega [rad/s]) executed during the step (constant over it).
        prev_true_velocity: (B, N, 2) the one executed the step before (for the accelerometer).
        true_pose: (B, N, 3) true pose after the step (used by the ``ground_truth`` source).
        dt: step length [s] (> 0).
        rng: source of exactly B * N * 8 standard normals per call (one call).

    Returns:
        The new :class:`EstimatorState`.
    """
    if not dt > 0.0:
        raise ConfigError(f"step_estimator.dt: {dt!r} must be > 0")
    u = true_velocity
    if u.shape != state.velocity_estimate.shape:
        raise ConfigError(f"step_estimator.true_velocity: shape {u.shape}, expected {state.velocity_estimate.shape}")
    c = params._constants(dt)
    shape = u.shape[:-1]  # (B, N)
    n = shape[-1]
    m = u.size // 2  # B * N; everything below runs on flat (B*N, .) arrays (fewer, faster loops)
    big = m > _BIG_BATCH
    same = c["same_geom"]
    sn = rng.standard_normal(shape + (N_NOISE_STEP,)).reshape(m, N_NOISE_STEP) * c["nscale"]
    uf = u.reshape(m, 2)

    # --- encoders: true wheel speeds, slip + noise
    bias = state.gyro_bias.reshape(m) + sn[:, 4]
    vw = uf[:, 0:1] * uf[:, 1:2]
    dv = uf - prev_true_velocity.reshape(m, 2)
    ud = np.concatenate((uf, dv, bias[:, None], vw), axis=1)  # v, w, dv, dw, bias, v w
    kappa = np.minimum(np.abs(ud) @ c["slip"], params.slip_std)  # slip_std * slip intensity
    s2 = kappa * kappa + params.wheel_noise_rel**2  # relative wheel-speed variance this step
    wm = state.wheel_map.reshape(m, 2, 2)
    phi = np.einsum("mi,mij->mj", uf, wm) if big else (uf[:, None, :] @ wm)[:, 0, :]
    phi *= 1.0 + np.sqrt(s2)[:, None] * sn[:, 0:2]
    phi += sn[:, 2:4]

    # --- IMU: (omega + bias, dv/dt, v omega) + noise
    imu = ud @ c["imu_map"] + sn[:, 5:8]

    # --- EKF update. The measurements (phi_left, phi_right, gyro) with independent noise are mapped
    # to z' = (wheel v, wheel omega, gyro - wheel omega), so that H = [e_v, e_omega, e_bias] and the
    # innovation covariance S stays well conditioned when the noise is tiny; R' = cov(z').
    x = state.ekf_mean.reshape(m, K_STATE)
    p = state.ekf_cov.reshape(m, K_STATE, K_STATE)
    zp = _per_robot(phi, c["m2_t"], c["m2_t0"], same, n)
    zp[:, 2] += imu[:, 0]
    y = zp - x[:, 3:]
    # R' = M diag(r_left, r_right, r_gyro) M^T; wheel variance r_i = (s^2 + radius_error_std^2) phi_i^2
    # + (track_error_std (phi_r - phi_l))^2 / 2 + wheel_noise_abs^2 (white noise, slip, stand-ins for the
    # systematic radius and track errors); q = (phi_l^2, phi_r^2, (track_error_std (phi_r - phi_l))^2 / 2)
    q = phi @ c["q_map"]
    q *= q
    q[:, 0:2] *= (s2 + params.radius_error_std**2)[:, None]
    rpf = _per_robot(q, c["r_map"], c["r_map0"], same, n)
    if same:
        rpf += c["r_const0"]
    else:
        rpf.reshape(m // n, n, 9)[...] += c["r_const"].reshape(n, 9)
    if big:  # closed-form inverse of the symmetric S = P_bb + R' on (M,) columns
        pf = p.reshape(m, K_STATE * K_STATE)
        s00, s01, s02, s11, s12, s22 = (pf[:, _BB_FLAT[i]] + rpf[:, i] for i in (0, 1, 2, 4, 5, 8))
        a00 = s11 * s22 - s12 * s12
        a01 = s02 * s12 - s01 * s22
        a02 = s01 * s12 - s02 * s11
        rdet = 1.0 / (s00 * a00 + s01 * a01 + s02 * a02)
        adj = np.empty((m, 9))
        for k, a in enumerate((a00, a01, a02, a01, s00 * s22 - s02 * s02, s01 * s02 - s00 * s12)):
            np.multiply(a, rdet, out=adj[:, k])
        adj[:, 6] = adj[:, 2]
        adj[:, 7] = adj[:, 5]
        np.multiply(s00 * s11 - s01 * s01, rdet, out=adj[:, 8])
    else:
        sf = (p[:, 3:, 3:] + rpf.reshape(m, 3, 3)).reshape(m, 9)  # S = P_bb + R' (flattened 3x3)
        t = sf[:, _ADJ_INDEX]
        t = t[:, 0:2, :] * t[:, 2:4, :]
        adj = t[:, 0, :] - t[:, 1, :]  # adjugate of S
        det = sf[:, None, 0:3] @ adj[:, 0::3, None]  # (m,1,1)
    gain_t = adj.reshape(m, 3, 3) @ p[:, 3:, :]  # K^T (m,3,6); S^-1 = adj / det
    if not big:
        gain_t /= det
    x = x + (np.einsum("mi,mij->mj", y, gain_t) if big else (y[:, None, :] @ gain_t)[:, 0, :])
    rp = rpf.reshape(m, 3, 3)
    if params.ekf_use_accel:
        x, p, gain_t, rp = _accel_update(x, p, gain_t, rp, imu[:, 2], c)

    # --- odometry and EKF pose along their arcs, as (2, M) arrays: row 0 odometry, row 1 EKF
    arcs = np.concatenate((state.odom_pose.reshape(m, 3), zp[:, 0:2], x[:, 0:5]), axis=1).T.reshape(2, 5, m)
    half = arcs[:, 4] * (0.5 * dt)
    ha = np.abs(half) + 1e-300
    dtch = np.sin(ha) / ha * dt  # dt * sin(h) / h
    dist = arcs[:, 3] * dtch
    mid = arcs[:, 2] + half
    cos_m, sin_m = np.cos(mid), np.sin(mid)
    new2 = np.empty((2, m, 3))  # new poses
    nx, ny, nth = new2[..., 0], new2[..., 1], new2[..., 2]
    np.multiply(dist, cos_m, out=nx)  # dx
    np.multiply(dist, sin_m, out=ny)  # dy

    # --- EKF covariance: Joseph form and propagation in one, P <- G P G^T + (F K) R' (F K)^T + Q with
    # G = F (I - K H); F is the arc Jacobian at the updated mean (built transposed, all contiguous).
    # [G^T; (F K)^T] is built in one (M, 9, 6) buffer: P_new = [G, F K] [P G^T; R' (F K)^T]
    lt = np.empty((m, 9, K_STATE))
    ltf = lt.reshape(m, 9 * K_STATE)
    ltf[:, :36] = c["ft0_flat"]
    # F^T[2, 0:2], F^T[4, 0:2] = (1, dt/2) d (-sin, cos); F^T[3, 0:2] = dt chord (cos, sin) of the EKF arc
    if big:  # (M,) columns: no loops over tiny inner dimensions
        np.negative(ny[1], out=ltf[:, 12])
        ltf[:, 13] = nx[1]
        np.multiply(ny[1], -0.5 * dt, out=ltf[:, 24])
        np.multiply(nx[1], 0.5 * dt, out=ltf[:, 25])
    else:  # (dy, dx) of the EKF arc times [[-1, 1], [-dt/2, dt/2]]
        np.multiply(new2[1, :, None, 1::-1], c["perp"], out=lt[:, 2:5:2, 0:2])
    np.multiply(cos_m[1], dtch[1], out=ltf[:, 18])
    np.multiply(sin_m[1], dtch[1], out=ltf[:, 19])

    nx += arcs[:, 0]
    ny += arcs[:, 1]
    mid += half
    mid += np.pi
    np.remainder(mid, _TWO_PI, out=mid)
    np.subtract(mid, np.pi, out=nth)
    xn = np.concatenate((new2[1], x[:, 3:]), axis=1)
    new2.flags.writeable = False  # odom_pose and estimate may be views of it

    g_t = lt[:, :6]
    fk_t = lt[:, 6:]
    np.matmul(gain_t, g_t, out=fk_t)  # (F K)^T
    g_t[:, 3:, :] -= fk_t
    nn = np.empty((m, 9, K_STATE))
    np.matmul(p, g_t, out=nn[:, :6])
    np.matmul(rp, fk_t, out=nn[:, 6:])
    raw = np.swapaxes(lt, -1, -2) @ nn
    w = raw + np.swapaxes(raw, -1, -2)  # exactly symmetric
    w *= 0.5
    wf = w.reshape(m, K_STATE * K_STATE)
    if big:
        for k in range(K_STATE):
            wf[:, 7 * k] += c["q_diag"][k]
    else:
        wf[:, ::7] += c["q_diag"]
    p_sym = w.reshape(state.ekf_cov.shape)

    odom = new2[0].reshape(shape + (3,))
    uniform = c["uniform"]
    if uniform == 0:
        estimate = true_pose.copy()
    elif uniform == 1:
        estimate = odom
    elif uniform == 2:
        estimate = new2[1].reshape(shape + (3,))
    else:
        both = np.swapaxes(new2, 0, 1).reshape(shape + (2, 3))
        estimate = np.concatenate((true_pose[..., None, :], both), axis=-2)[:, c["robots"], c["src_index"]]
    vel_est = zp[:, 0:2].reshape(shape + (2,))
    return EstimatorState(
        odom_pose=odom,
        ekf_mean=xn.reshape(shape + (K_STATE,)),
        ekf_cov=p_sym,
        gyro_bias=bias.reshape(shape),
        wheel_scale=state.wheel_scale,
        track_scale=state.track_scale,
        estimate=estimate,
        velocity_estimate=np.where(c["gt"], u, vel_est) if c["any_gt"] else vel_est,
        imu=imu.reshape(shape + (3,)),
        wheel_map=state.wheel_map,
    )
