"""The thesis's phase-plane spline (Chapter 3, Appendix A.3): sd(s), its motion and its limits.

The trajectory is a clamped cubic spline ``sd(s)`` through (0, 0), the knots (s_k, sd_k) and
(1, 0), with the end slopes d(sd)/ds at s = 0 and s = 1 as boundary conditions (3.3, 3.4); the
parameters are ``p = (k_0, sd_1 .. sd_p, k_f)`` (3.6, before normalization). ``sd`` on a fixed
grid is linear in p, so the grid values are one matrix product (:meth:`PhaseSpline.basis`).

Motion time (A-8..A-10): between grid nodes the pseudo-jerk is constant; eliminating it from
A-8 leaves one quadratic in the step time t, solved in closed form,

    (sdd_i / 6) t^2 + ((2 sd_i + sd_{i+1}) / 3) t - (s_{i+1} - s_i) = 0,
    sddd_i = 2 (sd_{i+1} - sd_i - sdd_i t) / t^2,     sdd_{i+1} = sdd_i + sddd_i t    (A-10),

its smallest positive root taken (the first arrival at s_{i+1}).

Closing the motion (docs/method.md#closing-the-motion; not in the thesis). A curve leaving rest with
a finite slope k has sd ~ k s, so integral ds / sd diverges, and the last step into rest
generally has no root of (A-8, A-9): the recursion arrives with sdd ~ -k^2 ds, beyond the
-(2/3) sd^2 / ds from which rest is reachable in one step. Two end models:

- ``"linear"`` (the thesis's spline and steps, literally): the first step is a constant-
  acceleration start from rest, A-8, A-9 with sddd = 0: ``t_0 = 2 ds / sd_1``,
  ``sdd_0 = sd_1^2 / (2 ds)`` (the PCTOM's first step, whose secant is the thesis's normalizing
  slope, docs/method.md#end-slopes); the last step is its mirror, ``t = 2 ds / sd_{N-1}``,
  ``sdd = -sd_{N-1}^2 / (2 ds)``, so sdd jumps at node N-1 (``Motion.end_jump``). The motion
  time grows like ln(1 / ds) / k at each end as the grid is refined.
- ``"jerk"``: over eps at each end (half the way to the nearest knot) the spline is multiplied
  by ``w(r) = 1 + (r^(-1/3) - 1) beta(r)``, r = s / eps, beta the quintic smoothstep from 1 to
  0, so ``sd ~ k eps^(1/3) s^(2/3)``: the constant-pseudo-jerk start of a jerk-limited motion
  (sddd -> (2/9) k^3 eps). The last step is an A-8, A-9 step when it has a root (arriving with
  sdd <= 0, which may jump to 0 at rest, the thesis's exception of section 3.1), else the
  constant-jerk stop ``t = 3 ds / sd_{N-1}`` arriving with sdd = 0 (the two agree where the root
  disappears). sdd_0 >= 0 is chosen so that the steps carry no parasitic mode
  (:func:`_matched_march`): a jump of sdd at rest (allowed there by section 3.1), which shrinks
  with the grid. The motion time converges as the grid is refined (the study
  ``ftm_grid_sensitivity`` tabulates both).

The parasitic mode (measured; the thesis does not mention it): A-10 makes sdd_{i+1} =
2 (sd_{i+1} - sd_i) / t_i - sdd_i, which has a neutral alternating solution: an error e_i in sdd
comes back as -e_i (1 - (sd_{i+1} - sd_i) / (3 sd)), so (-1)^i e_i sd_i^(1/3) stays constant
along the whole path. Whatever error the start leaves rings to the end with the pseudo-jerk
2 e / t. After the linear model's constant-acceleration start it is ~ ds^(1/3): it shrinks only
slowly with the grid and dominates the torque-rate constraints (tests/test_spline.py).

Constraints (A-11..A-14): ``1 - max ratio`` of the torques at every node (both one-sided values
where sdd jumps) and of the torque rates at both ends of every step, with the ratios of
:func:`spctom_casadi.problem.limits.limit_ratio` (|T| / T_max for the thesis's symmetric limits:
A-11 and
A-12 in one number, likewise A-13 and A-14). The optimizer sees the worst torque and the worst
rate over all joints (the violation T(x) of A-15 is the same); per joint in
:meth:`SplineProblem.ratios`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from spctom_casadi.problem.dynamics import PathDynamics
from spctom_casadi.problem.limits import Limits, limit_ratio
from spctom_casadi.trajectory import Trajectory

END_MODELS = ("linear", "jerk")
HANDLED = ("torque", "torque_rate")  # the kinds of A-11..A-14; any other is refused


def _hermite(u: np.ndarray, h: np.ndarray, derivative: int = 0) -> np.ndarray:
    """Cubic Hermite basis (value at 0, value at 1, slope at 0, slope at 1) at u in [0, 1] on
    an interval of length h, or its derivative d/ds (``derivative=1``)."""
    u2, u3 = u * u, u * u * u
    if derivative == 0:
        return np.stack(
            [2 * u3 - 3 * u2 + 1, -2 * u3 + 3 * u2, h * (u3 - 2 * u2 + u), h * (u3 - u2)], axis=1
        )
    return np.stack(
        [(6 * u2 - 6 * u) / h, (6 * u - 6 * u2) / h, 3 * u2 - 4 * u + 1, 3 * u2 - 2 * u], axis=1
    )


def _blend(r: np.ndarray, derivative: int = 0) -> np.ndarray:
    """w(r) = 1 + (r^(-1/3) - 1) beta(r) for 0 < r < 1, else 1 (the 'jerk' end model), or
    dw/dr; beta(r) = 1 - r^3 (10 - 15 r + 6 r^2), the quintic smoothstep, so that w - 1 has a
    fourfold zero at r = 1 (w is C^3 there) and w = r^(-1/3) (1 + O(r^3)) near r = 0."""
    w = np.full_like(r, 1.0 - derivative)
    inside = (r > 0) & (r < 1)
    ri = r[inside]
    beta = 1 - ri**3 * (10 - 15 * ri + 6 * ri**2)
    if derivative == 0:
        w[inside] = 1 + (ri ** (-1 / 3) - 1) * beta
    else:
        w[inside] = -(ri ** (-4 / 3)) * beta / 3 - 30 * (ri ** (-1 / 3) - 1) * ri**2 * (1 - ri) ** 2
    return w


class PhaseSpline:
    """Clamped cubic spline sd(s) through (0, 0), the knots and (1, 0) (Chapter 3.3).

    ``knots_s``: the fixed knot locations, strictly inside (0, 1) and increasing. Parameters
    ``p = (k_0, sd_1, ..., sd_p, k_f)``: the end slopes d(sd)/ds (k_f < 0 for a stop) and the
    knot pseudo-velocities. ``end_model``: "linear" (the spline as is) or "jerk" (the ends
    blended into sd ~ s^(2/3) over ``blend`` = (eps_0, eps_1), default half the way to the
    nearest knot).
    """

    def __init__(
        self,
        knots_s: Sequence[float],
        end_model: str = "linear",
        blend: tuple[float, float] | None = None,
    ) -> None:
        ks = np.asarray(knots_s, dtype=float).ravel()
        if ks.size and (ks[0] <= 0 or ks[-1] >= 1 or np.any(np.diff(ks) <= 0)):
            raise ValueError(f"knots must increase strictly inside (0, 1), got {ks.tolist()}")
        if end_model not in END_MODELS:
            raise ValueError(f"end_model must be one of {END_MODELS}, got {end_model!r}")
        self.knots_s, self.end_model = ks, end_model
        self.nodes = np.r_[0.0, ks, 1.0]
        if blend is None:  # half the way to the nearest knot
            blend = (self.nodes[1] / 2, (1 - self.nodes[-2]) / 2)
        self.blend = (float(blend[0]), float(blend[1]))
        if not (0 < self.blend[0] <= self.nodes[1] and 0 < self.blend[1] <= 1 - self.nodes[-2]):
            raise ValueError(f"the blends {self.blend} must end before the nearest knots")
        self._values = np.zeros((self.nodes.size, self.n_params))  # y = (0, sd_1..sd_p, 0)
        self._values[1:-1, 1:-1] = np.eye(self.nodes.size - 2)
        self._slopes = self._slope_map()

    @property
    def n_params(self) -> int:
        return self.knots_s.size + 2

    def _slope_map(self) -> np.ndarray:
        """Node slopes as a linear map of p (C^2 at the knots, end slopes clamped)."""
        x, m = self.nodes, self.nodes.size
        h = np.diff(x)
        K, R = np.zeros((m, m)), np.zeros((m, m))  # K slopes = R values (+ the end slopes)
        K[0, 0] = K[-1, -1] = 1.0
        for k in range(1, m - 1):  # second-derivative continuity at node k
            K[k, k - 1], K[k, k], K[k, k + 1] = 1 / h[k - 1], 2 / h[k - 1] + 2 / h[k], 1 / h[k]
            R[k, k - 1], R[k, k + 1] = -3 / h[k - 1] ** 2, 3 / h[k] ** 2
            R[k, k] = 3 / h[k - 1] ** 2 - 3 / h[k] ** 2
        E = np.zeros((m, self.n_params))  # the clamped end slopes are p[0] and p[-1]
        E[0, 0], E[-1, -1] = 1.0, 1.0
        return np.linalg.solve(K, R @ self._values + E)

    def _spline_basis(self, s: np.ndarray, derivative: int) -> np.ndarray:
        x = self.nodes
        i = np.clip(np.searchsorted(x, s, side="right") - 1, 0, x.size - 2)
        h = x[i + 1] - x[i]
        H = _hermite((s - x[i]) / h, h, derivative)
        Y, D = self._values, self._slopes
        return H[:, :1] * Y[i] + H[:, 1:2] * Y[i + 1] + H[:, 2:3] * D[i] + H[:, 3:] * D[i + 1]

    def basis(self, s, derivative: int = 0) -> np.ndarray:
        """The matrix (len(s), n_params) with sd(s) = basis(s) @ p (end model included), or
        with d(sd)/ds(s) = basis(s, 1) @ p."""
        s = np.asarray(s, dtype=float).ravel()
        out = self._spline_basis(s, derivative)
        if self.end_model == "linear":
            return out
        (e0, e1), r0, r1 = self.blend, s / self.blend[0], (1 - s) / self.blend[1]
        w = _blend(r0) * _blend(r1)
        if derivative == 0:
            return out * w[:, None]
        dw = _blend(r0, 1) * _blend(r1) / e0 - _blend(r0) * _blend(r1, 1) / e1
        return out * w[:, None] + self._spline_basis(s, 0) * dw[:, None]

    def __call__(self, p, s) -> np.ndarray:
        """sd(s) for the parameters p."""
        return self.basis(s) @ np.asarray(p, dtype=float)


@dataclass
class Motion:
    """The A-8..A-10 steps on a grid: nodes s, sd (N+1); per step its time t, starting sdd and
    constant sddd (N each); ``end_jump``: the jump of sdd at node N-1 made by the closing step
    (0 when the last step is an A-8, A-9 step)."""

    s: np.ndarray
    sd: np.ndarray
    t: np.ndarray
    sdd: np.ndarray
    sddd: np.ndarray
    end_jump: float
    hint: tuple | None = None  # (sdd_0^2, the mode's slope) of a matched start: the next guess

    @property
    def time(self) -> float:
        return float(np.sum(self.t))

    def sdd_end(self) -> np.ndarray:
        """sdd at the end of each step (A-10)."""
        return self.sdd + self.sddd * self.t


@dataclass(frozen=True)
class Steps:
    """What the A-8..A-10 march needs of each step i of a grid (s, sd), computed once per sd
    (vectorized) and held as lists of Python floats, which the sequential march reads fastest:
    ``h2`` = 2 (s_{i+1} - s_i), ``b`` = (2 sd_i + sd_{i+1}) / 3, ``rise`` = sd_{i+1} - sd_i,
    ``sd`` = sd_i. Each is the same floating-point operation the scalar form of A-8, A-9 does
    (doubling is exact), so the march is bitwise that of the formulas written out per step."""

    h2: list[float]
    b: list[float]
    rise: list[float]
    sd: list[float]

    @classmethod
    def of(cls, s: np.ndarray, sd: np.ndarray) -> Steps:
        s, sd = np.asarray(s, dtype=float), np.asarray(sd, dtype=float)
        lo, hi = sd[:-1], sd[1:]
        return cls(
            (2 * np.diff(s)).tolist(), ((2 * lo + hi) / 3).tolist(), (hi - lo).tolist(), lo.tolist()
        )


def _march(steps: Steps, a: float, start: int, stop: int):
    """Steps start .. stop-1 by A-8..A-10 from sdd_start = a: lists (t, sdd, sddd) and the sdd
    reached at node ``stop``, or None when a step is inadmissible. Each step: the smallest
    positive root t of (sdd_i / 6) t^2 + ((2 sd_i + sd_{i+1}) / 3) t - h_i = 0 (A-8 and A-9
    with the jerk eliminated), in a form free of cancellation; none when the discriminant is
    negative, or when sd(tau) dips below zero inside the step. A plain loop over Python
    floats: the recursion is sequential, and numpy's per-call overhead would dominate."""
    t, sdd, sddd = [], [], []
    put_t, put_sdd, put_sddd, sqrt = t.append, sdd.append, sddd.append, math.sqrt
    h2, b, rise, sd = steps.h2, steps.b, steps.rise, steps.sd
    for i in range(start, stop):
        bi, hi2 = b[i], h2[i]
        disc = bi * bi + a * hi2 / 3  # b^2 + 2 a h / 3
        if disc < 0:
            return None
        den = bi + sqrt(disc)
        if den <= 0:
            return None
        ti = hi2 / den
        j = 2 * (rise[i] - a * ti) / (ti * ti)
        if j > 0 and 0 < -a < j * ti and sd[i] - a * a / (2 * j) < -1e-12:
            return None  # sd(tau), quadratic in tau, has its minimum inside and below 0
        put_t(ti)
        put_sdd(a)
        put_sddd(j)
        a += j * ti
    return t, sdd, sddd, a


class _Mode:
    """Amplitude J of the alternating (parasitic) mode of the A-10 recursion in sdd - curve,
    from its filtered second difference times sd^(1/3) (the mode keeps (-1)^i e_i sd_i^(1/3)
    constant), averaged over the nodes N/8 .. N/4 (after the start has settled). The weights
    (-1)^i sd_i^(1/3) and the curve's window do not depend on the trial: computed once."""

    def __init__(self, curve: np.ndarray, sd: np.ndarray) -> None:
        N = sd.size - 1
        i = np.arange(max(2, N // 8), max(4, N // 4))
        self.window = slice(int(i[0]) - 1, int(i[-1]) + 2)
        self.curve = curve[self.window]
        # the filter's 1/4 goes into the weights and the mean is sum / count: dividing by a
        # power of 2 is exact, so J is bitwise the mean of (second difference / 4) x weight
        self.weight = (-1.0) ** i * np.cbrt(sd[i]) / 4
        self.count = float(i.size)

    def __call__(self, sdd: list) -> float:
        e = np.asarray(sdd[self.window]) - self.curve
        return float(np.add.reduce((e[:-2] - 2 * e[1:-1] + e[2:]) * self.weight)) / self.count


def _next_start(p0, p1, lo, hi, slope: float | None) -> float:
    """The next v = sdd_0^2 to try: a secant step (Newton with ``slope``), bisection inside a
    bracket [lo, hi] (mode values of opposite signs) when it leaves it, halfway back from an
    inadmissible trial; never below 0. In v the mode is nearly linear (in sdd_0 it is flat at
    0: J ~ J(0) - c sdd_0^2)."""
    if p1[1] is None:
        return 0.5 * (p0[0] + p1[0])
    v = p1[0] - p1[2] / slope if slope else 0.5 * p1[0]
    if lo is not None and hi is not None and not min(lo[0], hi[0]) < v < max(lo[0], hi[0]):
        v = 0.5 * (lo[0] + hi[0])
    return max(v, 0.0)


def _matched_march(steps: Steps, sd: np.ndarray, curve: np.ndarray, hint):
    """The march from the sdd_0 >= 0 that zeroes the parasitic mode (see :func:`phase_steps`),
    and the hint (sdd_0^2, dJ/d(sdd_0^2)) for the next call. Newton from ``hint`` (the last
    answer) if it is admissible, else a secant from 0 and a probe at a tenth of the curve's sdd
    at node 1; then secant steps in v = sdd_0^2, safeguarded by bisection once the root is
    bracketed. The trials march only as far as :class:`_Mode` looks, the winner then on to the
    end. Returns (None, None) if no trial is admissible."""
    N = sd.size - 1
    # the mode's pseudo-jerk is ~ 2 J sd^(2/3) / ds: stop when that is 1e-4 of sdd's scale / ds
    tiny = 1e-4 / N * float(np.max(np.abs(curve))) * float(np.cbrt(np.max(sd)))
    stop = max(4, N // 4) + 1
    mode = _Mode(curve, sd)

    def trial(v: float):
        run = _march(steps, math.sqrt(v), 0, stop)
        return v, run, (math.inf if run is None else mode(run[1] + [run[3]]))

    p0 = p1 = trial(hint[0]) if hint else None
    slope = hint[1] if hint else None
    if p1 is None or p1[1] is None:
        p0, p1 = trial(0.0), trial((0.1 * max(float(curve[1]), 1e-9)) ** 2)
        slope = (p1[2] - p0[2]) / p1[0] if p0[1] is not None and p1[1] is not None else None
    lo = hi = None
    for _ in range(16):
        if p1[1] is not None:
            lo, hi = (p1, hi) if p1[2] > 0 else (lo, p1)
            if abs(p1[2]) <= tiny:
                break
        v = _next_start(p0, p1, lo, hi, slope)
        if v == p1[0]:
            break  # at sdd_0 = 0 with the root below: a start moving backwards; the mode stays
        if p1[1] is not None and p0[1] is not None and p1[0] != p0[0]:
            slope = (p1[2] - p0[2]) / (p1[0] - p0[0])
        p0, p1 = (p1 if p1[1] is not None else p0), trial(v)
    good = [p for p in (p0, p1, lo, hi) if p is not None and p[1] is not None]
    if not good:
        return None, None
    best = min(good, key=lambda p: abs(p[2]))
    t, sdd, sddd, a_stop = best[1]
    rest = _march(steps, a_stop, stop, N - 1)
    if rest is None:
        return None, None
    return (t + rest[0], sdd + rest[1], sddd + rest[2], rest[3]), (best[0], slope)


def phase_steps(
    s: np.ndarray,
    sd: np.ndarray,
    end_model: str = "linear",
    curve_sdd: np.ndarray | None = None,
    hint=None,
) -> Motion | None:
    """The motion through the grid nodes (s, sd), rest to rest (A-8..A-10 and the end model of
    the module docstring), or None if inadmissible (sd <= 0 inside, a step without a root).
    ``curve_sdd``, the curve's sdd = sd d(sd)/ds at the nodes: choose sdd_0 >= 0 so that the
    steps carry no parasitic mode (:func:`_matched_march`; ``hint``: Motion.hint of a nearby
    call); without it sdd_0 is the end model's (constant acceleration or jerk from rest)."""
    N = s.size - 1
    if N < 3 or sd[0] != 0 or sd[-1] != 0 or not np.all(sd[1:-1] > 0):
        return None
    steps = Steps.of(s, sd)
    if curve_sdd is not None and N >= 16:
        run, hint = _matched_march(steps, sd, curve_sdd, hint)
    else:  # constant acceleration (linear) or constant jerk (jerk) from rest
        a0 = float(sd[1]) ** 2 / (2 * float(s[1] - s[0])) if end_model == "linear" else 0.0
        run = _march(steps, a0, 0, N - 1)
    if run is None:
        return None
    t, sdd, sddd, a = run
    last = _march(steps, a, N - 1, N) if end_model == "jerk" else None
    if last is None:
        h_last, sd_last = float(s[-1] - s[-2]), float(sd[-2])
        last = _closing_step(h_last, sd_last, end_model)
        a_last = -sd_last / last[0] - last[1] * last[0] / 2  # A-8 with sd_N = 0
    else:  # an step into rest
        last, a_last = (last[0][0], last[2][0]), a
    t.append(last[0])
    sdd.append(a_last)
    sddd.append(last[1])
    return Motion(s, sd, np.array(t), np.array(sdd), np.array(sddd), a_last - a, hint)


def _closing_step(h: float, sd: float, end_model: str) -> tuple[float, float]:
    """(t, sddd) of the last step into rest, the mirror of the end model's start: constant
    deceleration (t = 2 h / sd) or constant jerk arriving with sdd = 0 (t = 3 h / sd)."""
    if end_model == "linear":
        return 2 * h / sd, 0.0
    t = 3 * h / sd
    return t, 2 * sd / t**2


def _joint_ratios(values: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Worst limit ratio of each joint over all samples (limit_ratio, joint by joint)."""
    return np.array(
        [limit_ratio(values[:, [j]], lo[[j]], hi[[j]]).max() for j in range(values.shape[1])]
    )


class SplineProblem:
    """Motion time f(x) and constraints g(x) >= 0 of the normalized variables x (3.6), on a
    fixed s grid whose path coefficients are evaluated once.

    ``scale``: the normalizers, ``p = scale * x`` (the PCTOM's end slopes and knot sd).
    ``grid``: the number of uniform intervals or the grid itself. ``margin``: the limits are
    taken as shrunk about their midpoints by this fraction (a back-off, 0 normally).
    ``cancel_mode``: choose sdd_0 so that the steps carry no parasitic mode (:func:`phase_steps`).
    The last evaluation is cached, so f and g at the same x cost one motion. With
    ``cancel_mode`` the secant starts from the last answer, so f(x) is reproducible to the
    secant's tolerance only.
    """

    def __init__(
        self,
        dynamics: PathDynamics,
        limits: Limits,
        spline: PhaseSpline,
        scale: Sequence[float],
        grid: int | Sequence[float] = 250,
        cancel_mode: bool = False,
    ) -> None:
        limits.check_robot(dynamics.n)
        if not limits.has_jerk:
            raise ValueError("the spline SPCTOM needs jerk limits (use the PCTOM for torque only)")
        other = [k.name for k in limits.kinds if k.name not in HANDLED]
        if other:
            raise ValueError(
                "the spline SPCTOM bounds torques and torque rates only (A-11..A-14)"
                f"; use solve_ipopt for {', '.join(other)} limits"
            )
        s = np.linspace(0.0, 1.0, int(grid) + 1) if np.isscalar(grid) else np.asarray(grid, float)
        if s.size < 4 or s[0] != 0 or s[-1] != 1 or np.any(np.diff(s) <= 0):
            raise ValueError("the grid must increase strictly from 0 to 1, >= 3 intervals")
        self.dynamics, self.limits, self.spline, self.s = dynamics, limits, spline, s
        self.scale = np.asarray(scale, dtype=float)
        self.margin = 0.0
        self._basis = spline.basis(s) * self.scale  # sd on the grid = basis @ x
        self._basis[[0, -1]] = 0.0  # rest at both ends, exactly
        self._slope = spline.basis(s, 1) * self.scale if cancel_mode else None
        co = dynamics.evaluate(s)  # once: the grid is fixed, the coefficients do not depend on x
        N = s.size - 1  # the rows of :meth:`values`: every step's start node, then its end node
        self._ends = co.slice(np.r_[np.arange(N), np.arange(1, N + 1)])
        rows = 2 * N  # the limits per entry of those rows flattened (joint fastest)
        self._row_limits = [
            (np.tile(limits.torque_min, rows), np.tile(limits.torque_max, rows)),
            (np.tile(limits.jerk_min, rows), np.tile(limits.jerk_max, rows)),
        ]
        self.evaluations = 0
        self.forget()

    def forget(self) -> None:
        """Drop the cached motion and the secant's hint: what follows does not depend on the
        points evaluated before (an FTM run then gives the same result wherever it runs)."""
        self._key, self._motion, self._hint = None, None, None

    def __getstate__(self) -> dict:
        """For a worker process: everything but the PathDynamics (its CasADi Functions), which
        only :meth:`trajectory` needs; the motion time and the constraints are all numpy."""
        return self.__dict__ | {"dynamics": None}

    def sd(self, x) -> np.ndarray:
        return self._basis @ np.asarray(x, dtype=float)

    def motion(self, x) -> Motion | None:
        """The A-8..A-10 motion of x, or None if inadmissible (cached for the last x)."""
        x = np.asarray(x, dtype=float)
        key = x.tobytes()
        if key != self._key:
            self.evaluations += 1
            sd = self.sd(x)
            curve = None if self._slope is None else sd * (self._slope @ x)  # sdd = sd sd'
            m = phase_steps(self.s, sd, self.spline.end_model, curve, self._hint)
            if m is not None and m.hint is not None:
                self._hint = m.hint  # the next x is usually close: a good first guess
            self._key, self._motion = key, m
        return self._motion

    def time(self, x) -> float:
        """The motion time (3.5 on the grid, A-8..A-10); inf when x is inadmissible."""
        m = self.motion(x)
        return math.inf if m is None else m.time

    def values(self, m: Motion) -> tuple[np.ndarray, np.ndarray]:
        """Torques (2.37) and torque rates (2.31) at both ends of every step, shape (2N, n)."""
        sd = np.concatenate([m.sd[:-1], m.sd[1:]])
        sdd = np.concatenate([m.sdd, m.sdd_end()])
        sddd = np.concatenate([m.sddd, m.sddd])
        return self._ends.torque(sd, sdd), self._ends.torque_rate(sd, sdd, sddd)

    def ratios(self, m: Motion) -> tuple[np.ndarray, np.ndarray]:
        """Per joint, the worst torque and torque-rate ratios at the grid nodes (A-11..A-14)."""
        torque, rate, lim = *self.values(m), self.limits
        return (
            _joint_ratios(torque, lim.torque_min, lim.torque_max),
            _joint_ratios(rate, lim.jerk_min, lim.jerk_max),
        )

    def constraints(self, x) -> np.ndarray:
        """g(x) >= 0: ``1 - ratio / (1 - margin)`` for the worst torque and the worst torque
        rate over all joints (the violation T(x) of A-15 is the same as with the 4n constraints
        A-11..A-14, one per joint and side); -inf for an inadmissible x."""
        m = self.motion(x)
        if m is None:
            return np.full(2, -math.inf)
        torque, rate = self.values(m)
        # one row of all samples and joints: numpy's max along a 2- or 3-long axis costs
        # more than the whole rest of the constraints; the ratios themselves are the same
        (t_lo, t_hi), (j_lo, j_hi) = self._row_limits
        worst = (
            limit_ratio(torque.reshape(1, -1), t_lo, t_hi)[0],
            limit_ratio(rate.reshape(1, -1), j_lo, j_hi)[0],
        )
        return 1.0 - np.array(worst) / (1.0 - self.margin)

    def trajectory(self, x, method: str = "ftm", info: dict | None = None) -> Trajectory:
        """The piecewise-cubic Trajectory of x: the A-8..A-10 steps themselves (not certified)."""
        m = self.motion(x)
        if m is None:
            raise ValueError("inadmissible spline: no motion to build")
        t = np.r_[0.0, np.cumsum(m.t)]
        return Trajectory(
            self.dynamics, self.limits, t, m.s, m.sd, m.sdd, m.sddd, method, info=dict(info or {})
        )
