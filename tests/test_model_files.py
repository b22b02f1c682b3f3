"""Model files: the built-in robots, paths and limits against the thesis, bad files, and the
built-in models found by name from an installed (non-editable) copy of the package."""

from __future__ import annotations

import importlib.util
import os
import re
import shutil
import subprocess
import sys
import zipfile
from importlib import metadata, resources
from pathlib import Path as FsPath

import numpy as np
import pytest

import spctom_casadi
from spctom_casadi import Limits, ModelFileError, PathDynamics, PathError, solvers
from spctom_casadi.model.files import (
    builtin_names,
    limit_set_names,
    load_limits,
    load_path,
    load_robot,
    path_robot,
)

sin, cos = np.sin, np.cos
RNG = np.random.default_rng(99)
Q_RANDOM = RNG.uniform(-np.pi, np.pi, size=(20, 3))


def _elbow_M_G(q):
    """Appendix B.1: (B-3..B-7), (B-19, B-20), M22 = 6.7771 (docs/method.md#elbow-manipulator)."""
    _, q2, q3 = q
    m11 = (
        1.89 * cos(q3)
        + 8.4455
        + 2.4295 * cos(2 * q2)
        + 1.89 * cos(2 * q2 + q3)
        + 0.896 * cos(2 * q2 + 2 * q3)
    )
    m23 = 1.89 * cos(q3) + 1.812
    M = [[m11, 0, 0], [0, 3.78 * cos(q3) + 6.7771, m23], [0, m23, 1.812]]
    G = [0, 66.5118 * cos(q2) + 24.7212 * cos(q2 + q3), 24.7212 * cos(q2 + q3)]
    return np.array(M), np.array(G)


def _scorbot_M_G(q):
    """Appendix B.2: (B-21..B-29), (B-44, B-45)."""
    _, q2, q3 = q
    m11 = (
        0.1575 * cos(2 * q2 + q3)
        + 0.033 * cos(q2)
        + 0.1575 * cos(q3)
        + 0.0478 * cos(2 * q2 + 2 * q3)
        + 0.27725 * cos(2 * q2)
        + 0.0525 * cos(q2 + q3)
        + 0.9499
    )
    m12 = -0.019 * sin(q2 + q3) - 0.012 * sin(q2)
    m13 = -0.019 * sin(q2 + q3)
    m23 = 0.1575 * cos(q3) + 0.1656
    M = [[m11, m12, m13], [m12, 0.315 * cos(q3) + 0.94, m23], [m13, m23, 0.1656]]
    G = [0, -3.2373 * cos(q2) - 5.15 * cos(q2 + q3), -5.15 * cos(q2 + q3)]
    return np.array(M), np.array(G)


@pytest.mark.parametrize("name,printed", [("elbow", _elbow_M_G), ("scorbot", _scorbot_M_G)])
def test_builtin_robot_is_appendix_b(name, printed, robots):
    robot = robots[name]
    for q in Q_RANDOM:
        M, G = printed(q)
        # same expressions, parsed: roundoff only
        np.testing.assert_allclose(np.asarray(robot.M(q)), M, rtol=0, atol=1e-13)
        np.testing.assert_allclose(np.asarray(robot.G(q)).ravel(), G, rtol=0, atol=1e-13)
    assert robot.n == 3 and len(robot.joint_names) == 3


def test_builtin_friction(robots):
    fr = robots["scorbot"].friction  # docs/method.md#scorbot-er-vii: simulation only
    np.testing.assert_array_equal(fr.coulomb, [2.0] * 3)
    np.testing.assert_array_equal(fr.viscous, [0.2] * 3)
    assert robots["elbow"].friction is None


def test_builtin_paths_are_the_thesis_paths(paths):
    s = np.linspace(0, 1, 11)
    th = 5.5 * s + 0.4
    expected = {
        "parabolic": [0.5 + 0 * s, 20 * s**3 - 30 * s**2 + 10 * s, s - 0.5],  # (2.1)
        "circular": [0.85 - 0.65 * cos(th), 0.65 * sin(th), 0.1 + 0 * s],  # (4.2)
        "line": [0.4 + 0 * s, 0.3 * s - 0.1, 0.2 * s + 0.3],  # (4.5)
    }
    for name, xyz in expected.items():
        np.testing.assert_allclose(np.asarray(paths[name].r(s.reshape(1, -1))), xyz, atol=1e-14)
        assert paths[name].branch == "up"
    assert path_robot("line") == "scorbot" and path_robot("circular") == "elbow"


LIMIT_TABLE = {  # docs/method.md#limit-sets (Tables 2.2/4.2 and 4.10; Chapter 5)
    "elbow": (
        [140, 140, 50],
        {"medium": [500, 500, 100], "high": [5000, 2000, 1000], "low": [140, 140, 50]},
    ),
    "scorbot": (
        [10, 10, 10],
        {
            "medium": [100] * 3,
            "high": [1000] * 3,
            "low": [10] * 3,
            "j20": [20] * 3,
            "j50": [50] * 3,
        },
    ),
}


@pytest.mark.parametrize("robot", ["elbow", "scorbot"])
def test_builtin_limits_are_the_thesis_tables(robot):
    torque, sets = LIMIT_TABLE[robot]
    only = load_limits(robot)
    np.testing.assert_array_equal(only.torque_max, torque)
    np.testing.assert_array_equal(only.torque_min, -np.array(torque))
    assert not only.has_jerk
    assert sorted(limit_set_names(robot)) == sorted(sets)
    for name, jerk in sets.items():
        lim = load_limits(robot, name)
        np.testing.assert_array_equal(lim.jerk_max, jerk)
        np.testing.assert_array_equal(lim.jerk_min, -np.array(jerk))
        np.testing.assert_array_equal(lim.torque_max, torque)


def test_builtin_names():
    assert builtin_names("robots") == ["elbow", "scorbot"]
    assert builtin_names("paths") == ["circular", "line", "parabolic"]
    assert builtin_names("limits") == ["elbow", "scorbot"]


# ---------------------------------------------------------------- bad input, written to tmp_path


def _resource_text(kind: str, name: str) -> str:
    """A built-in file's text, to be altered into a bad one."""
    return (resources.files("spctom_casadi.models") / kind / f"{name}.toml").read_text()


def _line_of(text: str, start: str) -> int:
    return next(i for i, line in enumerate(text.splitlines(), 1) if line.startswith(start))


def _write(tmp_path: FsPath, name: str, text: str) -> FsPath:
    f = tmp_path / name
    f.write_text(text)
    return f


def test_path_out_of_reach_names_the_s_range(tmp_path, elbow):
    text = _resource_text("paths", "parabolic").replace('x = "0.5"', 'x = "2.0"')
    f = _write(tmp_path, "far.toml", text)
    with pytest.raises(
        PathError, match=r"out of the robot's reach for s in \[0\.0000, 1\.0000\]"
    ) as err:
        PathDynamics(elbow, load_path(f))
    assert str(f) in str(err.value)


def test_path_partly_out_of_reach_names_the_s_range(tmp_path, elbow):
    text = _resource_text("paths", "circular")
    text = re.sub(r"^x = .*$", 'x = "0.5 + 1.5*s"', text, flags=re.M)
    text = re.sub(r"^y = .*$", 'y = "0"', text, flags=re.M)
    with pytest.raises(PathError) as err:  # |x| > 1.5 for s > 2/3
        PathDynamics(elbow, load_path(_write(tmp_path, "ramp.toml", text)))
    lo, hi = map(float, re.search(r"s in \[([0-9.]+), ([0-9.]+)\]", str(err.value)).groups())
    assert abs(lo - 2 / 3) < 1e-3 and hi == 1.0  # resolution of the 4001-point reach scan


def test_robot_with_unknown_symbol_names_file_and_line(tmp_path):
    text = _resource_text("robots", "elbow")
    text = text.replace('"24.7212*cos(q2 + q3)"]', '"24.7212*cos(q2 + q4)"]')
    f = _write(tmp_path, "bad_symbol.toml", text)
    with pytest.raises(ModelFileError, match="unknown symbol 'q4'") as err:
        load_robot(f)
    assert str(f) in str(err.value)
    assert f"line {_line_of(text, 'G =')}" in str(err.value)


def test_robot_with_expression_syntax_error_names_file_and_line(tmp_path):
    text = _resource_text("robots", "elbow").replace('"1.812"]', '"1.812 +"]')
    f = _write(tmp_path, "bad_expr.toml", text)
    with pytest.raises(ModelFileError, match="syntax error") as err:
        load_robot(f)
    assert str(f) in str(err.value)
    row3 = _line_of(text, '    ["0", "1.89*cos(q3) + 1.812", "1.812 +"]')
    assert f"line {row3}" in str(err.value)


def test_robot_with_toml_syntax_error_names_file_and_line(tmp_path):
    text = _resource_text("robots", "elbow").replace('name = "elbow"', "name = elbow")
    f = _write(tmp_path, "bad_toml.toml", text)
    with pytest.raises(ModelFileError) as err:
        load_robot(f)
    assert str(f) in str(err.value)
    assert f"line {_line_of(text, 'name = elbow')}" in str(err.value)


def test_asymmetric_mass_matrix_is_rejected(tmp_path):
    text = _resource_text("robots", "scorbot").replace(
        '["-0.019*sin(q2 + q3)", "0.1575*cos(q3) + 0.1656", "0.1656"]',
        '["-0.029*sin(q2 + q3)", "0.1575*cos(q3) + 0.1656", "0.1656"]',
    )
    f = _write(tmp_path, "asym.toml", text)
    with pytest.raises(ModelFileError, match=r"M is not symmetric \(M13 != M31\)") as err:
        load_robot(f)
    assert str(f) in str(err.value)


def test_limits_with_min_not_below_max(tmp_path):
    text = _resource_text("limits", "elbow").replace(
        "torque = [140, 140, 50]", "torque = [140, 140, 50]\ntorque_min = [-140, 150, -50]"
    )
    f = _write(tmp_path, "lim.toml", text)
    with pytest.raises(ModelFileError, match="torque limit of joint 2: min 150 >= max 140") as err:
        load_limits(f)
    assert str(f) in str(err.value)
    with pytest.raises(ValueError, match="jerk limits must bracket 0"):
        Limits(-np.ones(3), np.ones(3), np.ones(3), 2 * np.ones(3)).validated()


def test_limits_of_the_wrong_length(tmp_path):
    text = _resource_text("limits", "elbow").replace(
        "medium = [500, 500, 100]", "medium = [500, 500]"
    )
    f = _write(tmp_path, "short.toml", text)
    with pytest.raises(ModelFileError, match="jerk min/max need 3 entries") as err:
        load_limits(f, "medium")
    assert str(f) in str(err.value)
    with pytest.raises(ValueError, match="torque has 2 entries, the robot has 3 joints"):
        Limits.symmetric([10, 10], n=3)
    with pytest.raises(ValueError, match="have 3 joints, the robot has 2"):
        load_limits("scorbot").check_robot(2)


def test_unknown_builtin_names_list_the_builtins():
    with pytest.raises(ModelFileError, match="unknown robot 'puma560'; built-in: elbow, scorbot"):
        load_robot("puma560")
    with pytest.raises(ModelFileError, match="built-in: circular, line, parabolic"):
        load_path("zigzag")
    with pytest.raises(ModelFileError, match="no limit set 'extreme'; sets: medium, high, low"):
        load_limits("elbow", "extreme")
    with pytest.raises(ModelFileError, match="no such robot file"):
        load_robot("does/not/exist.toml")


def test_path_missing_a_coordinate(tmp_path):
    text = re.sub(r"^z = .*$", "", _resource_text("paths", "line"), flags=re.M)
    with pytest.raises(ModelFileError, match="missing 'z'"):
        load_path(_write(tmp_path, "noz.toml", text))


# ------------------------------------------------------- the installed package finds its models


def _can_build_wheel() -> bool:
    """setuptools >= 70.1 builds wheels itself; older ones need the `wheel` package."""
    version = tuple(int(p) for p in metadata.version("setuptools").split(".")[:2])
    return version >= (70, 1) or importlib.util.find_spec("wheel") is not None


def _install_tree(src: FsPath, tmp: FsPath) -> FsPath:
    """The package as an install lays it out: from a real wheel when this environment can
    build one, else from setuptools' build_py (the step of bdist_wheel that collects the
    modules and package data, driven by the same pyproject.toml)."""
    site = tmp / "site"
    if _can_build_wheel():
        subprocess.run(
            [
                sys.executable,
                "-m",
                "pip",
                "wheel",
                "--no-deps",
                "--no-build-isolation",
                "-q",
                "-w",
                str(tmp / "dist"),
                str(src),
            ],
            check=True,
            capture_output=True,
        )
        (wheel,) = (tmp / "dist").glob("spctom_casadi-*.whl")
        zipfile.ZipFile(wheel).extractall(site)
    else:
        subprocess.run(
            [
                sys.executable,
                "-c",
                "from setuptools import setup; setup()",
                "-q",
                "build_py",
                "--build-lib",
                str(site),
            ],
            cwd=src,
            check=True,
            capture_output=True,
        )
    return site


def test_builtin_models_found_from_installed_package(tmp_path):
    checkout = FsPath(spctom_casadi.__file__).resolve().parents[1]
    if not (checkout / "pyproject.toml").is_file():
        pytest.skip("spctom_casadi is not imported from a source checkout")
    src = tmp_path / "src"  # a copy, so that no build/ or egg-info lands in the checkout
    src.mkdir()
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc")
    for item in ("pyproject.toml", "README.md", "spctom_casadi", "models", "studies"):
        if (checkout / item).is_dir():
            shutil.copytree(checkout / item, src / item, ignore=ignore)
        elif (checkout / item).is_file():
            shutil.copy(checkout / item, src / item)
    site = _install_tree(src, tmp_path)
    shipped = {
        p.relative_to(site / "spctom_casadi" / "models").as_posix()
        for p in (site / "spctom_casadi" / "models").rglob("*.toml")
    }
    expected = {
        p.relative_to(checkout / "models").as_posix() for p in (checkout / "models").rglob("*.toml")
    }
    assert shipped == expected and {s.split("/")[0] for s in shipped} == {
        "robots",
        "paths",
        "limits",
    }
    probe = (
        "import spctom_casadi as p; from spctom_casadi.model.files import *; "
        "print(p.__file__); print(load_robot('scorbot').source); "
        "print(load_path('circular').source); print(load_limits('elbow', 'high').name)"
    )
    env = dict(os.environ, PYTHONPATH=str(site))
    out = subprocess.run(
        [sys.executable, "-c", probe],
        cwd=tmp_path,
        env=env,
        check=True,
        capture_output=True,
        text=True,
    ).stdout.split()
    assert all(line.startswith(str(site)) for line in out[:3]), out
    assert out[3] == "high"


@pytest.mark.parametrize("method", ["pctom", "ipopt", "quintic"])
@pytest.mark.parametrize(
    "fields, message",
    [
        ({"torque_min": [140, 140, 50], "torque_max": [-140, -140, -50]}, "min 140 >= max -140"),
        ({"torque_max": [np.nan, 140, 50]}, "torque limits must be finite"),
        ({"torque_max": ["a", 1, 1]}, "torque_max must be numbers"),
        ({"velocity_max": [0.0, 1.0, 1.0]}, "velocity_max needs 3 positive finite entries"),
        ({"tool_speed_max": [1.0, 2.0]}, "tool_speed_max is one number"),
    ],
)
def test_limits_built_directly_are_validated_before_a_solve(method, fields, message):
    """Limits built in Python (no file, so no reader's check) are checked by every solver:
    a swapped or NaN torque range, a zero velocity limit once planned without complaint."""
    dyn = PathDynamics(load_robot("elbow"), load_path("parabolic"))
    given = {"torque_min": [-140, -140, -50], "torque_max": [140, 140, 50]} | fields
    with pytest.raises(ValueError, match=message):
        solvers.solve(method, dyn, Limits(**given))
