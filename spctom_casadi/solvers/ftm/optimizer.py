"""Flexible Tolerance Method (FTM) of Paviani and Himmelblau, as in the thesis, Appendix A.

A general derivative-free constrained minimizer; nothing in here knows about robots.

Problem (A-3): minimize ``f(x)`` subject to ``h_j(x) = 0`` and ``g_i(x) >= 0``, recast as the
single constraint ``Phi(k) - T(x) >= 0`` (A-5, A-6) with the violation measure (A-15 as
intended, docs/method.md#flexible-tolerance-method; the printed case split is garbled)::

    T(x) = max(0, max_i(-g_i(x)), max_j |h_j(x)|)          # the worst violation

and the flexible tolerance (A-17)::

    Phi(0) = phi0,   Phi(k) = min(Phi(k-1), kappa * sum_{i=1..n+1} ||x_i - x_centr||)

``x_centr`` being the centroid of the polyhedron without its highest vertex. A point is
accepted (feasible or near-feasible) when ``T(x) <= Phi(k)``. Phi is floored at tol / 10, so
that a polyhedron collapsing onto a point does not demand exact feasibility.

Outer search (section A.2): the Nelder-Mead flexible polyhedron on ``f`` (reflection 1,
expansion 2, outside/inside contraction 1/2, shrink 1/2; Lagarias et al. acceptance rules).
Inner search (section A.3, Figures A.1-A.3): a nonfeasible trial point is replaced by a
bisection line search toward the point it came from (reflection: toward the reflected vertex,
stopping before the centroid; expansion: toward the reflection point; contraction: toward its
origin). With equality constraints the trial point is first moved by minimizing T from it, as
Paviani and Himmelblau do (no line search lands in the thin band ``|h| <= Phi`` around a
curved surface), then pulled back toward the trial point by a short bisection (the
T-minimization may land anywhere in the band, and the f it loses there stalls the polyhedron
short of the optimum). Vertices left nonfeasible by a shrink or a tightening of Phi are walked
toward ``safe_point`` in steps that start small and double (Figure A.1(d)), so that a vertex
just outside the band is not moved deep inside it; without a safe point (or if the walk
fails), T is minimized by a short Nelder-Mead started at the vertex until ``T <= Phi(k)``.

Restarts (a Nelder-Mead polyhedron can collapse against the constraints) are local
refinements: from the best point, a polyhedron and a Phi(0) a tenth of the first pass's,
randomly rotated. A full-size restart is a new global search whose result is a random draw.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from functools import partial

import numpy as np

VectorFn = Callable[[np.ndarray], Sequence[float] | np.ndarray | float]
_RHO, _CHI, _GAMMA, _SIGMA = 1.0, 2.0, 0.5, 0.5  # Nelder-Mead coefficients
_BISECTIONS = 6  # bisection steps per line search (resolution 1/64 of the segment)
_PULLBACK_BISECTIONS = 2  # pull-back of a T-minimized point toward its trial point
_WALK_FIRST = 4  # the safe-point walk starts with a step of scale / 2^4, then doubles it
_RESTART_SCALE = 0.1  # a restart's polyhedron side and Phi(0), relative to the first pass's
_PATIENCE = 1  # passes in a row without improvement before stopping
_INNER_EVALS_PER_DIM = 60  # budget of one T-minimization: 60 (n + 1) evaluations
_START_ROUNDS = 10  # T-minimization rounds allowed to make x0 near-feasible


@dataclass
class FTMResult:
    """Outcome of :func:`minimize_ftm`. ``violation`` is T(x) (A-15), ``feasible`` means
    ``violation <= tol``; ``history`` holds the best f of every iteration."""

    x: np.ndarray
    f: float
    violation: float
    feasible: bool
    iterations: int
    evaluations: int
    status: str  # converged | max_iterations | max_evaluations | infeasible
    message: str
    history: list[float] = field(default_factory=list)


@dataclass
class _Point:
    x: np.ndarray
    f: float
    t: float  # violation T(x), A-15; inf when f or a constraint is inadmissible


class _BudgetExhausted(Exception):
    """Raised by the evaluator when ``max_evaluations`` is reached."""


def _worst(values: VectorFn | None, x: np.ndarray, absolute: bool) -> float:
    """Largest violation of one constraint family: ``max(-g)`` or ``max |h|`` (A-15); inf if a
    value is nan."""
    if values is None:
        return 0.0
    v = np.asarray(values(x), dtype=float).ravel()
    if v.size == 0:
        return 0.0
    worst = float(np.max(np.abs(v) if absolute else -v))
    return math.inf if math.isnan(worst) else worst


class _Context:
    """Evaluator with an evaluation budget, plus the settings shared by the searches."""

    def __init__(self, f, inequality, equality, max_evaluations, safe_point, rng) -> None:
        self.f, self.g, self.h = f, inequality, equality
        self.max_evaluations, self.evaluations = max_evaluations, 0
        self.safe = None if safe_point is None else np.asarray(safe_point, dtype=float)
        self.rng = rng
        self.resolution = 0.0  # a bisection stops once its bracket is this short (_bisect)

    def __call__(self, x: np.ndarray) -> _Point:
        """Evaluate f and T (A-15); inf/nan or an arithmetic error make the point inadmissible."""
        if self.evaluations >= self.max_evaluations:
            raise _BudgetExhausted
        self.evaluations += 1
        x = np.array(x, dtype=float)
        try:
            with np.errstate(all="ignore"):
                fx = float(self.f(x))
                if not math.isfinite(fx):
                    return _Point(x, math.inf, math.inf)
                t = max(0.0, _worst(self.g, x, False), _worst(self.h, x, True))
        except ArithmeticError:
            return _Point(x, math.inf, math.inf)
        return _Point(x, fx, t if not math.isnan(t) else math.inf)


def _sort(simplex: list[_Point], phi: float) -> None:
    """Order the vertices: accepted ones by f, then the nonfeasible ones by T."""
    simplex.sort(key=lambda p: (0, p.f, 0.0) if p.t <= phi else (1, p.t, p.f))


def _centroid(simplex: list[_Point]) -> np.ndarray:
    """Centroid of the polyhedron after the elimination of its highest vertex (A-17)."""
    return sum(p.x for p in simplex[:-1]) / (len(simplex) - 1)


def _spread(simplex: list[_Point]) -> float:
    """``sum_i ||x_i - x_centr||`` over all n + 1 vertices, the size used in A-17."""
    x = np.array([p.x for p in simplex])
    c = x[:-1].sum(axis=0) / (len(simplex) - 1)
    return float(np.sqrt(((x - c) ** 2).sum(axis=1)).sum())


def _regular_simplex(x0: np.ndarray, edge: float, rotation: np.ndarray | None = None) -> list:
    """Regular simplex of side ``edge`` with x0 as a vertex (Spendley et al.; Paviani-Himmelblau
    start the FTM this way): ``x_i = x0 + Q (d2 * 1 + (d1 - d2) e_i)``, Q a rotation or I."""
    n = x0.size
    d1 = edge / (n * math.sqrt(2.0)) * (math.sqrt(n + 1.0) + n - 1.0)
    d2 = edge / (n * math.sqrt(2.0)) * (math.sqrt(n + 1.0) - 1.0)
    offsets = d2 + (d1 - d2) * np.eye(n)
    if rotation is not None:  # offsets @ rotation.T, elementwise (no BLAS)
        offsets = (offsets[:, None, :] * rotation[None, :, :]).sum(axis=2)
    return [x0.copy()] + [x0 + offsets[i] for i in range(n)]


def _random_rotation(rng: np.random.Generator, n: int) -> np.ndarray:
    """Random orthogonal matrix: the product of n Householder reflections ``I - 2 v v^T / v^T v``
    with Gaussian v, in elementwise numpy (no LAPACK/BLAS, whose rounding depends on the CPU
    kernel, so that a seed gives the same polyhedra on every machine)."""
    q = np.eye(n)
    for v in rng.standard_normal((n, n)):
        q = q - (2.0 / (v * v).sum()) * (q * v).sum(axis=1)[:, None] * v
    return q


def _norm(v: np.ndarray) -> float:
    """Euclidean norm without BLAS (np.linalg.norm of a vector calls dot)."""
    return math.sqrt(float((v * v).sum()))


def _bisect(
    ev: _Context, anchor: np.ndarray, trial: np.ndarray, ok, steps: int = _BISECTIONS
) -> _Point | None:
    """Line search by bisection on ``anchor + s (trial - anchor)``: the accepted point with the
    largest s, or None (Figure A.1(a)-(c)). s >= 2^-steps > 0: a reflection, searched from the
    centroid, stops before it, and the polyhedron keeps its dimension (section A.3). After the
    first step it stops early once the bracket is shorter than ``ev.resolution`` (0 unless
    :func:`minimize_ftm` is given one)."""
    lo, hi, found = 0.0, 1.0, None
    span = _norm(trial - anchor)
    for k in range(steps):
        if k and (hi - lo) * span <= ev.resolution:
            break
        mid = 0.5 * (lo + hi)
        p = ev(anchor + mid * (trial - anchor))
        if ok(p):
            lo, found = mid, p
        else:
            hi = mid
    return found


Replace = Callable[[np.ndarray, "_Point"], "_Point | None"]


def _line_search(ev: _Context, ok) -> Replace:
    """Replacement of a nonfeasible trial point by a bisection line search toward ``anchor``,
    the point it came from (section A.3, Figure A.1)."""
    return lambda anchor, p: _bisect(ev, anchor, p.x, ok)


def _projection(ev: _Context, s: _State) -> Replace:
    """Paviani-Himmelblau replacement, used when there are equality constraints (a line search
    cannot land in the thin band |h| <= Phi around a curved surface): minimize T from the
    trial point, then take the accepted point nearest the trial point on the segment back to
    it (``_PULLBACK_BISECTIONS`` bisections); if T cannot be brought into Phi, the line search."""

    def replace(anchor: np.ndarray, p: _Point) -> _Point | None:
        scale = max(0.5 * _spread(s.simplex) / len(s.simplex), 1e-12)
        ok = lambda z: z.t <= s.phi  # noqa: E731
        q = _minimize_violation(ev, p, s.phi, scale) if math.isfinite(p.t) else p
        if not ok(q):
            return _bisect(ev, anchor, p.x, ok)
        return _bisect(ev, q.x, p.x, ok, _PULLBACK_BISECTIONS) or q

    return replace


def _trial(ev: _Context, anchor: np.ndarray, x: np.ndarray, ok, replace) -> _Point | None:
    """Evaluate a Nelder-Mead trial point; if it is nonfeasible, ``replace`` it (inner search)."""
    p = ev(x)
    return p if ok(p) else replace(anchor, p)


def _nm_step(simplex: list[_Point], ev: _Context, key, ok, replace) -> bool:
    """One Nelder-Mead stage on a sorted polyhedron (A.2, Figures A.2-A.3); returns True after
    a shrink. ``key``: the value minimized (inf if nonfeasible); ``ok``: the acceptance test;
    ``replace(anchor, point)``: the inner search for a nonfeasible trial point."""
    best, worst, c = simplex[0], simplex[-1], _centroid(simplex)
    trial = lambda a, x: _trial(ev, a, x, ok, replace)  # noqa: E731
    kb, kn, kw = key(best), key(simplex[-2]), key(worst)
    r = trial(c, c + _RHO * (c - worst.x))  # reflection, searched toward the centroid
    kr = key(r) if r is not None else math.inf
    if r is not None and kr < kb:
        e = trial(r.x, c + _CHI * (r.x - c))  # expansion, searched toward r
        simplex[-1] = e if e is not None and key(e) < kr else r
        return False
    if r is not None and kr < kn:
        simplex[-1] = r
        return False
    if r is not None and kr < kw:  # outside contraction, searched toward r
        o = trial(r.x, c + _GAMMA * (r.x - c))
        if o is not None and key(o) <= kr:
            simplex[-1] = o
            return False
    else:  # inside contraction, searched toward the highest vertex
        i = trial(worst.x, c + _GAMMA * (worst.x - c))
        if i is not None and key(i) < kw:
            simplex[-1] = i
            return False
    for j in range(1, len(simplex)):  # shrink around the lowest vertex
        simplex[j] = ev(best.x + _SIGMA * (simplex[j].x - best.x))
    return True


def _minimize_violation(ev: _Context, p: _Point, phi: float, scale: float) -> _Point:
    """Inner search of Paviani-Himmelblau: Nelder-Mead on T from ``p`` until ``T <= phi`` or
    its budget is spent; returns the point of least T. The axis steps have random signs."""
    n = p.x.size
    steps = np.diag(scale * ev.rng.choice([-1.0, 1.0], size=n))
    simplex = [p] + [ev(p.x + steps[i]) for i in range(n)]
    budget = ev.evaluations + _INNER_EVALS_PER_DIM * (n + 1)
    ok = lambda q: math.isfinite(q.t)  # noqa: E731
    key = lambda q: q.t if ok(q) else math.inf  # noqa: E731
    while ev.evaluations < budget:
        simplex.sort(key=key)
        if simplex[0].t <= phi or _spread(simplex) < 1e-14 * (1.0 + _norm(p.x)):
            break
        _nm_step(simplex, ev, key, ok, _line_search(ev, ok))
    return min(simplex, key=key)


def _walk_to_safe(ev: _Context, p: _Point, phi: float, scale: float) -> _Point | None:
    """Move a vertex toward the safe point until accepted (Figure A.1(d)): the first step is
    ``scale / 2^_WALK_FIRST`` long, each next one reaches twice as far, the last one reaches
    the safe point. A vertex just outside the band lands near its edge (a fixed step of the
    polyhedron's size would throw it deep inside, losing f it had, which on the unit disc
    stalled the search 3e-4 short of the optimum). The first step is at least
    ``ev.resolution`` long: a late, tiny polyhedron does not creep out in steps the search
    cannot resolve."""
    d = ev.safe - p.x
    dist = _norm(d)
    if dist == 0.0:
        return None
    first = max(scale * 2.0**-_WALK_FIRST, ev.resolution) / dist
    fracs = [first * 2.0**j for j in range(int(math.log2(1.0 / first)) + 1)] if first < 1 else []
    fracs.append(1.0)
    for frac in fracs:
        q = ev(p.x + frac * d)
        if q.t <= phi:
            return q
    return None


def _restore(ev: _Context, p: _Point, phi: float, scale: float, rounds: int = 1) -> _Point:
    """Replace a vertex with ``T > phi`` by a near-feasible one: the safe-point walk when a safe
    point is given, else (or if the walk fails) up to ``rounds`` T-minimizations. Returns the
    point of least T found; a vertex left nonfeasible ranks last and is removed by the
    polyhedron moves."""
    if p.t <= phi:
        return p
    q = _walk_to_safe(ev, p, phi, scale) if ev.safe is not None else None
    if q is not None:
        return q
    for _ in range(rounds):
        if not math.isfinite(p.t) or p.t <= phi:
            break
        q = _minimize_violation(ev, p, phi, scale)
        if q.t >= p.t:
            break
        p = q
    return p


def _restore_all(ev: _Context, simplex: list[_Point], phi: float) -> None:
    """Restore every nonfeasible vertex (after a shrink or a tightening of Phi), then sort."""
    scale = max(0.5 * _spread(simplex) / len(simplex), 1e-12)
    for j, p in enumerate(simplex):
        simplex[j] = _restore(ev, p, phi, scale)
    _sort(simplex, phi)


def _start(ev: _Context, x0: np.ndarray, step: float, phi: float, rotation=None) -> list[_Point]:
    """Initial polyhedron: x0 (restored first if nonfeasible) and a regular simplex of side
    ``step`` with x0 as a vertex, its nonfeasible vertices restored."""
    p0 = _restore(ev, ev(x0), phi, step, _START_ROUNDS)
    if p0.t > phi:
        return [p0]
    simplex = [p0] + [ev(x) for x in _regular_simplex(p0.x, step, rotation)[1:]]
    _restore_all(ev, simplex, phi)
    return simplex


def _converged(simplex: list[_Point], size: float, phi: float, tol: float) -> bool:
    """Stopping rule: the A-17 size ``kappa sum ||x_i - x_centr||`` (hence Phi) is at most tol,
    every vertex is accepted and the f values agree to ``tol (1 + |f_best|)``."""
    fs = [p.f for p in simplex]
    accepted = all(p.t <= phi for p in simplex)
    return accepted and size <= tol and max(fs) - min(fs) <= tol * (1.0 + abs(fs[0]))


@dataclass
class _State:
    """Mutable search state, so that a limit or an interrupt can return the best so far."""

    phi: float
    simplex: list[_Point] = field(default_factory=list)
    history: list[float] = field(default_factory=list)
    k: int = 0  # iterations, summed over the passes
    best: _Point | None = None  # best point of the converged passes
    pass_start: int = 0  # s.k at the start of the current pass


def _search(ev: _Context, s: _State, kappa: float, tol: float, max_iterations: int, progress):
    """One FTM pass (Figures A.2-A.3) from the current polyhedron; returns (status, message)."""
    key = lambda p: p.f if p.t <= s.phi else math.inf  # noqa: E731
    ok = lambda p: p.t <= s.phi  # noqa: E731
    replace = _projection(ev, s) if ev.h is not None else _line_search(ev, ok)
    while True:
        size = kappa * _spread(s.simplex)
        s.phi = min(s.phi, max(size, 0.1 * tol))  # A-17, floored at tol / 10
        _restore_all(ev, s.simplex, s.phi)
        if s.simplex[0].t > s.phi:
            return "infeasible", "no vertex could be made near-feasible"
        if _converged(s.simplex, size, s.phi, tol):
            return "converged", "tolerance met"
        if s.k - s.pass_start >= max_iterations:
            return "max_iterations", "iteration limit reached"
        if _nm_step(s.simplex, ev, key, ok, replace):
            _restore_all(ev, s.simplex, s.phi)
        _sort(s.simplex, s.phi)
        s.k += 1
        s.history.append(s.simplex[0].f)
        if progress is not None:
            progress(s.k - 1, s.simplex[0].f, s.phi)


def _passes(ev: _Context, s: _State, x0: np.ndarray, step: float, phi0: float, tol: float, run):
    """FTM passes: a converged pass is restarted from the best point so far with a fresh
    polyhedron (a Nelder-Mead polyhedron can collapse against the constraints), its side and
    Phi(0) ``_RESTART_SCALE`` times the first pass's (a local refinement, not a new global
    search), until ``_PATIENCE`` passes in a row improve f by no more than ``tol (1 + |f|)``.
    ``max_iterations`` bounds each pass (``s.pass_start``)."""
    x, fails = x0, 0
    for npass in itertools.count(1):
        s.pass_start = s.k
        size = 1.0 if npass == 1 else _RESTART_SCALE
        s.phi = phi0 * size
        rotation = None if npass == 1 else _random_rotation(ev.rng, x.size)
        s.simplex = _start(ev, x, step * size, s.phi, rotation)
        if s.simplex[0].t > s.phi:
            if s.best is None:
                return "infeasible", "x0 could not be made near-feasible"
            return "converged", f"tolerance met, {npass - 1} passes"
        status, message = run(ev, s)
        if status == "infeasible" and s.best is not None:
            return "converged", f"tolerance met, {npass - 1} passes (pass {npass} lost Phi)"
        if status != "converged":
            return status, message
        b, old = s.simplex[0], s.best
        s.best = b if old is None or b.f < old.f else old
        gain = math.inf if old is None else old.f - b.f
        fails = fails + 1 if gain <= tol * (1.0 + abs(s.best.f)) else 0
        if fails >= _PATIENCE:
            return "converged", f"tolerance met, {npass} passes"
        x = s.best.x
    raise AssertionError("unreachable")  # pragma: no cover


def _result(ev: _Context, s: _State, tol: float, status: str, message: str) -> FTMResult:
    """Pack the best point: of the converged passes or of the current polyhedron."""
    _sort(s.simplex, s.phi)
    best = s.simplex[0]
    if s.best is not None and (best.t > tol or s.best.f <= best.f):
        best = s.best
    msg = f"{message}; Phi = {s.phi:.3g}, T(x) = {best.t:.3g}"
    feasible = best.t <= tol
    return FTMResult(best.x, best.f, best.t, feasible, s.k, ev.evaluations, status, msg, s.history)


def minimize_ftm(
    f: Callable[[np.ndarray], float],
    x0: Sequence[float] | np.ndarray,
    *,
    inequality: VectorFn | None = None,
    equality: VectorFn | None = None,
    step: float = 0.2,
    kappa: float | None = None,
    phi0: float = 0.2,
    tol: float = 1e-6,
    max_iterations: int = 2000,
    max_evaluations: int = 50000,
    rng: np.random.Generator | int | None = None,
    progress: Callable[[int, float, float], None] | None = None,
    safe_point: Sequence[float] | np.ndarray | None = None,
    resolution: float = 0.0,
) -> FTMResult:
    """Minimize ``f(x)`` subject to ``inequality(x) >= 0`` and ``equality(x) = 0`` by the FTM.

    ``f`` may return inf or nan, or raise an ArithmeticError: the point is inadmissible and
    treated as nonfeasible. Phi(0) = ``phi0`` = 0.2 as in the thesis (A.3; Paviani-Himmelblau
    use 2 (m + 1) step). ``kappa`` (A-17, "appropriately chosen" in the thesis) defaults to the
    Paviani-Himmelblau ``(m + 1) / (r + 1)``, m equality constraints, r = n - m degrees of
    freedom: without equalities Phi is the mean distance of the vertices from the centroid.
    The first polyhedron is the regular simplex of side ``step`` with x0 as a vertex, as in
    Paviani-Himmelblau. ``safe_point``: a point known to be feasible (the origin for SPCTOM:
    slower motions), toward which nonfeasible vertices are walked.

    Stopping rule: a pass converges when ``kappa sum ||x_i - x_centr|| <= tol`` (so Phi(k) <=
    tol, every vertex near-feasible within tol) and the vertex f values agree to
    ``tol (1 + |f|)``. It is then restarted from its best point with a fresh, randomly rotated
    polyhedron of side ``step / 10`` and Phi(0) = ``phi0 / 10`` (a Nelder-Mead polyhedron can
    collapse against the constraints; the restart refines locally); status "converged" once
    a pass improves f by no more than ``tol (1 + |f|)``. Otherwise "max_iterations" (a pass
    took ``max_iterations`` iterations; ``iterations`` sums the passes), "max_evaluations"
    (summed over the passes), "infeasible" (no vertex could be made near-feasible); the best
    point so far is returned. Ctrl-C is not caught: it stops the whole solve at once. ``rng``
    (seed or Generator; None means seed 0) draws the rotations and the orientation of the
    T-minimization simplices, the only random choices: a seed fixes the run.
    ``progress(iteration, best_f, phi)`` is called after every iteration (0-based).
    ``resolution``: a line search stops bisecting once its bracket is shorter than this (after
    its first step), and the safe-point walk starts with a step at least this long; 0, the
    default, is the search above as it is. Set to the tol with which the polyhedron's size ends
    a pass, neither locates the boundary finer than the search resolves x anyway; it costs
    accuracy where f is steep across the boundary at that scale (HS35 with tol 1e-6: |f - f*|
    1.8e-5 for one seed of 20, against <= 2.6e-6 without).
    """
    x0 = np.asarray(x0, dtype=float).ravel()
    m = 0 if equality is None else np.asarray(equality(x0), dtype=float).size
    kappa = (m + 1.0) / (max(x0.size - m, 0) + 1.0) if kappa is None else float(kappa)
    rng = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng or 0)
    ev = _Context(f, inequality, equality, max_evaluations, safe_point, rng)
    ev.resolution = float(resolution)
    s = _State(float(phi0), [_Point(x0, math.inf, math.inf)])
    run = partial(_search, kappa=kappa, tol=tol, max_iterations=max_iterations, progress=progress)
    try:
        status, message = _passes(ev, s, x0, step, float(phi0), tol, run)
    except _BudgetExhausted:
        status, message = "max_evaluations", "evaluation limit reached"
    return _result(ev, s, tol, status, message)
