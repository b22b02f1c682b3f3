"""The transcription NLP's constraint Jacobian and Hessian of the Lagrangian, assembled
interval by interval (issue 13, sixth round).

CasADi's own derivatives of the mapped NLP graph differentiate through the coefficient
spline's call nodes once per colour of the sparse Jacobian and Hessian: on the elbow default
about 1.0 of the Hessian's 1.7 ms per Ipopt iteration went to repeated spline derivative
evaluations. Here every s at which an interval reads coefficients gets one spline evaluation
with its first and second s-derivatives (:func:`spline_taylor_function`), and each interval's
rows are differentiated in SX with the coefficients replaced by their second-order Taylor
expansion about that s (:func:`taylor_coefficients`). At the point of evaluation the
expansion has the spline's value, slope and curvature, so the Jacobian and the Hessian are
the exact ones of the NLP (tests/test_nlp_derivatives.py compares them with CasADi's), only
cheaper.

The blocks do not overlap: an interval's rows are its own, and its Lagrangian is nonlinear
only in its start node, its control and its step (the next node enters its defect
linearly), so both global matrices are permutations of the blocks' nonzeros.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass

import casadi as ca
import numpy as np

from spctom_casadi.solvers import intervals
from spctom_casadi.solvers.intervals import (
    STATES,
    end_rows,
    interval_defect,
    limit_rows,
    point_rows,
    point_states,
    row_fractions,
    row_matrices,
)


def spline_taylor_function(spline: ca.Function, n_live: int) -> ca.Function:
    """s -> (3 n_live): the live coefficients' spline values, first and second s-derivatives
    at s (clamped to [0, 1] as in the NLP: outside, the slope and curvature are zero)."""
    s = ca.SX.sym("s")
    v = spline(ca.fmin(ca.fmax(s, 0.0), 1.0))
    d1 = ca.jacobian(v, s)
    return ca.Function("K_taylor", [s], [ca.vertcat(v, d1, ca.jacobian(d1, s))])


def taylor_coefficients(kd, s_bar, s, live, rows) -> tuple:
    """(K2, K3) at s from their values, slopes and curvatures ``kd`` (3 n_live) at s_bar."""
    n = kd.numel() // 3
    d = s - s_bar
    return row_matrices(kd[:n] + kd[n : 2 * n] * d + 0.5 * kd[2 * n :] * d**2, live, rows)


@dataclass
class NlpShape:
    """Where things sit in the NLP of :class:`.transcription.Transcription`: N intervals,
    the control's form, the interval fractions, the row counts, the live coefficients, the
    decision vector's indices of the steps (N,), states (nx, N + 1) and controls (N,) as
    the transcription's layout places them, the first limit row of g (after the
    defects and the steps' equality rows) and the rows between the check points."""

    N: int
    control: str
    fractions: np.ndarray
    rows: tuple[int, int]  # (r2, r3)
    live: np.ndarray
    columns: tuple[np.ndarray, np.ndarray, np.ndarray]
    first_limit_row: int
    between: str = "vertex"
    state: tuple[int, ...] = ()  # the state rows among the second-order ones (intervals.py)

    @property
    def nx(self) -> int:
        return STATES[self.control]

    @property
    def defects(self) -> int:  # per interval
        return 3 if self.control == "jump" else self.nx

    @property
    def points(self) -> np.ndarray:  # fractions with coefficient reads
        return row_fractions(self.fractions, self.control, self.between)


PIECES = ("s_at", "interval_rows", "interval_jac", "interval_hess")
END_PIECES = ("end_rows", "end_jac", "end_hess")  # the linear form's last node


def piece_description(shape: NlpShape) -> str:
    """What defines the per-interval code (:func:`interval_pieces`): the shape without N,
    the decision vector's columns or the path (a readable part of the library key)."""
    fractions = ",".join(f"{f:.12g}" for f in shape.fractions)
    live = hashlib.sha256(np.asarray(shape.live, np.int64).tobytes()).hexdigest()[:10]
    state = "-".join(str(i) for i in shape.state) or "none"
    r2, r3 = shape.rows
    # the smoothings are read when the pieces are built: a run that sets them otherwise
    # (benchmarks/bench_ipopt_variants.py) gets its own library
    eps = f"{intervals.VERTEX_EPSILON:g}-{intervals.HULL_EPSILON:g}"
    return (
        f"pieces_{shape.control}_{shape.between}_r{r2}x{r3}_live{len(shape.live)}-{live}"
        f"_state{state}_f{fractions}_eps{eps}"
    )


def interval_pieces(shape: NlpShape) -> dict[str, ca.Function]:
    """The per-interval Functions the NLP is assembled from (:class:`IntervalDerivatives`),
    SX on the point states, the rows' mid-sums and ranges, the interval's back-off scale and
    the coefficients' values, slopes and curvatures ``kd`` at its points' ``s_bar``: no N
    and no path data, so one compiled library serves every grid and path of the shape.

    ``s_at`` (x0, u, h): the s of the points where the interval reads coefficients;
    ``interval_rows``: the defect and the scaled second- and third-order rows (their values:
    the Taylor expansion read at s = s_bar); ``interval_jac``, ``interval_hess``: their
    Jacobian in (x0, x1, u, h) and the Hessian of the Lagrangian in (x0, u, h) (the next
    node enters linearly), by the chain rule through the points (:func:`_through_points`);
    for the linear form, ``end_rows``, ``end_jac``, ``end_hess`` of the last node."""
    pieces = _interval_functions(shape)
    if shape.control == "linear":
        pieces.update(_end_functions(shape))
    return pieces


def _piece_symbols(shape: NlpShape):
    r2, r3 = shape.rows
    x0, x1 = ca.SX.sym("x0", shape.nx), ca.SX.sym("x1", shape.nx)
    u, h, scale = ca.SX.sym("u"), ca.SX.sym("h"), ca.SX.sym("scale")
    prm = [ca.SX.sym(k, r) for k, r in (("mid2", r2), ("rng2", r2), ("mid3", r3), ("rng3", r3))]
    kd = ca.SX.sym("kd", 3 * len(shape.live), shape.points.size)
    s_bar = ca.SX.sym("s_bar", shape.points.size)
    return x0, x1, u, h, prm, scale, kd, s_bar


def _interval_functions(sh: NlpShape) -> dict[str, ca.Function]:
    x0, x1, u, h, prm, scale, kd, s_bar = _piece_symbols(sh)
    z = ca.vertcat(x0, u, h)  # the next node x1 enters linearly (its defect)
    y_of_z = point_states(x0, u, h, sh.fractions, sh.control, sh.between)
    ys = [ca.SX.sym(f"y{k}", y.numel()) for k, y in enumerate(y_of_z)]
    state, spacing = np.asarray(sh.state, dtype=int), sh.fractions[1] - sh.fractions[0]
    live = np.asarray(sh.live)
    Z = []
    for k, y in enumerate(ys):
        co = taylor_coefficients(kd[:, k], s_bar[k], y[0], live, sh.rows)
        Z.append(ca.vertcat(*point_rows(co, y, prm, state, spacing)))
    (r2, r3), r = sh.rows, Z[0].numel()
    Zs = ca.SX.sym("Z", r * len(Z))
    parts = ca.vertsplit(Zs, list(range(0, Zs.numel() + 1, r)))
    second, third = limit_rows(
        [q[:r2] for q in parts],
        [q[r2 : r2 + r3] for q in parts],
        [q[r2 + r3 :] for q in parts],
        state,
        sh.control,
        sh.between,
    )
    defect = interval_defect(x0, x1, u, h, sh.control)
    lam = [ca.SX.sym(n, e.numel()) for n, e in (("ld", defect), ("l2", second), ("l3", third))]
    rows = scale * ca.vertcat(second, third)
    hess, rows_z = _through_points(rows, ca.vertcat(lam[1], lam[2]), Zs, Z, ys, y_of_z, z)
    hess += ca.hessian(ca.dot(lam[0], defect), z)[0]
    jac = ca.vertcat(ca.jacobian(defect, ca.vertcat(x0, x1, u, h)), _with_next(rows_z, sh.nx))
    values = ca.substitute(
        ca.substitute(rows, Zs, ca.vertcat(*Z)), ca.vertcat(*ys), ca.vertcat(*y_of_z)
    )
    n2 = second.numel()
    args = [x0, x1, u, h, *prm, scale, kd, s_bar]
    return {
        "s_at": ca.Function("s_at", [x0, u, h], [ca.vertcat(*(y_k[0] for y_k in y_of_z))]),
        "interval_rows": ca.Function("interval_rows", args, [defect, values[:n2], values[n2:]]),
        "interval_jac": ca.Function("interval_jac", args, [jac]),
        "interval_hess": ca.Function("interval_hess", [*args, *lam], [hess]),
    }


def _end_functions(sh: NlpShape) -> dict[str, ca.Function]:
    """The linear form's rows at the last node, on x = (s, sd, sdd, sddd) alone."""
    r3 = sh.rows[1]
    x, mid3, rng3 = ca.SX.sym("x", 4), ca.SX.sym("mid3", r3), ca.SX.sym("rng3", r3)
    kd, s_bar = ca.SX.sym("kd", 3 * len(sh.live)), ca.SX.sym("s_bar")
    scale, lam = ca.SX.sym("scale"), ca.SX.sym("l", r3)
    coefficients = taylor_coefficients(kd, s_bar, x[0], np.asarray(sh.live), sh.rows)
    rows = scale * end_rows(coefficients, x, mid3, rng3)
    args = [x, mid3, rng3, scale, kd, s_bar]
    return {
        "end_rows": ca.Function("end_rows", args, [rows]),
        "end_jac": ca.Function("end_jac", args, [ca.jacobian(rows, x)]),
        "end_hess": ca.Function("end_hess", [*args, lam], [ca.hessian(ca.dot(lam, rows), x)[0]]),
    }


class IntervalDerivatives:
    """The NLP's constraint rows (:meth:`rows`) and nlpsol's ``jac_g`` and ``hess_lag``
    Functions (:meth:`functions`; named as Ipopt's own) assembled from the per-interval
    ``pieces`` (:func:`interval_pieces`, SX or loaded from a compiled library) and the
    coefficient ``lookup``: a callable taking a row of s values (MX, 1 x K) and the NLP
    parameter that names the path's coefficient table (:mod:`.pieces`) to their
    coefficients' values, slopes and curvatures (3 n_live x K)."""

    def __init__(self, shape: NlpShape, pieces: dict[str, ca.Function], lookup) -> None:
        self.shape, self.pieces, self.lookup = shape, pieces, lookup
        self._common_args: list | None = None
        self.jac, self.hess = pieces["interval_jac"], pieces["interval_hess"]
        self.n2 = pieces["interval_rows"].numel_out(1)
        self.n3 = pieces["interval_rows"].numel_out(2)
        if shape.control == "linear":
            self.end_jac, self.end_hess = pieces["end_jac"], pieces["end_hess"]

    def _common(self, states, controls, steps, prm, scale, table) -> list:
        """The mapped pieces' arguments: the nodes, controls, steps, row parameters and
        scales of every interval, and the coefficients at every point's s. Built once: the
        rows (g) and their derivatives share the lookup in nlpsol's ``jac_g``."""
        if self._common_args is not None:
            return self._common_args
        N, P = self.shape.N, self.shape.points.size
        x0, x1 = states[:, :-1], states[:, 1:]
        s_at = self.pieces["s_at"].map(N)(x0, controls, steps)  # P x N
        kd = self.lookup(ca.reshape(s_at, 1, N * P), table)
        self._common_args = [x0, x1, controls, steps, *prm, scale, kd, s_at]
        return self._common_args

    def _end(self, states, prm, scale, table) -> list:
        s_end = states[0, -1]
        kd = self.lookup(s_end, table)
        return [states[:, -1], prm[2][:, 0], prm[3][:, 0], scale[-1], kd, s_end]

    def rows(self, steps, states, controls, prm, scale, table) -> tuple[ca.MX, ca.MX, ca.MX]:
        """The defects, normalized (and backed-off) second- and third-order rows, each a
        column in the order of g."""
        common = self._common(states, controls, steps, prm, scale, table)
        defect, second, third = self.pieces["interval_rows"].map(self.shape.N)(*common)
        if self.shape.control == "linear":  # the jerk at the last node (the others: a start row)
            end = self.pieces["end_rows"](*self._end(states, prm, scale, table))
            third = ca.vertcat(ca.vec(third), end)
        return ca.vec(defect), ca.vec(second), ca.vec(third)

    def functions(self, w, p, g, steps, states, controls, prm, scale, table) -> dict:
        """nlpsol's ``jac_g`` and ``hess_lag`` for the NLP with decision vector ``w``
        (steps, states and controls its parts), parameters ``p`` (the rows' ``prm`` and
        the intervals' ``scale`` 1 / (1 - margin) taken from them) and constraints ``g``."""
        sh, N = self.shape, self.shape.N
        common = self._common(states, controls, steps, prm, scale, table)
        # lam_f has no term: the objective, the sum of the steps, is linear
        lam_g, lam_f = ca.MX.sym("lam_g", g.numel()), ca.MX.sym("lam_f")
        jac_nz = [_nonzeros(self.jac.map(N)(*common)), ca.DM(np.tile([-1.0, 1.0], N - 1))]
        hess_nz = [_nonzeros(self.hess.map(N)(*common, *self._interval_multipliers(lam_g)))]
        if sh.control == "linear":
            end = self._end(states, prm, scale, table)
            jac_nz.append(_nonzeros(self.end_jac(*end)))
            hess_nz.append(_nonzeros(self.end_hess(*end, lam_g[-sh.rows[1] :])))
        nw = w.numel()
        jac = _assemble(g.numel(), nw, self._jacobian_triplets(), ca.vertcat(*jac_nz))
        rows, cols, keep = self._hessian_triplets()
        hess = _assemble(nw, nw, (rows, cols), ca.vertcat(*hess_nz)[keep.tolist()])
        # the objective, the motion time: the sum of the steps (given, as CasADi's own would
        # differentiate the whole NLP graph, compiled pieces included)
        grad_f = ca.DM.zeros(nw)
        grad_f[sh.columns[0].tolist()] = 1.0
        f = ca.sum1(w[sh.columns[0].tolist()])
        return {
            "grad_f": ca.Function("nlp_grad_f", [w, p], [f, grad_f], ["x", "p"], ["f", "grad_f_x"]),
            "jac_g": ca.Function("nlp_jac_g", [w, p], [g, jac], ["x", "p"], ["g", "jac_g_x"]),
            "hess_lag": ca.Function(
                "nlp_hess_l",
                [w, p, lam_f, lam_g],
                [hess],
                ["x", "p", "lam_f", "lam_g"],
                ["triu_hess_gamma_x_x"],  # the names nlpsol looks up in a library
            ),
        }

    def _offsets(self) -> tuple[int, int, int]:
        """Where the torque, jerk and last-node rows start in g."""
        N, torque = self.shape.N, self.shape.first_limit_row
        return torque, torque + self.n2 * N, torque + (self.n2 + self.n3) * N

    def _interval_multipliers(self, lam_g):
        N, nd = self.shape.N, self.shape.defects
        t, j, e = self._offsets()
        return (
            ca.reshape(lam_g[: nd * N], nd, N),
            ca.reshape(lam_g[t:j], self.n2, N),
            ca.reshape(lam_g[j:e], self.n3, N),
        )

    def _columns(self, k: np.ndarray, local: np.ndarray, with_next: bool) -> np.ndarray:
        """Global columns of interval k's local variables: (x0, x1, u, h) or (x0, u, h)."""
        steps, states, controls = self.shape.columns
        table = [states[c, k] for c in range(self.shape.nx)]
        if with_next:
            table += [states[c, k + 1] for c in range(self.shape.nx)]
        table += [controls[k], steps[k]]
        return np.choose(local, table)

    def _jacobian_triplets(self) -> tuple[np.ndarray, np.ndarray]:
        sh, (t, j, e) = self.shape, self._offsets()
        N, nd = sh.N, sh.defects
        r, c = (np.asarray(v) for v in self.jac.sparsity_out(0).get_triplet())
        k = np.repeat(np.arange(N), r.size)
        r, c = np.tile(r, N), np.tile(c, N)
        rows = np.select(
            [r < nd, r < nd + self.n2],
            [k * nd + r, t + k * self.n2 + r - nd],
            j + k * self.n3 + r - nd - self.n2,
        )
        steps, states, _ = sh.columns
        pairs = np.arange(N - 1)  # h_{k+1} - h_k: -1 at h_k, +1 at h_{k+1}
        rows = [rows, np.repeat(nd * N + pairs, 2)]
        cols = [self._columns(k, c, True), np.column_stack([steps[:-1], steps[1:]]).ravel()]
        if sh.control == "linear":
            r, c = (np.asarray(v) for v in self.end_jac.sparsity_out(0).get_triplet())
            rows.append(e + r)
            cols.append(states[c, -1])
        return np.concatenate(rows), np.concatenate(cols)

    def _hessian_triplets(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The upper triangle's (row, col) and which of the blocks' nonzeros they are."""
        sh = self.shape
        N = sh.N
        r, c = (np.asarray(v) for v in self.hess.sparsity_out(0).get_triplet())
        k = np.repeat(np.arange(N), r.size)
        rows = [self._columns(k, np.tile(r, N), False)]
        cols = [self._columns(k, np.tile(c, N), False)]
        if sh.control == "linear":
            r, c = (np.asarray(v) for v in self.end_hess.sparsity_out(0).get_triplet())
            last = sh.columns[1][:, -1]
            rows.append(last[r])
            cols.append(last[c])
        rows, cols = np.concatenate(rows), np.concatenate(cols)
        keep = np.flatnonzero(rows <= cols)
        return rows[keep], cols[keep], keep


def _through_points(rows, lam, Zs, Z, ys, y_of_z, z) -> tuple[ca.SX, ca.SX]:
    """The Hessian of ``lam . rows`` and the Jacobian of ``rows`` in z, where the rows are a
    map of the stacked point values Zs (symbols), the values Z_p functions of the points'
    states ys (symbols) and the states y_of_z polynomials in z. By the chain rule,

        H = J_y^T (J_Z^T H_R J_Z + diag_p hess(w_p . Z_p)) J_y + sum_i g_i hess(y_i(z)),

    with w = d(lam . rows)/dZ, g = J_Z^T w, and the small blocks J_Z = dZ_p/dy_p (per point)
    and J_y = dy/dz: exact, but the vertex rows' coupling of three points enters through the
    (row, point) matrix H_R alone. Instructions against differentiating the rows through Z's
    expressions: the elbow's vertex rows 2980 -> 1840 (Jacobian), 7350 -> 4670 (Hessian),
    its plain samples 1510 -> 980, 1950 -> 1360; the UR5's Hessian 16600 -> 9200 and
    3900 -> 2500."""
    H_R, w = ca.hessian(ca.dot(lam, rows), Zs)
    J_Z = ca.diagcat(*(ca.jacobian(Z_p, y) for Z_p, y in zip(Z, ys, strict=True)))
    r, W = Z[0].numel(), ca.SX.sym("w", Z[0].numel())
    point_hessians = [
        ca.substitute(ca.hessian(ca.dot(W, Z_p), y)[0], W, w[k * r : (k + 1) * r])
        for k, (Z_p, y) in enumerate(zip(Z, ys, strict=True))
    ]
    y, y_z = ca.vertcat(*ys), ca.vertcat(*y_of_z)
    J_y, G = ca.jacobian(y_z, z), ca.SX.sym("g", y.numel())
    hess = ca.mtimes([J_y.T, ca.mtimes([J_Z.T, H_R, J_Z]) + ca.diagcat(*point_hessians), J_y])
    # dense: a state component no row reads (the step h without state rows) is a zero
    hess += ca.substitute(ca.hessian(ca.dot(G, y_z), z)[0], G, ca.densify(ca.mtimes(J_Z.T, w)))
    rows_z = ca.mtimes([ca.jacobian(rows, Zs), J_Z, J_y])
    # back from the intermediate symbols: Z at the points' states, the states at z
    hess, rows_z = ca.substitute([hess, rows_z], [Zs], [ca.vertcat(*Z)])
    return tuple(ca.substitute([hess, rows_z], [y], [y_z]))


def _with_next(jac_z: ca.SX, nx: int) -> ca.SX:
    """A Jacobian in z = (x0, u, h) with the zero columns of x1 inserted: in (x0, x1, u, h)."""
    return ca.horzcat(jac_z[:, :nx], ca.SX(jac_z.size1(), nx), jac_z[:, nx:])


def _nonzeros(matrix: ca.MX) -> ca.MX:
    """The nonzeros of a sparse matrix as a column (in CasADi's column-major order)."""
    return ca.vec(matrix.nz[:])


def _assemble(nrow: int, ncol: int, triplets, nonzeros: ca.MX) -> ca.MX:
    """The sparse matrix whose nonzeros, listed in ``triplets`` order, are ``nonzeros``."""
    rows, cols = triplets
    order = np.lexsort((rows, cols))  # column-major, as CasADi stores them
    r, c = rows[order], cols[order]
    if np.any((r[1:] == r[:-1]) & (c[1:] == c[:-1])):
        raise AssertionError("overlapping derivative blocks")  # the layout changed
    pattern = ca.Sparsity.triplet(nrow, ncol, r.tolist(), c.tolist())
    return ca.MX(pattern, nonzeros[order.tolist()])
