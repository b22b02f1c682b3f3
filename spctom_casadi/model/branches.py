"""The smooth signed root of an IK radicand along a path (docs/method.md#elbow-manipulator).

A closed-form IK has ``q3 = f(sigma sqrt(h))`` with h >= 0 the reachability radicand and
sigma = +-1 the elbow branch. Where a path touches the workspace boundary, h has a double
root at some s*: staying on one branch puts a kink in q(s), while flipping sigma at s* gives
the analytic continuation, in which ``sigma sqrt(h) = sigma_before (s* - s) sqrt(g(s))`` with
``g(s) = h(s) / (s - s*)^2``.

Decision: near s* the root is evaluated through that factorization, with g a Taylor
polynomial whose coefficients are the exact (AD) derivatives of h at s*. This matters for
numbers, not only for style: h near s* is computed by cancellation (absolute error ~1e-16
against a value ~(s - s*)^2), and q''' from ``sqrt(h)`` directly loses ~1e-16 / |s - s*|^4,
i.e. all digits at |s - s*| ~ 1e-4. The patch has order 16 and a
radius up to 0.05, shrunk until the Taylor tail is below 1e-14 (:func:`patch_radius`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca
import numpy as np

from spctom_casadi.errors import PathError


@dataclass(frozen=True)
class Touch:
    """A point where the path touches the workspace boundary and the IK changes branch."""

    s: float
    taylor: tuple[float, ...]  # h^(k)(s*) / k!, k = 0 .. order


def find_touches(
    h: ca.SX,
    s: ca.SX,
    *,
    samples: int = 4001,
    tol: float = 1e-9,
    order: int = 16,
    source: str = "path",
) -> list[Touch]:
    """Locate double roots of h(s) in (0, 1); raise PathError where h < 0 (out of reach)."""
    hf = ca.Function("h", [s], [h])
    grid = np.linspace(0.0, 1.0, samples)
    vals = np.asarray(hf.map(samples)(grid)).ravel()
    scale = max(float(np.max(np.abs(vals))), 1e-12)
    _raise_if_unreachable(grid, vals, -tol * scale, source)
    candidates = [
        i
        for i in range(1, samples - 1)
        if vals[i] <= vals[i - 1] and vals[i] < vals[i + 1] and vals[i] < 1e-3 * scale
    ]
    if not candidates:
        return []
    derivs = [h]
    for _ in range(order):
        derivs.append(ca.jacobian(derivs[-1], s))
    dfun = ca.Function("dh", [s], derivs)
    touches = []
    for i in candidates:
        s_star = _newton_minimum(dfun, float(grid[i]))
        coeffs = [float(d) / math.factorial(k) for k, d in enumerate(dfun(s_star))]
        if abs(coeffs[0]) <= tol * scale and coeffs[2] > 0:
            touches.append(Touch(s_star, tuple(coeffs)))
        elif coeffs[0] < 0:
            raise PathError(f"{source}: out of reach near s = {s_star:.6f}")
    return touches


def _raise_if_unreachable(grid, vals, floor, source):
    bad = np.flatnonzero(vals < floor)
    if bad.size:
        raise PathError(
            f"{source}: the path is out of the robot's reach for s in "
            f"[{grid[bad[0]]:.4f}, {grid[bad[-1]]:.4f}] (reach radicand {vals[bad].min():.3g})"
        )


def _newton_minimum(dfun: ca.Function, s0: float, iters: int = 30) -> float:
    """Refine a minimum of h by Newton on h'(s) = 0."""
    s = s0
    for _ in range(iters):
        d = dfun(s)
        d1, d2 = float(d[1]), float(d[2])
        if d2 <= 0:
            break
        step = d1 / d2
        s = min(max(s - step, 0.0), 1.0)
        if abs(step) < 1e-15:
            break
    return s


def patch_radius(t: Touch, largest: float = 0.05, tol: float = 1e-14) -> float:
    """Largest radius (<= ``largest``) where the Taylor tail of g is below ``tol`` |g(s*)|."""
    g = np.abs(t.taylor[2:])
    radius = largest
    while radius > 1e-4 and max(g[-2:] * radius ** np.arange(g.size - 2, g.size)) > tol * g[0]:
        radius /= 2
    return radius


def signed_root(h: ca.SX, s: ca.SX, sigma0: float, touches: list[Touch]) -> ca.SX:
    """``sigma(s) sqrt(h(s))``, sigma flipping at each touch, Taylor-patched near it."""
    sigma = ca.SX(sigma0)
    for t in touches:
        sigma = sigma * ca.if_else(s > t.s, -1, 1)
    root = sigma * ca.sqrt(ca.fmax(h, 0))
    for i, t in enumerate(touches):
        before = sigma0 * (-1) ** i
        g = sum(c * (s - t.s) ** (k - 2) for k, c in enumerate(t.taylor) if k >= 2)
        patch = before * (t.s - s) * ca.sqrt(ca.fmax(g, 0))
        root = ca.if_else(ca.fabs(s - t.s) < patch_radius(t), patch, root)
    return root
