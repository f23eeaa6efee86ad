"""Sonar ring model (Pioneer-style Polaroid transducers), batched over B worlds x N robots.

Each transducer is a cone of full width ``cone_width`` sampled by ``n_rays`` rays (the first and
last on the cone edges, as in Stage's ``ranger``); its reading is the nearest hit over those rays
from the transducer's world position (the min-over-rays rule of the hector / Gazebo range
plugins). No echo within ``range_max`` reads ``range_max``; echoes closer than ``range_min`` read
``range_min`` (MobileSim clamps the same way).

Noise (on echoes only, never on a ``range_max`` reading; r is the noise-free hit distance), then
clipping to [range_min, range_max]:
    * ``"proportional"``: sigma = max(sigma_min, sigma_rel * r) (about +-1 % of reading);
    * ``"cubic"``: sigma^2 = cubic_coeff * r^3 (the MIT 6.01 soar empirical model, c = 0.0017 m^-1);
    * ``"none"``.

Specular dropout: when the nearest hit's incidence angle (from the surface normal) exceeds
``dropout_critical_angle``, the echo is lost with ``dropout_probability`` and ``range_max`` is
reported (MobileSim's "throwaway" emulation, driven here by the true incidence angle).

Firing: ``"all"`` fires every valid transducer every step; ``"sequential"`` multiplexes one
transducer at a time per robot, ``fire_interval`` each (Pioneer ARCOS default 40 ms), cycling in
index order; transducers that did not fire keep their previous reading. Step 0 is a full scan.

Randomness: every call of :func:`sense` draws exactly ``standard_normal((B, N, S))`` then
``random((B, N, S))`` from the given generator, whatever the configuration and the data.

Implementation: :func:`sense` is one call of the compiled kernel
:func:`formation_env.kernels.rays.sense_kernel` (transducer poses, cone casting, noise, dropout,
firing schedule and padding, for every batch size); the packed per-configuration arrays are cached
on :class:`SonarParams` and the packed obstacles on the Scene.

Precision: ``precision="auto"`` (the default) and ``"float64"`` cast in float64; ``"float32"``
makes the kernel run its intersection arithmetic in float32 (readings differ by ~1e-6 m). float32
was measured slower than float64 in the compiled kernel (fujimori2018_large_obstacle, B = 4096,
one core), so "auto" no longer switches to it. Results never depend on the thread count.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from formation_env.errors import ConfigError
from formation_env.geometry import Scene, _check_boxes, cast_ray_reference
from formation_env.kernels import checks
from formation_env.kernels import rays as _rays

__all__ = ["SonarParams", "SonarReading", "fired_mask", "ray_offsets", "sense", "sense_checked", "sense_reference_loop"]

_NOISE_MODELS = ("none", "proportional", "cubic")
_FIRING_MODES = ("all", "sequential")
_PRECISIONS = ("auto", "float32", "float64")
_SCHEDULE_EPS = 1e-6  # firing instants within this fraction of fire_interval of a step boundary belong to it


def _err(field: str, value: object, constraint: str) -> ConfigError:
    return ConfigError(f"SonarParams.{field}={value!r}: {constraint}")


def _finite_scalar(name: str, value: object, low: float | None = None, high: float | None = None,
                   low_open: bool = False, high_open: bool = False) -> float:
    try:
        x = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError) as exc:
        raise _err(name, value, "must be a real number") from exc
    if not np.isfinite(x):
        raise _err(name, value, "must be finite")
    if low is not None and (x < low or (low_open and x == low)):
        raise _err(name, value, f"must be {'>' if low_open else '>='} {low:g}")
    if high is not None and (x > high or (high_open and x == high)):
        raise _err(name, value, f"must be {'<' if high_open else '<='} {high:g}")
    return x


@dataclass(frozen=True, eq=False)
class SonarParams:
    """Sonar configuration of the N robots (padded to S transducers each).

    Attributes:
        mount_xy: (N, S, 2) transducer positions in the body frame [m] (relative to the pose point).
        mount_angle: (N, S) mounting angles [rad], CCW from forward.
        valid: (N, S) bool; robots with fewer transducers are padded (Pioneer-1 has 7, Pioneer-2 8).
        range_min: (N,) minimum reported range [m] (scalar broadcast), >= 0.
        range_max: (N,) maximum range [m] (scalar broadcast), > range_min.
        cone_width: full beam width [rad], in [0, pi).
        n_rays: rays sampled across the cone (1 = boresight only), 1..64.
        noise_model: "none" | "proportional" | "cubic".
        sigma_min: [m] floor of the proportional model.
        sigma_rel: [-] slope of the proportional model.
        cubic_coeff: [m^-1] c of the cubic model sigma^2 = c r^3.
        dropout_probability: probability of reporting range_max when the incidence is steep.
        dropout_critical_angle: [rad] incidence angle from the normal beyond which dropout may happen.
        firing_mode: "all" | "sequential".
        fire_interval: [s] per transducer in sequential mode.
        precision: ray-casting precision, "auto" (= "float64", see the module doc), "float32", "float64".
    """

    mount_xy: np.ndarray
    mount_angle: np.ndarray
    valid: np.ndarray
    range_min: np.ndarray
    range_max: np.ndarray
    cone_width: float = np.deg2rad(30.0)
    n_rays: int = 5
    noise_model: str = "proportional"
    sigma_min: float = 0.01
    sigma_rel: float = 0.01
    cubic_coeff: float = 0.0017
    dropout_probability: float = 0.0
    dropout_critical_angle: float = np.deg2rad(20.0)
    firing_mode: str = "all"
    fire_interval: float = 0.04
    precision: str = "auto"

    def __post_init__(self) -> None:
        try:
            xy = np.array(self.mount_xy, dtype=np.float64)
            ang = np.array(self.mount_angle, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise _err("mount_xy/mount_angle", (self.mount_xy, self.mount_angle), "must be numeric arrays") from exc
        if xy.ndim != 3 or xy.shape[-1] != 2 or xy.shape[0] < 1 or xy.shape[1] < 1:
            raise _err("mount_xy", f"array of shape {xy.shape}", "must have shape (N, S, 2) with N, S >= 1")
        n, s = xy.shape[:2]
        if not np.all(np.isfinite(xy)):
            raise _err("mount_xy", xy.tolist(), "must be finite")
        if ang.shape != (n, s):
            raise _err("mount_angle", f"array of shape {ang.shape}", f"must have shape {(n, s)} like mount_xy")
        if not np.all(np.isfinite(ang)):
            raise _err("mount_angle", ang.tolist(), "must be finite")
        valid = np.array(self.valid)
        if valid.shape != (n, s):
            raise _err("valid", f"array of shape {valid.shape}", f"must have shape {(n, s)}")
        if valid.dtype != bool:
            if not np.all((valid == 0) | (valid == 1)):
                raise _err("valid", valid.tolist(), "must be boolean")
            valid = valid.astype(bool)
        rng: dict[str, np.ndarray] = {}
        for name in ("range_min", "range_max"):
            raw = getattr(self, name)
            try:
                arr = np.array(np.broadcast_to(np.asarray(raw, dtype=np.float64), (n,)))
            except (TypeError, ValueError) as exc:
                raise _err(name, raw, f"must be a scalar or an array of shape ({n},)") from exc
            if not np.all(np.isfinite(arr)):
                raise _err(name, raw, "must be finite")
            rng[name] = arr
        if np.any(rng["range_min"] < 0):
            raise _err("range_min", self.range_min, "must be >= 0")
        if np.any(rng["range_max"] <= rng["range_min"]):
            raise _err("range_max", self.range_max, f"must be > range_min ({self.range_min})")
        cone = _finite_scalar("cone_width", self.cone_width, 0.0, np.pi, high_open=True)
        if isinstance(self.n_rays, bool) or int(self.n_rays) != self.n_rays or not 1 <= int(self.n_rays) <= 64:
            raise _err("n_rays", self.n_rays, "must be an integer in [1, 64]")
        if self.noise_model not in _NOISE_MODELS:
            raise _err("noise_model", self.noise_model, f"must be one of {_NOISE_MODELS}")
        sig_min = _finite_scalar("sigma_min", self.sigma_min, 0.0)
        sig_rel = _finite_scalar("sigma_rel", self.sigma_rel, 0.0)
        cubic = _finite_scalar("cubic_coeff", self.cubic_coeff, 0.0)
        p_drop = _finite_scalar("dropout_probability", self.dropout_probability, 0.0, 1.0)
        crit = _finite_scalar("dropout_critical_angle", self.dropout_critical_angle, 0.0, np.pi / 2)
        if self.firing_mode not in _FIRING_MODES:
            raise _err("firing_mode", self.firing_mode, f"must be one of {_FIRING_MODES}")
        interval = _finite_scalar("fire_interval", self.fire_interval, 0.0, low_open=True)
        if self.precision not in _PRECISIONS:
            raise _err("precision", self.precision, f"must be one of {_PRECISIONS}")
        for name, val in (("mount_xy", xy), ("mount_angle", ang), ("valid", valid), ("range_min", rng["range_min"]),
                          ("range_max", rng["range_max"])):
            val.setflags(write=False)
            object.__setattr__(self, name, val)
        for name, val in (("cone_width", cone), ("sigma_min", sig_min), ("sigma_rel", sig_rel),
                          ("cubic_coeff", cubic), ("dropout_probability", p_drop),
                          ("dropout_critical_angle", crit), ("fire_interval", interval)):
            object.__setattr__(self, name, val)
        object.__setattr__(self, "n_rays", int(self.n_rays))

    @property
    def n_robots(self) -> int:
        """N."""
        return int(self.mount_xy.shape[0])

    @property
    def n_sensors(self) -> int:
        """S (padded transducer count)."""
        return int(self.mount_xy.shape[1])

    @cached_property
    def _derived(self) -> dict[str, np.ndarray]:
        """Firing-schedule data: rank of each transducer among its robot's valid ones, and their count."""
        return {
            "rank": np.cumsum(self.valid, axis=1) - 1,
            "count": np.maximum(self.valid.sum(axis=1), 1)[None, :, None],
        }

    @cached_property
    def _kernel_args(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Packed arrays of :func:`formation_env.kernels.rays.sense_kernel`: (sensor, ray_rot, consts).

        sensor (N, S, 9): mount x, y [m], cos, sin of the mounting angle, range_min, range_max [m],
        valid, firing rank, valid count; ray_rot (Rr, 2): cos, sin of the cone's ray offsets;
        consts (8,): noise model code, sigma_min, sigma_rel, cubic_coeff, dropout_probability,
        cos(dropout_critical_angle), firing mode (1 = sequential), schedule tolerance.
        """
        n, s = self.valid.shape
        d = self._derived
        sensor = np.empty((n, s, 9))
        sensor[..., :2] = self.mount_xy
        sensor[..., 2] = np.cos(self.mount_angle)
        sensor[..., 3] = np.sin(self.mount_angle)
        sensor[..., 4] = self.range_min[:, None]
        sensor[..., 5] = self.range_max[:, None]
        sensor[..., 6] = self.valid
        sensor[..., 7] = d["rank"]
        sensor[..., 8] = d["count"][0]
        off = ray_offsets(self)
        ray_rot = np.stack([np.cos(off), np.sin(off)], axis=-1)
        model = {"none": _rays.NOISE_NONE, "proportional": _rays.NOISE_PROPORTIONAL, "cubic": _rays.NOISE_CUBIC}
        consts = np.array([model[self.noise_model], self.sigma_min, self.sigma_rel, self.cubic_coeff,
                           self.dropout_probability, np.cos(self.dropout_critical_angle),
                           float(self.firing_mode == "sequential"), _SCHEDULE_EPS])
        if self.precision == "float32":
            ray_rot = ray_rot.astype(np.float32)
        return sensor, ray_rot, consts  # writable: numba's dispatcher types read-only arrays on a slower path


@dataclass(frozen=True, eq=False)
class SonarReading:
    """One sonar update of B worlds x N robots x S transducers.

    Attributes:
        ranges: (B, N, S) latest reading [m] in [range_min, range_max]; transducers that did not
            fire keep ``previous``; padded transducers read range_max.
        fired: (B, N, S) bool; False for padded transducers.
        true_ranges: (B, N, S) noise-free cone reading this step (min over rays, no dropout,
            clipped to [range_min, range_max]; range_max for padded transducers).
    """

    ranges: np.ndarray
    fired: np.ndarray
    true_ranges: np.ndarray


def ray_offsets(params: SonarParams) -> np.ndarray:
    """(n_rays,) angle offsets [rad] of the rays within the cone; first/last on the cone edges."""
    if params.n_rays == 1:
        return np.zeros(1)
    half = 0.5 * params.cone_width
    return np.linspace(-half, half, params.n_rays)


def _check_steps(step_index: np.ndarray, dt: float) -> np.ndarray:
    """(B,) int64 C-contiguous step indices (no copy when they already are); checks dt too."""
    steps = np.asarray(step_index)
    if steps.ndim != 1 or steps.dtype.kind not in "iu":
        raise ConfigError(f"step_index={step_index!r}: must be a (B,) integer array")
    if steps.dtype != np.int64 or not steps.flags.c_contiguous:
        steps = np.ascontiguousarray(steps, dtype=np.int64)
    if checks.min_int(steps) < 0:
        raise ConfigError(f"step_index={step_index!r}: must be >= 0")
    try:
        ok = dt > 0 and math.isfinite(dt)
    except (TypeError, ValueError):
        ok = False
    if not ok:
        raise ConfigError(f"dt={dt!r}: must be finite and > 0")
    return steps


def fired_mask(params: SonarParams, step_index: np.ndarray, dt: float) -> np.ndarray:
    """Which transducers deliver a new reading at each world's current step.

    Args:
        params: sonar configuration.
        step_index: (B,) int, the step being sensed (0 = the reading at reset).
        dt: control period [s].

    Returns:
        (B, N, S) bool. Step 0: every valid transducer fires (initial full scan). Sequential mode:
        each robot fires its valid transducers in index order, one per ``fire_interval``, cycling;
        the j-th firing instant is j * fire_interval (j = 1, 2, ...), and a transducer fires at
        step k if one of its instants lies in ((k-1) dt, k dt]. Padded transducers never fire.
    """
    steps = _check_steps(step_index, dt)
    if params.firing_mode == "all":
        return params.valid[None].repeat(steps.shape[0], axis=0)
    d = params._derived
    ratio = dt / params.fire_interval
    n_prev = np.floor(np.maximum(steps - 1, 0) * ratio + _SCHEDULE_EPS).astype(np.int64)
    n_now = np.floor(steps * ratio + _SCHEDULE_EPS).astype(np.int64)
    fired = ((d["rank"][None] - n_prev[:, None, None]) % d["count"]) < (n_now - n_prev)[:, None, None]
    fired |= (steps == 0)[:, None, None]
    return fired & params.valid


def _check_inputs(params: SonarParams, poses: np.ndarray, boxes: np.ndarray, scene: Scene,
                  previous: np.ndarray | None) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """poses (B, N, 3), boxes (B, N, 5) and previous (B, N, S) as float64 C-contiguous arrays (no copies
    when they already are), checked against params and the scene."""
    poses = np.ascontiguousarray(poses, dtype=np.float64)
    n, s = params.valid.shape
    if poses.ndim != 3 or poses.shape[1] != n or poses.shape[2] != 3:
        raise ConfigError(f"poses: array of shape {poses.shape}: must have shape (B, {n}, 3)")
    b = poses.shape[0]
    if scene.batch != b:
        raise ConfigError(f"scene.batch={scene.batch}: must equal the poses' batch size {b}")
    boxes = _check_boxes(boxes, b, n)
    if previous is not None:
        if np.shape(previous) != (b, n, s):
            raise ConfigError(f"previous: array of shape {np.shape(previous)}: must have shape {(b, n, s)}")
        previous = np.ascontiguousarray(previous, dtype=np.float64)
    return poses, boxes, previous


def sense(params: SonarParams, poses: np.ndarray, boxes: np.ndarray, scene: Scene, step_index: np.ndarray,
          dt: float, rng: np.random.Generator, previous: np.ndarray | None) -> SonarReading:
    """Simulate one sonar update of every robot in every world (one compiled kernel call).

    Args:
        params: sonar configuration of the N robots.
        poses: (B, N, 3) true poses x [m], y [m], theta [rad] of the robots' reference points.
        boxes: (B, N, 5) robot bodies (:func:`formation_env.geometry.body_boxes`); every other
            robot is seen, the robot itself never.
        scene: static obstacles (including the arena walls).
        step_index: (B,) int step being sensed (0 = reset: full scan).
        dt: control period [s] (used by the sequential firing schedule).
        rng: the only source of randomness; draws standard_normal((B,N,S)) then random((B,N,S)).
        previous: (B, N, S) last ranges [m], kept by transducers that do not fire; None means no
            earlier reading (those transducers report range_max).

    Returns:
        :class:`SonarReading`; ``fired`` equals :func:`fired_mask`.
    """
    poses, boxes, previous = _check_inputs(params, poses, boxes, scene, previous)
    steps = np.asarray(step_index)
    if (steps.ndim != 1 or steps.dtype != np.int64 or not steps.flags.c_contiguous
            or not (isinstance(dt, float) and dt > 0 and math.isfinite(dt))):
        steps = _check_steps(steps, dt)  # else the kernel checks that the int64 steps are >= 0
    if steps.shape[0] != poses.shape[0]:
        raise ConfigError(f"step_index: shape {np.shape(step_index)}: must have shape ({poses.shape[0]},)")
    ranges, fired, true_ranges = sense_checked(params, poses, boxes, scene, steps, float(dt), rng, previous)
    return SonarReading(ranges, fired, true_ranges)


def sense_checked(params: SonarParams, poses: np.ndarray, boxes: np.ndarray, scene: Scene, step_index: np.ndarray,
                  dt: float, rng: np.random.Generator,
                  previous: np.ndarray | None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`sense` for arguments that are already known to be valid (the core's hot path).

    The caller guarantees what :func:`sense` checks: float64 C-contiguous ``poses`` (B, N, 3),
    ``boxes`` (B, N, 5) and ``previous`` (B, N, S) or None, int64 C-contiguous ``step_index`` (B,),
    ``scene.batch == B`` and a finite ``dt > 0`` [s]. Same draws and results as :func:`sense`;
    returns (ranges, fired, true_ranges) instead of a :class:`SonarReading`.
    """
    b = poses.shape[0]
    n, s = params.valid.shape
    z = rng.standard_normal((b, n, s))
    u = rng.random((b, n, s))
    ranges = np.empty((b, n, s))
    fired = np.empty((b, n, s), dtype=bool)
    true_ranges = np.empty((b, n, s))
    sensor, ray_rot, consts = params._kernel_args
    if params.precision == "float32":
        low = _rays.sense_kernel(poses.astype(np.float32), boxes.astype(np.float32), *scene._rays32, ray_rot,
                                 sensor, consts, step_index, dt / params.fire_interval, z, u, previous, ranges, fired,
                                 true_ranges)
    else:
        low = _rays.sense_kernel(poses, boxes, *scene._rays64, ray_rot, sensor, consts, step_index,
                                 dt / params.fire_interval, z, u, previous, ranges, fired, true_ranges)
    if low < 0:
        raise ConfigError(f"step_index={step_index!r}: must be >= 0")
    return ranges, fired, true_ranges


def _fires_reference(valid_row: np.ndarray, step: int, dt: float, interval: float) -> list[bool]:
    """Plain-loop firing schedule of one robot (independent of :func:`fired_mask`)."""
    order = [j for j, v in enumerate(valid_row) if v]
    out = [False] * len(valid_row)
    if step == 0:
        return [bool(v) for v in valid_row]
    if not order:
        return out
    lo, hi = (step - 1) * dt, step * dt
    i = 1
    while True:
        instant = i * interval
        if instant > hi + _SCHEDULE_EPS * interval:
            break
        if instant > lo + _SCHEDULE_EPS * interval:
            out[order[(i - 1) % len(order)]] = True
        i += 1
    return out


def sense_reference_loop(params: SonarParams, poses: np.ndarray, boxes: np.ndarray, scene: Scene,
                         step_index: np.ndarray, dt: float, rng: np.random.Generator,
                         previous: np.ndarray | None) -> SonarReading:
    """Plain-Python reference of :func:`sense` (same semantics and the same random draws).

    Loops over worlds, robots, transducers, rays and shapes using
    :func:`formation_env.geometry.cast_ray_reference`. Slow; for tests only.
    """
    poses, boxes, previous = _check_inputs(params, poses, boxes, scene, previous)
    steps = _check_steps(step_index, dt)
    b_count, n_count, s_count = poses.shape[0], params.n_robots, params.n_sensors
    shape = (b_count, n_count, s_count)
    z = rng.standard_normal(shape)
    u = rng.random(shape)
    offsets = ray_offsets(params)
    ranges = np.empty(shape)
    true_ranges = np.empty(shape)
    fired = np.zeros(shape, dtype=bool)
    cos_crit = np.cos(params.dropout_critical_angle)
    for b in range(b_count):
        for n in range(n_count):
            rmin, rmax = float(params.range_min[n]), float(params.range_max[n])
            x, y, th = (float(v) for v in poses[b, n])
            if params.firing_mode == "all" or steps[b] == 0:
                fires = [bool(v) for v in params.valid[n]]
            else:
                fires = _fires_reference(params.valid[n], int(steps[b]), dt, params.fire_interval)
            for s in range(s_count):
                if not params.valid[n, s]:
                    ranges[b, n, s] = true_ranges[b, n, s] = rmax
                    continue
                mx, my = params.mount_xy[n, s]
                ox = x + np.cos(th) * mx - np.sin(th) * my
                oy = y + np.sin(th) * mx + np.cos(th) * my
                best, best_cos = np.inf, 1.0
                for off in offsets:
                    t, ci, _ = cast_ray_reference(ox, oy, th + params.mount_angle[n, s] + off, rmax, scene, b,
                                                  boxes, n, True)
                    if t < best:
                        best, best_cos = t, ci
                echo = best <= rmax
                r = best if echo else rmax
                true_ranges[b, n, s] = min(max(r, rmin), rmax)
                if params.noise_model == "proportional":
                    r_noisy = r + max(params.sigma_min, params.sigma_rel * r) * z[b, n, s]
                elif params.noise_model == "cubic":
                    r_noisy = r + np.sqrt(params.cubic_coeff * r**3) * z[b, n, s]
                else:
                    r_noisy = r
                reading = min(max(r_noisy, rmin), rmax)
                if not echo or (params.dropout_probability > 0.0 and best_cos < cos_crit
                                and u[b, n, s] < params.dropout_probability):
                    reading = rmax
                fired[b, n, s] = fires[s]
                if fires[s]:
                    ranges[b, n, s] = reading
                else:
                    ranges[b, n, s] = rmax if previous is None else float(previous[b, n, s])
    return SonarReading(ranges, fired, true_ranges)
