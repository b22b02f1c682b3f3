"""PathDynamics: a robot on a path, reduced to the path parameter s.

Torque (2.37-2.41) and jerk (2.31-2.36, misprints corrected in docs/method.md#path-coefficients)::

    T    = A(s) sdd + B(s) sd^2 + Cg(s)
    Tdot = a(s) sddd + b(s) sd sdd + c(s) sd^3 + d(s) sd
    A = M q',  B = M q'' + C(q', q'),  Cg = G,  a = A,  b = dA/ds + 2 B,  c = dB/ds,  d = dG/ds

q(s) comes from the robot's IK of r(s); q', q'', q''' and the total s-derivatives are exact,
by algorithmic differentiation of CasADi expressions in s. A, B and G come from M, the
Christoffel symbols and G (the TOML robots' closed forms), or, for a robot with a recursive
inverse dynamics (a URDF chain's Newton-Euler, :mod:`spctom_casadi.model.rnea`), as
A = ID(q, 0, q') and B = ID(q, q', q'') without gravity and G = ID(q, 0, 0): expressions
that grow as O(n), not with M's chain Jacobians and the Christoffels (a 7-axis arm's
fields: 5300 SX operations against 72000), with one forward sweep along s for dA/ds, dB/ds
and dG/ds. Numeric work on a grid goes through one mapped Function with all fields stacked
in one output (:meth:`PathDynamics.evaluate`, in chunks of a fixed size), as compiled C from
the user's cache when there is one (:mod:`spctom_casadi.solvers.compiled`; ~40x faster than
the virtual machine on a 7-axis arm).
"""

from __future__ import annotations

from collections import OrderedDict
from dataclasses import dataclass, fields

import casadi as ca
import numpy as np

from spctom_casadi.errors import ModelFileError, PathError
from spctom_casadi.model.branches import Touch, find_touches, signed_root
from spctom_casadi.model.joint_limits import POSITION_GRID, check_positions
from spctom_casadi.model.joint_path import JointPath
from spctom_casadi.model.path import Path
from spctom_casadi.model.robot import Robot
from spctom_casadi.solvers.compiled import compiled_functions

MEMO_GRIDS = 4  # grids remembered by PathDynamics.evaluate
CHUNK = 1024  # points per mapped call of PathDynamics.evaluate (a power of two)
FIELDS = ("q", "dq", "ddq", "dddq", "A", "B", "Cg", "a", "b", "c", "d", "Fc", "Fv", "dFv")


@dataclass
class Coefficients:
    """Path quantities on a grid of s: each field has shape (len(s), n)."""

    s: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    ddq: np.ndarray
    dddq: np.ndarray
    A: np.ndarray
    B: np.ndarray
    Cg: np.ndarray
    a: np.ndarray
    b: np.ndarray
    c: np.ndarray
    d: np.ndarray
    Fc: np.ndarray | None = None  # planned Coulomb friction, coulomb sign(q') (None: zero)
    Fv: np.ndarray | None = None  # planned viscous friction, viscous q': torque Fv sd
    dFv: np.ndarray | None = None  # its s-derivative, viscous q''
    dr: np.ndarray | None = None  # tool point velocity per unit s, dr/ds (len(s), 3) [m]
    ddr: np.ndarray | None = None  # its s-derivative, d2r/ds2 (len(s), 3) [m]

    def __post_init__(self) -> None:
        for name in ("Fc", "Fv", "dFv"):
            if getattr(self, name) is None:
                setattr(self, name, np.zeros_like(self.A))
        for name in ("dr", "ddr"):
            if getattr(self, name) is None:
                setattr(self, name, np.zeros((self.A.shape[0], 3)))

    def slice(self, index) -> Coefficients:
        """The same quantities at the grid points ``index`` (a slice or an index array)."""
        return Coefficients(**{f.name: getattr(self, f.name)[index] for f in fields(self)})

    def torque(self, sd, sdd) -> np.ndarray:
        """T = A sdd + B sd^2 + Cg (2.37) (+ Fc + Fv sd, friction when planned with it)."""
        sd, sdd = np.asarray(sd)[:, None], np.asarray(sdd)[:, None]
        return self.A * sdd + self.B * sd**2 + self.Cg + self.Fc + self.Fv * sd

    def torque_rate(self, sd, sdd, sddd) -> np.ndarray:
        """Tdot = a sddd + b sd sdd + c sd^3 + d sd (2.31) (+ Fv sdd + dFv sd^2, the viscous
        friction's rate; a Coulomb step where q' changes sign has no finite rate)."""
        sd, sdd, sddd = (np.asarray(x)[:, None] for x in (sd, sdd, sddd))
        return (
            self.a * sddd
            + self.b * sd * sdd
            + self.c * sd**3
            + self.d * sd
            + self.Fv * sdd
            + self.dFv * sd**2
        )


class _OnGrid:
    """A CasADi Function of one s with one dense column output, evaluated on a grid of s into
    a numpy array (len(s), width), by maps over chunks of CHUNK points (the last padded to a
    power of two with its last s): CasADi's ``map(N)`` of a compiled Function costs O(N) to
    build, more than the evaluation (55 ms for 9001 points, a 7-axis arm), and every new
    grid size paid it."""

    def __init__(self, fn: ca.Function) -> None:
        self.fn, self.width = fn, fn.size1_out(0)
        self._mapped: dict[int, ca.Function] = {}

    def __call__(self, s_grid: np.ndarray) -> np.ndarray:
        out = np.empty((s_grid.size, self.width))
        for start in range(0, s_grid.size, CHUNK):
            stop = min(start + CHUNK, s_grid.size)
            self._chunk(s_grid[start:stop], out[start:stop])
        return out

    def _chunk(self, s: np.ndarray, out: np.ndarray) -> None:
        size = min(CHUNK, 1 << (s.size - 1).bit_length())
        if size not in self._mapped:
            self._mapped[size] = self.fn.map(size)
        if size != s.size:
            padded = np.empty((size, self.width))
            self._run(size, np.r_[s, np.full(size - s.size, s[-1])], padded)
            out[:] = padded[: s.size]
        else:
            self._run(size, np.ascontiguousarray(s), out)

    def _run(self, size: int, s: np.ndarray, out: np.ndarray) -> None:
        # Through CasADi's buffer interface, straight into numpy memory: converting the DM
        # result element by element cost as much as evaluating it (6-axis arm, 9001 points).
        buffer, run = self._mapped[size].buffer()
        buffer.set_arg(0, memoryview(s))
        buffer.set_res(0, memoryview(out))
        run()


class PathDynamics:
    """The robot ``robot`` following ``path`` on IK branch ``branch``.

    Raises PathError when the path leaves the workspace or its joint rates blow up
    (|q'| above ``max_joint_rate`` rad per unit s, e.g. through a singular pose).

    ``plan_friction``: include the robot's Coulomb and viscous friction in the planned
    torques (off by default, as in the thesis; the simulation always has it). Along a path
    with sd > 0 the Coulomb torque is ``coulomb sign(q')`` and the viscous one ``viscous q'
    sd``; the PCTOM and the VLC cannot take the viscous term (it is linear in sd, not in
    sd^2) and say so; the transcription can.

    ``check_position_limits``: q(s) must stay within the robot's joint position limits
    (``robot.limits``, e.g. a URDF's lower/upper), checked on a dense s grid before anything
    is planned (:func:`~spctom_casadi.model.joint_limits.check_positions`: PathError naming the
    joint, the s and the excess); False plans regardless.

    ``compile``: the numeric coefficients as compiled C (:mod:`spctom_casadi.solvers.compiled`:
    ``"auto"`` loads the cached library or compiles it in the background for the next run,
    ``True`` compiles now, ``False`` never); ``self.code`` says which one runs.
    """

    def __init__(
        self,
        robot: Robot,
        path: Path | JointPath,
        branch: str | None = None,
        max_joint_rate: float = 1e3,
        plan_friction: bool = False,
        check_position_limits: bool = True,
        compile="auto",
    ) -> None:
        self.robot, self.path = robot, path
        self.branch = branch or path.branch or robot.default_branch
        if robot.elbow is not None and self.branch not in robot.branches:
            raise ValueError(
                f"{path.source}: unknown IK branch {self.branch!r} for robot {robot.name!r}; "
                f"choose one of {tuple(robot.branches)}"
            )
        self.n = robot.n
        self.s = ca.SX.sym("s")
        self.touches: list[Touch] = []
        self.q_expr = self._joint_path()
        if plan_friction and robot.friction is None:
            raise ValueError(f"robot {robot.name!r} has no friction parameters to plan with")
        self.plan_friction = plan_friction
        dr = self._tool_velocity()
        exprs = self._expressions(self.q_expr) + [dr, ca.jacobian(dr, self.s)]
        self.function = ca.Function(
            "path_dynamics", [self.s], exprs, ["s"], [*FIELDS, "dr", "ddr"], {"cse": True}
        )
        # one dense output for numeric work; built from the CSE'd Function's own algorithm
        # (calling it on SX keeps its shared subexpressions: no second CSE pass)
        outputs = self.function.call([self.s])
        stacked = ca.Function("path_dynamics_stacked", [self.s], [ca.densify(ca.vertcat(*outputs))])
        description = f"dyn_{robot.name}_{path.name}_{self.branch}_{plan_friction}"
        # M(q(s)) for the model check, in the same library (one gcc, one file)
        M = ca.substitute(robot.M_fun(robot.q), robot.q, self.q_expr)
        mass = ca.Function("mass_on_path", [self.s], [ca.densify(ca.vec(M))])
        functions, self.code = compiled_functions([stacked, mass], description, compile)
        self._numeric = functions[0]
        self._grid, self._mass = _OnGrid(functions[0]), _OnGrid(functions[1])
        self._memo: OrderedDict[int, Coefficients] = OrderedDict()
        self._check_joint_rates(max_joint_rate)
        check_model_on_path(self)
        if check_position_limits and robot.limits is not None and robot.limits.has_position:
            self._check_positions()

    def _joint_path(self) -> ca.SX:
        if isinstance(self.path, JointPath):
            q = self.path.q(self.s)
            if q.numel() != self.robot.n:
                raise ValueError(
                    f"{self.path.source}: joint path {self.path.name!r} has "
                    f"{q.numel()} joints, robot {self.robot.name!r} has "
                    f"{self.robot.n}"
                )
            return q
        r = self.path.r(self.s)
        elbow = self.robot.elbow
        if elbow is None:
            if not self.robot.has_ik:
                raise ValueError(
                    f"robot {self.robot.name!r} has no inverse kinematics for the Cartesian "
                    f"path {self.path.name!r}: give a JointPath, or build one with "
                    "spctom_casadi.model.joint_path.numerical_ik_path"
                )
            return ca.vec(self.robot.inverse_kinematics(r, self.branch))
        source = f"{self.path.source} ({self.path.name} on {self.robot.name})"
        h = elbow.radicand(r)
        self.touches = find_touches(h, self.s, source=source)
        root = signed_root(h, self.s, elbow.branch_sign(self.branch), self.touches)
        return ca.vec(self.robot.inverse_kinematics(r, self.branch, root))

    def _expressions(self, q: ca.SX) -> list[ca.SX]:
        s, n = self.s, self.n
        dq = ca.jacobian(q, s)
        ddq = ca.jacobian(dq, s)
        dddq = ca.jacobian(ddq, s)
        A, B, G = self._torque_terms(q, dq, ddq)
        # the total s-derivatives, in one forward sweep along s for all three
        dA, dB, dG = ca.vertsplit(ca.jacobian(ca.vertcat(A, B, G), s), [0, n, 2 * n, 3 * n])
        fc, fv = self._friction()
        friction = [fc * ca.sign(dq), fv * dq, fv * ddq]
        return [q, dq, ddq, dddq, A, B, G, A, dA + 2 * B, dB, dG, *friction]

    def _torque_terms(self, q: ca.SX, dq: ca.SX, ddq: ca.SX) -> tuple[ca.SX, ca.SX, ca.SX]:
        """A = M q', B = M q'' + C(q', q'), Cg = G (2.39-2.41).

        By the robot's recursive inverse dynamics when it has one (a URDF chain's Newton-Euler,
        O(n): A = ID(q, 0, q'), B = ID(q, q', q'') without gravity, G = ID(q, 0, 0)), else from
        M, the Christoffel symbols and G, the model's definition (the TOML robots: a few
        closed-form entries, cheaper than any recursion).
        """
        rob = self.robot
        if rob.rnea_fun is not None:
            A, _ = rob.rnea_fun.call([q, ca.SX.zeros(self.n), dq])
            B, G = rob.rnea_fun.call([q, dq, ddq])
            return A, B, G
        M = ca.substitute(rob.M_fun(rob.q), rob.q, q)
        G = ca.substitute(rob.G_fun(rob.q), rob.q, q)
        return ca.mtimes(M, dq), ca.mtimes(M, ddq) + rob.coriolis(q, dq, dq), G

    def _tool_velocity(self) -> ca.SX:
        """dr/ds of the tool point (the tool-speed rows): the Cartesian path's r(s), a joint
        path's own ``tool_point`` (pose and IK paths: their target r(s)), else fk(q(s));
        ``has_tool_point`` says whether there is one (zeros if not)."""
        if not isinstance(self.path, JointPath):
            point = ca.vec(self.path.r(self.s))
        elif self.path.tool_point is not None:
            point = ca.vec(self.path.tool_point(self.s))
        elif self.robot.fk_fun is not None:
            point = self.robot.fk_fun(self.q_expr)
        else:
            point = None
        self.has_tool_point = point is not None
        return ca.SX.zeros(3) if point is None else ca.jacobian(point, self.s)

    def _friction(self) -> tuple[ca.DM, ca.DM]:
        if not self.plan_friction:
            return ca.DM.zeros(self.n), ca.DM.zeros(self.n)
        f = self.robot.friction
        return ca.DM(np.asarray(f.coulomb, float)), ca.DM(np.asarray(f.viscous, float))

    def _check_joint_rates(self, bound: float) -> None:
        grid = np.linspace(0.0, 1.0, 2001)
        co = self.evaluate(grid)
        rate = np.max(np.abs(co.dq), axis=1)
        # The mean rate |dq|/ds over each grid interval is bounded by max |q'| there (mean
        # value theorem): checking it too catches a jump of q that falls between samples,
        # e.g. q1 flipping by pi where a line crosses the base axis off the grid.
        mean = np.max(np.abs(np.diff(co.q, axis=0)), axis=1) / np.diff(grid)
        rate[1:] = np.maximum(rate[1:], mean)
        undefined = np.flatnonzero(~np.all(np.isfinite(co.q), axis=1))
        if undefined.size:  # no pose at all (an infinite q' is a singular one, below)
            raise PathError(
                f"{self.path.source}: q(s) of path {self.path.name!r} on robot "
                f"{self.robot.name!r} is not a number at s = {grid[undefined[0]]:.4f}: "
                "the path is undefined there (an expression such as log or sqrt, or the IK)"
            )
        bad = np.flatnonzero(~np.isfinite(rate) | (rate > bound))
        if bad.size:
            raise PathError(
                f"{self.path.source}: the joint rates |dq/ds| of path {self.path.name!r} on "
                f"robot {self.robot.name!r} blow up (or q jumps) near s = {grid[bad[0]]:.4f} "
                f"(max {np.nanmax(rate[bad]) if np.isfinite(rate[bad]).any() else np.inf:.3g}"
                f" > {bound:g}): a singular pose?"
            )

    def _check_positions(self) -> None:
        grid = np.linspace(0.0, 1.0, POSITION_GRID)
        q = np.asarray(ca.Function("q", [self.s], [self.q_expr]).map(grid.size)(grid)).T
        where = f"{self.path.source}: path {self.path.name!r} on robot {self.robot.name!r}"
        check_positions(self.robot.limits, grid, q, where)

    def evaluate(self, s_grid) -> Coefficients:
        """Every path quantity on the grid ``s_grid`` by one mapped CasADi call.

        The last few grids are remembered (their arrays are read-only): a solver that plans
        and certifies on the same s-grids again (the PCTOM, for any limits) evaluates them
        once per path.
        """
        s_grid = np.array(s_grid, dtype=float).ravel()  # a copy: it is kept read-only
        if s_grid.size == 0:
            raise ValueError("empty s grid")
        if s_grid.min() < -1e-12 or s_grid.max() > 1 + 1e-12:
            raise ValueError("s must lie in [0, 1]")
        key = hash(s_grid.tobytes())
        hit = self._memo.get(key)
        if hit is not None and np.array_equal(hit.s, s_grid):
            self._memo.move_to_end(key)
            return hit
        co = self._evaluate(s_grid)
        self._memo[key] = co
        if len(self._memo) > MEMO_GRIDS:
            self._memo.popitem(last=False)
        return co

    def _evaluate(self, s_grid: np.ndarray) -> Coefficients:
        N = s_grid.size
        width = len(FIELDS) * self.n  # every field (n values each), then dr and ddr (3 each)
        out = self._grid(s_grid)
        out.flags.writeable = False
        s_grid.flags.writeable = False
        per_field = out[:, :width].reshape(N, len(FIELDS), self.n)  # DM columns: the s points
        arrays = {k: per_field[:, i] for i, k in enumerate(FIELDS)}
        tool = {"dr": out[:, width : width + 3], "ddr": out[:, width + 3 :]}
        return Coefficients(s=s_grid, **tool, **arrays)

    def mass_matrix(self, s_grid) -> np.ndarray:
        """M(q(s)) on the grid, shape (len(s), n, n) (compiled with the coefficients)."""
        s_grid = np.array(s_grid, dtype=float).ravel()
        return self._mass(s_grid).reshape(s_grid.size, self.n, self.n).transpose(0, 2, 1)

    def at(self, s: float) -> Coefficients:
        """The path quantities at one s."""
        return self.evaluate([s])


def check_model_on_path(dyn: PathDynamics, grid: np.ndarray | None = None) -> None:
    """M(q(s)) must be positive definite along the path (B-1: the kinetic energy qd' M qd /
    2 is positive for every qd != 0) and every coefficient a number; a wrong sign or entry in
    a model file is otherwise planned on. Checked by the eigenvalues of M on a grid of s
    (2001 points by default).
    """
    grid = np.linspace(0.0, 1.0, 2001) if grid is None else np.asarray(grid, float)
    rob, co = dyn.robot, dyn.evaluate(grid)
    for name in FIELDS:
        bad = np.flatnonzero(~np.all(np.isfinite(getattr(co, name)), axis=1))
        if bad.size:
            raise ModelFileError(
                f"{rob.source}: {name}(s) of robot {rob.name!r} on path {dyn.path.name!r} is "
                f"not a number at s = {grid[bad[0]]:.4f}: an expression of M or G undefined "
                "there?"
            )
    mats = dyn.mass_matrix(grid)
    eig = np.linalg.eigvalsh(0.5 * (mats + np.swapaxes(mats, 1, 2)))
    # relative to the largest: a singular M (an eigenvalue at rounding level) is refused too
    bad = np.flatnonzero(~(eig[:, 0] > 1e-9 * np.abs(eig).max(axis=1)))
    if bad.size:
        k = int(bad[0])
        raise ModelFileError(
            f"{rob.source}: the mass matrix M of robot {rob.name!r} is not positive definite "
            f"on path {dyn.path.name!r} at s = {grid[k]:.4f} (smallest eigenvalue "
            f"{eig[k, 0]:.4g}): a wrong sign or entry in M?"
        )
