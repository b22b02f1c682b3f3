"""Joint-space paths q(s): splines through joint waypoints, and Cartesian paths solved by
numerical inverse kinematics (issue 8), for robots without a closed-form IK.

Both are piecewise polynomials in s written as CasADi SX expressions, so that
:class:`~spctom_casadi.problem.dynamics.PathDynamics` gets q', q'', q''' (and the jerk coefficients
(2.31-2.36), which need q''') exactly, by AD of the interpolant. One engine serves both: on
each knot interval a two-point Hermite polynomial of degree 2k - 1 fixed by q, q', ...,
q^(k-1) at its two knots, written as the Taylor polynomial at the left knot plus
``t^k R(t)`` (t = (s - s_i)/h_i), so that the high coefficients come from small differences
and stay accurate for short intervals.

Decision: casadi.interpolant('bspline', degree 5) does interpolate a grid (not-a-knot end
conditions) and can be called on SX, but as an opaque call node, with fixed end conditions
and no way to take derivative data, which the IK interpolant needs; so we build our own.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from fractions import Fraction

import casadi as ca
import numpy as np

from spctom_casadi.errors import PathError
from spctom_casadi.model.joint_limits import POSITION_TOL
from spctom_casadi.model.path import Path
from spctom_casadi.model.robot import Robot


@dataclass
class JointPath:
    """A joint-space path ``q(s)``, s in [0, 1], for robots without a closed-form IK.

    ``joints`` maps a CasADi SX scalar s to the n-vector q(s); it must be C^3 (the jerk
    coefficients need q'''). See :mod:`spctom_casadi.model.joint_path` for interpolants through
    waypoints and for Cartesian paths solved by numerical IK.
    """

    name: str
    joints: Callable[[ca.SX], ca.SX]
    description: str = ""
    source: str = "<python>"
    branch: str | None = None
    tool_point: Callable[[ca.SX], ca.SX] | None = None  # r(s) an IK path was solved for

    def q(self, s):
        return ca.vec(ca.SX(self.joints(s))) if isinstance(s, ca.SX) else self.joints(s)


@dataclass
class PiecewisePath(JointPath):
    """A JointPath that is a piecewise polynomial through Hermite data at ``knots``.

    ``derivatives[i, j]`` is d^j q / ds^j at ``knots[i]`` (j < k): shape (m, k, n). The
    interpolant has degree 2k - 1 and is C^(k-1) by construction (C^(2k-2) for the natural
    splines of :func:`waypoint_path`). ``info`` carries how it was made.
    """

    knots: np.ndarray = field(default_factory=lambda: np.zeros(0))
    derivatives: np.ndarray = field(default_factory=lambda: np.zeros((0, 0, 0)))
    info: dict = field(default_factory=dict)

    @functools.cached_property
    def _polynomials(self) -> tuple[np.ndarray, np.ndarray]:
        """The knot intervals' lengths and polynomials (:func:`_interval_coefficients`),
        monomial by monomial: (2k, m - 1, n)."""
        h = np.diff(self.knots)
        coeffs = _interval_coefficients(h, self.derivatives[:-1], self.derivatives[1:])
        return h, np.ascontiguousarray(coeffs.transpose(1, 0, 2))  # (2k, m - 1, n)

    def position_excess(self, lower: np.ndarray, upper: np.ndarray) -> float:
        """The largest excess of q(s), s in [0, 1], over [lower, upper] (<= 0 inside):
        exact, from each piece's values at its ends and at its derivative's real roots."""
        return float(np.max(_overshoot(self._polynomials[1].transpose(1, 0, 2), lower, upper)))

    def derivatives_on(self, s_grid) -> np.ndarray:
        """q, q', q'' and q''' on ``s_grid`` in numpy, shape (4, len(s), n).

        :meth:`q` (the same operations: equal) and its AD derivatives (equal to round-off)
        without the CasADi virtual machine: the PathDynamics path stage of a spline (the jerk
        coefficients (2.31-2.36) need q'''). The interval is picked as :func:`_piecewise`
        picks it (s >= knot i: interval i; s beyond the ends extends the first or the last
        polynomial), the r-th derivative of its polynomial in t = (s - s_i)/h_i by Horner,
        times (1/h_i)^r.
        """
        s = np.asarray(s_grid, dtype=float).ravel()
        h, coeffs = self._polynomials
        i = np.searchsorted(self.knots[1:-1], s, side="right")
        inv_h = 1.0 / h[i]
        t = ((s - self.knots[i]) * inv_h)[:, None]  # as _piecewise forms it, bit for bit
        poly = coeffs[:, i]  # (2k, len(s), n): the monomials in t, lowest first
        top = poly.shape[0] - 1
        out = np.zeros((4, s.size, poly.shape[2]))
        for r in range(min(4, top + 1)):
            # the r-th t-derivative by Horner on c_j perm(j, r), high-order terms added last
            value = poly[top] * math.perm(top, r)
            for lvl in range(top - 1, r - 1, -1):
                value = (poly[lvl] * math.perm(lvl, r) if r else poly[lvl]) + t * value
            out[r] = value * (inv_h**r)[:, None]
        return out


def hermite_path(
    name: str,
    knots,
    derivatives,
    description: str = "",
    info: dict | None = None,
    tool_point: Callable[[ca.SX], ca.SX] | None = None,
) -> PiecewisePath:
    """The piecewise Hermite polynomial of degree 2k - 1 through ``derivatives`` (m, k, n)."""
    knots = np.asarray(knots, dtype=float)
    data = np.asarray(derivatives, dtype=float)
    if knots.ndim != 1 or not np.all(np.diff(knots) > 0):
        raise ValueError(f"joint path {name!r}: knots must increase strictly, got {knots}")
    if data.ndim != 3 or data.shape[0] != knots.size or knots.size < 2:
        raise ValueError(
            f"joint path {name!r}: need derivatives of shape (m >= 2, k, n) "
            f"matching {knots.size} knots, got {data.shape}"
        )
    coeffs = _interval_coefficients(np.diff(knots), data[:-1], data[1:])
    s = ca.SX.sym("s")
    fun = ca.Function(f"q_{_identifier(name)}", [s], [_piecewise(s, knots, coeffs)])
    return PiecewisePath(
        name,
        fun,
        description=description,
        tool_point=tool_point,
        knots=knots,
        derivatives=data,
        info=dict(info or {}),
    )


def _identifier(name: str) -> str:
    """A valid CasADi Function name (letters, digits, single underscores)."""
    return "_".join("".join(c if c.isalnum() else " " for c in name).split()) or "path"


@functools.cache
def _remainder_inverse(k: int) -> np.ndarray:
    """Inverse of ``A[i, l] = (k + l)! / (k + l - i)!`` (d^i/dt^i of t^(k+l) at t = 1), exactly
    (Gauss-Jordan in rationals: the entries are integers of a few hundred)."""
    rows = [
        [Fraction(math.perm(k + l, i)) for l in range(k)]
        + [Fraction(int(i == j)) for j in range(k)]
        for i in range(k)
    ]
    for c in range(k):
        p = next(r for r in range(c, k) if rows[r][c] != 0)
        rows[c], rows[p] = rows[p], rows[c]
        rows[c] = [v / rows[c][c] for v in rows[c]]
        for r in range(k):
            if r != c and rows[r][c] != 0:
                rows[r] = [a - rows[r][c] * b for a, b in zip(rows[r], rows[c], strict=True)]
    return np.array([[float(v) for v in row[k:]] for row in rows])


def _interval_coefficients(h, left, right) -> np.ndarray:
    """Monomial coefficients in t of each interval's Hermite polynomial: (m-1, 2k, ...).

    ``left``/``right`` hold the s-derivatives 0..k-1 at the interval ends (m-1, k, ...).
    Linear in the data, so it also builds the spline system (:func:`_natural_derivatives`).
    """
    k = left.shape[1]
    j = np.arange(k)
    shape = (-1, k) + (1,) * (left.ndim - 2)
    scale = np.asarray(h, float).reshape(-1, *(1,) * (left.ndim - 1)) ** j.reshape(shape)
    a = left * scale / np.array([math.factorial(i) for i in j]).reshape(shape)
    y1 = right * scale  # t-derivatives at t = 1
    taylor = np.array([[math.perm(jj, i) for jj in j] for i in j], float)  # d^i t^j at t = 1
    e = y1 - np.einsum("ij,mj...->mi...", taylor, a)
    e[:, 0] = (right[:, 0] - left[:, 0]) - a[:, 1:].sum(axis=1)  # the difference first: exact
    b = np.einsum("il,ml...->mi...", _remainder_inverse(k), e)
    return np.concatenate([a, b], axis=1)


def _piecewise(s: ca.SX, knots: np.ndarray, coeffs: np.ndarray) -> ca.SX:
    """q(s) selecting the interval by 0/1 indicators (exact; their derivative is zero)."""
    m1, deg1, n = coeffs.shape
    ge = [ca.SX(1)] + [s >= float(x) for x in knots[1:-1]] + [ca.SX(0)]
    onehot = ca.vertcat(*[ge[i] - ge[i + 1] for i in range(m1)])
    start = ca.dot(onehot, ca.DM(knots[:-1]))
    inv_h = ca.dot(onehot, ca.DM(1.0 / np.diff(knots)))
    table = ca.mtimes(ca.DM(coeffs.reshape(m1, deg1 * n).T), onehot)
    t = (s - start) * inv_h
    q = table[(deg1 - 1) * n :]
    for lvl in range(deg1 - 2, -1, -1):  # Horner: the small high-order terms are added last
        q = table[lvl * n : (lvl + 1) * n] + t * q
    return q


def waypoint_path(
    name: str,
    waypoints,
    s_knots=None,
    degree: int = 5,
    description: str = "",
    position_limits=None,
) -> PiecewisePath:
    """The natural spline of odd ``degree`` (5 or 7) through joint waypoints (m, n).

    Degree 2k - 1 is C^(2k-2) (quintic: C^4, so q''' is continuous) and among all C^k
    interpolants minimizes the integral of |q^(k)|^2 over s (for the quintic, the "jerk"
    q'''). End conditions: the natural ones, q^(k) = ... = q^(2k-2) = 0 at s = 0 and 1;
    q' and q'' stay free (rest is made by the time law, not by the path: pinning q' = 0 would
    zero A(s) = M q' and make the end points singular for the parameterization). With fewer
    than k waypoints the spline is the interpolating polynomial of degree m - 1 (m = 2: the
    straight line). Knots: ``s_knots`` (strictly increasing from 0 to 1), by default the
    chord length sum |q_i - q_(i-1)| normalized to [0, 1].

    ``position_limits``: a :class:`~spctom_casadi.model.joint_limits.JointLimits` (e.g.
    ``robot.limits``) or a pair (lower, upper) of n-vectors. Then the path stays inside them
    or this raises ValueError (a waypoint outside, naming it and the joint): where the natural
    spline overshoots, :func:`limited_spline` replaces it.
    """
    q = _check_waypoints(name, waypoints)
    if degree not in (5, 7):
        raise ValueError(
            f"joint path {name!r}: degree must be 5 or 7 (C^3 or better), got {degree!r}"
        )
    knots = _chord_knots(name, q) if s_knots is None else _check_knots(name, s_knots, len(q))
    k = (degree + 1) // 2
    data = _natural_derivatives(knots, q, k) if len(q) >= k else _polynomial_data(knots, q, k)
    info = {"method": "waypoints", "degree": degree, "waypoints": len(q)}
    about = description or f"natural degree-{degree} spline"
    if position_limits is not None:
        lower, upper = _position_bounds(name, position_limits, q)
        coeffs = _interval_coefficients(np.diff(knots), data[:-1], data[1:])
        if np.any(_overshoot(coeffs, lower, upper) > POSITION_TOL):
            return limited_spline(name, knots, _septic_data(knots, coeffs), lower, upper, about)
        info["position_limits"] = "the natural spline is inside"
    return hermite_path(name, knots, data, about, info=info)


def limited_spline(name: str, knots, data, lower, upper, description: str = ""):
    """A C^3 septic Hermite spline through the waypoints ``data[:, 0]`` inside [lower, upper].

    ``data`` (m, 4, n): q and its first three s-derivatives at the knots (those of a natural
    spline: the septic Hermite through them is that spline, interval by interval). Decision
    (knot-derivative shrinking, not knot insertion, which would add points the user did not
    ask for): where joint j leaves its limits on an interval, its derivatives 1..3 at both
    knots of the interval are halved, repeatedly, and after 12 halvings set to 0. With zero
    derivatives an interval is the degree-7 smoothstep ``q_i + (q_(i+1) - q_i)(35 t^4 - 84
    t^5 + 70 t^6 - 20 t^7)``, monotone between two waypoints that are inside: so the loop
    ends, and the intervals where nothing overshoots keep the natural spline's shape. The
    extremes are found exactly (the real roots of dq/ds on each interval). Cost of the fix:
    a joint whose derivatives are all zero at a knot pauses there (dq/ds = 0), which the time
    law takes in its stride while another joint moves (``info`` lists the shrunk knots).
    """
    knots, data = np.asarray(knots, float), np.array(data, float)
    h, factor = np.diff(knots), np.ones((len(knots), data.shape[2]))
    for _ in range(14):
        scaled = data.copy()
        scaled[:, 1:] *= factor[:, None, :]
        over = _overshoot(_interval_coefficients(h, scaled[:-1], scaled[1:]), lower, upper)
        bad = over > POSITION_TOL  # (m - 1, n)
        if not bad.any():
            shrunk = sorted({int(i) for i in np.argwhere(factor < 1)[:, 0]})
            info = {"method": "waypoints within position limits", "shrunk_knots": shrunk}
            return hermite_path(name, knots, scaled, description, info=info)
        knot_bad = np.zeros(factor.shape, bool)
        knot_bad[:-1] |= bad
        knot_bad[1:] |= bad
        factor[knot_bad] = np.where(factor[knot_bad] > 2.0**-12, factor[knot_bad] / 2, 0.0)
    raise ValueError(  # unreachable while the waypoints are inside (see the docstring)
        f"joint path {name!r}: no spline inside the position limits found"
    )


def _position_bounds(name: str, limits, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    lower, upper = (
        (limits.lower, limits.upper) if hasattr(limits, "lower") else (limits[0], limits[1])
    )
    n = q.shape[1]
    lower, upper = (np.asarray(b, float).ravel() for b in (lower, upper))
    if {lower.size, upper.size} - {1, n}:
        raise ValueError(
            f"joint path {name!r}: position limits need one value or one per joint ({n}), "
            f"got {lower.size} lower and {upper.size} upper"
        )
    lower, upper = np.broadcast_to(lower, (n,)), np.broadcast_to(upper, (n,))
    if not np.all(np.isfinite(lower) & np.isfinite(upper) & (lower < upper)):
        raise ValueError(
            f"joint path {name!r}: position limits must be finite with lower < upper, got "
            f"lower {lower.tolist()}, upper {upper.tolist()}"
        )
    out = np.argwhere((q < lower - POSITION_TOL) | (q > upper + POSITION_TOL))
    if out.size:
        i, j = out[0]
        raise ValueError(
            f"joint path {name!r}: waypoint {i} is outside the position limits of joint "
            f"{j + 1}: {q[i, j]:.6g} not in [{lower[j]:.6g}, {upper[j]:.6g}]"
        )
    return lower, upper


def _overshoot(coeffs: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
    """Largest excess over [lower, upper] per interval and joint (<= 0 inside): exact, from
    each interval polynomial's values at t = 0, 1 and at the real roots of its derivative."""
    m1, deg1, n = coeffs.shape
    out = np.empty((m1, n))
    for i in range(m1):
        for j in range(n):
            c = coeffs[i, :, j]
            roots = np.polynomial.polynomial.polyroots(np.arange(1, deg1) * c[1:])
            t = np.concatenate([[0.0, 1.0], roots.real[abs(roots.imag) < 1e-9]])
            v = np.polynomial.polynomial.polyval(np.clip(t, 0.0, 1.0), c)
            out[i, j] = max(v.max() - upper[j], lower[j] - v.min())
    return out


def _septic_data(knots: np.ndarray, coeffs: np.ndarray) -> np.ndarray:
    """q and its first three s-derivatives at the knots of a piecewise polynomial
    (coefficients in t per interval; the last knot from the last interval's end)."""
    h = np.diff(knots)
    m1, deg1, n = coeffs.shape
    data = np.empty((m1 + 1, 4, n))
    for r in range(4):
        scale = math.factorial(r) / h[:, None] ** r
        data[:-1, r] = coeffs[:, r] * scale
        ends = sum(math.perm(lv, r) * coeffs[-1, lv] for lv in range(r, deg1))
        data[-1, r] = ends / h[-1] ** r
    return data


# The spline's end conditions are solved as one dense system of k m unknowns (m waypoints):
# 100 000 waypoints asked for 447 GiB, 3000 took minutes; 1000 is 72 MB and under a second.
MAX_WAYPOINTS = 1000


def _check_waypoints(name: str, waypoints) -> np.ndarray:
    q = np.asarray(waypoints, dtype=float)
    if q.ndim != 2 or q.shape[1] < 1:
        raise ValueError(
            f"joint path {name!r}: waypoints must be an (m, n) array, one row "
            f"per waypoint, got shape {q.shape}"
        )
    if q.shape[0] < 2:
        raise ValueError(f"joint path {name!r}: need at least 2 waypoints, got {q.shape[0]}")
    if q.shape[0] > MAX_WAYPOINTS:
        raise ValueError(
            f"joint path {name!r}: at most {MAX_WAYPOINTS} waypoints, got {q.shape[0]}: plan "
            "it as segments of fewer"
        )
    bad = np.argwhere(~np.isfinite(q))
    if bad.size:
        raise ValueError(f"joint path {name!r}: waypoint {bad[0][0]} is not finite: {q[bad[0][0]]}")
    return q


def _chord_knots(name: str, q: np.ndarray) -> np.ndarray:
    chord = np.linalg.norm(np.diff(q, axis=0), axis=1)
    zero = np.flatnonzero(chord <= 1e-12 * max(chord.max(), 1e-300))
    if zero.size:
        i = int(zero[0])
        raise ValueError(
            f"joint path {name!r}: waypoints {i} and {i + 1} coincide (zero chord:"
            " chord-length knots need distinct consecutive waypoints; drop one or "
            "give s_knots)"
        )
    return np.concatenate([[0.0], np.cumsum(chord)]) / chord.sum()


def _check_knots(name: str, s_knots, m: int) -> np.ndarray:
    knots = np.asarray(s_knots, dtype=float).ravel()
    if knots.size != m or not np.all(np.isfinite(knots)):
        raise ValueError(f"joint path {name!r}: s_knots needs {m} finite values, got {knots}")
    if knots[0] != 0.0 or knots[-1] != 1.0 or np.any(np.diff(knots) <= 0):
        raise ValueError(f"joint path {name!r}: s_knots must increase strictly from 0 to 1")
    return knots


def _natural_derivatives(knots: np.ndarray, q: np.ndarray, k: int) -> np.ndarray:
    """Knot derivatives 1..k-1 of the natural spline: C^(2k-2) at interior knots, derivatives
    k..2k-2 zero at both ends; (k-1) m equations for as many unknowns, solved densely
    (equilibrated; waypoint counts are small)."""
    m, h = len(knots), np.diff(knots)
    eye = np.eye(2 * k)
    maps = _interval_coefficients(
        h, np.broadcast_to(eye[:k], (m - 1, k, 2 * k)), np.broadcast_to(eye[k:], (m - 1, k, 2 * k))
    )
    orders = range(k, 2 * k - 1)
    at0 = np.stack([maps[:, r] * math.factorial(r) / h[:, None] ** r for r in orders], 1)
    at1 = np.stack(
        [
            sum(math.perm(lv, r) * maps[:, lv] for lv in range(r, 2 * k)) / h[:, None] ** r
            for r in orders
        ],
        1,
    )
    rows = k - 1
    A = np.zeros((m * rows, m * k))
    for i in range(m):
        if i > 0:
            A[i * rows : (i + 1) * rows, (i - 1) * k : (i + 1) * k] += at1[i - 1]
        if i < m - 1:
            A[i * rows : (i + 1) * rows, i * k : (i + 2) * k] -= at0[i]
    known = np.arange(m) * k
    unknown = np.setdiff1d(np.arange(m * k), known)
    Au = A[:, unknown]
    # Derivatives r >= 1 of an interval depend on its q values through q1 - q0 only, so the
    # right side is taken on the differences (no cancellation of q_i / h^r terms).
    rhs = -np.cumsum(A[:, known[::-1]], axis=1)[:, -2::-1] @ np.diff(q, axis=0)
    col = np.abs(Au).max(axis=0)
    row = np.abs(Au / col).max(axis=1)
    x = np.linalg.solve(Au / col / row[:, None], rhs / row[:, None]) / col[:, None]
    data = np.empty((m, k, q.shape[1]))
    data[:, 0] = q
    data[:, 1:] = x.reshape(m, rows, -1)
    return data


def _polynomial_data(knots: np.ndarray, q: np.ndarray, k: int) -> np.ndarray:
    """Derivatives 0..k-1 at the knots of the interpolating polynomial of degree m - 1."""
    P = np.polynomial.Polynomial
    polys = [
        P.fit(knots, q[:, j], len(knots) - 1, domain=[0, 1], window=[0, 1])
        for j in range(q.shape[1])
    ]
    data = np.stack([np.stack([p.deriv(d)(knots) for p in polys], -1) for d in range(k)], 1)
    data[:, 0] = q  # the fit reproduces them only to roundoff
    return data


def numerical_ik_path(
    robot: Robot,
    path: Path,
    q_start,
    *,
    grid: int = 401,
    tol: float = 1e-12,
    substeps: int = 16,
    min_singular: float = 1e-6,
    max_iter: int = 50,
) -> PiecewisePath:
    """q(s) solving ``fk(q(s)) = r(s)`` on ``grid`` nodes, as a septic Hermite JointPath.

    For a robot with forward kinematics ``robot.fk_fun`` (q -> tool position) and n >= 3.
    q(s) is the resolved-rate flow ``q' = J^+ r'`` (J = dfk/dq, J^+ = J^T (J J^T)^-1, the
    minimum-norm joint rate; J^-1 for n = 3) from the solution at s = 0 that the corrector
    below reaches from ``q_start`` (for n > 3, close to the nearest one).
    Nodes: an RK4 predictor (``substeps`` per interval) then a minimum-norm Gauss-Newton
    corrector (backtracking) to ``|fk(q) - r| <= tol`` plus one polishing step. q', q'', q'''
    at the nodes are the flow's exact total derivatives by AD of fk (for n = 3 the implicit
    function theorem: J q' = r', J q'' = r'' - J' q', ...). Decision, for n > 3: taking the
    minimum-norm solution of each differentiated equation separately would give q'', q''' that
    are the derivatives of no curve through the nodes, and the interpolant would be wrong by
    O(h) in q'''; and the predictor must be accurate because Newton corrects only across the
    self-motion manifold, not along it. Interpolant: exact at the nodes, error O(h^8) in q
    (O(h^5) in q''') between, plus node roundoff entering q''' as ~50 eps |q| / h^3.
    Raises PathError, naming s, where Newton fails (out of reach) or the smallest singular
    value of J falls below ``min_singular`` times the largest (a singular pose).
    """
    q0 = _check_ik_inputs(robot, path, q_start, grid)
    q, s = ca.SX.sym("q", robot.n), ca.SX.sym("s")
    x, r = robot.fk_fun(q), ca.vec(path.r(s))
    task = IKTask(q, s, r - x, ca.jacobian(x, q), ca.jacobian(r, s))
    where = f"{path.source}: numerical IK of {path.name!r} on {robot.name!r}"
    about = f"{path.name} by numerical IK on {robot.name}"
    return ik_path(
        task,
        q0,
        f"{path.name} (numerical IK)",
        about,
        where,
        grid=grid,
        tol=tol,
        substeps=substeps,
        min_singular=min_singular,
        max_iter=max_iter,
        tool_point=path.r,
    )


@dataclass
class IKTask:
    """An IK problem along s: the residual e(q, s) (zero on the solution), the task Jacobian
    J(q) (d(task)/dq, so that Newton steps by J^+ e) and the task rate v(s) (J q' = v along
    the solution). Position IK: e = r(s) - fk(q), J = dfk/dq, v = r'(s); pose IK adds the
    orientation rows (:mod:`spctom_casadi.model.pose_path`). SX in the symbols q and s."""

    q: ca.SX
    s: ca.SX
    residual: ca.SX
    jacobian: ca.SX
    rate: ca.SX


def ik_path(
    task: IKTask,
    q0: np.ndarray,
    name: str,
    description: str,
    where: str,
    *,
    grid: int = 401,
    tol: float = 1e-12,
    substeps: int = 16,
    min_singular: float = 1e-6,
    max_iter: int = 50,
    tool_point: Callable[[ca.SX], ca.SX] | None = None,
) -> PiecewisePath:
    """The septic Hermite JointPath of the IK flow of ``task`` from ``q0`` (the engine of
    :func:`numerical_ik_path`, whose docstring says how it works); ``where`` starts every
    error message; ``tool_point``: the target r(s), kept for tool-speed limits."""
    fun = _IKFunctions(task, substeps)
    s_grid = np.linspace(0.0, 1.0, grid)
    nodes, iters = np.empty((grid, q0.size)), []
    q = q0
    for i, s in enumerate(s_grid):
        if i:
            q = np.asarray(fun.step(nodes[i - 1], s_grid[i - 1], s - s_grid[i - 1])).ravel()
        nodes[i], it = _newton(fun, q, float(s), tol, max_iter, min_singular, where)
        iters.append(it)
    d1, d2, d3 = (np.asarray(x).T for x in fun.derivs.map(grid)(nodes.T, s_grid))
    info = dict(method="numerical IK", grid=grid, newton_iterations=max(iters))
    data = np.stack([nodes, d1, d2, d3], 1)
    return hermite_path(name, s_grid, data, description, info, tool_point)


def _check_ik_inputs(robot: Robot, path: Path, q_start, grid: int) -> np.ndarray:
    if robot.fk_fun is None:
        raise ValueError(f"robot {robot.name!r} has no forward kinematics (fk)")
    if robot.n < 3:
        raise ValueError(f"robot {robot.name!r}: position IK needs n >= 3 joints, has {robot.n}")
    if grid < 2:
        raise ValueError(f"grid must have at least 2 nodes, got {grid}")
    q0 = np.asarray(q_start, dtype=float).ravel()
    if q0.size != robot.n or not np.all(np.isfinite(q0)):
        raise ValueError(f"q_start must be {robot.n} finite joint values, got {q_start!r}")
    return q0


class _IKFunctions:
    """CasADi Functions of the IK flow: residual and J, the flow's derivatives, an RK4 step.

    The flow is ``q' = J^-1 v`` for a square J, else the minimum-norm ``J^T (J J^T)^-1 v``.
    """

    def __init__(self, task: IKTask, substeps: int) -> None:
        q, s, h, J = task.q, task.s, ca.SX.sym("h"), task.jacobian
        square = J.shape[0] == J.shape[1]
        flow = ca.solve(J, task.rate) if square else ca.mtimes(J.T, ca.solve(J @ J.T, task.rate))
        F = ca.Function("flow", [q, s], [flow])
        self.res_jac = ca.Function("res_jac", [q, s], [task.residual, J])
        self.derivs = self._taylor(F, q, s)
        y, dt = q, h / substeps
        for i in range(substeps):
            t = s + i * dt
            k1 = F(y, t)
            k2 = F(y + dt / 2 * k1, t + dt / 2)
            k3 = F(y + dt / 2 * k2, t + dt / 2)
            k4 = F(y + dt * k3, t + dt)
            y = y + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        self.step = ca.Function("rk4", [q, s, h], [y])

    @staticmethod
    def _taylor(F: ca.Function, q: ca.SX, s: ca.SX) -> ca.Function:
        """(q, s) -> (q', q'', q''') of the flow q' = F(q, s): the sigma-derivatives at 0 of
        F(q + a1 sigma + a2 sigma^2 / 2, s + sigma) are q'' (with a1 = q') and q''' (with
        a2 = q'' too): Taylor-mode AD, exact."""
        n = q.numel()
        sig, a1, a2 = ca.SX.sym("sigma"), ca.SX.sym("a1", n), ca.SX.sym("a2", n)
        phi = F(q + a1 * sig + a2 * sig**2 / 2, s + sig)
        d1 = ca.jacobian(phi, sig)
        d2 = ca.jacobian(d1, sig)
        D = ca.Function("D", [q, s, a1, a2], ca.substitute([d1, d2], [sig], [ca.SX(0)]))
        q1 = F(q, s)
        q2 = D(q, s, q1, ca.SX.zeros(n))[0]
        q3 = D(q, s, q1, q2)[1]
        return ca.Function("flow_derivatives", [q, s], [q1, q2, q3])


def _newton(
    fun: _IKFunctions,
    q: np.ndarray,
    s: float,
    tol: float,
    max_iter: int,
    min_singular: float,
    where: str,
) -> tuple[np.ndarray, int]:
    """Minimum-norm Gauss-Newton with backtracking on e(q, s) = 0; checks J at the end."""
    if not np.all(np.isfinite(q)):
        raise PathError(
            f"{where} fails at s = {s:.6f}: the predictor diverged (a singular pose "
            "between the nodes?)"
        )
    res, J = _residual(fun, q, s)
    steps = 0
    while steps <= max_iter:
        steps += 1
        polish = np.linalg.norm(res) <= tol  # one more full step past tol, kept if it helps
        q, res, J, moved = _gauss_newton_step(fun, q, res, J, s, 1.0 if polish else 1e-6)
        if polish or not moved:
            break
    sv = np.linalg.svd(J, compute_uv=False)
    if not np.linalg.norm(res) <= tol:
        raise PathError(
            f"{where} fails at s = {s:.6f}: Newton stalls at |residual| = "
            f"{np.linalg.norm(res):.3g} > {tol:g}: out of reach, or a singular pose "
            f"(singular values of J there: {sv[-1]:.3g} to {sv[0]:.3g})"
        )
    if not sv[-1] >= min_singular * sv[0]:
        raise PathError(
            f"{where} fails at s = {s:.6f}: the Jacobian is singular (smallest "
            f"singular value {sv[-1]:.3g} < {min_singular:g} x largest {sv[0]:.3g})"
        )
    return q, steps


def _gauss_newton_step(fun: _IKFunctions, q, res, J, s: float, smallest: float):
    """The minimum-norm step J^+ res, halved down to ``smallest`` until |res| decreases."""
    dq = np.linalg.lstsq(J, res, rcond=None)[0]  # minimum-norm when n > 3
    step = 1.0
    while step >= smallest:
        res_new, J_new = _residual(fun, q + step * dq, s)
        if np.linalg.norm(res_new) < np.linalg.norm(res):
            return q + step * dq, res_new, J_new, True
        step /= 2
    return q, res, J, False


def _residual(fun: _IKFunctions, q: np.ndarray, s: float):
    res, J = fun.res_jac(q, s)
    return np.asarray(res).ravel(), np.asarray(J)
