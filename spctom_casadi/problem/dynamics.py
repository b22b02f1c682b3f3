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
fields: 5300 SX operations against 72000). :attr:`PathDynamics.function` is all of it as one
symbolic Function of s, with one forward sweep along s for dA/ds, dB/ds and dG/ds (what the
NLP's exact coefficients are built from).

Numeric work on a grid (:meth:`PathDynamics.evaluate`) runs in two stages, so that the
compiled code depends on the robot alone:

1. the path stage, s -> (q, q', q'', q''') and, when the path has a tool point of its own,
   its dr/ds and d2r/ds2: in numpy for a spline
   (:meth:`~spctom_casadi.model.joint_path.PiecewisePath.derivatives_on`), else (a Cartesian
   path through the IK, any other JointPath) a CasADi Function of s on the virtual machine;
2. the robot stage, (q, q', q'', q''') -> A, B, Cg, a, b, c, d and the friction terms (and
   dr/ds = J q' and d2r/ds2 when the tool point is the forward kinematics'), every total
   s-derivative by the chain rule, dF/ds = F_q q' + F_q' q'' + F_q'' q''' (one forward
   directional derivative), and M(q) for the model check; and its torque part alone (A, B,
   Cg, the friction terms and the tool point's), for limits without rates (the PCTOM and its
   certificate: a 7-axis arm's 9000 dense points 26 -> 6 ms, as the forward sweep for
   a ... d is most of the stage's cost). It holds no path data, so one
   library of compiled C per robot (:mod:`spctom_casadi.solvers.compiled`; ~40x faster than
   the virtual machine on a 7-axis arm) serves every path, and ``compile="auto"`` starts
   its compile on the robot's first use (``first_use`` of
   :func:`~spctom_casadi.solvers.compiled.compiled_functions`).

Both stages are mapped over chunks of a fixed size, all fields stacked in one output.
"""

from __future__ import annotations

import functools
from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass, fields

import casadi as ca
import numpy as np

from spctom_casadi.errors import ModelFileError, PathError
from spctom_casadi.model.branches import Touch, find_touches, signed_root
from spctom_casadi.model.joint_limits import POSITION_GRID, POSITION_TOL, check_positions
from spctom_casadi.model.joint_path import JointPath, PiecewisePath
from spctom_casadi.model.path import Path
from spctom_casadi.model.robot import Robot
from spctom_casadi.solvers import compiled

MEMO_GRIDS = 4  # grids remembered by PathDynamics.evaluate
CHUNK = 1024  # points per mapped call of PathDynamics.evaluate (a power of two)
FIELDS = ("q", "dq", "ddq", "dddq", "A", "B", "Cg", "a", "b", "c", "d", "Fc", "Fv", "dFv")
PATH_FIELDS, ROBOT_FIELDS = FIELDS[:4], FIELDS[4:]  # what each stage gives (module docstring)
RATE_FIELDS = ("a", "b", "c", "d")  # left out by the torque part of the robot stage
TORQUE_FIELDS = tuple(f for f in ROBOT_FIELDS if f not in RATE_FIELDS)


@dataclass
class Coefficients:
    """Path quantities on a grid of s: each field has shape (len(s), n); a ... d are None
    when evaluated without the rate terms (``PathDynamics.evaluate(s, rates=False)``)."""

    s: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    ddq: np.ndarray
    dddq: np.ndarray
    A: np.ndarray
    B: np.ndarray
    Cg: np.ndarray
    a: np.ndarray | None
    b: np.ndarray | None
    c: np.ndarray | None
    d: np.ndarray | None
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
        values = {f.name: getattr(self, f.name) for f in fields(self)}
        return Coefficients(**{k: None if v is None else v[index] for k, v in values.items()})

    def torque(self, sd, sdd) -> np.ndarray:
        """T = A sdd + B sd^2 + Cg (2.37) (+ Fc + Fv sd, friction when planned with it)."""
        sd, sdd = np.asarray(sd)[:, None], np.asarray(sdd)[:, None]
        return self.A * sdd + self.B * sd**2 + self.Cg + self.Fc + self.Fv * sd

    def torque_rate(self, sd, sdd, sddd) -> np.ndarray:
        """Tdot = a sddd + b sd sdd + c sd^3 + d sd (2.31) (+ Fv sdd + dFv sd^2, the viscous
        friction's rate; a Coulomb step where q' changes sign has no finite rate)."""
        if self.a is None:
            raise ValueError("these coefficients were evaluated without the rate terms a ... d")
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
    """A CasADi Function of one dense column with one dense column output, evaluated on the
    rows of an array (N, width in) (a grid of s: (N,)) into a numpy array (N, width), by maps
    over chunks of CHUNK rows (the last padded to a power of two with its last row): CasADi's
    ``map(N)`` of a compiled Function costs O(N) to build, more than the evaluation (55 ms
    for 9001 points, a 7-axis arm), and every new grid size paid it. A C-ordered row is the
    mapped input's column: the rows go to CasADi as they lie in memory."""

    def __init__(self, fn: ca.Function) -> None:
        self.fn, self.width = fn, fn.size1_out(0)
        self._mapped: dict[int, ca.Function] = {}

    def __call__(self, rows: np.ndarray) -> np.ndarray:
        rows = rows.reshape(rows.shape[0], -1)
        out = np.empty((rows.shape[0], self.width))
        for start in range(0, rows.shape[0], CHUNK):
            stop = min(start + CHUNK, rows.shape[0])
            self._chunk(rows[start:stop], out[start:stop])
        return out

    def _chunk(self, rows: np.ndarray, out: np.ndarray) -> None:
        count = rows.shape[0]
        size = min(CHUNK, 1 << (count - 1).bit_length())
        if size not in self._mapped:
            self._mapped[size] = self.fn.map(size)
        if size != count:
            padded = np.empty((size, self.width))
            self._run(size, np.concatenate([rows, np.repeat(rows[-1:], size - count, 0)]), padded)
            out[:] = padded[:count]
        else:
            self._run(size, np.ascontiguousarray(rows), out)

    def _run(self, size: int, rows: np.ndarray, out: np.ndarray) -> None:
        # Through CasADi's buffer interface, straight into numpy memory: converting the DM
        # result element by element cost as much as evaluating it (6-axis arm, 9001 points).
        buffer, run = self._mapped[size].buffer()
        buffer.set_arg(0, memoryview(rows))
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

    ``compile``: the robot stage of the numeric coefficients (module docstring) as compiled
    C, one library per robot (``"auto"`` loads the cached library or starts its compile in
    the background at the robot's first use, ``True`` compiles now, ``False`` never);
    ``self.code`` says which one runs. A path stage that is not a spline's numpy (a
    Cartesian path through the IK, a pose path's tool point) is the path's own code: its
    library is compiled at the path's second use ("auto"); ``self.path_code`` says which
    runs (None: numpy).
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
        self._dr = self._tool_velocity()
        self._spline = isinstance(path, PiecewisePath)  # its path stage runs in numpy
        self.path_code = None  # a spline's path stage: numpy
        self._path_vm = self._path_stage_function(compile)
        functions, self.code = self._robot_stage(compile)
        self._robot_stage, self._mass, self._torque_stage = (_OnGrid(f) for f in functions)
        self._memo: OrderedDict[tuple[int, bool], Coefficients] = OrderedDict()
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
        s = self.s
        dq = ca.jacobian(q, s)
        ddq = ca.jacobian(dq, s)
        dddq = ca.jacobian(ddq, s)

        def along_s(F: ca.SX) -> ca.SX:  # F is an expression of s: its total derivative
            return ca.jacobian(F, s)

        return [q, dq, ddq, dddq, *self._robot_fields(q, dq, ddq, along_s)]

    def _robot_fields(
        self, q: ca.SX, dq: ca.SX, ddq: ca.SX, total: Callable[[ca.SX], ca.SX], rates=True
    ) -> list[ca.SX]:
        """A, B, Cg, a, b, c, d (2.31-2.41) and the friction terms of :data:`ROBOT_FIELDS`
        (``rates=False``: those of :data:`TORQUE_FIELDS`), from q, q', q''; ``total(F)`` is
        the total s-derivative of an expression F of them (AD along s in :attr:`function`,
        the chain rule in the robot stage)."""
        n = self.n
        A, B, G = self._torque_terms(q, dq, ddq)
        fc, fv = self._friction()
        friction = [fc * ca.sign(dq), fv * dq, fv * ddq]
        if not rates:
            return [A, B, G, *friction]
        # the total s-derivatives, in one forward sweep for all three
        dA, dB, dG = ca.vertsplit(total(ca.vertcat(A, B, G)), [0, n, 2 * n, 3 * n])
        return [A, B, G, A, dA + 2 * B, dB, dG, *friction]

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
        ``has_tool_point`` says whether there is one (zeros if not), ``_tool_source`` which
        stage gives it ("path", "fk" or None)."""
        if not isinstance(self.path, JointPath):
            point, self._tool_source = ca.vec(self.path.r(self.s)), "path"
        elif self.path.tool_point is not None:
            point, self._tool_source = ca.vec(self.path.tool_point(self.s)), "path"
        elif self.robot.fk_fun is not None:
            point, self._tool_source = self.robot.fk_fun(self.q_expr), "fk"
        else:
            point, self._tool_source = None, None
        self.has_tool_point = point is not None
        return ca.SX.zeros(3) if point is None else ca.jacobian(point, self.s)

    @functools.cached_property
    def function(self) -> ca.Function:
        """s -> every field (:data:`FIELDS`, then dr and ddr), symbolic: the exact
        coefficients as one CasADi Function of s (built when first asked for)."""
        exprs = self._expressions(self.q_expr) + [self._dr, ca.jacobian(self._dr, self.s)]
        return ca.Function(
            "path_dynamics", [self.s], exprs, ["s"], [*FIELDS, "dr", "ddr"], {"cse": True}
        )

    def _robot_stage(self, compile) -> tuple[list[ca.Function], str]:
        """The robot stage's Functions (compiled or on the VM) and which code runs. Built once
        per robot object, friction option and tool source: with their library key kept on
        the robot, a new path costs no symbolic work here (a 7-axis arm: ~55 ms)."""
        tool = "fk" if self._tool_source == "fk" else "no_fk"
        description = f"robot_{self.robot.name}_{self.plan_friction}_{tool}"
        stages = self.robot.__dict__.setdefault("_robot_stages", {})
        if description not in stages:
            fns = self._robot_stage_functions()
            key = compiled.library_key(description, "\0".join(fn.serialize() for fn in fns))
            stages[description] = fns, key
        fns, key = stages[description]
        return compiled.compiled_functions(fns, description, compile, first_use=True, key=key)

    def _path_stage_function(self, compile) -> _OnGrid | None:
        """What of the path stage runs on the virtual machine, s -> one column: [q; q'; q'';
        q'''] (not for a spline: numpy gives them), then [dr/ds; d2r/ds2] when the path has
        a tool point of its own; None when nothing does. Taken from :attr:`function`'s
        outputs (called on SX, its shared subexpressions stay shared, and the new Function
        keeps only what these outputs need)."""
        if self._spline and self._tool_source != "path":
            return None
        parts = []
        if not self._spline:
            q = [self.q_expr]
            for _ in range(3):
                q.append(ca.jacobian(q[-1], self.s))
            parts += q
        if self._tool_source == "path":
            parts += [self._dr, ca.jacobian(self._dr, self.s)]
        stacked = ca.densify(ca.vertcat(*parts))
        fn = ca.Function("path_stage", [self.s], [stacked], {"cse": True})
        # the path's own code: compiled at its second use, as any code that holds a path
        # (a Cartesian path through the IK runs 5-10 us per point on the virtual machine)
        description = f"path_{self.robot.name}_{self.path.name}_{self.branch}"
        (fn,), self.path_code = compiled.compiled_functions([fn], description, compile)
        return _OnGrid(fn)

    def _robot_stage_functions(self) -> list[ca.Function]:
        """The robot stage (module docstring): [q; q'; q''; q'''] -> the stacked
        :data:`ROBOT_FIELDS` (then dr/ds = J q' and d2r/ds2 when the tool point is fk(q)),
        q -> vec M(q), and the stage's torque part (:data:`TORQUE_FIELDS`, then the tool
        point's). Of the robot alone: the same Functions on every path."""
        q, dq, ddq, dddq = (ca.SX.sym(name, self.n) for name in PATH_FIELDS)
        state, rate = ca.vertcat(q, dq, ddq), ca.vertcat(dq, ddq, dddq)

        def total(F: ca.SX) -> ca.SX:  # the chain rule along s, one directional derivative
            return ca.jtimes(F, state, rate)

        tool = []
        if self._tool_source == "fk":
            dr = total(self.robot.fk_fun(q))
            tool = [dr, total(dr)]

        def stage(name: str, rates: bool) -> ca.Function:
            out = self._robot_fields(q, dq, ddq, total, rates) + tool
            x = ca.vertcat(q, dq, ddq, dddq)
            return ca.Function(name, [x], [ca.densify(ca.vertcat(*out))], {"cse": True})

        mass = ca.Function("robot_mass", [q], [ca.densify(ca.vec(self.robot.M_fun(q)))])
        return [stage("robot_stage", True), mass, stage("robot_torque", False)]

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
        limits = self.robot.limits
        if self._spline and self.path.position_excess(limits.lower, limits.upper) <= POSITION_TOL:
            return  # exact on the polynomial pieces; the samples below name where it leaves
        grid = np.linspace(0.0, 1.0, POSITION_GRID)
        if self._spline:  # numpy: the dense grid costs milliseconds
            q = self.path.derivatives_on(grid)[0]
        else:  # q alone: its derivatives through an IK would cost several times more
            q = np.asarray(ca.Function("q", [self.s], [self.q_expr]).map(grid.size)(grid)).T
        where = f"{self.path.source}: path {self.path.name!r} on robot {self.robot.name!r}"
        check_positions(self.robot.limits, grid, q, where)

    def evaluate(self, s_grid, rates: bool = True) -> Coefficients:
        """Every path quantity on the grid ``s_grid``: the path stage, then the robot stage
        (module docstring), each one mapped call per chunk; ``rates=False``: without the
        rate terms a ... d (None), by the robot stage's torque part (what limits without
        rates need, at a quarter of the cost on a URDF arm).

        The last few grids are remembered (their arrays are read-only): a solver that plans
        and certifies on the same s-grids again (the PCTOM, for any limits) evaluates them
        once per path. A grid remembered with the rate terms serves a call without them.
        """
        s_grid = np.array(s_grid, dtype=float).ravel()  # a copy: it is kept read-only
        if s_grid.size == 0:
            raise ValueError("empty s grid")
        if s_grid.min() < -1e-12 or s_grid.max() > 1 + 1e-12:
            raise ValueError("s must lie in [0, 1]")
        key = hash(s_grid.tobytes())
        for level in (True,) if rates else (True, False):
            hit = self._memo.get((key, level))
            if hit is not None and np.array_equal(hit.s, s_grid):
                self._memo.move_to_end((key, level))
                return hit
        co = self._evaluate(s_grid, rates)
        self._memo[(key, rates)] = co
        if len(self._memo) > MEMO_GRIDS:
            self._memo.popitem(last=False)
        return co

    def _path_stage(self, s_grid: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
        """Rows [q, q', q'', q'''] (len(s), 4n), the robot stage's input, and the path's own
        tool point's [dr/ds, d2r/ds2] (len(s), 6), or None when it has none."""
        n4 = 4 * self.n
        vm = None if self._path_vm is None else self._path_vm(s_grid)
        if not self._spline:
            return vm[:, :n4], (vm[:, n4:] if self._tool_source == "path" else None)
        joints = self.path.derivatives_on(s_grid)  # (4, len(s), n): to rows of 4n
        return joints.transpose(1, 0, 2).reshape(s_grid.size, n4), vm

    def _evaluate(self, s_grid: np.ndarray, rates: bool = True) -> Coefficients:
        N, n = s_grid.size, self.n
        names = ROBOT_FIELDS if rates else TORQUE_FIELDS
        joints, tool = self._path_stage(s_grid)
        # the fields of `names`, then fk's dr, ddr
        robot = (self._robot_stage if rates else self._torque_stage)(joints)
        if self._tool_source == "fk":
            tool = robot[:, len(names) * n :]
        elif tool is None:
            tool = np.zeros((N, 6))
        for array in (s_grid, joints, robot, tool):  # before the views: they inherit it
            array.flags.writeable = False
        arrays = dict(zip(PATH_FIELDS, joints.reshape(N, 4, n).transpose(1, 0, 2), strict=True))
        per_field = robot[:, : len(names) * n].reshape(N, len(names), n)
        arrays |= dict.fromkeys(RATE_FIELDS) | {k: per_field[:, i] for i, k in enumerate(names)}
        return Coefficients(s=s_grid, dr=tool[:, :3], ddr=tool[:, 3:], **arrays)

    def mass_matrix(self, s_grid) -> np.ndarray:
        """M(q(s)) on the grid, shape (len(s), n, n) (the robot stage's, in its library)."""
        q = self.evaluate(s_grid).q  # a grid just checked is in the memo
        return self._mass(q).reshape(q.shape[0], self.n, self.n).transpose(0, 2, 1)

    def at(self, s: float) -> Coefficients:
        """The path quantities at one s."""
        return self.evaluate([s])


def check_model_on_path(dyn: PathDynamics, grid: np.ndarray | None = None) -> None:
    """M(q(s)) must be positive definite along the path (B-1: the kinetic energy qd' M qd /
    2 is positive for every qd != 0) and every coefficient a number; a wrong sign or entry in
    a model file is otherwise planned on. Checked by the eigenvalues of M on a grid of s
    (2001 points by default): the smallest above 1e-9 of the largest magnitude.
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
    mats = 0.5 * (mats + np.swapaxes(mats, 1, 2))
    if _clearly_definite(mats):
        return
    eig = np.linalg.eigvalsh(mats)
    # relative to the largest: a singular M (an eigenvalue at rounding level) is refused too
    bad = np.flatnonzero(~(eig[:, 0] > 1e-9 * np.abs(eig).max(axis=1)))
    if bad.size:
        k = int(bad[0])
        raise ModelFileError(
            f"{rob.source}: the mass matrix M of robot {rob.name!r} is not positive definite "
            f"on path {dyn.path.name!r} at s = {grid[k]:.4f} (smallest eigenvalue "
            f"{eig[k, 0]:.4g}): a wrong sign or entry in M?"
        )


def _clearly_definite(mats: np.ndarray) -> bool:
    """True when every symmetric matrix of ``mats`` passes :func:`check_model_on_path`'s
    test by a Cholesky factorization of M - eps I, eps = 1e-9 ||M||_inf: it exists only if
    the smallest eigenvalue exceeds eps, which is at least 1e-9 of the largest magnitude
    (||M||_inf bounds it). Six times cheaper than the eigenvalues (a 7-axis arm, 2001
    points); False sends the check to the eigenvalues, which decide and name the place."""
    eps = 1e-9 * np.abs(mats).sum(axis=2).max(axis=1)
    try:
        chol = np.linalg.cholesky(mats - eps[:, None, None] * np.eye(mats.shape[1]))
    except np.linalg.LinAlgError:
        return False
    return bool(np.all(np.isfinite(chol)))
