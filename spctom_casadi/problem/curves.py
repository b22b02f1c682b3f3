"""Velocity limit curves on a grid of s: VLC (2.47), JL-VLC (2.53-2.56), SMVLC (2.57).

Every curve here takes a :class:`~spctom_casadi.problem.dynamics.Coefficients` (from
``PathDynamics.evaluate``) and never evaluates the dynamics itself.

One piece of algebra serves all three. A family of two-sided rows

    L_i <= P_i w + Q_i z + R_i <= U_i,        i = 1..n,

bounds the "fast" variable w at each z. Where P_i != 0 the row says ``l_i(z) <= w <= h_i(z)``
with l_i, h_i linear in z; some w exists iff ``l_i(z) <= h_j(z)`` for every pair (i, j), and
each pair is one linear inequality in z (Fourier-Motzkin elimination of w, exact). Where
P_i = 0 the row bounds z directly. So the set of admissible z is an interval, found exactly.

- Torque (2.42): w = sdd, z = x = sd^2, P = A, Q = B, R = Cg. The admissible x form an
  interval [x_lo, x_hi]; the VLC is sqrt(x_hi) (2.47, including the parallel-row and A_i = 0
  cases the closed form of (2.47) leaves out). x_lo > 0 means gravity alone breaks a limit.
- Jerk (2.48) at fixed (s, sd): w = sddd, z = sdd, P = a, Q = b sd, R = c sd^3 + d sd. The
  admissible sdd form an interval (2.53-2.54), intersected here with the torque bounds on sdd.
"""

from __future__ import annotations

import numpy as np

from spctom_casadi.problem.constraints import Rows, linear_in_x, second_order, third_order
from spctom_casadi.problem.dynamics import Coefficients
from spctom_casadi.problem.limits import Limits

# |P_i| at or below this (relative to the largest |P_j| at that s) counts as P_i = 0: the row
# no longer bounds w and bounds z directly (an actuator with A_i = 0, thesis after (2.47)).
P_TOL = 1e-12


def _rows_w(P, Q, R, lo, hi, z, p_tol: float = P_TOL):
    """Bounds on w at given z (shape (m,)) from rows of shape (m, n): (w_lo, w_hi, z_ok).

    Rows with P ~ 0 do not bound w; z_ok is False where such a row is broken at z.
    """
    zero = np.abs(P) <= p_tol * np.max(np.abs(P), axis=1, keepdims=True)
    Ps = np.where(zero, 1.0, P)
    rest = Q * z[:, None] + R
    a, b = (lo - rest) / Ps, (hi - rest) / Ps
    w_lo = np.where(zero, -np.inf, np.minimum(a, b)).max(axis=1)
    w_hi = np.where(zero, np.inf, np.maximum(a, b)).min(axis=1)
    z_ok = np.all(~zero | ((rest >= lo) & (rest <= hi)), axis=1)
    return w_lo, w_hi, z_ok


def rows_z(P, Q, R, lo, hi, p_tol: float = P_TOL):
    """Exact interval (z_lo, z_hi) of z for which some w satisfies every row (see module doc).

    Rows (m, n); lo, hi broadcast to them. An empty set gives z_lo > z_hi.
    """
    m = P.shape[0]
    zero = np.abs(P) <= p_tol * np.max(np.abs(P), axis=1, keepdims=True)
    Ps = np.where(zero, 1.0, P)
    # w in [l0 - k z, h0 - k z] for rows with P != 0 (the bounds swap when P < 0)
    k = Q / Ps
    l0 = np.where(Ps > 0, (lo - R) / Ps, (hi - R) / Ps)
    h0 = np.where(Ps > 0, (hi - R) / Ps, (lo - R) / Ps)
    # pair (i, j): l_i(z) <= h_j(z)  <=>  (k_j - k_i) z <= h0_j - l0_i; only rows that bound
    # w somewhere are paired (a joint velocity row, P = 0 throughout, never is): the pairs are
    # the cost, O(rows^2) per point
    paired = ~np.all(zero, axis=0)
    kp, l0p, h0p, zp = k[:, paired], l0[:, paired], h0[:, paired], zero[:, paired]
    g = kp[:, None, :] - kp[:, :, None]
    r = h0p[:, None, :] - l0p[:, :, None]
    both = ~(zp[:, :, None] | zp[:, None, :])
    g, r = g.reshape(m, -1), r.reshape(m, -1)
    both = both.reshape(m, -1)
    # rows with P = 0: lo <= Q z + R <= hi, i.e. g z <= r for g = Q, r = hi - R and g = -Q, ...
    g = np.concatenate([g, Q, -Q], axis=1)
    r = np.concatenate(
        [r, np.broadcast_to(hi - R, Q.shape), np.broadcast_to(R - lo, Q.shape)], axis=1
    )
    use = np.concatenate([both, zero, zero], axis=1)
    return _half_lines(g, r, use)


def _half_lines(g, r, use):
    """Intersection of {z : g z <= r} over the used entries of each row: (z_lo, z_hi)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        q = r / g
    up = np.where(use & (g > 0), q, np.inf).min(axis=1)
    down = np.where(use & (g < 0), q, -np.inf).max(axis=1)
    broken = np.any(use & (g == 0) & (r < 0), axis=1)  # parallel rows that cannot both hold
    return np.where(broken, np.inf, down), np.where(broken, -np.inf, up)


def sdd_bounds(co: Coefficients, sd, limits: Limits) -> tuple[np.ndarray, np.ndarray]:
    """Torque bounds on sdd at each grid point and pseudo-velocity sd (2.45-2.46).

    An actuator with A_i = 0 does not bound sdd; it bounds sd through B_i sd^2 + Cg_i, and
    where that is broken the state is inadmissible: then lo = +inf and hi = -inf.
    """
    return sdd_bounds_rows(
        second_order(co, limits), np.broadcast_to(np.asarray(sd, float), co.s.shape)
    )


def sdd_bounds_rows(rows: Rows, sd) -> tuple[np.ndarray, np.ndarray]:
    """:func:`sdd_bounds` for given second-order rows (torque, joint velocity, acceleration)."""
    P, Q, R, S = rows.coeffs
    sd = np.asarray(sd)
    lo, hi, ok = _rows_w(P, Q, R + S * sd[:, None], rows.lo, rows.hi, sd**2)
    return np.where(ok, lo, np.inf), np.where(ok, hi, -np.inf)


def sd2_interval(co: Coefficients, limits: Limits) -> tuple[np.ndarray, np.ndarray]:
    """Exact interval [x_lo, x_hi] of x = sd^2 >= 0 admitting some sdd under the torque limits.

    x_lo > 0 where gravity alone breaks a limit (no rest state); x_lo > x_hi where no sd at all
    is admissible. x_hi may be +inf (no actuator bounds sd there).
    """
    return sd2_interval_rows(second_order(co, limits))


def sd2_interval_rows(rows: Rows) -> tuple[np.ndarray, np.ndarray]:
    """:func:`sd2_interval` for given second-order rows."""
    x_lo, x_hi = rows_z(*linear_in_x(rows), rows.lo, rows.hi)
    return np.maximum(x_lo, 0.0), x_hi


def sd_max_T(co: Coefficients, limits: Limits) -> np.ndarray:
    """The VLC (2.47): the largest sd at which some sdd meets every torque limit.

    Exact (intersection of lines in x = sd^2); NaN where no sd is admissible.
    """
    return vlc_rows(second_order(co, limits))


def vlc_rows(rows: Rows) -> np.ndarray:
    """:func:`sd_max_T` for given second-order rows (the VLC of all of them)."""
    x_lo, x_hi = sd2_interval_rows(rows)
    return np.where(x_lo <= x_hi, np.sqrt(np.maximum(x_hi, 0.0)), np.nan)


def jerk_sdd_bounds(co: Coefficients, sd, limits: Limits) -> tuple[np.ndarray, np.ndarray]:
    """The sdd interval (2.53-2.54) in which some sddd meets every third-order row (torque
    rate (2.48), friction terms included, and joint jerk) at each (s, sd): the exact
    elimination of sddd; lo > hi where none does."""
    sd = np.broadcast_to(np.asarray(sd, float), co.s.shape)[:, None]
    rows = third_order(co, limits)
    a, b, c, d, e, f = rows.coeffs
    return rows_z(a, b * sd + e, c * sd**3 + d * sd + f * sd**2, rows.lo, rows.hi)


def jerk_feasible(co: Coefficients, sd, limits: Limits, with_torque: bool = True) -> np.ndarray:
    """True where some (sdd, sddd) meets the jerk rows (2.48) at (s, sd), exactly.

    With ``with_torque`` the sdd must also lie within the torque bounds (2.45-2.46).
    """
    if not limits.has_rates:
        raise ValueError("jerk_feasible needs jerk (torque-rate or joint-jerk) limits")
    lo, hi = jerk_sdd_bounds(co, sd, limits)
    sd = np.broadcast_to(np.asarray(sd, float), co.s.shape)[:, None]
    if with_torque:
        t_lo, t_hi = sdd_bounds(co, sd[:, 0], limits)
        lo, hi = np.maximum(lo, t_lo), np.minimum(hi, t_hi)
    return lo <= hi


def sd_max_J(
    co: Coefficients,
    limits: Limits,
    with_torque: bool = True,
    n_scan: int = 32,
    iters: int = 50,
    sd_cap: float = 1e3,
) -> np.ndarray:
    """The JL-VLC (2.53-2.56): the largest sd at which the jerk rows admit some (sdd, sddd).

    Method (the thesis's "numerical search", here made explicit): the feasibility test at fixed
    (s, sd) is exact (:func:`jerk_feasible`, a 2-D LP solved by elimination), but the feasible
    sd need not form one interval, so each s is first scanned at ``n_scan`` equally spaced sd
    in (0, sd_up] and then bisected (``iters`` halvings) between the last feasible and the
    first infeasible scan point: the result is the upper end of the feasible stretch that
    starts at rest. With ``with_torque`` (default) the torque bounds on sdd apply too, so
    sd_up is the VLC and the result never exceeds it; without, sd_up grows by doubling up to
    ``sd_cap`` (returned where still feasible). NaN where sd = 0 itself is inadmissible.
    """
    rest_ok = jerk_feasible(co, 0.0, limits, with_torque)
    up = sd_max_T(co, limits) if with_torque else np.ones_like(co.s)
    up = np.minimum(np.nan_to_num(up, nan=0.0), sd_cap)
    if not with_torque:
        for _ in range(int(np.ceil(np.log2(sd_cap))) + 1):
            grow = jerk_feasible(co, up, limits, False) & (up < sd_cap)
            up = np.where(grow, np.minimum(2 * up, sd_cap), up)
    frac = np.arange(1, n_scan + 1) / n_scan
    ok = np.stack([jerk_feasible(co, f * up, limits, with_torque) for f in frac], axis=1)
    first_bad = np.where(ok.all(axis=1), n_scan, np.argmin(ok, axis=1))
    lo = np.where(first_bad > 0, frac[np.maximum(first_bad - 1, 0)], 0.0) * up
    hi = np.where(first_bad < n_scan, frac[np.minimum(first_bad, n_scan - 1)], 1.0) * up
    done = first_bad == n_scan
    for _ in range(iters):
        mid = 0.5 * (lo + hi)
        good = jerk_feasible(co, mid, limits, with_torque)
        lo, hi = np.where(good, mid, lo), np.where(good, hi, mid)
    out = np.where(done, up, lo)
    return np.where(rest_ok, out, np.nan)


def smvlc(co: Coefficients, limits: Limits, **kwargs) -> np.ndarray:
    """SMVLC = min(VLC, JL-VLC) (2.57): an upper bound on every feasible SPCTOM trajectory."""
    return np.fmin(sd_max_T(co, limits), sd_max_J(co, limits, **kwargs))
