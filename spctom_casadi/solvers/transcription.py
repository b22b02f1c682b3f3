"""SPCTOM to optimality: a direct transcription solved by Ipopt (thesis section 2.3.6).

N intervals of equal length h = T / N, free final time T minimized (2.59-2.63, without the
SMVLC, which the torque and jerk constraints imply). The pseudo-jerk sddd has two forms
(``control``), each integrated exactly, since the chain of integrators is linear:

- ``"linear"`` (the default): states x = (s, sd, sdd, sddd), control the pseudo-snap
  v = sdddd, constant per interval, so the pseudo-jerk is linear in each interval and
  continuous at the nodes (the quadruple integrator: s quartic in t per interval);
- ``"constant"`` (the design card's formulation): states x = (s, sd, sdd), control the
  pseudo-jerk u, constant per interval (the triple integrator 2.61):

      s+ = s + sd h + sdd h^2/2 + u h^3/6,   sd+ = sd + sdd h + u h^2/2,   sdd+ = sdd + u h;

- ``"jump"`` (measured, not recommended): linear in each interval and free to jump at the
  nodes (x = (s, sd, sdd, sddd at the interval's start), no defect on sddd).

Why linear is the default (docs/speed.md, "The mesh"): on an arc where a torque-rate limit
is active, the rate ``a sddd + b sd sdd + c sd^3 + d sd`` moves along the interval through
its state terms, so a constant pseudo-jerk must stay O(h) below the continuous optimum: the
motion time converges at first order (elbow parabolic medium, N = 200: +0.73 % above the
mesh-converged optimum; the rate dips 3.9 % of its limit inside the intervals). The linear
form follows the arc to O(h^2): +0.052 % at N = 200 (second order; the dip 0.14 %), in
about the same time (28 Ipopt iterations against 27, one local back-off), with ~the same
NLP size (one state more per node). The jumping form is as accurate at N = 200 but takes
45 iterations. (On the URDF arms, velocity-limited, the linear form gains nothing and takes
1.1-2x the iterations: docs/speed.md.)

Limits: torque ``A sdd + B sd^2 + Cg`` and jerk ``a sddd + b sd sdd + c sd^3 + d sd``
through the exact coefficient Function of :class:`PathDynamics`, at the start of every
interval and at ``check_points`` interior points; the jerk also at each interval's end where
it may jump there (constant, jump), else at the last node. Each constraint is normalized,
``(2 v - (hi + lo)) / (hi - lo)`` in [-1 + m_k, 1 - m_k] on interval k, with the ranges and
margins m_k as NLP *parameters*: a solve with other limits reuses the built solver. The
interval expressions are :mod:`.intervals`'; with the spline coefficients (the default) the
NLP's rows, Jacobian and Hessian are assembled interval by interval (:mod:`.nlp_derivatives`)
from per-interval Functions compiled once per problem shape, whatever the path and N
(:mod:`.pieces`); the path enters as its coefficient spline's table (:mod:`.coefficient_spline`).

Between-node safety (decision): interior check points (default 1, the midpoint) whose rows
are vertex rows (``between="vertex"``, :mod:`.intervals`: they bound the parabola through
each interval's samples, so the optimizer cannot ride a limit at the samples and bulge over
it in between), then the dense check of the returned Trajectory, interval by interval.
Where intervals still break a limit by more than 0.1 %, their own margins m_k are raised
(by their excess) and the NLP is re-solved warm, at most :data:`LOCAL_BACKOFFS` times; what
is still over goes to the uniform back-off of every solver
(:mod:`spctom_casadi.solvers.certify`: every m_k raised to the measured excess, at most
``max_backoffs`` times). The local step matters where a row is not close to a parabola
within an interval (the UR5's squared joint velocities near the end of its path): a
uniform back-off would cost the whole motion that one interval's excess. With plain samples
(``between="samples"``, the default until issue 13's seventh round) the elbow default and
the arms needed 1-3 local re-solves (a third of the arms' iterations); with vertex rows
the elbow none, the Panda 1, the UR5 2 (docs/speed.md).
"""

from __future__ import annotations

import functools
import threading
import time
import weakref
from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass, field, fields
from types import SimpleNamespace
from typing import NamedTuple

import casadi as ca
import numpy as np

from spctom_casadi.errors import PlanningError, Status
from spctom_casadi.problem.constraints import (
    second_order,
    second_order_bounds,
    state_row_slopes,
    state_rows,
    third_order,
    third_order_bounds,
)
from spctom_casadi.problem.dynamics import Coefficients, PathDynamics
from spctom_casadi.problem.limits import Limits
from spctom_casadi.problem.states import REST_END, REST_START, State, check_states
from spctom_casadi.solvers import compiled, intervals, nlp_derivatives
from spctom_casadi.solvers.certify import (
    DENSE_PER_INTERVAL,
    MAX_BACKOFFS,
    TOLERANCE,
    SolverInfo,
    backed_off,
    certify_with_backoff,
)
from spctom_casadi.solvers.coefficient_spline import KNOTS, CoefficientSpline
from spctom_casadi.solvers.compiled import NlpSource
from spctom_casadi.solvers.intervals import (
    BETWEEN,
    NO_STATE_ROWS,
    STATES,
    end_rows_function,
    interval_function,
    row_matrices,
)
from spctom_casadi.solvers.nlp_derivatives import IntervalDerivatives, NlpShape
from spctom_casadi.solvers.pieces import AssembledNlp, Pieces
from spctom_casadi.trajectory import Trajectory

CONTROLS = ("linear", "constant", "jump")
# NLP graphs on compiled pieces kept per process, by (library, N): a new path of a shape
# planned before builds none (the graph and its derivatives hold no path data)
SHARED_GRAPHS = 8
_SHARED_GRAPHS: OrderedDict[tuple[str, int], dict] = OrderedDict()
_SHARED_LOCK = threading.RLock()  # re-entered: the derivatives are built on the graph
# Re-solves with a back-off local to the intervals whose dense check fails, before the
# certificate's uniform back-off (which costs the whole motion the worst interval's excess:
# elbow parabolic medium, linear form, N = 60: T +0.47 % uniform, +0.02 % local). Each is a
# warm solve of 2-25 iterations; with the vertex rows elbow parabolic medium at N = 60 / 100
# / 150 / 200 takes 1 / 1 / 0 / 0 (with plain samples 2 / 2 / 3 / 1), the UR5 2 and the Panda
# 1 (3 each with samples; 6 allowed: an interval whose rate peaks between its check points
# can need a margin of ~15 %).
LOCAL_BACKOFFS = 6
# Each round backs an interval off by this times its excess. 1, not 2 (docs/speed.md, fourth
# round): a re-solve's iterations grow with the margin (elbow x1.2: 17 at 2x, 12 at 1x), and
# the motion gives up only what it must (T 1e-5 ... 1e-3 lower on every problem backed off).
LOCAL_GAIN = 1.0
# The local check samples 4x denser than the certificate: the linear form's rate can peak
# between the certificate's 9 points (tests/test_joint_limits.py at 16 points per interval:
# 1.0020 with the local check at 8), so a plan that passes here passes there with room.
LOCAL_CHECK_PER_INTERVAL = 4 * DENSE_PER_INTERVAL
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
    control: str = "constant"  # the pseudo-jerk: "linear" (continuous) or "constant"
    # the rows between the check points, "vertex" or "samples" (a plan saved before the
    # vertex rows has none: samples)
    between: str = "samples"
    local_backoffs: int = 0  # re-solves with a back-off on single intervals (last plan)
    local_margin: float = 0.0  # the largest of those intervals' margins
    ipopt_status: str = ""
    ipopt_iterations: int = 0
    function_seconds: float = 0.0  # of solve_seconds: the NLP functions, every Ipopt call
    build_seconds: float = 0.0
    mesh: list[tuple[int, float]] = field(default_factory=list)
    guess: str = ""
    nlp_code: str = ""  # which code evaluated the NLP: compiled C or the CasADi VM


class WarmStart(NamedTuple):
    """What a solve leaves for a re-plan of its rest on the same grid (:meth:`Transcription.
    warm_from`): the solution, its multipliers and interval margins, the limits they were
    for, and the NLP's shape."""

    w: np.ndarray
    lam_x: np.ndarray
    lam_g: np.ndarray
    local: np.ndarray
    limits: Limits
    shape: tuple


class NlpSymbols(NamedTuple):
    """The NLP's symbols: decision vector w, parameters p, constraints g(w, p) (for
    derivative checks of the built problem)."""

    w: ca.MX
    p: ca.MX
    g: ca.MX


# Ipopt's stopping tolerance on the scaled NLP error (docs/speed.md, "Sixth round"). 1e-7,
# not 1e-9: the last iterations only polish the multipliers while mu falls to 1e-11; T moves
# by at most 1.2e-6 relative (near-axis; <= 1e-7 on the elbow, UR5 and Panda plans, the
# mesh error at N = 200 is 5e-4), the nodes still join to 1e-12, every plan is certified
# the same; iterations: UR5 81 -> 62, the elbow's warm x1.2 re-plan 30 -> 25, the
# robustness problems 629 -> 603. (1e-6: T moves by up to 4.5e-6, which blurs the mesh
# studies' gaps; 1e-8 gains a third as much.)
IPOPT_TOL = 1e-7
# How far two solves of one NLP from different starts may end apart in T (relative): the
# largest measured spread under IPOPT_TOL (1.2e-6), with room for other machines' round-off;
# distinct local optima differ by percent.
SAME_OPTIMUM = 1e-5

IPOPT_OPTIONS = {
    "ipopt.print_level": 0,
    "print_time": False,
    "ipopt.tol": IPOPT_TOL,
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
    # No residual check (nor iterative refinement) of each KKT solve: MUMPS solves these
    # systems well enough, and every plan is certified afterwards anyway. Ipopt's own time
    # per iteration -12..-26 % (elbow 4.2-4.8 -> 3.6-4.2 ms), the same iterations and T (8
    # digits) on the elbow cases and the UR5 / Panda (1.31 -> 1.17 s, 1.10 -> 0.99 s), the
    # robustness problems 634 -> 629 iterations, the same back-offs, total 9.8 -> 9.1 s
    # (docs/speed.md, "Fifth round"; benchmarks/bench_ipopt_variants.py --ipopt-cost).
    "ipopt.fast_step_computation": "yes",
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
    dyn: PathDynamics, limits: Limits, kind: str = "spline", knots: int = KNOTS
) -> ca.Function:
    """s -> (K2, K3): the coefficients of every second-order row (r2 x 5: P, Q, R, S and
    the state rows' dQ/ds) and third-order row (r3 x 6: a, b, c, d, e, f) of
    :mod:`spctom_casadi.problem.constraints` for the kinds of limit in ``limits``; the exact
    Function, or its cubic B-spline on ``knots``.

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


# The coefficient splines of the paths in use, per PathDynamics: the NLPs of one path with
# limits of the same kinds (re-plans, back-offs, fallbacks, other limits) fit it once (the UR5
# weld line: 8 ms of a 25 ms build)
_PATH_COEFFICIENTS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def path_coefficients(dyn: PathDynamics, limits: Limits) -> tuple[tuple, CoefficientSpline]:
    """:func:`coefficient_data` and its spline, fitted once per path and kinds of limit: the
    row coefficients depend on which rows the limits have (their kinds and the joint count),
    not on their values (:mod:`spctom_casadi.problem.constraints`)."""
    key = (tuple(kind.name for kind in limits.kinds), limits.n)
    per_path = _PATH_COEFFICIENTS.setdefault(dyn, {})
    if key not in per_path:
        data = coefficient_data(dyn, limits)
        per_path[key] = (data, CoefficientSpline(data[1]))
    return per_path[key]


def coefficient_data(dyn: PathDynamics, limits: Limits, knots: int = KNOTS):
    """The spline's data: the knots, the exact row coefficients on them (knots x outputs) of
    the outputs that are not zero by construction (:func:`live_outputs`), their indices,
    and the row counts (r2, r3)."""
    grid = np.linspace(0.0, 1.0, knots)
    K2, K3 = _row_matrices(dyn.evaluate(grid), limits, lambda *c: np.stack(c, axis=2))
    flat = np.concatenate([K2.reshape(knots, -1), K3.reshape(knots, -1)], axis=1)
    live = live_outputs(dyn, limits)
    dead = np.setdiff1d(np.arange(flat.shape[1]), live)
    if np.any(flat[:, dead] != 0.0):  # a row form changed without live_outputs
        raise AssertionError("a coefficient taken for zero by construction is not zero")
    return grid, flat[:, live], live, (K2.shape[1], K3.shape[1])


def live_outputs(dyn: PathDynamics, limits: Limits) -> np.ndarray:
    """The row coefficients that are not zero by construction (no friction: S, e, f; joint
    velocity rows: P, R; the slope column of the rows that are no state rows): only these go
    through the spline, the zeros stay constants, so the interval expressions and their
    derivatives drop those terms (a 6-axis arm: 84 -> 42 outputs). Read off the rows of
    generic path quantities (random, nonzero; friction only where it is planned), not off
    the path: a path on which a coefficient happens to vanish (a joint that does not move,
    a straight line's q'') has the same NLP shape, and so the same compiled pieces, as any
    other (:mod:`.pieces`)."""
    rng = np.random.default_rng(0)
    generic = {f.name: rng.uniform(0.5, 1.5, (3, dyn.n)) for f in fields(Coefficients)}
    generic |= {"s": np.array([0.25, 0.5, 0.75])}
    generic |= {k: rng.uniform(0.5, 1.5, (3, 3)) for k in ("dr", "ddr")}
    if not dyn.plan_friction:
        generic |= {k: np.zeros((3, dyn.n)) for k in ("Fc", "Fv", "dFv")}
    K2, K3 = _row_matrices(Coefficients(**generic), limits, lambda *c: np.stack(c, axis=2))
    flat = np.concatenate([K2.reshape(3, -1), K3.reshape(3, -1)], axis=1)
    return np.flatnonzero(np.any(flat != 0.0, axis=0))


def spline_function(grid, values, live, rows) -> ca.Function:
    """s -> (K2, K3) through the cubic spline of :func:`coefficient_data`'s values
    (:class:`~.coefficient_spline.CoefficientSpline`)."""
    spline = CoefficientSpline(values).function
    s = ca.SX.sym("s")
    # the spline is zero outside its grid: clamp s (between-node points may overshoot 1)
    K2s, K3s = row_matrices(spline(ca.fmin(ca.fmax(s, 0.0), 1.0)), live, rows)
    return ca.Function("K", [s], [K2s, K3s])


def _row_matrices(co, limits: Limits, stack):
    """The row coefficients side by side: (..., r2, 5) (P, Q, R, S and the state rows' dQ/ds)
    and (..., r3, 6)."""
    r2, r3 = second_order(co, limits), third_order(co, limits)
    return stack(*r2.coeffs, state_row_slopes(co, limits)), stack(*r3.coeffs)


@dataclass
class _Layout:
    """Where the steps H, states X (nx per node) and controls U sit in the decision vector.

    Each interval has its own step h_k, tied to its neighbours by the linear constraints
    h_{k+1} = h_k (so T = N h): with a single T variable the Hessian of the Lagrangian has a
    dense row and column, and its colouring (hence every Ipopt iteration) grew like N^2.
    """

    N: int
    nx: int = 3

    def split(self, w):
        N, nx = self.N, self.nx
        H = ca.reshape(w[:N], 1, N)
        X = ca.reshape(w[N : N + nx * (N + 1)], nx, N + 1)
        U = ca.reshape(w[N + nx * (N + 1) :], 1, N)
        return H, X, U

    def join(self, T, X, U) -> np.ndarray:
        H = np.full(self.N, T / self.N)
        return np.concatenate([H, np.asarray(X).T.ravel(), np.asarray(U).ravel()])

    @property
    def size(self) -> int:
        return self.nx * (self.N + 1) + 2 * self.N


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
        control: str = "linear",
        between: str | None = None,
    ) -> None:
        """``control``: the pseudo-jerk's representation (module docstring): "linear" in each
        interval and continuous (states s, sd, sdd, sddd, a constant pseudo-snap per interval;
        the default, second order in the step), "constant" per interval (the design card's
        states s, sd, sdd, first order in the step) or "jump" (linear, free to jump at the
        nodes; measured, slower).

        ``between``: how the interior check points' rows bound a limit between the samples
        (:mod:`.intervals`): "vertex" bounds the parabola through the samples, and the
        cubic Hermite through a state row's (joint velocity, tool speed) values and rates,
        so that the plan rarely needs a back-off re-solve; "samples" the plain samples
        (before issue 13's seventh round: docs/speed.md). The default (None) is "vertex"
        with one check point and "samples" with any other number: with none there is
        nothing between the samples to bound, and with 2 or 3 the denser samples catch the
        bulges themselves while the vertex rows' overlapping triples cost Ipopt iterations
        (elbow default: 92 and 52 against 28 and 39).

        ``ipopt_options`` go to casadi.nlpsol (e.g. ``{"expand": True}`` trades a build
        time growing with N for ~1.5x faster iterations; benchmarks/bench_ipopt.py).

        ``compile``: the NLP functions as cached compiled C (:mod:`.compiled`): ``"auto"``
        loads the cached library, else solves on the CasADi virtual machine and compiles in
        the background for the next run; ``True`` compiles now (seconds); ``False`` never.
        ``info["nlp_code"]`` of every result says which ran."""
        if intervals < 4:
            raise ValueError(f"need at least 4 intervals, got {intervals}")
        if control not in CONTROLS:
            raise ValueError(f"control must be one of {CONTROLS}, got {control!r}")
        between = between or ("vertex" if check_points == 1 else "samples")
        if between not in BETWEEN:
            raise ValueError(f"between must be one of {BETWEEN}, got {between!r}")
        t0 = time.perf_counter()
        self.dynamics, self.N, self.n, self.control = dynamics, intervals, dynamics.n, control
        self.between = between
        self.layout = _Layout(intervals, STATES[control])
        fractions = np.linspace(0.0, 1.0, check_points + 2)
        self.points = fractions.size
        self.template = limits or _default_template(self.n)
        self.last_solution: np.ndarray | None = None  # the start of a solve without a guess
        self._local = (None, np.zeros(intervals))  # the last limits, their interval margins
        self.kinds = _kinds(self.template)
        self._fractions = fractions
        # the state rows get hull rows between the check points (intervals.py)
        self._state = state_rows(self.template) if between == "vertex" else NO_STATE_ROWS
        if coefficients == "spline":
            self._data, self._spline = path_coefficients(dynamics, self.template)
            self._r = self._data[3]
        else:
            K, self._data = coefficient_function(dynamics, self.template, coefficients), None
            self._r, self._K = (K.size_out(0)[0], K.size_out(1)[0]), K
        self._build(ipopt_options or {}, compile, coefficients)
        self.build_seconds = time.perf_counter() - t0

    def _build(self, options: dict, compile, coefficients: str) -> None:
        """The Ipopt solver. With the spline coefficients: assembled from the per-interval
        pieces of this problem's shape (:mod:`.pieces`: compiled once per shape, whatever
        the path and N), the path entering as the coefficient spline's table. With the exact
        ones: the whole NLP from its own cached library (keyed on the path), else from the
        graph."""
        self._ng = self._row_counts(self.N)
        self._options = IPOPT_OPTIONS | options
        if self._data is not None:
            self._setup_pieces(compile)
            self._source = AssembledNlp(
                lambda: self._graph[1], lambda: self._derivatives, self._pieces
            )
        else:
            description = self._code_description(options, coefficients)
            self._source = NlpSource(lambda: self._graph[1], description, self._interval, compile)
        self.solver, self._cold_code = self._source.solver("spctom", self._options)
        self._warm: tuple[ca.Function, str] | None = None
        self._multipliers: tuple | None = None

    @functools.cached_property
    def _interval(self) -> ca.Function:
        r2, r3 = self._r
        return interval_function(
            self._K, r2, r3, self._fractions, self.control, self.between, self._state
        )

    @property
    def symbols(self) -> NlpSymbols:
        """The NLP's symbols (for derivative checks of the built problem)."""
        return self._graph[0]

    @property
    def constraints(self) -> ca.Function:
        """g(w, p): the constraint rows."""
        w, p, g = self.symbols
        return ca.Function("g", [w, p], [g])

    def _shared(self, part: str, build: Callable[[], object]):
        """``build()``, or on compiled pieces, whose graph holds no path data, the one
        ``part`` ("graph" or "derivatives") every NLP of this shape and N in this process
        shares (:data:`_SHARED_GRAPHS`: the elbow's graph and derivatives cost ~15 ms)."""
        if self._data is None or not self._pieces.shared:
            return build()
        key = (str(self._pieces.library), self.N)  # its tables live in that library
        with _SHARED_LOCK:  # batch jobs may plan in threads
            entry = _SHARED_GRAPHS.setdefault(key, {})
            _SHARED_GRAPHS.move_to_end(key)
            if len(_SHARED_GRAPHS) > SHARED_GRAPHS:
                _SHARED_GRAPHS.popitem(last=False)
            if part not in entry:
                entry[part] = build()
            return entry[part]

    @functools.cached_property
    def _graph(self) -> tuple[NlpSymbols, dict]:
        """The NLP's CasADi graph: its symbols and the nlpsol dict."""
        return self._shared("graph", self._build_graph)

    @functools.cached_property
    def _derivatives(self) -> dict:
        """nlpsol's derivative options of the graph (:meth:`_build_derivatives`)."""
        return self._shared("derivatives", lambda: self._build_derivatives(self.symbols))

    def _build_graph(self) -> tuple[NlpSymbols, dict]:
        w = ca.MX.sym("w", self.layout.size)
        p = ca.MX.sym("p", self.parameter_count)
        H, X, U = self.layout.split(w)
        defect, torque, jerk = self.rows(H, X, U, p)
        g = ca.vertcat(defect, ca.vec(H[1:] - H[:-1]), torque, jerk)
        assert (g.numel(), torque.numel(), jerk.numel()) == (sum(self._ng), *self._ng[1:])
        return NlpSymbols(w, p, g), {"x": w, "p": p, "f": ca.sum2(H), "g": g}

    def _setup_pieces(self, compile) -> None:
        """The per-interval pieces of this NLP's shape, the lookup of this path's spline
        coefficients and the assembly of both (the spline coefficients only)."""
        self._shape = self._nlp_shape()
        self._pieces = Pieces(self._shape, compile)
        lookup, self._table_owner, self._table = self._pieces.lookup(self._spline)
        self._assembly = IntervalDerivatives(self._shape, self._pieces.functions, lookup)

    def _nlp_shape(self) -> NlpShape:
        index = (ca.DM(np.arange(self.layout.size)),)
        steps, states, controls = (np.asarray(v).astype(int) for v in self.layout.split(*index))
        return NlpShape(
            self.N,
            self.control,
            self._fractions,
            self._r,
            self._data[2],
            (steps.ravel(), states, controls.ravel()),
            self._ng[0],
            self.between,
            tuple(self._state.tolist()),
        )

    def _build_derivatives(self, symbols: NlpSymbols) -> dict:
        """nlpsol's ``grad_f``, ``jac_g`` and ``hess_lag`` of the graph, assembled interval
        by interval (:mod:`.nlp_derivatives`) with the spline coefficients; with the exact
        ones, none (CasADi differentiates the graph itself)."""
        if self._data is None:
            return {}
        w, p, g = symbols
        H, X, U = self.layout.split(w)
        prm, scale = self._row_parameters(p)
        return self._assembly.functions(w, p, g, H, X, U, prm, scale, p[-1])

    @property
    def parameter_count(self) -> int:
        """mid-sums and ranges of the second- and third-order rows, a margin per interval,
        and the slot of the path's coefficient table (:mod:`.pieces`; unused on the VM)."""
        r2, r3 = self._r
        return 2 * r2 + 2 * r3 + self.N + 1

    def rows(self, H, X, U, p) -> tuple[ca.MX, ca.MX, ca.MX]:
        """The defects, normalized torque rows and jerk rows of steps H, states X, controls U
        with the parameters p (:meth:`parameters`), each a column, backed off per interval."""
        N, r3 = self.N, self._r[1]
        prm, scale = self._row_parameters(p)
        if self._data is not None:
            return self._assembly.rows(H, X, U, prm, scale, p[-1])
        defect, torque, jerk = self._interval.map(N)(X[:, :-1], X[:, 1:], U, H, *prm)
        torque, jerk = (ca.vec(v * ca.repmat(scale, v.size1(), 1)) for v in (torque, jerk))
        if self.control == "linear":  # the jerk at the last node (the others: a start row)
            end = end_rows_function(self._K, r3)
            jerk = ca.vertcat(jerk, scale[-1] * end(X[:, -1], prm[2][:, 0], prm[3][:, 0]))
        return ca.vec(defect), torque, jerk

    def _row_parameters(self, p) -> tuple[list, ca.MX]:
        """The rows' mid-sums and ranges repeated for every interval, and each interval's
        back-off scale: |normalized value| <= 1 - margin_k, i.e. value / (1 - margin_k)."""
        N, (r2, r3) = self.N, self._r
        cuts = np.cumsum([0, r2, r2, r3, r3])
        prm = [ca.repmat(p[cuts[k] : cuts[k + 1]], 1, N) for k in range(4)]
        return prm, ca.reshape(1 / (1 - p[cuts[-1] : cuts[-1] + N]), 1, N)

    def _code_description(self, options: dict, coefficients: str) -> str:
        """What defines the generated C besides the interval Function: the grid, the
        CasADi-level options, and the source of the code that assembles the NLP."""
        dyn = self.dynamics
        casadi_opts = {k: v for k, v in sorted(options.items()) if not k.startswith("ipopt.")}
        return (
            f"{dyn.robot.name}_{dyn.path.name}_N{self.N}_p{self.points}_{'-'.join(self.kinds)}"
            f"_{self.control}_{self.between}_{coefficients}_{casadi_opts}_{_source_hash()}"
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

    def _bounds(
        self,
        t_max: float,
        start: State = REST_START,
        end: State = REST_END,
        duration: float | None = None,
    ):
        N, lay, nx = self.N, self.layout, self.layout.nx
        lbx, ubx = np.full(lay.size, -np.inf), np.full(lay.size, np.inf)
        lbx[:N], ubx[:N] = 1e-3 / N, t_max / N
        if duration is not None:  # the motion time fixed: the first step (the rows make the
            lbx[0] = ubx[0] = duration / N  # others equal; fixing all would repeat them)
        X_lb = np.tile([0.0, 0.0] + [-np.inf] * (nx - 2), (N + 1, 1))
        X_ub = np.tile([1.0] + [np.inf] * (nx - 1), (N + 1, 1))
        # the boundary states: s, sd, sdd fixed at both ends (a stop's s free up to end.s);
        # the pseudo-jerk there is free
        X_lb[0, :3] = X_ub[0, :3] = [start.s, start.sd, start.sdd]
        X_lb[-1, :3] = X_ub[-1, :3] = [end.s, end.sd, end.sdd]
        if end.free_s:
            X_lb[-1, 0] = start.s
        if self.control == "jump":  # the last node's jerk: in no row (the last start's is)
            X_lb[-1, 3] = X_ub[-1, 3] = 0.0
        states = slice(N, N + nx * (N + 1))
        lbx[states], ubx[states] = X_lb.ravel(), X_ub.ravel()
        nd, nt, nj = self._ng
        lbg = np.r_[np.zeros(nd), -np.ones(nt + nj)]
        ubg = np.r_[np.zeros(nd), np.ones(nt + nj)]
        return lbx, ubx, lbg, ubg

    def parameters(self, limits: Limits, margin) -> np.ndarray:
        """NLP parameters: mid-sums and ranges of every row's bounds, and the back-off of
        each interval (``margin`` a scalar for all, or one per interval)."""
        lo2, hi2, _ = second_order_bounds(limits)
        lo3, hi3, _ = third_order_bounds(limits)
        margins = np.broadcast_to(np.asarray(margin, float), (self.N,))
        table = getattr(self, "_table", 0.0)
        return np.r_[hi2 + lo2, hi2 - lo2, hi3 + lo3, hi3 - lo3, margins, table]

    def solve(
        self,
        limits: Limits,
        guess: Trajectory | None = None,
        *,
        progress: Callable[[str], None] | None = None,
        tolerance: float = TOLERANCE,
        max_backoffs: int = MAX_BACKOFFS,
        max_time: float | None = None,
        start: State = REST_START,
        end: State = REST_END,
        duration: float | None = None,
    ) -> Trajectory:
        """Minimum-time motion within ``limits`` from ``start`` to ``end`` (rest to rest by
        default; the states are bounds of the first and last node, so the NLP is the same
        for every state) from the initial guess ``guess``, certified; with ``duration``, a
        motion of exactly that time (the steps fixed: a feasibility problem, answered near
        the start point; :mod:`.duration` chooses the limits that make it the smoothest)
        (:func:`~spctom_casadi.solvers.certify.certify_with_backoff`: a back-off re-solve
        starts warm from the last solution).

        Without a guess the last solution of this NLP and its multipliers are the start (a
        warm re-plan, e.g. with new jerk limits; with the same limits, also its intervals'
        local margins). ``max_time`` bounds the motion time (default 100x the guess's): a
        problem with no motion below it is reported by Ipopt as infeasible and raised as
        PlanningError.
        """
        _check_limits(limits, self.n)
        check_states(start, end)
        if _kinds(limits) != self.kinds:
            raise ValueError(
                f"this NLP has rows for {self.kinds}, the limits have "
                f"{_kinds(limits)}: build a Transcription with limits=..."
            )
        w0, t0 = self._start(guess), time.perf_counter()
        t_guess = float(np.sum(w0[: self.N]))
        if max_time is not None:
            w0[: self.N] = np.fmin(w0[: self.N], max_time / self.N)
        if duration is not None:
            w0[: self.N] = duration / self.N
        lbx, ubx, lbg, ubg = self._bounds(max_time or 100 * t_guess, start, end, duration)
        iterations, functions, warm = 0, 0.0, guess is None
        # the intervals' own margins, kept over uniform back-offs. A warm re-plan with the
        # same limits starts from the last solve's (its solution rides them: 1 iteration);
        # any other solve from none, so that its answer is the cold start's
        bounds = self.parameters(limits, 0.0)
        same = guess is None and np.array_equal(bounds, self._local[0])
        local = self._local[1].copy() if same else np.zeros(self.N)

        def solve_once(margin: float, local: np.ndarray) -> Trajectory:
            nonlocal w0, iterations, functions, warm
            p = self.parameters(limits, margin + local)
            sol = self._solve_nlp(w0, p, (lbx, ubx, lbg, ubg), warm)
            stats, warm = self._stats, True  # a back-off re-solve starts warm
            iterations += int(stats["iter_count"])
            functions += sum(v for k, v in stats.items() if k.startswith("t_wall_nlp"))
            info = self._info(stats, iterations, margin, time.perf_counter() - t0)
            info.function_seconds = functions
            if not stats["success"]:
                status = FAIL_STATUS.get(stats["return_status"], Status.NOT_CONVERGED)
                raise PlanningError(status, f"Ipopt: {stats['return_status']}", info)
            w0 = np.asarray(sol["x"]).ravel()  # a back-off re-solve starts from here
            return self.trajectory(w0, limits, info, start, end)

        def plan(margin: float) -> Trajectory:
            """Solved, then backed off locally: the intervals whose dense resampling breaks
            a limit by more than the tolerance get their own margin (:func:`backed_off`
            of their own excess), and the NLP is re-solved warm, at most LOCAL_BACKOFFS
            times; what is still over is left to the uniform back-off of the certificate."""
            nonlocal local
            for rounds in range(LOCAL_BACKOFFS + 1):
                traj = solve_once(margin, local)
                ratios = traj.interval_ratios(LOCAL_CHECK_PER_INTERVAL)
                if np.all(ratios <= 1 + tolerance) or rounds == LOCAL_BACKOFFS:
                    break
                local = _local_margins(local, margin, ratios, tolerance)
            traj.info.local_backoffs, traj.info.local_margin = rounds, float(local.max())
            return traj

        traj = certify_with_backoff(
            plan, max_backoffs=max_backoffs, tolerance=tolerance, progress=progress
        )
        self.last_solution, self._local = w0.copy(), (bounds, local)
        lam_x, lam_g = (np.asarray(v).ravel() for v in self._multipliers)
        traj.warm_start = WarmStart(w0.copy(), lam_x, lam_g, local.copy(), limits, self._warm_shape)
        return traj

    @property
    def _warm_shape(self) -> tuple:
        return (self.N, self.kinds, self.control, self.between, self.points, self._r)

    def warm_from(self, warm: WarmStart, k: int) -> bool:
        """Start the next solve without a guess from ``warm`` (a solve of this NLP's shape
        on N + k intervals) restricted to its intervals k, k + 1, ...: the solution, its
        multipliers (every block of w and g is interval-major, so the rest of each block is
        its slice) and interval margins. False, and nothing set, when the shapes differ."""
        N_old, *rest = warm.shape
        if N_old != self.N + k or tuple(rest) != self._warm_shape[1:]:
            return False
        self.last_solution = _rest_of_w(warm.w, self.layout, k)
        lam_x = _rest_of_w(warm.lam_x, self.layout, k)
        lam_g = self._rest_of_g(warm.lam_g, N_old, k)
        self._multipliers = self._rest_multipliers(lam_x, lam_g, warm.lam_g, k)
        self._local = (self.parameters(warm.limits, 0.0), warm.local[k:].copy())
        return True

    def _rest_multipliers(self, lam_x, lam_g, lam_g_old, k: int) -> tuple:
        """The plan's multipliers on its rest made stationary for the rest's own NLP.

        The plan's steps are one common h (rows h_j+1 - h_j = 0, multipliers mu_j), so at its
        optimum ``1 + dh_j + mu_j-1 - mu_j = 0`` on every interval j (dh_j: the h-derivative
        of the other rows of j weighted by their multipliers; the objective is sum h). The
        rest has no row between intervals k - 1 and k, which leaves mu_k-1 as dual
        infeasibility at its first interval (the elbow at 0.2 T: 0.92, and Ipopt took 20
        iterations to confirm a plan it was started at). Every other stationarity row is
        linear and homogeneous in the multipliers (the objective depends on h alone), so
        scaling them all by ``c = (N - k) / (N - k + mu_k-1)`` keeps those and balances the
        sum over the rest; the steps' multipliers then follow from the identity, from 0 at
        the rest's start: ``mu'_j = (j + 1)(1 - c) + c (mu_k+j - mu_k-1)``. What is left is
        the pseudo-jerk's own row at the join, where the rest may jump and the plan did not.
        """
        if k == 0:
            return lam_x, lam_g
        n = self.N  # the rest's intervals (N - k above); the plan's n + k
        steps = self._g_blocks(lam_g_old, n + k)[1]  # the plan's mu_j
        c = n / (n + steps[k - 1])
        if not np.isfinite(c) or c <= 0:  # no balance by a positive scale: leave them
            return lam_x, lam_g
        lam_x, lam_g = c * lam_x, c * lam_g
        j = np.arange(n - 1)
        self._g_blocks(lam_g, n)[1][:] = (j + 1) * (1 - c) + c * (steps[k + j] - steps[k - 1])
        return lam_x, lam_g

    def _row_counts(self, N: int) -> tuple[int, int, int]:
        """The sizes of g's blocks on N intervals: the defects with the steps' equalities,
        the second-order rows, the third-order rows (the linear form's: a start row per
        interval point, then the last node's)."""
        (r2, r3), P, linear = self._r, self.points, self.control == "linear"
        jerk_rows = (N * (P - 1) + 1) * r3 if linear else N * r3 * P
        return (self._defects + 1) * N - 1, N * r2 * (P - 1), jerk_rows

    @property
    def _defects(self) -> int:
        """Defects per interval: one per state the control integrates (the jumping form's
        pseudo-jerk at an interval's start is free: none for it)."""
        return 4 if self.control == "linear" else 3

    def _g_blocks(self, g: np.ndarray, N: int) -> tuple[np.ndarray, ...]:
        """Views of the blocks of a vector laid out as g on N intervals (g's values or its
        multipliers): the defects, the steps' equalities, the second- and third-order rows."""
        d, (nd, n2, _) = self._defects, self._row_counts(N)
        return g[: d * N], g[d * N : nd], g[nd : nd + n2], g[nd + n2 :]

    def _rest_of_g(self, lam_g: np.ndarray, N_old: int, k: int) -> np.ndarray:
        """The rows of intervals k, k + 1, ... of g on N_old intervals (the defects, the
        steps' equalities, the second- and third-order rows, the last node's rows): each
        block is interval-major, so the rest is the block's slice."""
        defects, steps, rows2, rows3 = self._g_blocks(lam_g, N_old)
        last = self._r[1] if self.control == "linear" else 0  # the last node's own rows
        d, b2, b3 = self._defects, rows2.size // N_old, (rows3.size - last) // N_old
        return np.concatenate([defects[d * k :], steps[k:], rows2[b2 * k :], rows3[b3 * k :]])

    def _start(self, guess: Trajectory | None) -> np.ndarray:
        if guess is not None:
            return self.initial_point(guess)
        if self.last_solution is None:
            raise ValueError("no guess given and no earlier solution to start from")
        return self.last_solution.copy()

    def _info(self, stats: dict, iterations: int, margin: float, seconds: float) -> IpoptInfo:
        return IpoptInfo(
            control=self.control,
            between=self.between,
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
        """Decision vector from any Trajectory, sampled at N + 1 equal time steps (the last
        state variable's differences over a step give the control)."""
        T = guess.motion_time
        t = np.linspace(guess.t[0], guess.t[-1], self.N + 1)
        s, sd, sdd, sddd = guess.state(t)
        sdd = np.r_[sdd[:-1], 0.0]
        X = np.vstack([s, sd, sdd, sddd][: self.layout.nx])
        return self.layout.join(T, X, np.diff(X[-1]) / (T / self.N))

    def trajectory(
        self,
        w: np.ndarray,
        limits: Limits,
        info: IpoptInfo,
        start: State = REST_START,
        end: State = REST_END,
    ) -> Trajectory:
        H, X, U = (np.asarray(v) for v in self.layout.split(ca.DM(w)))
        t = np.r_[0.0, np.cumsum(H.ravel())]
        if end.free_s:  # a stop (or slow-down) anywhere: the state it reached is its end
            end = State(float(np.clip(X[0, -1], start.s, end.s)), end.sd, end.sdd)
        linear = self.control != "constant"
        # Ipopt may relax the bound sd >= 0 by ~1e-8 (bound_relax_factor): clip it.
        return Trajectory(
            self.dynamics,
            limits,
            t,
            X[0],
            np.fmax(X[1], 0.0),
            X[2, :-1],
            X[3, :-1] if linear else U.ravel(),
            "ipopt",
            info=info,
            sdddd=U.ravel() if linear else None,
            jerk_jumps=self.control == "jump",
            start=start,
            end=end,
        )


def _rest_of_w(w: np.ndarray, layout: _Layout, k: int) -> np.ndarray:
    """Steps, states and controls of intervals k, k + 1, ... of a decision vector on
    layout.N + k intervals (nodes k ... N: node-major states)."""
    N, nx = layout.N + k, layout.nx
    steps, states, controls = w[:N], w[N : N + nx * (N + 1)], w[N + nx * (N + 1) :]
    return np.concatenate([steps[k:], states[nx * k :], controls[k:]])


def _local_margins(local: np.ndarray, margin: float, ratios: np.ndarray, tolerance: float):
    """The intervals' own margins after a plan whose dense check gave ``ratios`` (one per
    interval): each interval over 1 + tolerance, and its two neighbours, backed off by
    LOCAL_GAIN times the excess (:func:`backed_off`). The optimizer rides the shrunk rows
    again, so an interval can need a few rounds (at most 3 measured); the neighbours too,
    since the excess otherwise moves next door (the UR5's joint velocities near the end:
    intervals 192, 194, 196 in turn)."""
    excess = np.where(ratios > 1 + tolerance, ratios - 1, 0.0)
    spread = np.maximum(excess, np.maximum(np.r_[excess[1:], 0.0], np.r_[0.0, excess[:-1]]))
    grow = spread > 0
    out = local.copy()
    out[grow] = backed_off(margin + local[grow], 1 + LOCAL_GAIN * spread[grow], tolerance) - margin
    return out


@functools.cache
def _source_hash() -> str:
    """A hash of the source of the code that assembles the NLP: this module, the interval
    expressions and the derivative assembly (a conservative key part: any edit there
    recompiles)."""
    return compiled.sources_digest(__file__, intervals.__file__, nlp_derivatives.__file__)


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


def initial_guess(
    dynamics: PathDynamics,
    limits: Limits,
    guess,
    start: State = REST_START,
    end: State = REST_END,
) -> Trajectory:
    """A Trajectory to start from: 'quintic' (stretched into the limits), 'pctom', or any
    Trajectory (e.g. an FTM result or an earlier solve). Between other states than rest at
    s = 0 and 1 the quintic is replaced by the PCTOM between the states (a stop: the PCTOM's
    fastest stop, :func:`~spctom_casadi.solvers.pctom.pctom_stop`)."""
    if isinstance(guess, Trajectory):
        return guess
    if (start, end) != (REST_START, REST_END) and guess in ("quintic", "pctom"):
        return _pctom_guess(dynamics, limits.without_rates(), start, end)
    if guess == "quintic":
        from spctom_casadi.solvers.quintic import stretch_to_limits

        # a start, not a plan: the Ipopt plan is certified (the quintic's own dense check
        # and the finer bisection grid cost ~25 ms on a 6-axis arm, half a toppra plan)
        return stretch_to_limits(dynamics, limits, samples=2001, certify=False)
    if guess == "pctom":
        from spctom_casadi.solvers.pctom import solve_pctom

        return solve_pctom(dynamics, limits.without_rates())
    raise ValueError(f"guess must be 'quintic', 'pctom' or a Trajectory, got {guess!r}")


def _pctom_guess(dynamics: PathDynamics, limits: Limits, start: State, end: State):
    """The PCTOM between the states as a start for Ipopt (a stop: its fastest stop; a free
    end moving: the PCTOM to rest at end.s). A start a little above the PCTOM's bound (a
    state of a plan certified to its 0.1 % tolerance) starts it from that bound instead."""
    from spctom_casadi.solvers.pctom import pctom_stop, solve_pctom

    for _ in range(2):
        try:
            if end.free_s:
                return pctom_stop(dynamics, limits, start, end.s)
            return solve_pctom(dynamics, limits, start=start, end=end)
        except PlanningError as err:
            bound = (err.info or {}).get("sd_max") if isinstance(err.info, dict) else None
            if bound is None or not 0 < bound < start.sd:
                raise
            start = State(start.s, bound * (1 - 1e-6), start.sdd)
    raise AssertionError("unreachable")  # pragma: no cover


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
    start: State = REST_START,
    end: State = REST_END,
    warm: tuple[WarmStart, int] | None = None,
    **options,
) -> Trajectory:
    """Time-optimal SPCTOM by direct transcription, certified; with ``refine_tol``, the grid
    N doubles (warm-started from the last solution) until T changes by less than
    ``refine_tol`` relatively. ``tolerance``, ``max_backoffs``, ``max_time`` go to
    :meth:`Transcription.solve`, ``options`` to :class:`Transcription` (e.g. ``control=
    "constant"`` for the design card's piecewise-constant pseudo-jerk). ``info.mesh`` lists
    (N, T) of every solve. ``start``, ``end``: the boundary states (:mod:`.states`; rest at
    s = 0 and 1 by default; :func:`~spctom_casadi.problem.states.stop_at` for a stop).
    ``warm`` = (a plan's ``warm_start``, k): start from that plan's solution and multipliers
    on its intervals k, k + 1, ... (a re-plan of its rest on the same grid, ``intervals`` =
    its N - k, ``start`` its node k; :meth:`Transcription.warm_from`), else from ``guess``."""
    _check_limits(limits, dynamics.n)
    check_states(start, end)
    first = initial_guess(dynamics, limits, guess, start, end)
    mesh, N, source = [], intervals, ""
    solve_options = {"tolerance": tolerance, "max_backoffs": max_backoffs, "max_time": max_time}
    solve_options |= {"start": start, "end": end}
    while True:
        tr = Transcription(dynamics, N, limits=limits, **options)
        warmed = warm is not None and not mesh and tr.warm_from(*warm)
        source = "warm start" if warmed else (source if mesh else first.method)
        traj = tr.solve(limits, None if warmed else first, progress=progress, **solve_options)
        mesh.append((N, traj.motion_time))
        if progress:
            progress(f"ipopt N={N}: T = {traj.motion_time:.5f} s")
        done = refine_tol is None or (
            len(mesh) > 1 and abs(mesh[-1][1] - mesh[-2][1]) <= refine_tol * mesh[-1][1]
        )
        if done or max_intervals < 2 * N:
            traj.info.mesh, traj.info.guess = mesh, source
            return traj
        first, N = traj, 2 * N
