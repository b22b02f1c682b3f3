"""Tracking simulation (thesis 4.3, Table 5.1): a planned Trajectory under a discrete PID.

The "true" robot is the planning model plus friction the planner does not know
(docs/method.md#tracking): ``M(q) qdd + C(qd, qd) + G(q) + F(qd) = tau`` (B-1) with

    F(qd) = F_c tanh(qd / eps) + F_v qd           F_c = 2.0 N m, F_v = 0.2 N m s (SCORBOT)

The sign of the Coulomb term is smoothed by tanh with ``eps`` = 0.01 rad/s (0.57 deg/s): above
3 eps (|tanh| > 0.995) it is full Coulomb friction; near rest it acts as a stiff damper
(F_c / eps = 200 N m s/rad) that stands in for stiction: a joint under an unbalanced torque
tau < F_c creeps at ``eps atanh(tau / F_c)`` (below eps for tau < 0.76 F_c) instead of sticking.
The tracking measures of Table 5.1 are insensitive to eps at this size (a thirty times smaller
eps moves them by a fraction of a percent). The ODE is integrated by a classical RK4 with
``substeps`` fixed steps per control period (10 by default: 0.5 ms, inside RK4's stability
limit h < 2.78 J eps / F_c = 2.3 ms for the lightest SCORBOT link, J = 0.1656 kg m^2).

Controller: independent-joint PID at ``rate_hz`` (200 Hz) on the sampled joint positions,
derivative by the backward difference of the error, zero-order hold, torque saturation::

    e_k = q_des(t_k) - q(t_k)
    u_k = sat(Kp e_k + Ki T sum_{j<=k} e_j + Kd (e_k - e_{k-1}) / T + ff_k)

Tuning (:func:`tune_pid`, "critical damping and a 200 ms rise time", thesis 4.3, ref. [36]):
each joint is taken as a pure inertia J_i = M_ii(q_nominal); the PD loop ``J s^2 + Kd s + Kp``
with a double pole at -wn, ``Kp = J wn^2, Kd = 2 J wn``, has the critically damped step
response ``1 - (1 + wn t) exp(-wn t)``, whose 10-90 % rise time is ``3.3579 / wn``; so
``wn = 3.3579 / t_r``. A small integral gain ``Ki = 0.01 J wn^3`` (the closed loop
``J s^3 + Kd s^2 + Kp s + Ki`` keeps a slow pole near -0.01 wn: integral time about 6 s at
t_r = 0.2 s) slowly removes the static error of gravity and friction while shortening the
rise time by about 4 % (0.05 J wn^3 would shorten it by 17 %, with 8 % overshoot). "Rise time"
is that of the regulation from a position offset (a set-point step without the derivative
kick), the response that the closed-loop poles alone define. The integrator is preloaded with
the static torque at the start pose (the arm has been held there by this controller), and it
is frozen while its joint is saturated in the direction of the error (conditional integration
against wind-up).
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass

import casadi as ca
import numpy as np

from spctom_casadi.model.robot import Robot
from spctom_casadi.trajectory import Trajectory

RISE_FACTOR = 3.3579  # wn * t_r (10-90 %) of the critically damped step 1 - (1 + x) exp(-x)
INTEGRAL_RATIO = 0.01  # Ki = INTEGRAL_RATIO * J wn^3
FRICTION_EPS = 0.01  # rad/s, width of the tanh-smoothed Coulomb sign
FEEDFORWARDS = (None, "gravity", "model")


@dataclass(frozen=True)
class PIDGains:
    """Continuous-time PID gains per joint and the controller rate they are meant for.

    kp [N m/rad], ki [N m/(rad s)], kd [N m s/rad]; ``inertia``, ``wn`` and ``rise_time``
    record how they were tuned (None for hand-made gains).
    """

    kp: np.ndarray
    ki: np.ndarray
    kd: np.ndarray
    rate_hz: float
    inertia: np.ndarray | None = None
    wn: np.ndarray | None = None
    rise_time: float | None = None

    def __post_init__(self) -> None:
        for name in ("kp", "ki", "kd"):
            v = np.atleast_1d(np.asarray(getattr(self, name), float))
            if not np.all(np.isfinite(v)) or np.any(v < 0):
                raise ValueError(f"PID gain {name} must be finite and >= 0, got {v.tolist()}")
            object.__setattr__(self, name, v)
        if not self.kp.size == self.ki.size == self.kd.size:
            raise ValueError("kp, ki and kd need one entry per joint each")
        _check_rate(self.rate_hz)

    @property
    def n(self) -> int:
        return self.kp.size

    @property
    def period(self) -> float:
        return 1.0 / self.rate_hz

    @classmethod
    def zeros(cls, n: int, rate_hz: float = 200.0) -> PIDGains:
        """No feedback at all (open-loop feed-forward runs)."""
        return cls(np.zeros(n), np.zeros(n), np.zeros(n), rate_hz)


def tune_pid(
    robot: Robot,
    q_nominal,
    rise_time: float = 0.2,
    rate_hz: float = 200.0,
    integral_ratio: float = INTEGRAL_RATIO,
) -> PIDGains:
    """Critically damped PID per joint with a 10-90 % rise time ``rise_time`` (module doc).

    The nominal inertia of joint i is ``M_ii(q_nominal)`` (the coupling and the change of M
    along the path are what an independent-joint controller ignores).
    """
    if not (math.isfinite(rise_time) and rise_time > 0):
        raise ValueError(f"the rise time must be positive and finite, got {rise_time}")
    J = np.diag(np.asarray(robot.M(np.asarray(q_nominal, float))))
    if np.any(J <= 0):
        raise ValueError(f"nominal inertias must be positive, got {J.tolist()}")
    wn = np.full(robot.n, RISE_FACTOR / rise_time)
    return PIDGains(
        J * wn**2,
        integral_ratio * J * wn**3,
        2.0 * J * wn,
        rate_hz,
        inertia=J,
        wn=wn,
        rise_time=rise_time,
    )


def _check_rate(rate_hz: float) -> None:
    if not (isinstance(rate_hz, numbers.Real) and math.isfinite(rate_hz) and rate_hz > 0):
        raise ValueError(f"the controller rate must be a positive finite number, got {rate_hz}")


def _check_substeps(substeps) -> int:
    if (
        isinstance(substeps, bool)
        or not isinstance(substeps, numbers.Real)
        or not float(substeps).is_integer()
        or substeps < 1
    ):
        raise ValueError(
            f"substeps must be a positive integer (RK4 steps per control period), got {substeps!r}"
        )
    return int(substeps)


def plant_period(
    robot: Robot, period: float, substeps: int, friction: bool = True, eps: float = FRICTION_EPS
) -> ca.Function:
    """x(t_k) -> x(t_k + period) under a held torque: ``substeps`` RK4 steps, x = (q, qd)."""
    n = robot.n
    x, tau = ca.SX.sym("x", 2 * n), ca.SX.sym("tau", n)
    q, qd = x[:n], x[n:]
    rhs = tau - robot.coriolis(q, qd, qd) - robot.G(q)
    if friction:
        if robot.friction is None:
            raise ValueError(f"robot {robot.name!r} has no friction model; use friction=False")
        fc, fv = (
            ca.DM(np.asarray(v, float)) for v in (robot.friction.coulomb, robot.friction.viscous)
        )
        rhs -= fc * ca.tanh(qd / eps) + fv * qd
    f = ca.Function("f", [x, tau], [ca.vertcat(qd, ca.solve(robot.M(q), rhs))])
    h = period / substeps
    k1 = f(x, tau)
    k2 = f(x + h / 2 * k1, tau)
    k3 = f(x + h / 2 * k2, tau)
    k4 = f(x + h * k3, tau)
    step = ca.Function("rk4", [x, tau], [x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)])
    acc = step.mapaccum("acc", substeps)
    xm, taum = ca.MX.sym("x", 2 * n), ca.MX.sym("tau", n)
    xs = acc(xm, ca.repmat(taum, 1, substeps))
    return ca.Function("period", [xm, taum], [xs[:, -1]], ["x", "tau"], ["x_next"])


class _DiscretePID:
    """The discrete PID law of the module doc, with its state (integral, previous error)."""

    def __init__(self, gains: PIDGains, saturation: np.ndarray, preload, anti_windup: bool):
        T = gains.period
        self.kp, self.ki, self.kd = gains.kp, gains.ki * T, gains.kd / T  # discrete gains
        self.sat, self.anti_windup = saturation, anti_windup
        self.integral = np.zeros(gains.n)
        if preload is not None:  # the integral torque that holds the arm at the start pose
            pre = np.broadcast_to(np.asarray(preload, float), (gains.n,))
            self.integral = np.divide(pre, self.ki, out=np.zeros(gains.n), where=self.ki > 0)
        self.e_prev: np.ndarray | None = None

    def command(self, e: np.ndarray, ff: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(saturated torque, saturated flags) for the sampled error e."""
        de = np.zeros_like(e) if self.e_prev is None else e - self.e_prev
        integral = self.integral + e
        u = self.kp * e + self.ki * integral + self.kd * de + ff
        over = np.abs(u) > self.sat
        if self.anti_windup and np.any(over):  # freeze where saturated in e's direction
            integral = np.where(over & (np.sign(u) == np.sign(e)), self.integral, integral)
            u = self.kp * e + self.ki * integral + self.kd * de + ff
        self.integral, self.e_prev = integral, e
        return np.clip(u, -self.sat, self.sat), over


@dataclass
class LoopRun:
    """Closed-loop samples at the control instants t_k = k T: state and commanded torque."""

    q: np.ndarray
    qd: np.ndarray
    torque: np.ndarray
    saturated: np.ndarray


def run_loop(
    robot: Robot,
    q_ref: np.ndarray,
    x0: np.ndarray,
    gains: PIDGains,
    *,
    substeps: int = 10,
    saturation=10.0,
    friction: bool = True,
    feedforward: np.ndarray | None = None,
    preload: np.ndarray | None = None,
    anti_windup: bool = True,
    friction_eps: float = FRICTION_EPS,
) -> LoopRun:
    """The PID loop (module doc) on the references ``q_ref`` (K+1, n) at t_k = k T.

    The first sample has no derivative kick (e_{-1} = e_0). ``feedforward`` (K+1, n) is added
    before saturation; ``preload`` [N m] is the integral torque at k = 0 (ignored for joints
    without integral action). The torque u_k is held over [t_k, t_k + T).
    """
    q_ref = np.atleast_2d(np.asarray(q_ref, float))
    n, K1 = robot.n, q_ref.shape[0]
    if gains.n != n or q_ref.shape[1] != n:
        raise ValueError(f"gains ({gains.n}) and references ({q_ref.shape[1]}) need n = {n}")
    sat = np.broadcast_to(np.asarray(saturation, float), (n,))
    if np.any(~(sat > 0)):
        raise ValueError(f"saturation must be > 0 (inf for none), got {saturation}")
    period = plant_period(robot, gains.period, _check_substeps(substeps), friction, friction_eps)
    ff = np.zeros((K1, n)) if feedforward is None else np.asarray(feedforward, float)
    pid = _DiscretePID(gains, sat, preload, anti_windup)
    x = np.asarray(x0, float).ravel().copy()
    run = LoopRun(*(np.zeros((K1, n)) for _ in range(3)), np.zeros((K1, n), bool))
    for k in range(K1):
        u, over = pid.command(q_ref[k] - x[:n], ff[k])
        run.q[k], run.qd[k], run.torque[k], run.saturated[k] = x[:n], x[n:], u, over
        x = np.asarray(period(x, u)).ravel()
    return run


@dataclass
class TrackingResult:
    """A simulated tracking run at the control instants t_k (module doc). Joint arrays are
    (K+1, n), positions (K+1, 3) [m]; ``torque`` is the commanded (saturated) torque."""

    t: np.ndarray
    q_des: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    torque: np.ndarray
    torque_planned: np.ndarray
    torque_rate_planned: np.ndarray
    position_des: np.ndarray
    position: np.ndarray
    cartesian_error: np.ndarray
    path_error: np.ndarray
    saturated: np.ndarray
    motion_time: float
    method: str
    gains: PIDGains

    def arrival_time(self, tolerance: float = 0.02) -> float:
        """First t_k from which the tool stays within ``tolerance`` [m] of the path's end (nan
        if it never does within the run). The default 2 cm sits above the static error that
        Coulomb friction leaves the P action (F_c / Kp_3 = 2.5 deg on the SCORBOT elbow, ~1.2 cm
        at the tool), which the slow integral removes over seconds only."""
        far = np.linalg.norm(self.position - self.position_des[-1], axis=1) > tolerance
        if not far.any():
            return float(self.t[0])
        last = int(np.flatnonzero(far)[-1])
        return float(self.t[last + 1]) if last + 1 < self.t.size else math.nan

    def measures(self, arrive_tol: float = 0.02) -> dict:
        """The Table 5.1 measures: planned motion time and arrival time [s], max Cartesian
        error [cm] (time-aligned, and distance to the path), RMS joint error per joint [deg]
        over the whole run (settling included), peak planned and commanded torques [N m] and
        torque rates [N m/s]. Both rates are per-sample differences over T, as a controller at
        this rate sees them: the PCTOM's torque jumps show up, a smooth plan's rate is within
        O(T) of its analytic peak (``torque_rate_planned``)."""
        T = float(self.t[1] - self.t[0])
        peak_rate = [
            np.abs(np.diff(x, axis=0)).max(axis=0) / T for x in (self.torque_planned, self.torque)
        ]
        return {
            "method": self.method,
            "motion_time": self.motion_time,
            "arrival_time": self.arrival_time(arrive_tol),
            "max_cartesian_error_cm": 100 * float(self.cartesian_error.max()),
            "max_path_error_cm": 100 * float(self.path_error.max()),
            "rms_joint_error_deg": np.degrees(
                np.sqrt(np.mean((self.q_des - self.q) ** 2, axis=0))
            ).tolist(),
            "peak_planned_torque": np.abs(self.torque_planned).max(axis=0).tolist(),
            "peak_torque": np.abs(self.torque).max(axis=0).tolist(),
            "peak_planned_torque_rate": peak_rate[0].tolist(),
            "peak_torque_rate": peak_rate[1].tolist(),
            "saturated_fraction": float(self.saturated.any(axis=1).mean()),
        }


@dataclass
class _Reference:
    q: np.ndarray
    torque: np.ndarray
    torque_rate: np.ndarray
    gravity: np.ndarray


def _reference(traj: Trajectory, t: np.ndarray) -> _Reference:
    """The plan at times t; after its end, rest at s = 1 holding the static torque."""
    t0, tf = traj.t[0], traj.t[-1]
    smp = traj.sample(np.clip(t, t0, tf))
    gravity = traj.dynamics.evaluate(smp.s).Cg
    torque, rate = smp.torque.copy(), smp.torque_rate.copy()
    after = t > tf
    torque[after], rate[after] = gravity[after], 0.0  # sd = sdd = sddd = 0 at rest
    return _Reference(smp.q, torque, rate, gravity)


def _distance_to_path(traj: Trajectory, p: np.ndarray, samples: int = 1001) -> np.ndarray:
    """Distance of each tool position to the planned path (polyline of ``samples`` points)."""
    robot, co = traj.dynamics.robot, traj.dynamics.evaluate(np.linspace(0, 1, samples))
    pts = np.asarray(robot.fk_fun.map(samples)(co.q.T)).T
    a, ab = pts[:-1], np.diff(pts, axis=0)
    out = np.empty(p.shape[0])
    for lo in range(0, p.shape[0], 256):  # chunks keep the (m, segments, 3) array small
        ap = p[lo : lo + 256, None, :] - a[None]
        w = np.clip(np.sum(ap * ab, axis=2) / np.sum(ab * ab, axis=1), 0.0, 1.0)
        out[lo : lo + 256] = np.linalg.norm(ap - w[..., None] * ab, axis=2).min(axis=1)
    return out


def _feedforward(traj: Trajectory, ref: _Reference, t: np.ndarray, T: float, kind):
    """(feed-forward torques or None, integral preload): the preload is what the feed-forward
    leaves of the static torque at the start (the arm held still there before t = 0)."""
    ff = {None: None, "gravity": ref.gravity}.get(kind)
    if kind == "model":  # the midpoint of each hold period: a ZOH's best reproduction
        ff = _reference(traj, t + T / 2).torque
    return ff, ref.gravity[0] - (0.0 if ff is None else ff[0])


def _check_options(feedforward, settle, horizon) -> None:
    if feedforward not in FEEDFORWARDS:
        raise ValueError(f"feedforward must be one of {FEEDFORWARDS}, got {feedforward!r}")
    if not (math.isfinite(settle) and settle >= 0):
        raise ValueError(f"settle must be a finite number of seconds >= 0, got {settle}")
    if horizon is not None and not (math.isfinite(horizon) and horizon > 0):
        raise ValueError(f"horizon must be positive and finite, got {horizon}")


def simulate_tracking(
    traj: Trajectory,
    *,
    gains: PIDGains | None = None,
    rate_hz: float = 200.0,
    saturation=10.0,
    friction: bool = True,
    feedforward: str | None = None,
    settle: float = 0.5,
    substeps: int = 10,
    horizon: float | None = None,
    anti_windup: bool = True,
    friction_eps: float = FRICTION_EPS,
) -> TrackingResult:
    """Track ``traj`` with the PID of the module doc on the friction-afflicted robot.

    The arm starts at rest on the path's start; the run lasts the motion plus ``settle`` s
    (or ``horizon`` s). ``gains`` default to :func:`tune_pid` at the start pose.
    ``feedforward``: None (the thesis), "gravity" (G(q_des(t_k))) or "model" (the planned
    torque at the period's midpoint t_k + T/2, the value a zero-order hold best reproduces).
    """
    _check_rate(rate_hz)
    _check_options(feedforward, settle, horizon)
    robot, T = traj.dynamics.robot, 1.0 / rate_hz
    end = traj.motion_time + settle if horizon is None else horizon
    t = traj.t[0] + np.arange(int(math.floor(end * rate_hz + 1e-9)) + 1) * T
    ref = _reference(traj, t)
    gains = tune_pid(robot, ref.q[0], rate_hz=rate_hz) if gains is None else gains
    if not math.isclose(gains.rate_hz, rate_hz):
        raise ValueError(f"the gains were tuned for {gains.rate_hz} Hz, not {rate_hz} Hz")
    ff, preload = _feedforward(traj, ref, t, T, feedforward)
    x0 = np.r_[ref.q[0], np.zeros(robot.n)]
    opts = {
        "substeps": substeps,
        "saturation": saturation,
        "friction": friction,
        "anti_windup": anti_windup,
        "friction_eps": friction_eps,
    }
    run = run_loop(robot, ref.q, x0, gains, feedforward=ff, preload=preload, **opts)
    fk = robot.fk_fun.map(t.size)
    p_des, p = (np.asarray(fk(x.T)).T for x in (ref.q, run.q))
    errors = (np.linalg.norm(p - p_des, axis=1), _distance_to_path(traj, p))
    planned = (ref.torque, ref.torque_rate, p_des, p, *errors, run.saturated)
    return TrackingResult(
        t, ref.q, run.q, run.qd, run.torque, *planned, traj.motion_time, traj.method, gains
    )
