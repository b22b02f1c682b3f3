"""PathDynamics: a robot on a path, reduced to the path parameter s.

Torque (2.37-2.41) and jerk (2.31-2.36, misprints corrected in REFERENCE.md section 2)::

    T    = A(s) sdd + B(s) sd^2 + Cg(s)
    Tdot = a(s) sddd + b(s) sd sdd + c(s) sd^3 + d(s) sd
    A = M q',  B = M q'' + C(q', q'),  Cg = G,  a = A,  b = dA/ds + 2 B,  c = dB/ds,  d = dG/ds

q(s) comes from the robot's IK of r(s); q', q'', q''' and the total s-derivatives are exact,
by algorithmic differentiation of CasADi expressions in s. Numeric work on a grid goes
through one mapped Function with all fields stacked in one output
(:meth:`PathDynamics.evaluate`), as compiled C from the user's cache when there is one
(:mod:`spctom_casadi.solvers.compiled`; ~25x faster than the virtual machine on a 6-axis
arm).
"""

from __future__ import annotations

from collections import OrderedDict
from dataclasses import dataclass

import casadi as ca
import numpy as np

from spctom_casadi.errors import PathError
from spctom_casadi.model.branches import Touch, find_touches, signed_root
from spctom_casadi.model.joint_path import JointPath
from spctom_casadi.model.path import Path
from spctom_casadi.model.robot import Robot
from spctom_casadi.solvers.compiled import compiled_function

MEMO_GRIDS = 4  # grids remembered by PathDynamics.evaluate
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

    def __post_init__(self) -> None:
        for name in ("Fc", "Fv", "dFv"):
            if getattr(self, name) is None:
                setattr(self, name, np.zeros_like(self.A))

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


class PathDynamics:
    """The robot ``robot`` following ``path`` on IK branch ``branch``.

    Raises PathError when the path leaves the workspace or its joint rates blow up
    (|q'| above ``max_joint_rate`` rad per unit s, e.g. through a singular pose).

    ``plan_friction``: include the robot's Coulomb and viscous friction in the planned
    torques (off by default, as in the thesis; the simulation always has it). Along a path
    with sd > 0 the Coulomb torque is ``coulomb sign(q')`` and the viscous one ``viscous q'
    sd``; the PCTOM and the VLC cannot take the viscous term (it is linear in sd, not in
    sd^2) and say so; the transcription can.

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
        compile="auto",
    ) -> None:
        self.robot, self.path = robot, path
        self.branch = branch or path.branch or robot.default_branch
        if robot.elbow is not None and self.branch not in robot.branches:
            raise ValueError(
                f"unknown IK branch {self.branch!r} for robot {robot.name!r}; "
                f"choose one of {tuple(robot.branches)}"
            )
        self.n = robot.n
        self.s = ca.SX.sym("s")
        self.touches: list[Touch] = []
        self.q_expr = self._joint_path()
        if plan_friction and robot.friction is None:
            raise ValueError(f"robot {robot.name!r} has no friction parameters to plan with")
        self.plan_friction = plan_friction
        exprs = self._expressions(self.q_expr)
        self.function = ca.Function(
            "path_dynamics", [self.s], exprs, ["s"], list(FIELDS), {"cse": True}
        )
        # one dense output for numeric work; built from the CSE'd Function's own algorithm
        # (calling it on SX keeps its shared subexpressions: no second CSE pass)
        fields = self.function.call([self.s])
        stacked = ca.Function("path_dynamics_stacked", [self.s], [ca.densify(ca.vertcat(*fields))])
        description = f"dyn_{robot.name}_{path.name}_{self.branch}_{plan_friction}"
        self._numeric, self.code = compiled_function(stacked, description, compile)
        self._mapped: dict[int, ca.Function] = {}
        self._memo: OrderedDict[int, Coefficients] = OrderedDict()
        self._check_joint_rates(max_joint_rate)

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
            if self.robot.ik is None:
                raise ValueError(
                    f"robot {self.robot.name!r} has no inverse kinematics for the Cartesian "
                    f"path {self.path.name!r}: give a JointPath, or build one with "
                    "spctom_casadi.model.joint_path.numerical_ik_path"
                )
            return ca.vec(self.robot.ik(r, self.branch))
        source = f"{self.path.source} ({self.path.name} on {self.robot.name})"
        h = elbow.radicand(r)
        self.touches = find_touches(h, self.s, source=source)
        root = signed_root(h, self.s, elbow.branch_sign(self.branch), self.touches)
        return ca.vec(elbow.solve(r, self.branch, root))

    def _expressions(self, q: ca.SX) -> list[ca.SX]:
        s, rob = self.s, self.robot
        dq = ca.jacobian(q, s)
        ddq = ca.jacobian(dq, s)
        dddq = ca.jacobian(ddq, s)
        M = ca.substitute(rob.M_fun(rob.q), rob.q, q)
        G = ca.substitute(rob.G_fun(rob.q), rob.q, q)
        A = ca.mtimes(M, dq)
        B = ca.mtimes(M, ddq) + rob.coriolis(q, dq, dq)
        b = ca.jacobian(A, s) + 2 * B
        c = ca.jacobian(B, s)
        d = ca.jacobian(G, s)
        fc, fv = self._friction()
        return [q, dq, ddq, dddq, A, B, G, A, b, c, d, fc * ca.sign(dq), fv * dq, fv * ddq]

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
        bad = np.flatnonzero(~np.isfinite(rate) | (rate > bound))
        if bad.size:
            raise PathError(
                f"{self.path.source}: the joint rates |dq/ds| of path {self.path.name!r} on "
                f"robot {self.robot.name!r} blow up (or q jumps) near s = {grid[bad[0]]:.4f} "
                f"(max {np.nanmax(rate[bad]) if np.isfinite(rate[bad]).any() else np.inf:.3g}"
                f" > {bound:g}): a singular pose?"
            )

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
        if N not in self._mapped:
            self._mapped[N] = self._numeric.map(N)
        # Through CasADi's buffer interface, straight into numpy memory: converting the DM
        # result element by element cost as much as evaluating it (6-axis arm, 9001 points).
        out = np.empty((N, len(FIELDS) * self.n))
        buffer, run = self._mapped[N].buffer()
        buffer.set_arg(0, memoryview(s_grid))
        buffer.set_res(0, memoryview(out))
        run()
        out.flags.writeable = False
        s_grid.flags.writeable = False
        fields = out.reshape(N, len(FIELDS), self.n)  # the DM's columns are the s points
        return Coefficients(s=s_grid, **{k: fields[:, i] for i, k in enumerate(FIELDS)})

    def at(self, s: float) -> Coefficients:
        """The path quantities at one s."""
        return self.evaluate([s])
