"""Trajectory: the one result type of every solver.

A trajectory is piecewise cubic in time: on interval i (``t_i <= t < t_{i+1}``)

    s(t) = s_i + sd_i tau + sdd_i tau^2 / 2 + sddd_i tau^3 / 6,     tau = t - t_i,

the exact solution of the triple integrator with a constant pseudo-jerk (A-8..A-10). A PCTOM
(bang-bang in sdd) is the special case sddd = 0 with sdd jumping at the nodes, so ``sdd`` holds
the value at the *start* of each interval. Everything else (q, qd, qdd, torques, torque rates)
is derived from s(t) through the exact path coefficients of :class:`PathDynamics`.

Certification: :meth:`Trajectory.check` resamples densely (every interval at ``per_interval``
interior points, both one-sided limits at the nodes) and reports the worst torque and jerk
ratios; solvers call it before returning, so no result leaves a solver unchecked.
"""

from __future__ import annotations

import csv
import json
from dataclasses import dataclass, field

import numpy as np

from spctom_casadi.errors import PlanningError, Status
from spctom_casadi.problem.dynamics import PathDynamics
from spctom_casadi.problem.limits import Limits, limit_ratio


@dataclass
class Check:
    """Dense-resampling certificate: worst ratios (1.0 = on the limit) and where."""

    max_torque_ratio: float
    max_jerk_ratio: float | None
    t_worst_torque: float
    t_worst_jerk: float | None
    samples: int
    tolerance: float
    ratios: dict = field(default_factory=dict)  # worst ratio of every limited quantity

    @property
    def worst(self) -> float:
        return max(self.ratios.values(), default=self.max_torque_ratio)

    @property
    def ok(self) -> bool:
        return self.worst <= 1 + self.tolerance


@dataclass
class Samples:
    """The trajectory sampled at given times: path state, joint state, torques, rates."""

    t: np.ndarray
    s: np.ndarray
    sd: np.ndarray
    sdd: np.ndarray
    sddd: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    qddd: np.ndarray
    torque: np.ndarray
    torque_rate: np.ndarray
    tool_speed: np.ndarray | None = None  # |dr/ds| sd of the tool point [m/s]


@dataclass
class Trajectory:
    """A rest-to-rest motion along ``dynamics.path``: nodes t, s, sd (N+1) and, per interval,
    the starting pseudo-acceleration sdd and the constant pseudo-jerk sddd (N each)."""

    dynamics: PathDynamics
    limits: Limits
    t: np.ndarray
    s: np.ndarray
    sd: np.ndarray
    sdd: np.ndarray
    sddd: np.ndarray
    method: str
    status: Status = Status.SUCCESS
    info: dict = field(default_factory=dict)
    check_result: Check | None = None

    def __post_init__(self) -> None:
        self.t, self.s, self.sd = (np.asarray(x, float).ravel() for x in (self.t, self.s, self.sd))
        self.sdd, self.sddd = np.asarray(self.sdd, float).ravel(), np.asarray(self.sddd, float)
        self.sddd = self.sddd.ravel()
        N = self.t.size - 1
        if N < 1 or self.s.size != N + 1 or self.sd.size != N + 1:
            raise ValueError("t, s, sd need N+1 >= 2 entries each")
        if self.sdd.size != N or self.sddd.size != N:
            raise ValueError("sdd and sddd need one entry per interval (N)")
        if np.any(np.diff(self.t) <= 0):
            raise ValueError("the time grid must increase strictly")

    @property
    def motion_time(self) -> float:
        return float(self.t[-1] - self.t[0])

    def state(self, t) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(s, sd, sdd, sddd) at times t, evaluating each interval's cubic exactly."""
        t = np.clip(np.asarray(t, float).ravel(), self.t[0], self.t[-1])
        i = np.clip(np.searchsorted(self.t, t, side="right") - 1, 0, self.t.size - 2)
        return self._on_interval(i, t - self.t[i])

    def _on_interval(self, i, tau):
        j, a = self.sddd[i], self.sdd[i]
        s = self.s[i] + self.sd[i] * tau + a * tau**2 / 2 + j * tau**3 / 6
        sd = self.sd[i] + a * tau + j * tau**2 / 2
        return np.clip(s, 0.0, 1.0), sd, a + j * tau, j

    def sample(self, t) -> Samples:
        """Everything at times t (one mapped coefficient evaluation)."""
        t = np.asarray(t, float).ravel()
        return self._samples(t, *self.state(t))

    def _samples(self, t, s, sd, sdd, sddd) -> Samples:
        co = self.dynamics.evaluate(s)
        qd = co.dq * sd[:, None]
        qdd = co.dq * sdd[:, None] + co.ddq * sd[:, None] ** 2
        # the corrected (2.25): qddd = q3 sd^3 + 3 q2 sd sdd + q1 sddd (qk: k-th s-derivative)
        qddd = co.dddq * sd[:, None] ** 3 + 3 * co.ddq * (sd * sdd)[:, None] + co.dq * sddd[:, None]
        return Samples(
            t,
            s,
            sd,
            sdd,
            sddd,
            co.q,
            qd,
            qdd,
            qddd,
            co.torque(sd, sdd),
            co.torque_rate(sd, sdd, sddd),
            np.linalg.norm(co.dr, axis=1) * sd,
        )

    def resample(self, rate_hz: float) -> Samples:
        """Samples at a controller rate (the last sample is the final rest state)."""
        if not rate_hz > 0:
            raise ValueError(f"the rate must be positive, got {rate_hz}")
        n = int(np.floor(self.motion_time * rate_hz + 1e-9))
        t = np.r_[self.t[0] + np.arange(n + 1) / rate_hz, self.t[-1]]
        return self.sample(np.unique(t))

    def dense(self, per_interval: int = 8) -> Samples:
        """Both ends and ``per_interval`` - 1 interior points of every interval."""
        N = self.t.size - 1
        frac = np.linspace(0.0, 1.0, per_interval + 1)
        i = np.repeat(np.arange(N), frac.size)
        tau = np.tile(frac, N) * np.diff(self.t)[i]
        return self._samples(self.t[i] + tau, *self._on_interval(i, tau))

    def check(self, per_interval: int = 8, tolerance: float = 1e-3) -> Check:
        """Worst ratio of every limited quantity over the dense resampling (1 = on the
        limit); stored on the result."""
        d, lim = self.dense(per_interval), self.limits
        if lim.tool_speed_max is not None and not self.dynamics.has_tool_point:
            raise ValueError("tool-speed limits on a path without a tool point: nothing to check")
        worst: dict[str, tuple[float, float]] = {}
        for name, values, lo, hi in _limited(d, lim):
            r = limit_ratio(values, lo, hi)
            k = int(np.argmax(r))
            worst[name] = (float(r[k]), float(d.t[k]))
        jerk = worst.get("torque_rate", (None, None))
        self.check_result = Check(
            worst["torque"][0],
            jerk[0],
            worst["torque"][1],
            jerk[1],
            d.t.size,
            tolerance,
            {k: v[0] for k, v in worst.items()},
        )
        return self.check_result

    def certified(self, **kwargs) -> Trajectory:
        """Check densely; raise PlanningError (status limits_violated) if a limit is broken."""
        c = self.check(**kwargs)
        if not np.all(self.sd >= -1e-9):
            raise PlanningError(Status.ERROR, "negative pseudo-velocity", self.info, self)
        if not c.ok:
            self.status = Status.LIMITS_VIOLATED
            raise PlanningError(
                Status.LIMITS_VIOLATED,
                f"{self.method}: dense check failed: worst ratios "
                + ", ".join(f"{k} {v:.5f}" for k, v in c.ratios.items()),
                self.info,
                self,
            )
        return self

    def report(self) -> dict:
        """The JSON report of a solve (CLI ``--json``)."""
        c = self.check_result or self.check()
        dyn = self.dynamics
        return {
            "robot": dyn.robot.name,
            "path": dyn.path.name,
            "branch": dyn.branch,
            "limits": self.limits.name,
            "method": self.method,
            "status": str(self.status),
            "motion_time": self.motion_time,
            "max_torque_ratio": c.max_torque_ratio,
            "max_jerk_ratio": c.max_jerk_ratio,
            "ratios": c.ratios,
            "check_samples": c.samples,
            "intervals": int(self.t.size - 1),
            **_jsonable(self.info),
        }

    def to_csv(self, path, rate_hz: float | None = None) -> None:
        """Write t, s, sd, sdd, sddd, q, qd, qdd, torque, torque_rate per joint."""
        smp = self.resample(rate_hz) if rate_hz else self.sample(self.t)
        n = self.dynamics.n
        head = ["t", "s", "sd", "sdd", "sddd"]
        cols = [smp.t, smp.s, smp.sd, smp.sdd, smp.sddd]
        for name in ("q", "qd", "qdd", "qddd", "torque", "torque_rate"):
            head += [f"{name}{j + 1}" for j in range(n)]
            cols += list(getattr(smp, name).T)
        with open(path, "w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(head)
            w.writerows(np.column_stack(cols).tolist())

    def save(self, path) -> None:
        """The nodes and diagnostics (NPZ), to be reloaded by :meth:`load` without a solve."""
        np.savez(
            path,
            t=self.t,
            s=self.s,
            sd=self.sd,
            sdd=self.sdd,
            sddd=self.sddd,
            method=self.method,
            status=str(self.status),
            info=json.dumps(_jsonable(self.info), default=str),
        )

    @classmethod
    def load(cls, path, dynamics: PathDynamics, limits: Limits) -> Trajectory:
        """A trajectory saved by :meth:`save`, re-attached to its dynamics and limits."""
        z = np.load(path)
        return cls(
            dynamics,
            limits,
            z["t"],
            z["s"],
            z["sd"],
            z["sdd"],
            z["sddd"],
            str(z["method"]),
            Status(str(z["status"])),
            json.loads(str(z["info"])),
        )

    def to_json(self, path) -> None:
        with open(path, "w") as fh:
            json.dump(self.report(), fh, indent=2)


def _limited(d: Samples, lim: Limits):
    """(name, values, lo, hi) of every quantity the limits bound."""
    yield "torque", d.torque, lim.torque_min, lim.torque_max
    if lim.has_jerk:
        yield "torque_rate", d.torque_rate, lim.jerk_min, lim.jerk_max
    for name, values, bound in (
        ("joint_velocity", d.qd, lim.velocity_max),
        ("joint_acceleration", d.qdd, lim.acceleration_max),
        ("joint_jerk", d.qddd, lim.joint_jerk_max),
    ):
        if bound is not None:
            yield name, values, -bound, bound
    if lim.tool_speed_max is not None:
        v = np.array([lim.tool_speed_max])
        yield "tool_speed", d.tool_speed[:, None], -v, v


def _jsonable(obj):
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.generic):
        return obj.item()
    return obj
