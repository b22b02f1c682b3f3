"""SPCTOM to optimality: a direct transcription solved by Ipopt (thesis section 2.3.6).

States x = (s, sd, sdd), control the pseudo-jerk u = sddd, piecewise constant on N intervals of
equal length h = T / N, free final time T minimized (2.59-2.63, without the SMVLC, which the
torque and jerk constraints imply). The triple integrator (2.61) is linear, so the
discretization is exact:

    s+   = s + sd h + sdd h^2/2 + u h^3/6,   sd+ = sd + sdd h + u h^2/2,   sdd+ = sdd + u h.

Limits: torque ``A sdd + B sd^2 + Cg`` and jerk ``a u + b sd sdd + c sd^3 + d sd`` through the
exact coefficient Function of :class:`PathDynamics`, at the start of every interval and at
``check_points`` interior points (jerk also at the interval's end, since it jumps at nodes).
Each constraint is normalized, ``(2 v - (hi + lo)) / (hi - lo)`` in [-1 + m, 1 - m], with the
ranges as NLP *parameters*: a solve with other limits reuses the built solver.

Between-node safety (decision): interior check points (default 1, the midpoint), then the
dense check of the returned Trajectory; if it fails by more than 0.1 %, the back-off m is
raised to the measured excess and the NLP re-solved warm (at most ``max_backoffs`` times;
:mod:`spctom_casadi.solvers.certify`, as every solver).
"""

from __future__ import annotations

import functools
import hashlib
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from types import SimpleNamespace
from typing import NamedTuple

import casadi as ca
import numpy as np

from spctom_casadi.errors import PlanningError, Status
from spctom_casadi.problem.constraints import (
    second_order,
    second_order_bounds,
    third_order,
    third_order_bounds,
)
from spctom_casadi.problem.dynamics import PathDynamics
from spctom_casadi.problem.limits import Limits
from spctom_casadi.solvers.certify import (
    MAX_BACKOFFS,
    TOLERANCE,
    SolverInfo,
    certify_with_backoff,
)
from spctom_casadi.solvers.compiled import NlpSource
from spctom_casadi.trajectory import Trajectory

FAIL_STATUS = {
    "Infeasible_Problem_Detected": Status.INFEASIBLE,
    "User_Requested_Stop": Status.INTERRUPTED,
}


@dataclass(kw_only=True)
class IpoptInfo(SolverInfo):
    """The transcription's diagnostics: Ipopt's last status and its iterations over every
    back-off solve, the grid, its check points, the NLP build time; after
    :func:`solve_ipopt`, ``mesh`` ((N, T) of every grid solved) and the ``guess``'s method."""

    intervals: int
    check_points: int
    ipopt_status: str = ""
    ipopt_iterations: int = 0
    build_seconds: float = 0.0
    mesh: list[tuple[int, float]] = field(default_factory=list)
    guess: str = ""
    nlp_code: str = ""  # which code evaluated the NLP: compiled C or the CasADi VM


class NlpSymbols(NamedTuple):
    """The NLP's symbols: decision vector w, parameters p, constraints g(w, p) (for
    derivative checks of the built problem)."""

    w: ca.MX
    p: ca.MX
    g: ca.MX


IPOPT_OPTIONS = {
    "ipopt.print_level": 0,
    "print_time": False,
    "ipopt.tol": 1e-9,
    "ipopt.max_iter": 3000,
    "ipopt.sb": "yes",
    "ipopt.mu_strategy": "adaptive",
    # MUMPS without its scaling, QAMD ordering, pivot tolerance 1e-8: the KKT rows are
    # normalized already; Ipopt's own time per iteration 7.7 -> 5.2 ms on the elbow (issue
    # 13's prototype), the UR5's cold solve 1.6 -> 0.7 s; the same status, T (8 digits) and
    # iterations on the robustness --quick problems (benchmarks/bench_speed_results.md).
    "ipopt.mumps_scaling": 0,
    "ipopt.mumps_permuting_scaling": 0,
    "ipopt.mumps_pivot_order": 2,
    "ipopt.mumps_pivtol": 1e-8,
}
# A re-solve from the last solution and its multipliers (same limits: 1 iteration; jerk
# limits x0.8 ... x1.2: 14-23 instead of 47-61 cold; without the multipliers the re-solve is
# erratic). The pushes off the bounds are tiny: the start is already interior and optimal.
WARM_OPTIONS = {
    "ipopt.warm_start_init_point": "yes",
    "ipopt.warm_start_bound_push": 1e-6,
    "ipopt.warm_start_bound_frac": 1e-6,
    "ipopt.warm_start_slack_bound_push": 1e-6,
    "ipopt.warm_start_slack_bound_frac": 1e-6,
    "ipopt.warm_start_mult_bound_push": 1e-6,
    "ipopt.mu_init": 1e-6,
}


def coefficient_function(
    dyn: PathDynamics, limits: Limits, kind: str = "spline", knots: int = 2001
) -> ca.Function:
    """s -> (K2, K3): the coefficients of every second-order row (r2 x 4: P, Q, R, S) and
    third-order row (r3 x 6: a, b, c, d, e, f) of :mod:`spctom_casadi.problem.constraints` for the
    kinds of
    limit in ``limits``; the exact Function, or its cubic B-spline on ``knots``.

    Decision: the default is the spline through the exact values on a fine grid. The exact
    Function differentiated twice inside every Ipopt iteration costs several times more per
    solve (benchmarks/bench_ipopt.py); the spline's worst error is ~1e-7 of each
    coefficient function's maximum (measured on 20001 points: 1.05e-7 elbow parabolic, 1.1e-8
    circular, 5e-12 SCORBOT line; largest near the ends, where the fourth derivative is), its
    motion times agree with the exact Function's to ~1e-8 (tests/test_transcription.py), and
    every returned trajectory is certified against the exact Functions by the dense check
    anyway.
    """
    if kind not in ("spline", "exact"):
        raise ValueError(f"coefficients must be 'exact' or 'spline', got {kind!r}")
    if kind == "exact":
        s = ca.SX.sym("s")
        co = SimpleNamespace(**dyn.function(s=s))
        K2, K3 = _row_matrices(co, limits, ca.horzcat)
        return ca.Function("K", [s], [K2, K3])
    return spline_function(*coefficient_data(dyn, limits, knots))


def coefficient_data(dyn: PathDynamics, limits: Limits, knots: int = 2001):
    """The spline's data: the knots, the exact row coefficients on them (knots x outputs) of
    the outputs that are not identically zero, their indices, and the row counts (r2, r3)."""
    grid = np.linspace(0.0, 1.0, knots)
    K2, K3 = _row_matrices(dyn.evaluate(grid), limits, lambda *c: np.stack(c, axis=2))
    flat = np.concatenate([K2.reshape(knots, -1), K3.reshape(knots, -1)], axis=1)
    # Only the coefficients that are not identically zero (no friction: S, e, f; joint
    # velocity rows: P, R) go through the spline; the zeros stay constants, so the interval
    # expressions and their derivatives drop those terms (a 6-axis arm: 84 -> 42 outputs).
    live = np.flatnonzero(np.any(flat != 0.0, axis=0))
    return grid, flat[:, live], live, (K2.shape[1], K3.shape[1])


def spline_function(grid, values, live, rows) -> ca.Function:
    """s -> (K2, K3) through the cubic B-spline of :func:`coefficient_data`'s values."""
    # the fit through the knots by QR: 2.4x faster to build than the default csparse
    # (15 vs 37 ms for 30 outputs), the same coefficients to round-off (issue 13)
    spline = ca.interpolant(
        "K", "bspline", [grid], values.ravel(), {"linear_solver": "qr"}
    )  # output fastest
    (r2, r3), s = rows, ca.SX.sym("s")
    v = ca.SX.zeros(4 * r2 + 6 * r3)
    # the spline is zero outside its grid: clamp s (between-node points may overshoot 1)
    v[live.tolist()] = spline(ca.fmin(ca.fmax(s, 0.0), 1.0))
    K2s = ca.reshape(v[: 4 * r2], 4, r2).T
    K3s = ca.reshape(v[4 * r2 :], 6, r3).T
    return ca.Function("K", [s], [K2s, K3s])


def _row_matrices(co, limits: Limits, stack):
    """The row coefficients side by side: (..., r2, 4) and (..., r3, 6)."""
    r2, r3 = second_order(co, limits), third_order(co, limits)
    return stack(*r2.coeffs), stack(*r3.coeffs)


def _interval_function(K: ca.Function, r2: int, r3: int, fractions: np.ndarray) -> ca.Function:
    """Defects and normalized row values of one interval (mapped over all N)."""
    x0, x1 = ca.SX.sym("x0", 3), ca.SX.sym("x1", 3)
    u, h = ca.SX.sym("u"), ca.SX.sym("h")
    mid2, rng2, mid3, rng3 = (
        ca.SX.sym(k, r) for k, r in (("mid2", r2), ("rng2", r2), ("mid3", r3), ("rng3", r3))
    )
    second, third = [], []
    for k, f in enumerate(fractions):
        s, sd, sdd = _advance(x0, u, f * h)
        K2, K3 = K(s)
        v2 = K2[:, 0] * sdd + K2[:, 1] * sd**2 + K2[:, 2] + K2[:, 3] * sd
        v3 = (
            K3[:, 0] * u
            + K3[:, 1] * sd * sdd
            + K3[:, 2] * sd**3
            + K3[:, 3] * sd
            + K3[:, 4] * sdd
            + K3[:, 5] * sd**2
        )
        if k < len(fractions) - 1:  # second-order rows are continuous: end = next start
            second.append((2 * v2 - mid2) / rng2)
        third.append((2 * v3 - mid3) / rng3)
    defect = ca.vertcat(*_advance(x0, u, h)) - x1
    return ca.Function(
        "interval",
        [x0, x1, u, h, mid2, rng2, mid3, rng3],
        [defect, ca.vertcat(*second), ca.vertcat(*third)],
    )


def _advance(x, u, tau):
    """Exact state of the triple integrator after time tau with constant jerk u."""
    s, sd, sdd = x[0], x[1], x[2]
    return (
        s + sd * tau + sdd * tau**2 / 2 + u * tau**3 / 6,
        sd + sdd * tau + u * tau**2 / 2,
        sdd + u * tau,
    )


@dataclass
class _Layout:
    """Where the steps H, states X and controls U sit in the decision vector.

    Each interval has its own step h_k, tied to its neighbours by the linear constraints
    h_{k+1} = h_k (so T = N h): with a single T variable the Hessian of the Lagrangian has a
    dense row and column, and its colouring (hence every Ipopt iteration) grew like N^2.
    """

    N: int

    def split(self, w):
        N = self.N
        H = ca.reshape(w[:N], 1, N)
        X = ca.reshape(w[N : N + 3 * (N + 1)], 3, N + 1)
        U = ca.reshape(w[N + 3 * (N + 1) :], 1, N)
        return H, X, U

    def join(self, T, X, U) -> np.ndarray:
        H = np.full(self.N, T / self.N)
        return np.concatenate([H, np.asarray(X).T.ravel(), np.asarray(U).ravel()])

    @property
    def size(self) -> int:
        return 3 * (self.N + 1) + 2 * self.N


class Transcription:
    """The NLP for one path and grid size, built once and solved for any limits and guess."""

    def __init__(
        self,
        dynamics: PathDynamics,
        intervals: int = 200,
        check_points: int = 1,
        coefficients: str = "spline",
        ipopt_options: dict | None = None,
        limits: Limits | None = None,
        compile="auto",
    ) -> None:
        """``ipopt_options`` go to casadi.nlpsol (e.g. ``{"expand": True}`` trades a build
        time growing with N for ~1.5x faster iterations; benchmarks/bench_ipopt.py).

        ``compile``: the NLP functions as cached compiled C (:mod:`.compiled`): ``"auto"``
        loads the cached library, else solves on the CasADi virtual machine and compiles in
        the background for the next run; ``True`` compiles now (seconds); ``False`` never.
        ``info["nlp_code"]`` of every result says which ran."""
        if intervals < 4:
            raise ValueError(f"need at least 4 intervals, got {intervals}")
        t0 = time.perf_counter()
        self.dynamics, self.N, self.n = dynamics, intervals, dynamics.n
        self.layout = _Layout(intervals)
        fractions = np.linspace(0.0, 1.0, check_points + 2)
        self.points = fractions.size
        self.template = limits or _default_template(self.n)
        self.last_solution: np.ndarray | None = None  # the start of a solve without a guess
        self.kinds = _kinds(self.template)
        self._fractions = fractions
        if coefficients == "spline":
            data = coefficient_data(dynamics, self.template)
            self._r, self._coefficients = data[3], functools.partial(spline_function, *data)
            key_code = _data_digest(data, fractions)
        else:
            K = coefficient_function(dynamics, self.template, coefficients)
            self._r, self._coefficients = (K.size_out(0)[0], K.size_out(1)[0]), lambda: K
            key_code = self._interval
        self._build(ipopt_options or {}, compile, coefficients, key_code)
        self.build_seconds = time.perf_counter() - t0

    def _build(self, options: dict, compile, coefficients: str, key_code) -> None:
        """The Ipopt solver: from the cached library if there is one (then the CasADi graph
        of the NLP is never built: 26 -> 4 ms on the elbow), else from the graph."""
        N, (r2, r3) = self.N, self._r
        self._ng = (4 * N - 1, N * r2 * (self.points - 1), N * r3 * self.points)
        self._options = IPOPT_OPTIONS | options
        description = self._code_description(options, coefficients)
        self._source = NlpSource(lambda: self._graph[1], description, key_code, compile)
        self.solver, self._cold_code = self._source.solver("spctom", self._options)
        self._warm: tuple[ca.Function, str] | None = None
        self._multipliers: tuple | None = None

    @functools.cached_property
    def _interval(self) -> ca.Function:
        r2, r3 = self._r
        return _interval_function(self._coefficients(), r2, r3, self._fractions)

    @property
    def symbols(self) -> NlpSymbols:
        """The NLP's symbols (for derivative checks of the built problem)."""
        return self._graph[0]

    @property
    def constraints(self) -> ca.Function:
        """g(w, p): the constraint rows."""
        w, p, g = self.symbols
        return ca.Function("g", [w, p], [g])

    @functools.cached_property
    def _graph(self) -> tuple[NlpSymbols, dict]:
        """The NLP's CasADi graph: its symbols and the nlpsol dict."""
        N, (r2, r3) = self.N, self._r
        w = ca.MX.sym("w", self.layout.size)
        p = ca.MX.sym("p", 2 * r2 + 2 * r3 + 1)  # mid2, rng2, mid3, rng3, margin
        H, X, U = self.layout.split(w)
        cuts = np.cumsum([0, r2, r2, r3, r3])
        prm = [ca.repmat(p[cuts[k] : cuts[k + 1]], 1, N) for k in range(4)]
        defect, torque, jerk = self._interval.map(N)(X[:, :-1], X[:, 1:], U, H, *prm)
        scale = 1 / (1 - p[-1])  # the back-off: |normalized value| <= 1 - margin
        g = ca.vertcat(
            ca.vec(defect), ca.vec(H[1:] - H[:-1]), scale * ca.vec(torque), scale * ca.vec(jerk)
        )
        assert (g.numel(), torque.numel(), jerk.numel()) == (sum(self._ng), *self._ng[1:])
        return NlpSymbols(w, p, g), {"x": w, "p": p, "f": ca.sum2(H), "g": g}

    def _code_description(self, options: dict, coefficients: str) -> str:
        """What defines the generated C besides the interval Function: the grid, the
        CasADi-level options, and the source of the code that assembles the NLP."""
        dyn = self.dynamics
        casadi_opts = {k: v for k, v in sorted(options.items()) if not k.startswith("ipopt.")}
        return (
            f"{dyn.robot.name}_{dyn.path.name}_N{self.N}_p{self.points}_{'-'.join(self.kinds)}"
            f"_{coefficients}_{casadi_opts}_{_source_hash()}"
        )

    def _solve_nlp(self, w0, p, bounds, warm: bool) -> dict:
        """One Ipopt call; ``warm`` starts from the stored multipliers of the last call (a
        warm start that fails is redone cold from the same point)."""
        lbx, ubx, lbg, ubg = bounds
        args = {"x0": w0, "p": p, "lbx": lbx, "ubx": ubx, "lbg": lbg, "ubg": ubg}
        sol = None
        if warm and self._multipliers is not None:
            if self._warm is None:
                self._warm = self._source.solver("spctom_warm", self._options | WARM_OPTIONS)
            solver, self._code = self._warm
            lam_x, lam_g = self._multipliers
            sol = solver(**args, lam_x0=lam_x, lam_g0=lam_g)
            self._stats = solver.stats()
        if sol is None or not self._stats["success"]:
            sol, self._code = self.solver(**args), self._cold_code
            self._stats = self.solver.stats()
        self._multipliers = (sol["lam_x"], sol["lam_g"])
        return sol

    def _bounds(self, t_max: float):
        N, lay = self.N, self.layout
        lbx, ubx = np.full(lay.size, -np.inf), np.full(lay.size, np.inf)
        lbx[:N], ubx[:N] = 1e-3 / N, t_max / N
        X_lb = np.tile([0.0, 0.0, -np.inf], (N + 1, 1))
        X_ub = np.tile([1.0, np.inf, np.inf], (N + 1, 1))
        X_lb[0] = X_ub[0] = [0, 0, 0]
        X_lb[-1] = X_ub[-1] = [1, 0, 0]
        lbx[N : N + 3 * (N + 1)], ubx[N : N + 3 * (N + 1)] = X_lb.ravel(), X_ub.ravel()
        nd, nt, nj = self._ng
        lbg = np.r_[np.zeros(nd), -np.ones(nt + nj)]
        ubg = np.r_[np.zeros(nd), np.ones(nt + nj)]
        return lbx, ubx, lbg, ubg

    def parameters(self, limits: Limits, margin: float) -> np.ndarray:
        """NLP parameters: mid-sums and ranges of every row's bounds, and the back-off."""
        lo2, hi2, _ = second_order_bounds(limits)
        lo3, hi3, _ = third_order_bounds(limits)
        return np.r_[hi2 + lo2, hi2 - lo2, hi3 + lo3, hi3 - lo3, margin]

    def solve(
        self,
        limits: Limits,
        guess: Trajectory | None = None,
        *,
        progress: Callable[[str], None] | None = None,
        tolerance: float = TOLERANCE,
        max_backoffs: int = MAX_BACKOFFS,
        max_time: float | None = None,
    ) -> Trajectory:
        """Minimum-time motion within ``limits`` from the initial guess ``guess``, certified
        (:func:`~spctom_casadi.solvers.certify.certify_with_backoff`: a back-off re-solve
        starts warm from the last solution).

        Without a guess the last solution of this NLP is the start (a warm re-plan, e.g. with
        new jerk limits). ``max_time`` bounds the motion time (default 100x the guess's): a
        problem with no motion below it is reported by Ipopt as infeasible and raised as
        PlanningError.
        """
        _check_limits(limits, self.n)
        if _kinds(limits) != self.kinds:
            raise ValueError(
                f"this NLP has rows for {self.kinds}, the limits have "
                f"{_kinds(limits)}: build a Transcription with limits=..."
            )
        w0, t0 = self._start(guess), time.perf_counter()
        t_guess = float(np.sum(w0[: self.N]))
        if max_time is not None:
            w0[: self.N] = np.fmin(w0[: self.N], max_time / self.N)
        lbx, ubx, lbg, ubg = self._bounds(t_max=max_time or 100 * t_guess)
        iterations, warm = 0, guess is None

        def plan(margin: float) -> Trajectory:
            nonlocal w0, iterations, warm
            sol = self._solve_nlp(w0, self.parameters(limits, margin), (lbx, ubx, lbg, ubg), warm)
            stats, warm = self._stats, True  # a back-off re-solve starts warm
            iterations += int(stats["iter_count"])
            info = self._info(stats, iterations, margin, time.perf_counter() - t0)
            if not stats["success"]:
                status = FAIL_STATUS.get(stats["return_status"], Status.NOT_CONVERGED)
                raise PlanningError(status, f"Ipopt: {stats['return_status']}", info)
            w0 = np.asarray(sol["x"]).ravel()  # a back-off re-solve starts from here
            return self.trajectory(w0, limits, info)

        traj = certify_with_backoff(
            plan, max_backoffs=max_backoffs, tolerance=tolerance, progress=progress
        )
        self.last_solution = w0.copy()
        return traj

    def _start(self, guess: Trajectory | None) -> np.ndarray:
        if guess is not None:
            return self.initial_point(guess)
        if self.last_solution is None:
            raise ValueError("no guess given and no earlier solution to start from")
        return self.last_solution.copy()

    def _info(self, stats: dict, iterations: int, margin: float, seconds: float) -> IpoptInfo:
        return IpoptInfo(
            ipopt_status=stats["return_status"],
            ipopt_iterations=iterations,
            intervals=self.N,
            check_points=self.points - 2,
            margin=margin,
            build_seconds=self.build_seconds,
            solve_seconds=seconds,
            nlp_code=self._code,
        )

    def initial_point(self, guess: Trajectory) -> np.ndarray:
        """Decision vector from any Trajectory, sampled at N + 1 equal time steps."""
        T = guess.motion_time
        t = np.linspace(guess.t[0], guess.t[-1], self.N + 1)
        s, sd, sdd, _ = guess.state(t)
        sdd = np.r_[sdd[:-1], 0.0]
        U = np.diff(sdd) / (T / self.N)
        return self.layout.join(T, np.vstack([s, sd, sdd]), U)

    def trajectory(self, w: np.ndarray, limits: Limits, info: IpoptInfo) -> Trajectory:
        H, X, U = (np.asarray(v) for v in self.layout.split(ca.DM(w)))
        t = np.r_[0.0, np.cumsum(H.ravel())]
        # Ipopt may relax the bound sd >= 0 by ~1e-8 (bound_relax_factor): clip it.
        return Trajectory(
            self.dynamics,
            limits,
            t,
            X[0],
            np.fmax(X[1], 0.0),
            X[2, :-1],
            U.ravel(),
            "ipopt",
            info=info,
        )


def _data_digest(data, fractions: np.ndarray) -> str:
    """A hash of what defines the interval code besides this module's source (in the
    description): the spline's knots, values and live outputs, the row counts and the check
    points' fractions. As the serialized interval Function would, without building it."""
    grid, values, live, rows = data
    digest = hashlib.sha256(repr((rows, values.shape)).encode())
    for array in (grid, values, live, fractions):
        digest.update(np.ascontiguousarray(array).tobytes())
    return digest.hexdigest()


@functools.cache
def _source_hash() -> str:
    """A hash of this module's source: the code that assembles the NLP (a conservative key
    part: any edit here recompiles)."""
    return hashlib.sha256(Path(__file__).read_bytes()).hexdigest()[:12]


def _check_limits(limits: Limits, n: int) -> None:
    limits.check_robot(n)
    if not limits.has_rates:
        raise ValueError(
            "the Ipopt SPCTOM needs jerk limits (torque rate or joint jerk); "
            "use the PCTOM for torque only"
        )


def _kinds(limits: Limits) -> tuple[str, ...]:
    return tuple(dict.fromkeys(second_order_bounds(limits)[2] + third_order_bounds(limits)[2]))


def _default_template(n: int) -> Limits:
    one = np.ones(n)
    return Limits(-one, one, -one, one, name="template")


def initial_guess(dynamics: PathDynamics, limits: Limits, guess) -> Trajectory:
    """A Trajectory to start from: 'quintic' (stretched into the limits), 'pctom', or any
    Trajectory (e.g. an FTM result or an earlier solve)."""
    if isinstance(guess, Trajectory):
        return guess
    if guess == "quintic":
        from spctom_casadi.solvers.quintic import stretch_to_limits

        return stretch_to_limits(dynamics, limits)
    if guess == "pctom":
        from spctom_casadi.solvers.pctom import solve_pctom

        return solve_pctom(dynamics, limits.without_rates())
    raise ValueError(f"guess must be 'quintic', 'pctom' or a Trajectory, got {guess!r}")


def solve_ipopt(
    dynamics: PathDynamics,
    limits: Limits,
    *,
    intervals: int = 200,
    progress: Callable[[str], None] | None = None,
    tolerance: float = TOLERANCE,
    max_backoffs: int = MAX_BACKOFFS,
    max_time: float | None = None,
    guess="quintic",
    refine_tol: float | None = None,
    max_intervals: int = 3200,
    **options,
) -> Trajectory:
    """Time-optimal SPCTOM by direct transcription, certified; with ``refine_tol``, the grid
    N doubles (warm-started from the last solution) until T changes by less than
    ``refine_tol`` relatively. ``tolerance``, ``max_backoffs``, ``max_time`` go to
    :meth:`Transcription.solve`, ``options`` to :class:`Transcription`. ``info.mesh`` lists
    (N, T) of every solve."""
    _check_limits(limits, dynamics.n)
    start = initial_guess(dynamics, limits, guess)
    mesh, N = [], intervals
    solve_options = {"tolerance": tolerance, "max_backoffs": max_backoffs, "max_time": max_time}
    while True:
        tr = Transcription(dynamics, N, limits=limits, **options)
        traj = tr.solve(limits, start, progress=progress, **solve_options)
        mesh.append((N, traj.motion_time))
        if progress:
            progress(f"ipopt N={N}: T = {traj.motion_time:.5f} s")
        done = refine_tol is None or (
            len(mesh) > 1 and abs(mesh[-1][1] - mesh[-2][1]) <= refine_tol * mesh[-1][1]
        )
        if done or max_intervals < 2 * N:
            traj.info.mesh, traj.info.guess = mesh, getattr(start, "method", str(guess))
            return traj
        start, N = traj, 2 * N
