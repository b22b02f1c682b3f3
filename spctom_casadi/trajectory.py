"""Trajectory: the one result type of every solver.

A trajectory is piecewise polynomial in time: on interval i (``t_i <= t < t_{i+1}``)

    s(t) = s_i + sd_i tau + sdd_i tau^2 / 2 + sddd_i tau^3 / 6 + sdddd_i tau^4 / 24,

tau = t - t_i: the exact solution of the triple integrator with a constant pseudo-jerk
(A-8..A-10) where ``sdddd`` is None (every solver but one: a cubic per interval), and of the
quadruple integrator with a constant pseudo-snap where it is given (the Ipopt transcription's
``control="linear"``: a pseudo-jerk linear in each interval and continuous at the nodes, so s
is quartic). A PCTOM (bang-bang in sdd) is the special case sddd = 0 with sdd jumping at the
nodes, so ``sdd`` and ``sddd`` hold the values at the *start* of each interval. One method,
:meth:`Trajectory.piece`, evaluates the polynomial of an interval; everything else calls it.
The joint quantities (q, qd, qdd, torques, torque rates) are derived from s(t) through the
exact path coefficients of :class:`PathDynamics`.

Certification: :meth:`Trajectory.check` resamples densely (every interval at
:data:`DENSE_PER_INTERVAL` + 1 points from its start to its end, so both one-sided limits at
every node) and reports the worst ratio of every limited quantity and where it is, and it
checks that the pieces are a motion (:meth:`Trajectory.motion_defects`: joins, rest at both
ends, sd >= 0, an increasing time grid). Every solver ends with :meth:`Trajectory.certified`
(through :func:`spctom_casadi.solvers.certify.certify_with_backoff`), so no result leaves a
solver unchecked.
"""

from __future__ import annotations

import csv
import json
import zipfile
from dataclasses import asdict, dataclass, field, is_dataclass, replace
from typing import Any

import numpy as np

from spctom_casadi.atomic import atomic_write
from spctom_casadi.errors import PlanningError, Status
from spctom_casadi.problem.dynamics import PathDynamics
from spctom_casadi.problem.limits import KINDS, Limits, limit_ratio
from spctom_casadi.problem.states import REST_END, REST_START, State

DENSE_PER_INTERVAL = 8  # dense check: intervals split in 8, so 9 samples from start to end
TOLERANCE = 1e-3  # the certificate's relative tolerance: ratios <= 1.001, joins to 0.1 %
SDD_JUMPS = ("none", "ends", "nodes")


@dataclass
class Check:
    """Dense-resampling certificate: the worst ratio of every limited quantity (1.0 = on the
    limit), the time where it occurs, and the defects of the motion itself (empty: the pieces
    form a rest-to-rest motion, see :meth:`Trajectory.motion_defects`)."""

    ratios: dict[str, float]
    t_worst: dict[str, float]
    samples: int
    tolerance: float
    defects: list[str] = field(default_factory=list)

    @property
    def max_torque_ratio(self) -> float:
        return self.ratios["torque"]

    @property
    def max_jerk_ratio(self) -> float | None:
        return self.ratios.get("torque_rate")

    @property
    def worst(self) -> float:
        """The largest ratio; a NaN ratio (a quantity that could not be evaluated) counts as
        infinitely far over its limit, whatever its place among the kinds."""
        return max((np.inf if np.isnan(r) else r for r in self.ratios.values()), default=0.0)

    @property
    def within_limits(self) -> bool:
        return self.worst <= 1 + self.tolerance

    @property
    def ok(self) -> bool:
        return self.within_limits and not self.defects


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
    torque_rate: np.ndarray | None  # None: sampled without the rate terms
    tool_speed: np.ndarray | None = None  # |dr/ds| sd of the tool point [m/s]
    tool_acceleration: np.ndarray | None = None  # r' sdd + r'' sd^2 per axis [m/s^2]


@dataclass
class Trajectory:
    """A motion along ``dynamics.path`` from ``start`` to ``end`` (:class:`State`; rest at
    s = 0 to rest at s = 1 by default): nodes t, s, sd (N+1) and, per interval, the starting
    pseudo-acceleration sdd and pseudo-jerk sddd (N each).

    ``sdddd``: None (the pseudo-jerk is constant on each interval and may jump at the nodes),
    or the constant pseudo-snap of each interval (N): the pseudo-jerk is then linear in each
    interval, and the certificate asks it to join at the nodes as s, sd and sdd do, unless
    ``jerk_jumps`` (a piecewise-linear pseudo-jerk free to jump at the nodes).

    ``sdd_jumps``: where the method lets sdd jump (the certificate then does not ask sdd to
    join): "none" (ipopt, quintic: sdd continuous, 0 at both ends), "ends" (the FTM: from and
    into rest and at the last interior node, the end models of the phase spline), "nodes"
    (the PCTOM: bang-bang, sdd constant per interval). ``info``: the solver's diagnostics
    (a dataclass per solver; a dict when loaded from a file).
    """

    dynamics: PathDynamics
    limits: Limits
    t: np.ndarray
    s: np.ndarray
    sd: np.ndarray
    sdd: np.ndarray
    sddd: np.ndarray
    method: str
    status: Status = Status.SUCCESS
    info: Any = field(default_factory=dict)
    check_result: Check | None = None
    sdd_jumps: str = "none"
    sdddd: np.ndarray | None = None
    jerk_jumps: bool = False
    start: State = REST_START
    end: State = REST_END

    def __post_init__(self) -> None:
        self.t, self.s, self.sd = (np.asarray(x, float).ravel() for x in (self.t, self.s, self.sd))
        self.sdd, self.sddd = np.asarray(self.sdd, float).ravel(), np.asarray(self.sddd, float)
        self.sddd = self.sddd.ravel()
        N = self.t.size - 1
        if N < 1 or self.s.size != N + 1 or self.sd.size != N + 1:
            raise ValueError("t, s, sd need N+1 >= 2 entries each")
        if self.sdd.size != N or self.sddd.size != N:
            raise ValueError("sdd and sddd need one entry per interval (N)")
        if self.sdddd is not None:
            self.sdddd = np.asarray(self.sdddd, float).ravel()
            if self.sdddd.size != N:
                raise ValueError("sdddd needs one entry per interval (N)")
        if np.any(np.diff(self.t) <= 0):
            raise ValueError("the time grid must increase strictly")
        if self.sdd_jumps not in SDD_JUMPS:
            raise ValueError(f"sdd_jumps must be one of {SDD_JUMPS}, got {self.sdd_jumps!r}")

    @property
    def motion_time(self) -> float:
        return float(self.t[-1] - self.t[0])

    def time_scaled(self, duration: float, method: str | None = None, info=None) -> Trajectory:
        """The same path motion run in ``duration`` s: s_new(t) = s(alpha t), alpha = T /
        duration, so sd scales by alpha, sdd by alpha^2, sddd by alpha^3 (exact); not
        certified (a slower motion keeps kinematic limits, not always torque ones)."""
        a = self.motion_time / duration
        return Trajectory(
            self.dynamics, self.limits, self.t[0] + (self.t - self.t[0]) / a, self.s,
            self.sd * a, self.sdd * a**2, self.sddd * a**3, method or self.method,
            info=self.info if info is None else info, sdd_jumps=self.sdd_jumps,
            sdddd=None if self.sdddd is None else self.sdddd * a**4,
            jerk_jumps=self.jerk_jumps,
            start=replace(self.start, sd=self.start.sd * a, sdd=self.start.sdd * a**2),
            end=replace(self.end, sd=self.end.sd * a, sdd=self.end.sdd * a**2),
        )  # fmt: skip

    def state_at(self, t: float) -> State:
        """The motion state at time t (a boundary state for a plan from there)."""
        s, sd, sdd, _ = self.state(t)
        return State(float(s[0]), max(float(sd[0]), 0.0), float(sdd[0]))

    def after(self, t: float) -> Trajectory:
        """The same motion from time t on, exactly: the interval around t cut there (its
        polynomial re-expanded about t: the same piece), times still on this clock, the
        start state the state at t. A Trajectory of the plain class (not certified)."""
        i, nodes, (s, sd, sdd, sddd) = self._cut(t)
        return Trajectory(
            self.dynamics, self.limits, np.r_[t, self.t[nodes]], np.r_[s, self.s[nodes]],
            np.r_[sd, self.sd[nodes]], np.r_[sdd, self.sdd[nodes[:-1]]],
            np.r_[sddd, self.sddd[nodes[:-1]]], self.method, self.status, self.info,
            sdd_jumps=self.sdd_jumps,
            sdddd=None if self.sdddd is None else self.sdddd[i:],
            jerk_jumps=self.jerk_jumps,
            start=State(float(s), max(float(sd), 0.0), float(sdd)), end=self.end,
        )  # fmt: skip

    def before(self, t: float) -> Trajectory:
        """The same motion up to time t, exactly (its end state the state at t)."""
        i, _, (s, sd, sdd, _) = self._cut(t, ending=True)
        return Trajectory(
            self.dynamics, self.limits, np.r_[self.t[: i + 1], t], np.r_[self.s[: i + 1], s],
            np.r_[self.sd[: i + 1], sd], self.sdd[: i + 1], self.sddd[: i + 1], self.method,
            self.status, self.info, sdd_jumps=self.sdd_jumps,
            sdddd=None if self.sdddd is None else self.sdddd[: i + 1],
            jerk_jumps=self.jerk_jumps, start=self.start,
            end=State(float(s), max(float(sd), 0.0), float(sdd)),
        )  # fmt: skip

    def _cut(self, t: float, ending: bool = False):
        """The interval i holding t (t on its start node, or on its end node if ``ending``),
        the nodes after t, and the state at t of interval i's own polynomial."""
        inside = self.t[0] < t <= self.t[-1] if ending else self.t[0] <= t < self.t[-1]
        if not inside:
            raise ValueError(
                f"t = {t:g} s is not inside the motion ({self.t[0]:g} to {self.t[-1]:g} s)"
            )
        i = int(np.searchsorted(self.t, t, side="right") - 1)
        if ending and t == self.t[i]:  # on a node: the part before ends with interval i - 1
            i -= 1
        state = self.piece(i, t - self.t[i])
        return i, np.arange(i + 1, self.t.size), tuple(float(v) for v in state)

    def state(self, t) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(s, sd, sdd, sddd) at times t, evaluating each interval's polynomial exactly."""
        t = np.clip(np.asarray(t, float).ravel(), self.t[0], self.t[-1])
        i = np.clip(np.searchsorted(self.t, t, side="right") - 1, 0, self.t.size - 2)
        return self._on_interval(i, t - self.t[i])

    @property
    def snap(self) -> np.ndarray:
        """The pseudo-snap of each interval (zeros for a piecewise-constant pseudo-jerk)."""
        return np.zeros(self.sdd.size) if self.sdddd is None else self.sdddd

    @property
    def pseudo_jerk(self) -> str:
        """The pseudo-jerk's form: "constant" per interval, "linear" and continuous, or
        "linear, jumping" at the nodes."""
        if self.sdddd is None:
            return "constant"
        return "linear, jumping" if self.jerk_jumps else "linear"

    def piece(self, i, tau) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(s, sd, sdd, sddd) of interval i's own polynomial at tau after its start, tau
        unclipped (past either end it is the polynomial extended): the exact solution of the
        triple (quadruple) integrator, A-8..A-10 with the snap term."""
        s0, sd0, a, j, v = self.s[i], self.sd[i], self.sdd[i], self.sddd[i], self.snap[i]
        s = s0 + tau * (sd0 + tau * (a / 2 + tau * (j / 6 + tau * v / 24)))
        sd = sd0 + tau * (a + tau * (j / 2 + tau * v / 6))
        return s, sd, a + tau * (j + tau * v / 2), j + v * tau

    def _on_interval(self, i, tau):
        s, sd, sdd, sddd = self.piece(i, tau)
        return np.clip(s, 0.0, 1.0), sd, sdd, sddd

    def sample(self, t) -> Samples:
        """Everything at times t (one mapped coefficient evaluation)."""
        t = np.asarray(t, float).ravel()
        return self._samples(t, *self.state(t))

    def _samples(self, t, s, sd, sdd, sddd, rates: bool = True) -> Samples:
        """Samples at (t, s, sd, sdd, sddd); ``rates=False``: without the torque rate (None;
        the coefficients by the robot stage's torque part alone)."""
        co = self.dynamics.evaluate(s, rates)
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
            co.torque_rate(sd, sdd, sddd) if rates else None,
            np.linalg.norm(co.dr, axis=1) * sd,
            co.dr * sdd[:, None] + co.ddr * sd[:, None] ** 2,
        )

    def resample(self, rate_hz: float) -> Samples:
        """Samples at a controller rate (the last sample is the final rest state)."""
        if not rate_hz > 0:
            raise ValueError(f"the rate must be positive, got {rate_hz}")
        n = int(np.floor(self.motion_time * rate_hz + 1e-9))
        t = np.r_[self.t[0] + np.arange(n + 1) / rate_hz, self.t[-1]]
        return self.sample(np.unique(t))

    def dense(self, per_interval: int = DENSE_PER_INTERVAL, rates: bool = True) -> Samples:
        """Both ends and ``per_interval`` - 1 interior points of every interval (``rates``:
        as :meth:`_samples`)."""
        N = self.t.size - 1
        frac = np.linspace(0.0, 1.0, per_interval + 1)
        i = np.repeat(np.arange(N), frac.size)
        tau = np.tile(frac, N) * np.diff(self.t)[i]
        return self._samples(self.t[i] + tau, *self._on_interval(i, tau), rates)

    def check(self, per_interval: int = DENSE_PER_INTERVAL, tolerance: float = TOLERANCE) -> Check:
        """Worst ratio of every limited quantity over the dense resampling (1 = on the
        limit), where it occurs, and the motion's defects; stored on the result."""
        if self.limits.has_tool_limits and not self.dynamics.has_tool_point:
            raise ValueError("tool limits on a path without a tool point: nothing to check")
        d = self.dense(per_interval, self.limits.has_rates)
        ratios, t_worst = {}, {}
        for kind, values in limited_values(d, self.limits):
            r = limit_ratio(values, *kind.bounds(self.limits))
            k = int(np.argmax(r))
            ratios[kind.name], t_worst[kind.name] = float(r[k]), float(d.t[k])
        defects = self.motion_defects(tolerance)
        self.check_result = Check(ratios, t_worst, d.t.size, tolerance, defects)
        return self.check_result

    def interval_ratios(self, per_interval: int = DENSE_PER_INTERVAL) -> np.ndarray:
        """Per interval, the worst ratio of every limited quantity on the dense resampling of
        :meth:`check` (its ``per_interval`` + 1 points from the interval's start to its end):
        where a plan breaks its limits, for a back-off local to those intervals."""
        d, m = self.dense(per_interval, self.limits.has_rates), per_interval + 1
        worst = np.zeros((self.t.size - 1, m))
        for kind, values in limited_values(d, self.limits):
            r = limit_ratio(values, *kind.bounds(self.limits)).reshape(-1, m)
            worst = np.fmax(worst, np.where(np.isnan(r), np.inf, r))
        return worst.max(axis=1)

    def node_ends(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(s, sd, sdd, sddd) of each interval's polynomial at its own end (unclipped), (N,)."""
        return self.piece(np.arange(self.t.size - 1), np.diff(self.t))

    def motion_defects(self, tolerance: float = TOLERANCE) -> list[str]:
        """What keeps the pieces from being a motion from :attr:`start` to :attr:`end`.

        Checked, each to ``tolerance`` times the quantity's largest magnitude at the nodes
        (1 for s; the limits' own relative tolerance, so that a join error is judged on the
        scale the limits are; the mean-jerk quintic, 50 intervals, joins to 1.3e-4):

        - the time grid increases strictly;
        - the pieces join: every interval's polynomial, evaluated at its end, gives the next
          node's s and sd, its sdd unless sdd may jump there (:attr:`sdd_jumps`), and its
          sddd where the pseudo-jerk is piecewise linear and continuous (``sdddd`` given,
          ``jerk_jumps`` false);
        - the ends: s, sd of the start state at the first node, those of the end state at
          the end of the last piece (for a stop, ``end.free_s``: s anywhere after the start
          up to ``end.s``); sdd of the states there too unless the method jumps there;
        - sd >= 0 everywhere (hence s monotone): at the nodes and at each piece's minima of
          sd inside its interval.
        """
        if np.any(np.diff(self.t) <= 0):
            return ["the time grid does not increase strictly"]
        ends = self.node_ends()
        scale = {
            "s": 1.0,
            "sd": max(float(np.max(np.abs(self.sd))), 1e-300),
            "sdd": max(float(np.max(np.abs(np.r_[self.sdd, ends[2]]))), 1e-300),
            "sddd": max(float(np.max(np.abs(np.r_[self.sddd, ends[3]]))), 1e-300),
        }
        free = _sdd_free_nodes(self.sdd_jumps, self.t.size)
        out = self._join_defects(ends, scale, free, tolerance)
        out += self._boundary_defects(ends[2][-1], scale, free, tolerance)
        sd_min = float(np.min(self._sd_minima()))
        if sd_min < -tolerance * scale["sd"]:
            out.append(f"sd < 0 (down to {sd_min:.3g}): s runs backwards")
        return out

    def _join_defects(self, ends, scale: dict, free: np.ndarray, tolerance: float) -> list[str]:
        """The first node where each of s, sd (sdd where it may not jump, sddd where it is
        piecewise linear) fails to join."""
        s1, sd1, sdd1, sddd1 = ends
        gaps = {"s": s1 - self.s[1:], "sd": sd1 - self.sd[1:]}
        gaps["sdd"] = np.r_[np.where(free[1:-1], 0.0, sdd1[:-1] - self.sdd[1:]), 0.0]
        if self.sdddd is not None and not self.jerk_jumps:
            gaps["sddd"] = np.r_[sddd1[:-1] - self.sddd[1:], 0.0]
        out = []
        for name, gap in gaps.items():
            bad = np.flatnonzero(np.abs(gap) > tolerance * scale[name])
            if bad.size:
                i = int(bad[0]) + 1
                out.append(
                    f"the pieces do not join at node {i} (t = {self.t[i]:.6g} s): {name} "
                    f"jumps by {gap[i - 1]:.3g}"
                )
        return out

    def _boundary_defects(self, sdd_end: float, scale: dict, free, tolerance: float):
        """The start state at the first node, the end state at the end (sdd only where the
        method does not jump; s of a stop anywhere after the start up to end.s)."""
        a, b = self.start, self.end
        s_end = min(max(self.s[-1], a.s), b.s) if b.free_s else b.s
        off = {  # (value, where it must be, scale)
            "s at the start": (self.s[0], a.s, 1.0),
            "sd at the start": (self.sd[0], a.sd, scale["sd"]),
            "s at the end": (self.s[-1], s_end, 1.0),
            "sd at the end": (self.sd[-1], b.sd, scale["sd"]),
        }
        if not free[0]:
            off["sdd at the start"] = (self.sdd[0], a.sdd, scale["sdd"])
        if not free[-1]:
            off["sdd at the end"] = (sdd_end, b.sdd, scale["sdd"])
        where = (
            "from rest at s = 0 to rest at s = 1"
            if (a, b) == (REST_START, REST_END)
            else f"from {a} to {b}"
        )
        return [
            f"not {where}: {k} is {v:.6g}, not {want:.6g}"
            for k, (v, want, unit) in off.items()
            if abs(v - want) > tolerance * unit
        ]

    def _sd_minima(self) -> np.ndarray:
        """Per interval, the smallest sd of its piece on [0, h]: at an end or where sdd (a
        quadratic in tau, ``v/2 tau^2 + j tau + a``) vanishes inside the interval."""
        h, a, j, v = np.diff(self.t), self.sdd, self.sddd, self.snap
        i = np.arange(h.size)
        lowest = np.minimum(self.sd[:-1], self.node_ends()[1])
        for tau in _quadratic_roots(v / 2, j, a):
            inside = (tau > 0) & (tau < h)
            sd = self.piece(i, np.where(inside, tau, 0.0))[1]
            lowest = np.minimum(lowest, np.where(inside, sd, np.inf))
        return lowest

    def certified(self, tolerance: float = TOLERANCE) -> Trajectory:
        """Check densely; raise PlanningError (status error) if the pieces are not a
        rest-to-rest motion, (status limits_violated) if a limit is broken."""
        c = self.check(tolerance=tolerance)
        if c.defects:
            self.status = Status.ERROR
            raise PlanningError(
                Status.ERROR,
                f"{self.method}: not a motion: " + "; ".join(c.defects),
                self.info,
                self,
            )
        if not c.within_limits:
            self.status = Status.LIMITS_VIOLATED
            raise PlanningError(
                Status.LIMITS_VIOLATED,
                f"{self.method}: dense check failed: worst ratios "
                + ", ".join(
                    f"{k} {v:.5f} at t = {c.t_worst[k]:.4g} s" for k, v in c.ratios.items()
                ),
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
            "t_worst": c.t_worst,
            "motion_defects": c.defects,
            "check_samples": c.samples,
            "intervals": int(self.t.size - 1),
            "sdd_jumps": self.sdd_jumps,
            "pseudo_jerk": self.pseudo_jerk,
            "start_state": asdict(self.start),
            "end_state": asdict(self.end),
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
        with atomic_write(path, newline="") as fh:
            w = csv.writer(fh)
            w.writerow(head)
            w.writerows(np.column_stack(cols).tolist())

    def save(self, path) -> None:
        """The nodes and diagnostics (NPZ), to be reloaded by :meth:`load` without a solve;
        ``path`` a file name (written atomically) or an open binary file."""
        if hasattr(path, "write"):
            self._savez(path)
            return
        with atomic_write(path, "wb") as fh:
            self._savez(fh)

    def _savez(self, fh) -> None:
        np.savez(
            fh,
            t=self.t,
            s=self.s,
            sd=self.sd,
            sdd=self.sdd,
            sddd=self.sddd,
            **({} if self.sdddd is None else {"sdddd": self.sdddd, "jerk_jumps": self.jerk_jumps}),
            method=self.method,
            status=str(self.status),
            sdd_jumps=self.sdd_jumps,
            info=json.dumps(_jsonable(self.info), default=str),
            info_type=_type_name(self.info),
            start=self.start.as_array(),
            end=self.end.as_array(),
        )

    @classmethod
    def load(cls, path, dynamics: PathDynamics, limits: Limits) -> Trajectory:
        """A trajectory saved by :meth:`save`, re-attached to its dynamics and limits.
        ValueError, naming the file, for a file that is not one :meth:`save` wrote whole."""
        try:
            z = np.load(path)
            missing = [k for k in SAVED_FIELDS if k not in z]
        except (OSError, ValueError, EOFError, zipfile.BadZipFile) as err:  # not an .npz, cut
            raise ValueError(f"{path}: not a saved trajectory ({err})") from err
        if missing:
            raise ValueError(
                f"{path}: not a whole saved trajectory: {', '.join(missing)} missing (a file "
                "written by Trajectory.save has them all)"
            )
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
            _typed_info(json.loads(str(z["info"])), str(z.get("info_type", ""))),
            sdd_jumps=str(z["sdd_jumps"]) if "sdd_jumps" in z else "none",
            sdddd=z.get("sdddd"),
            jerk_jumps=bool(z.get("jerk_jumps", False)),
            start=State.from_array(z["start"]) if "start" in z else REST_START,
            end=State.from_array(z["end"]) if "end" in z else REST_END,
        )

    def to_json(self, path) -> None:
        """The :meth:`report`, written atomically."""
        with atomic_write(path) as fh:
            json.dump(self.report(), fh, indent=2)


SAVED_FIELDS = ("t", "s", "sd", "sdd", "sddd", "method", "status", "info")  # Trajectory.save's


def limited_values(d: Samples, limits: Limits):
    """(kind, sampled values) of every kind of limit the limits bound (limits.KINDS)."""
    for kind in KINDS:
        if kind.present(limits):
            values = getattr(d, kind.sampled)
            yield kind, values if values.ndim == 2 else values[:, None]


def _quadratic_roots(A, B, C) -> tuple[np.ndarray, np.ndarray]:
    """Both real roots of A x^2 + B x + C = 0, elementwise (NaN where none; one root where A
    is 0), by the cancellation-free form q = -(B + sign(B) sqrt(B^2 - 4 A C)) / 2, roots q / A
    and C / q (so a snap near 0 gives the cubic's vertex -C / B to round-off)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        q = -(B + np.where(B < 0, -1.0, 1.0) * np.sqrt(B**2 - 4 * A * C)) / 2
        return q / A, C / q


def _sdd_free_nodes(sdd_jumps: str, nodes: int) -> np.ndarray:
    """Per node, True where sdd may jump (see :class:`Trajectory`)."""
    free = np.full(nodes, sdd_jumps == "nodes")
    if sdd_jumps == "ends":
        free[[0, -2, -1]] = True
    return free


def _type_name(info) -> str:
    t = type(info)
    return f"{t.__module__}:{t.__qualname__}" if is_dataclass(info) else ""


def _typed_info(data: dict, type_name: str):
    """A saved solver diagnostics dict back as its dataclass (a solver's own, by name; any
    other name, or a field it does not know, leaves the plain dict)."""
    module, _, name = type_name.partition(":")
    if not module.startswith("spctom_casadi.solvers."):
        return data
    import importlib

    cls = getattr(importlib.import_module(module), name, None)
    if cls is None or not is_dataclass(cls):
        return data
    try:
        return cls(**data)
    except TypeError:
        return data


def _jsonable(obj):
    if is_dataclass(obj) and not isinstance(obj, type):
        return _jsonable(asdict(obj))
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.generic):
        return obj.item()
    return obj
