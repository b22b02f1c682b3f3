"""Every bad input refused (issue 12): models, paths, limits, URDFs, CLI numbers and output
paths, run through the CLI in-process. Each case asserts the exit status (2), a message that
names the file (and line or s, where there is one) or the option, no traceback, and that no
output is left behind: stale outputs of an earlier run under the same names are removed and
no temporary file remains. Ctrl-C and study-cache faults are in test_interrupts.py and
test_study_cache.py."""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path

import pytest

from spctom_casadi.cli import main
from spctom_casadi.model.files import model_file

ROBOT = model_file("robots", "elbow").read_text()
SCORBOT = model_file("robots", "scorbot").read_text()
LIMITS = model_file("limits", "elbow").read_text()
PATH = model_file("paths", "parabolic").read_text()
URDF = (Path(__file__).parent / "data" / "planar2.urdf").read_text()
ELBOW_LIMITS = str(model_file("limits", "elbow"))

M_ROW3 = '["0", "1.89*cos(q3) + 1.812", "1.812"],'
DH_ROW1 = '[0, 0.1, 0.0, "pi/2"],'
G_LINE = 'G = ["0", "66.5118*cos(q2) + 24.7212*cos(q2 + q3)", "24.7212*cos(q2 + q3)"]'
JOINTS = 'joints = ["waist", "shoulder", "elbow"]'
TORQUE = "torque = [140, 140, 50]"
MEDIUM = "medium = [500, 500, 100]"
LIMITS_SHORT = f"{TORQUE}\n[jerk]\n{MEDIUM}\n"


def edit(text: str, old: str, new: str, count: int = 1) -> str:
    assert old in text, old  # the case edits what it means to edit
    return text.replace(old, new, count)


def block(text: str, start: str, new: str) -> str:
    """Replace a multi-line array that starts with ``start`` (up to its closing ']')."""
    pattern = re.compile(rf"^{re.escape(start)}.*?^\]\n", re.S | re.M)
    assert pattern.search(text), start
    return pattern.sub(new, text, count=1)


@dataclass
class Case:
    id: str
    argv: list[str]
    message: str  # regex the error must match
    names: str  # regex: the file (line, s) or option the message must name
    files: dict[str, str | bytes] = field(default_factory=dict)


def robot_case(id, text, message, names=r"robot\.toml, line \d+", extra=(), path=None):
    argv = ["solve", "--robot", "{tmp}/robot.toml", "--limits-file", ELBOW_LIMITS, *extra]
    files = {"robot.toml": text} | ({} if path is None else {"path.toml": path})
    argv += [] if path is None else ["--path", "{tmp}/path.toml"]
    return Case(f"robot-{id}", argv, message, names, files)


def path_case(id, text, message, names=r"path\.toml, line \d+"):
    argv = ["solve", "--path", "{tmp}/path.toml"]
    return Case(f"path-{id}", argv, message, names, {"path.toml": text})


def limits_case(id, text, message, names=r"limits\.toml, line \d+", extra=()):
    argv = ["solve", "--limits-file", "{tmp}/limits.toml", *extra]
    return Case(f"limits-{id}", argv, message, names, {"limits.toml": text})


def urdf_case(id, text, message, names=r"arm\.urdf"):
    argv = ["coefficients", "--robot", "{tmp}/arm.urdf", "--points", "3"]
    return Case(f"urdf-{id}", argv, message, names, {"arm.urdf": text})


def option_case(id, argv, option):
    return Case(id, argv, rf"argument {re.escape(option)}", re.escape(option))


NOT_PD = r"not positive definite on path 'parabolic' at s = \d\.\d{4}"
ROBOT_CASES = [
    robot_case("joints-int", edit(ROBOT, JOINTS, "joints = 3"), "joints must be a list of names"),
    robot_case("joints-empty", edit(ROBOT, JOINTS, "joints = []"), "must be a list of names"),
    robot_case("joints-numbers", edit(ROBOT, JOINTS, "joints = [1, 2, 3]"), "list of names"),
    robot_case(
        "joints-repeated", edit(ROBOT, JOINTS, 'joints = ["a", "a", "b"]'), "repeats a name"
    ),
    robot_case(
        "joints-two-for-3x3-M", edit(ROBOT, JOINTS, 'joints = ["a", "b"]'), "M needs 2 entries"
    ),
    robot_case("M-row-short", edit(ROBOT, M_ROW3, '["0", "1.812"],'), "M row 3 needs 3 entries"),
    robot_case("M-two-rows", edit(ROBOT, M_ROW3, ""), "M needs 3 entries, got 2"),
    robot_case("M-string", block(ROBOT, "M = [", 'M = "abc"\n'), "M needs 3 entries"),
    robot_case("M-table", block(ROBOT, "M = [", "M = {a = 1}\n"), "M needs 3 entries"),
    robot_case(
        "M-entry-true",
        edit(ROBOT, M_ROW3, '["0", "1.89*cos(q3) + 1.812", true],'),
        "expected a number or expression, got True",
        r"robot\.toml",
    ),
    robot_case(
        "M-asymmetric",
        edit(ROBOT, M_ROW3, '["0", "1.89*cos(q3) + 1.9", "1.812"],'),
        r"M is not symmetric \(M23 != M32\)",
        r"robot\.toml",
    ),
    robot_case(
        "M-not-positive-definite",
        edit(ROBOT, M_ROW3, '["0", "1.89*cos(q3) + 1.812", "-1.812"],'),
        NOT_PD,
        r"robot\.toml.*s = ",
    ),
    robot_case(
        "M-singular",
        edit(ROBOT, M_ROW3, '["0", "1.89*cos(q3) + 1.812", "0"],'),
        NOT_PD,
        r"robot\.toml.*s = ",
    ),
    robot_case(
        "M-zero-matrix",
        block(ROBOT, "M = [", 'M = [["0", "0", "0"], ["0", "0", "0"], ["0", "0", "0"]]\n'),
        NOT_PD,
        r"robot\.toml.*s = ",
    ),
    robot_case(
        "M-undefined-on-path",  # log of q3 < 0 (elbow up): NaN all along the path
        edit(ROBOT, M_ROW3, '["0", "1.89*cos(q3) + 1.812", "1.812 + log(q3)"],'),
        r"is not a number at s = ",
        r"robot\.toml.*s = ",
    ),
    robot_case(
        "M-unknown-symbol",
        edit(ROBOT, M_ROW3, '["0", "1.89*cos(q3) + 1.812", "1.812*q4"],'),
        "unknown symbol 'q4'",
    ),
    robot_case(
        "M-syntax-error",
        edit(ROBOT, M_ROW3, '["0", "1.89*cos(q3) + 1.812", "1.812 +"],'),
        "expected|syntax",
    ),
    robot_case(
        "M-implicit-product",
        edit(ROBOT, M_ROW3, '["0", "1.89*cos(q3) + 1.812", "2q3"],'),
        "implicit|expected|syntax",
    ),
    robot_case(
        "M-unknown-function",
        edit(ROBOT, M_ROW3, '["0", "1.89*cos(q3) + 1.812", "foo(q3)"],'),
        "unknown|function",
    ),
    robot_case(
        "M-eval-attempt",
        edit(ROBOT, M_ROW3, '["0", "1.89*cos(q3) + 1.812", "__import__(\'os\')"],'),
        "unknown|function|symbol|syntax|unexpected",
    ),
    robot_case("G-short", edit(ROBOT, G_LINE, 'G = ["0", "0"]'), "G needs 3 entries, got 2"),
    robot_case("G-number", edit(ROBOT, G_LINE, "G = 0"), "G needs 3 entries"),
    robot_case(
        "G-undefined",
        edit(ROBOT, G_LINE, 'G = ["0", "0", "sqrt(-1)"]'),
        r"Cg\(s\) .* is not a number at s = ",
        r"robot\.toml.*s = ",
    ),
    robot_case("dh-row-of-3", edit(ROBOT, DH_ROW1, "[0, 0.1, 0.0],"), "dh row 1 needs 4 entries"),
    robot_case("dh-row-of-5", edit(ROBOT, DH_ROW1, "[0, 0.1, 0.0, 0, 1],"), "needs 4 entries"),
    robot_case("dh-entry-abc", edit(ROBOT, DH_ROW1, '[0, 0.1, 0.0, "abc"],'), "unknown symbol"),
    robot_case(
        "dh-entry-true",
        edit(ROBOT, DH_ROW1, "[0, 0.1, 0.0, true],"),
        "expected a number or expression",
        r"robot\.toml",
    ),
    robot_case("dh-entry-joint", edit(ROBOT, DH_ROW1, '[0, 0.1, 0.0, "q1"],'), "unknown symbol"),
    robot_case("dh-number", block(ROBOT, "dh = [", "dh = 5\n"), "dh must be a list of rows"),
    robot_case(
        "no-dynamics",
        edit(ROBOT, "[dynamics]", "[dynamix]"),
        "missing key 'dynamics.M'",
        r"robot\.toml",
    ),
    robot_case("no-name", edit(ROBOT, 'name = "elbow"', ""), "missing key 'name'", r"robot\.toml"),
    robot_case("empty-file", "", "missing key 'joints'|this is|must be a list", r"robot\.toml"),
    robot_case("binary-file", b"\x89PNG\r\n\x1a\n\xff\xfe\x00", "not a text", r"robot\.toml"),
    robot_case(
        "toml-syntax", edit(ROBOT, "[kinematics]", "[kinematics"), r"line \d+", r"robot\.toml"
    ),
    robot_case("limits-file-as-robot", LIMITS, "this is a limits file", r"robot\.toml"),
    robot_case("path-file-as-robot", PATH, "this is a path file", r"robot\.toml"),
    robot_case(
        "friction-without-viscous",
        ROBOT + "\n[friction]\ncoulomb = [1, 1, 1]\n",
        r"\[friction\] needs coulomb and viscous",
        r"robot\.toml",
    ),
    robot_case(
        "friction-wrong-length",
        ROBOT + "\n[friction]\ncoulomb = [1, 1]\nviscous = [0.1, 0.1, 0.1]\n",
        "coulomb has 2 entries, the robot has 3 joints",
    ),
    robot_case(
        "friction-negative",
        ROBOT + "\n[friction]\ncoulomb = [1, 1, 1]\nviscous = [0.1, -0.1, 0.1]\n",
        "viscous must be >= 0",
    ),
    robot_case(
        "friction-abc",
        ROBOT + '\n[friction]\ncoulomb = [1, "abc", 1]\nviscous = [0.1, 0.1, 0.1]\n',
        "coulomb entry 'abc' is not a number",
    ),
    robot_case(
        "friction-nan",
        ROBOT + "\n[friction]\ncoulomb = [1, nan, 1]\nviscous = [0.1, 0.1, 0.1]\n",
        "coulomb must be finite",
    ),
    robot_case(
        "friction-number",
        edit(ROBOT, JOINTS, JOINTS + "\nfriction = 3"),
        r"\[friction\] needs coulomb and viscous",
        r"robot\.toml",
    ),
    robot_case(
        "friction-extra-key",
        ROBOT + "\n[friction]\ncoulomb = [1, 1, 1]\nviscous = [0.1, 0.1, 0.1]\nstatic = 1\n",
        r"\[friction\] needs coulomb and viscous",
        r"robot\.toml",
    ),
    robot_case(
        "default-branch-unknown",
        edit(ROBOT, 'default_branch = "up"', 'default_branch = "sideways"'),
        "unknown IK branch 'sideways'",
        r"path\.toml",  # the path it was asked to follow (which names no branch)
        path=edit(PATH, 'branch = "up"', ""),
    ),
]

PATH_CASES = [
    path_case(
        "log-s",
        edit(PATH, 'y = "20*s^3 - 30*s^2 + 10*s"', 'y = "0.3 + 0.01*log(s)"'),
        r"y\(s\) is not a finite number at s = 0\.0000",
    ),
    path_case(
        "sqrt-negative",
        edit(PATH, 'z = "s - 0.5"', 'z = "sqrt(s - 0.5)"'),
        r"z\(s\) is not a finite number at s = 0\.0000",
    ),
    path_case(
        "pole-at-half",
        edit(PATH, 'x = "0.5"', 'x = "0.5 + 0.01/(s - 0.5)"'),
        r"x\(s\) is not a finite number at s = 0\.5000",
    ),
    path_case(
        "negative-power",
        edit(PATH, 'x = "0.5"', 'x = "0.5 + s^-1"'),
        r"x\(s\) is not a finite number at s = 0\.0000",
    ),
    path_case(
        "x-true",
        edit(PATH, 'x = "0.5"', "x = true"),
        "expected a number or expression, got True",
        r"path\.toml",
    ),
    path_case("missing-z", edit(PATH, 'z = "s - 0.5"', ""), "missing 'z'", r"path\.toml"),
    path_case(
        "missing-y-and-z",
        edit(edit(PATH, 'z = "s - 0.5"', ""), 'y = "20*s^3 - 30*s^2 + 10*s"', ""),
        "missing 'y'",
        r"path\.toml",
    ),
    path_case(
        "position-number",
        'name = "p"\nrobot = "elbow"\nposition = 3\n',
        r"\[position\] must be a table",
    ),
    path_case("x-abc", edit(PATH, 'x = "0.5"', 'x = "abc"'), "unknown symbol 'abc'"),
    path_case("x-empty", edit(PATH, 'x = "0.5"', 'x = ""'), "expected|empty|syntax", r"path\.toml"),
    path_case(
        "out-of-reach",
        edit(PATH, 'x = "0.5"', 'x = "5"'),
        "out of the robot's reach for s in",
        r"path\.toml.*s in \[",
    ),
    path_case(
        "exp-blows-up",
        edit(PATH, 'x = "0.5"', 'x = "0.5 + exp(100*s)"'),
        "out of the robot's reach",
        r"path\.toml.*s in \[",
    ),
    path_case(
        "through-base-axis",  # q1 flips by pi where the line crosses the base axis
        edit(
            edit(PATH, 'x = "0.5"', 'x = "0"'), 'y = "20*s^3 - 30*s^2 + 10*s"', 'y = "0.6*s - 0.3"'
        ),
        r"blow up \(or q jumps\) near s = 0\.5",
        r"path\.toml.*s = ",
    ),
    path_case("binary-file", b"\x00\xff\xfe\x01", "not a text", r"path\.toml"),
    path_case("toml-syntax", edit(PATH, "[position]", "[position"), r"line \d+", r"path\.toml"),
    path_case("robot-file-as-path", ROBOT, "this is a robot file", r"path\.toml"),
    path_case("limits-file-as-path", LIMITS, "this is a limits file", r"path\.toml"),
    path_case(
        "unknown-robot",
        edit(PATH, 'robot = "elbow"', 'robot = "puma560"'),
        "unknown robot 'puma560'",
    ),
    path_case("robot-number", edit(PATH, 'robot = "elbow"', "robot = 3"), "robot must be a name"),
    path_case(
        "unknown-branch",
        edit(PATH, 'branch = "up"', 'branch = "sideways"'),
        "unknown IK branch 'sideways'",
        r"path\.toml",
    ),
    Case("unknown-builtin-path", ["solve", "--path", "zigzag"], "unknown path 'zigzag'", "zigzag"),
    Case(
        "missing-path-file", ["solve", "--path", "{tmp}/no.toml"], "no such path file", r"no\.toml"
    ),
    Case(
        "branch-option-unknown",
        ["solve", "--branch", "sideways"],
        "unknown IK branch 'sideways'",
        r"parabolic\.toml",
    ),
]

LIMITS_CASES = [
    limits_case(
        "torque-nan", edit(LIMITS, TORQUE, "torque = [140, nan, 50]"), "torque must be finite"
    ),
    limits_case(
        "torque-inf", edit(LIMITS, TORQUE, "torque = [140, inf, 50]"), "torque must be finite"
    ),
    limits_case(
        "torque-1e400", edit(LIMITS, TORQUE, "torque = [140, 1e400, 50]"), "torque must be finite"
    ),
    limits_case(
        "torque-abc",
        edit(LIMITS, TORQUE, 'torque = ["abc", 140, 50]'),
        "torque entry 'abc' is not a number",
    ),
    limits_case(
        "torque-int", edit(LIMITS, TORQUE, "torque = 140"), "torque must be a list of numbers"
    ),
    limits_case(
        "torque-table", edit(LIMITS, TORQUE, "torque = {a = 1, b = 2}"), "must be a list of numbers"
    ),
    limits_case("torque-empty", edit(LIMITS, TORQUE, "torque = []"), "must be a list of numbers"),
    limits_case(
        "torque-true",
        edit(LIMITS, TORQUE, "torque = [true, 140, 50]"),
        "entry True is not a number",
    ),
    limits_case(
        "torque-two-entries",
        "torque = [140, 140]\n[jerk]\nmedium = [500, 500]\n",
        "have 2 joints, the robot has 3",
        r"limits\.toml",
    ),
    limits_case(
        "torque-min-above-max",
        edit(LIMITS, TORQUE, TORQUE + "\ntorque_min = [-140, 150, -50]"),
        "torque limit of joint 2: min 150 >= max 140",
        r"limits\.toml",
    ),
    limits_case(
        "torque-negative",
        edit(LIMITS, TORQUE, "torque = [-140, 140, 50]"),
        "torque limit of joint 1: min 140 >= max -140",
        r"limits\.toml",
    ),
    limits_case(
        "torque-min-nan",
        edit(LIMITS, TORQUE, TORQUE + "\ntorque_min = [-140, nan, -50]"),
        "torque_min must be finite",
    ),
    limits_case(
        "jerk-nan",
        edit(LIMITS, MEDIUM, "medium = [500, nan, 100]"),
        'medium must be finite.*"none"',
    ),
    limits_case(
        "jerk-inf", edit(LIMITS, MEDIUM, "medium = [500, inf, 100]"), "medium must be finite"
    ),
    limits_case(
        "jerk-inf-quintic",
        edit(LIMITS, MEDIUM, "medium = [500, inf, 100]"),
        "medium must be finite",
        extra=("--method", "quintic"),
    ),
    limits_case(
        "jerk-abc",
        edit(LIMITS, MEDIUM, 'medium = [500, "abc", 100]'),
        "entry 'abc' is not a number",
    ),
    limits_case(
        "jerk-array-not-table",
        f"{TORQUE}\njerk = [500, 500, 100]\n",
        "jerk must be a table of named sets",
    ),
    limits_case(
        "jerk-wrong-length",
        edit(LIMITS, MEDIUM, "medium = [500, 500]"),
        "jerk min/max need 3 entries",
        r"limits\.toml",
    ),
    limits_case(
        "jerk-zero",
        edit(LIMITS, MEDIUM, "medium = [0, 500, 100]"),
        "jerk limit of joint 1: min -?0 >= max 0",
        r"limits\.toml",
    ),
    limits_case(
        "jerk-min-not-table",
        f"{TORQUE}\njerk_min = 5\n[jerk]\n{MEDIUM}\n",
        "jerk_min must be a table",
    ),
    limits_case(
        "jerk-min-positive",
        LIMITS_SHORT + "[jerk_min]\nmedium = [10, 10, 10]\n",
        "jerk limits must bracket 0",
        r"limits\.toml",
    ),
    limits_case(
        "jerk-min-nan",
        LIMITS_SHORT + "[jerk_min]\nmedium = [-500, nan, -100]\n",
        "medium must be finite",
    ),
    limits_case(
        "velocity-nan",
        edit(LIMITS, TORQUE, TORQUE + "\nvelocity = [1, nan, 1]"),
        'velocity must be finite.*velocity = "none"',
    ),
    limits_case(
        "velocity-negative",
        edit(LIMITS, TORQUE, TORQUE + "\nvelocity = [1, -1, 1]"),
        "velocity_max needs 3 positive finite entries",
        r"limits\.toml",
    ),
    limits_case(
        "velocity-wrong-length",
        edit(LIMITS, TORQUE, TORQUE + "\nvelocity = [1, 1]"),
        "velocity_max needs 3 positive finite entries",
        r"limits\.toml",
    ),
    limits_case(
        "acceleration-word",
        edit(LIMITS, TORQUE, TORQUE + '\nacceleration = "fast"'),
        "acceleration must be a list of numbers",
    ),
    limits_case(
        "joint-jerk-inf",
        edit(LIMITS, TORQUE, TORQUE + "\njoint_jerk = [inf, inf, inf]"),
        "joint_jerk must be finite",
    ),
    limits_case(
        "unknown-set",
        LIMITS,
        "no limit set 'extreme'; sets: medium, high, low",
        r"limits\.toml",
        extra=("--limits", "extreme"),
    ),
    limits_case("missing-torque", f"[jerk]\n{MEDIUM}\n", "missing key 'torque'", r"limits\.toml"),
    limits_case("binary-file", b"\xff\xd8\xff\xe0\x00", "not a text", r"limits\.toml"),
    limits_case("toml-syntax", edit(LIMITS, "\n[jerk]", "\n[jerk"), r"line \d+", r"limits\.toml"),
    limits_case("robot-file-as-limits", ROBOT, "this is a robot file", r"limits\.toml"),
    limits_case("path-file-as-limits", PATH, "this is a path file", r"limits\.toml"),
    Case(
        "robot-file-without-limits-file",
        ["solve", "--robot", "{tmp}/robot.toml"],
        "a robot file holds no limits; give them with --limits-file",
        r"robot\.toml",
        {"robot.toml": ROBOT},
    ),
    Case(
        "missing-limits-file",
        ["solve", "--limits-file", "{tmp}/no.toml"],
        "no such limits file",
        r"no\.toml",
    ),
    Case(
        "scorbot-limits-on-elbow-file-joints",
        ["solve", "--robot", "{tmp}/robot.toml", "--limits-file", "{tmp}/limits.toml"],
        "have 2 joints, the robot has 3",
        r"limits\.toml",
        {"robot.toml": SCORBOT, "limits.toml": "torque = [1, 1]\n[jerk]\nmedium = [5, 5]\n"},
    ),
]

SOLVE = ["solve", "--method", "pctom"]
OPTION_CASES = [
    option_case(f"{opt}-{value}", [*cmd, opt, value], opt)
    for cmd, opt, values in (
        (SOLVE, "--grid", ("0", "-5", "10000000", "abc", "1.5", "nan")),
        (SOLVE, "--rate", ("0", "-1", "1e-9", "inf", "nan", "1e9", "abc")),
        (["solve"], "--intervals", ("0", "-1", "10000000", "2.5")),
        (["solve"], "--refine", ("0", "-1", "nan", "inf", "2")),
        (["coefficients"], "--points", ("0", "10000000")),
        (["solve"], "--method", ("newton",)),
        (["solve"], "--guess", ("zero",)),
        (["simulate"], "--feedforward", ("full",)),
    )
    for value in values
]

# retime's numbers go through the same bounded types (the options are refused before the
# waypoints file is read, so it need not exist)
RETIME = ["retime", "waypoints.csv", "--acceleration", "5"]
OPTION_CASES += [
    option_case(f"retime{opt}-{value}", [*RETIME, opt, value], opt)
    for opt, values in (
        ("--rate", ("0", "inf", "nan", "1e9")),
        ("--intervals", ("0", "10000000")),
        ("--duration", ("0", "-1", "nan", "inf")),
        ("--velocity", ("2,x", "fast")),  # once numpy's "could not convert string to float"
        ("--acceleration", ("5,,5",)),
        ("--position-max", ("high",)),
    )
    for value in values
]
W2 = {"w.csv": "0,0\n1,0.5\n"}  # two joints
RETIME_VALUE_CASES = [
    Case(
        f"retime-{what}-{id}",
        ["retime", "{tmp}/w.csv", "--acceleration", "5", f"--{what}", value],
        message,
        what,  # the limit by name: the kinematic robot's acceleration rows are its "torque"
        W2,
    )
    for what, value, id, message in (
        ("acceleration", "5,5,5", "count", "3 values: give one for every joint or one per joint"),
        ("velocity", "0", "zero", "positive and finite"),
        ("jerk", "inf", "infinite", "positive and finite"),
        ("acceleration", "nan", "nan", "positive and finite"),
    )
]
RETIME_POSITION_CASES = [
    Case(
        f"retime-position-{id}",
        ["retime", "{tmp}/w.csv", "--acceleration", "5", *extra],
        message,
        names,
        W2,
    )
    for id, extra, message, names in (
        ("min-only", ["--position-min=-1"], "both --position-min and --position-max", "position"),
        ("swapped", ["--position-min", "1", "--position-max=-1"], "lower < upper", r"w\.csv"),
        ("count", ["--position-min=-1,-1,-1", "--position-max", "1"], "one per joint", r"w\.csv"),
        (
            "waypoint-outside",
            ["--position-min=-1", "--position-max", "0.9"],
            "waypoint 1",
            r"w\.csv",
        ),
    )
]
OPTION_CASES += RETIME_VALUE_CASES + RETIME_POSITION_CASES

PROC = "/proc/spctom-no-such-folder"  # not creatable, even by root
OUTPUT_CASES = [
    Case(
        "json-below-a-file",
        [*SOLVE, "--json", "{tmp}/afile/plan.json"],
        "afile is a file, not a folder",
        r"afile",
        {"afile": "x"},
    ),
    Case(
        "csv-below-a-file",
        [*SOLVE, "--csv", "{tmp}/afile/deeper/plan.csv"],
        "is a file, not a folder",
        r"afile",
        {"afile": "x"},
    ),
    Case(
        "plot-below-a-file",
        [*SOLVE, "--plot", "{tmp}/afile/plan.png"],
        "is a file, not a folder",
        r"afile",
        {"afile": "x"},
    ),
    Case(
        "json-is-a-folder",
        [*SOLVE, "--json", "{tmp}/adir"],
        "is a folder, not a file",
        r"adir",
        {"adir/keep": "x"},
    ),
    Case("json-unwritable", [*SOLVE, "--json", f"{PROC}/plan.json"], "cannot write in", PROC),
    # two outputs in one file; a figure suffix we would not write in its format
    Case(
        "json-and-csv-one-file",
        [*SOLVE, "--json", "{tmp}/plan.out", "--csv", "{tmp}/plan.out"],
        "--json and --csv name the same file",
        r"plan\.out",
    ),
    Case(
        "retime-json-and-plot-one-file",
        [
            "retime",
            "{tmp}/w.csv",
            "--acceleration",
            "5",
            "--json",
            "{tmp}/a.png",
            "--plot",
            "{tmp}/a.png",
        ],
        "--json and --plot name the same file",
        r"a\.png",
        {"w.csv": "0,0\n1,0.5\n"},
    ),
    Case("plot-jpg", [*SOLVE, "--plot", "{tmp}/plan.jpg"], "a figure file ends in", r"--plot"),
    # sizes have bounds, printed in the message
    Case(
        "retime-too-many-waypoints",
        ["retime", "{tmp}/w.csv", "--acceleration", "5"],
        "at most 1000 waypoints, got 1001",
        r"w\.csv",
        {"w.csv": "".join(f"{0.001 * i},0\n" for i in range(1001))},
    ),
    Case("plot-no-suffix", [*SOLVE, "--plot", "{tmp}/plan"], "not '\\(none\\)'", r"--plot"),
    Case("csv-unwritable", [*SOLVE, "--csv", f"{PROC}/plan.csv"], "cannot write in", PROC),
    Case(
        "study-out-a-file",
        ["study", "limit_curves", "--out", "{tmp}/afile"],
        "study --out .*afile is a file, not a folder",
        r"afile",
        {"afile": "x"},
    ),
    Case(
        "study-out-below-a-file",
        ["study", "limit_curves", "--out", "{tmp}/afile/results"],
        "is a file, not a folder",
        r"afile",
        {"afile": "x"},
    ),
    Case("study-out-unwritable", ["study", "limit_curves", "--out", PROC], "cannot write", PROC),
    Case(
        "coefficients-csv-below-a-file",
        ["coefficients", "--csv", "{tmp}/afile/c.csv"],
        "is a file, not a folder",
        r"afile",
        {"afile": "x"},
    ),
    Case(
        "simulate-json-below-a-file",
        ["simulate", "--method", "pctom", "--json", "{tmp}/afile/t.json"],
        "is a file, not a folder",
        r"afile",
        {"afile": "x"},
    ),
]

JOINT_J2 = '<joint name="j2" type="continuous">'
ORIGIN_J1 = '<origin xyz="0 0 0.1" rpy="0 0 0"/>'
URDF_CASES = [
    urdf_case("malformed-xml", URDF[:300], r"arm\.urdf: .*line \d+"),
    urdf_case(
        "root-not-robot",
        URDF.replace("<robot", "<rob").replace("</robot>", "</rob>"),
        "not <robot>",
    ),
    urdf_case(
        "unknown-joint-type",
        edit(URDF, JOINT_J2, '<joint name="j2" type="slider">'),
        "unknown joint type 'slider'",
    ),
    urdf_case(
        "joint-without-parent", edit(URDF, '<parent link="world"/>', ""), "needs <parent link"
    ),
    urdf_case(
        "origin-two-numbers",
        edit(URDF, ORIGIN_J1, '<origin xyz="0 0" rpy="0 0 0"/>'),
        "expected 3 finite numbers",
    ),
    urdf_case(
        "origin-words",
        edit(URDF, ORIGIN_J1, '<origin xyz="a b c" rpy="0 0 0"/>'),
        "expected 3 finite numbers",
    ),
    urdf_case(
        "origin-nan",
        edit(URDF, ORIGIN_J1, '<origin xyz="nan 0 0" rpy="0 0 0"/>'),
        "expected 3 finite numbers",
    ),
    urdf_case(
        "negative-mass", edit(URDF, '<mass value="2.0"/>', '<mass value="-2.0"/>'), "negative mass"
    ),
    urdf_case(
        "mass-word",
        edit(URDF, '<mass value="2.0"/>', '<mass value="heavy"/>'),
        "expected 1 finite number",
    ),
    urdf_case("zero-axis", edit(URDF, '<axis xyz="0 0 1"/>', '<axis xyz="0 0 0"/>'), "zero axis"),
    urdf_case("mimic-on-chain", edit(URDF, JOINT_J2, JOINT_J2 + '<mimic joint="j1"/>'), "mimic"),
    urdf_case(
        "branching-tree",
        edit(
            URDF,
            '<link name="tool_link"/>',
            '<link name="tool_link"/><joint name="j3" type="revolute"><parent link="world"/>'
            '<child link="side"/><axis xyz="0 0 1"/></joint><link name="side"/>',
        ),
        "branches",
    ),
    urdf_case(
        "massless-chain",
        re.sub(r"<inertial>.*?</inertial>", "", URDF, flags=re.S),
        "singular|massless|positive definite",
    ),
    urdf_case("binary-file", b"\x00\x01\x02\xff", r"arm\.urdf"),
    # a rigid body's principal moments: >= 0, and each at most the sum of the other two
    urdf_case(
        "negative-principal-inertia",
        edit(URDF, 'ixx="0.01" ixy="0"', 'ixx="-1" ixy="0"'),
        "not physical: a principal moment is negative",
        names=r"arm\.urdf: link 'link1'",
    ),
    # one joint without a velocity limit must not drop the others' (the plan is refused)
    Case(
        "urdf-one-joint-velocity-zero",
        ["solve", "--robot", "{tmp}/arm.urdf", "--method", "pctom", "--path", "{tmp}/p.toml"],
        "no positive velocity limit",
        r"arm\.urdf: joint 'j2'",
        {
            "arm.urdf": edit(
                URDF, '<limit effort="25" velocity="3"/>', '<limit effort="25" velocity="0"/>'
            ),
            "p.toml": 'name = "p"\n[joints]\nwaypoints = [[0.1, 0.2], [0.5, -0.3]]\n',
        },
    ),
    # a joint path file's errors along s name the file (not <python>), and say how to keep
    # a waypoint spline inside the limits
    Case(
        "urdf-waypoints-leave-the-position-limits",
        ["solve", "--robot", "{tmp}/arm.urdf", "--method", "pctom", "--path", "{tmp}/p.toml"],
        "leaves its position limits.*within_limits = true",
        r"p\.toml: path 'p'",
        {
            "arm.urdf": URDF,
            "p.toml": 'name = "p"\n[joints]\nwaypoints = [[0.1, 0.2], [3.5, -0.3]]\n',
        },
    ),
    # a limit given is a limit kept: the PCTOM has no jerk rows
    Case(
        "retime-jerk-with-pctom",
        ["retime", "{tmp}/w.csv", "--acceleration", "5", "--jerk", "50", "--method", "pctom"],
        "keeps no jerk limit",
        r"--jerk",
        {"w.csv": "0,0\n1,0.5\n"},
    ),
    Case(
        "missing-urdf",
        ["coefficients", "--robot", "{tmp}/no.urdf"],
        "no such URDF file",
        r"no\.urdf",
    ),
]

BINARY = bytes(range(240, 256)) * 8  # not UTF-8 from its first byte: a file given by mistake
# files that are no text: once a bare "'utf-8' codec can't decode byte" naming no file
TEXT_FILE_CASES = [
    Case(
        f"binary-{name.replace('.', '-')}",
        [*argv, f"{{tmp}}/{name}", *rest],
        "not a text \\(UTF-8\\)",
        re.escape(name),
        {name: BINARY},
    )
    for name, argv, rest in (
        ("jobs.toml", ["batch"], ["--out", "{tmp}/out/batch"]),
        ("jobs.csv", ["batch"], ["--out", "{tmp}/out/batch"]),
        ("waypoints.csv", ["retime"], ["--acceleration", "5"]),
    )
] + [
    Case(
        "retime-waypoints-is-a-folder",
        ["retime", "{tmp}/folder", "--acceleration", "5"],
        "cannot be read",
        "folder",
        {"folder/x": "0,0\n"},
    )
]

CASES = ROBOT_CASES + PATH_CASES + LIMITS_CASES + OPTION_CASES + OUTPUT_CASES + URDF_CASES
CASES += TEXT_FILE_CASES
OUTPUT_OPTIONS = {
    "solve": ("json", "csv", "plot"),
    "simulate": ("json", "plot"),
    "coefficients": ("csv",),
}


def test_at_least_100_cases():
    assert len(CASES) >= 100 and len({c.id for c in CASES}) == len(CASES)


def _stale_outputs(case: Case, out: Path) -> list[str]:
    """Files an earlier run left under the output names this run is given."""
    extra = []
    for kind in OUTPUT_OPTIONS.get(case.argv[0], ()):
        if f"--{kind}" not in case.argv:
            target = out / f"plan.{'png' if kind == 'plot' else kind}"
            target.write_text("an earlier run's output")
            extra += [f"--{kind}", str(target)]
    return extra


@pytest.mark.parametrize("case", CASES, ids=lambda c: c.id)
def test_bad_input_is_refused(case: Case, tmp_path, capsys):
    for name, content in case.files.items():
        f = tmp_path / name
        f.parent.mkdir(parents=True, exist_ok=True)
        f.write_bytes(content if isinstance(content, bytes) else content.encode())
    out = tmp_path / "out"
    out.mkdir()
    argv = [a.replace("{tmp}", str(tmp_path)) for a in case.argv] + _stale_outputs(case, out)
    try:
        code = main(argv)
    except SystemExit as stop:  # argparse refuses an option with exit 2
        code = stop.code
    err = capsys.readouterr().err
    assert code == 2, err
    assert "Traceback" not in err
    assert re.search(case.message, err), err
    assert re.search(case.names, err), err
    assert list(out.iterdir()) == [], "a failed run left output behind"
    assert not list(tmp_path.rglob("*.tmp")) and not list(tmp_path.rglob("*.probe"))


def test_explicit_none_is_no_limit(tmp_path, capsys):
    """The "none" that the messages offer is accepted: no joint velocity limit, a torque-only
    set (a good input, the counterpart of the finite-limit cases)."""
    f = tmp_path / "limits.toml"
    f.write_text(f'{TORQUE}\nvelocity = "none"\n[jerk]\n{MEDIUM}\ntorque_only = "none"\n')
    js = tmp_path / "plan.json"
    argv = ["solve", "--method", "pctom", "--grid", "100", "--limits-file", str(f)]
    assert main([*argv, "--limits", "torque_only", "--json", str(js)]) == 0
    assert js.exists() and "worst jerk ratio n/a" in capsys.readouterr().out
