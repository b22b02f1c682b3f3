"""Tests for the whitelisted expression parser in spctom_casadi.model.expressions."""

import importlib.util
import math
import sys
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

if importlib.util.find_spec("spctom_casadi") is None:  # running from a source checkout
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from spctom_casadi.model.expressions import (  # noqa: E402
    ExpressionError,
    parse_expression,
    parse_vector,
)

SOURCE = "models/robots/elbow.toml"
RNG = np.random.default_rng(1234)


@pytest.fixture
def q():
    return ca.SX.sym("q", 3)


@pytest.fixture
def symbols(q):
    return {f"q{i + 1}": q[i] for i in range(3)}


def evaluate(expr, q, values) -> float:
    """Evaluate an SX/MX expression of the vector ``q`` at ``values``."""
    return float(ca.Function("f", [q], [expr])(values))


def constant(expr) -> float:
    return float(ca.evalf(expr))


FORMULAS = [
    (
        "1.89*cos(q3) + 8.4455 + 2.4295*cos(2*q2)",
        lambda q1, q2, q3: 1.89 * np.cos(q3) + 8.4455 + 2.4295 * np.cos(2 * q2),
    ),
    ("-q1^2 + 3*q2**2 - q3/2", lambda q1, q2, q3: -(q1**2) + 3 * q2**2 - q3 / 2),
    (
        "sin(q1)*cos(q2) - tan(q3/4) + exp(-q1) * sqrt(q2^2 + 1)",
        lambda q1, q2, q3: (
            np.sin(q1) * np.cos(q2) - np.tan(q3 / 4) + np.exp(-q1) * np.sqrt(q2**2 + 1)
        ),
    ),
    (
        "atan2(q2, q1) + atan(q3) + asin(q1/10) + acos(q2/10)",
        lambda q1, q2, q3: (
            np.arctan2(q2, q1) + np.arctan(q3) + np.arcsin(q1 / 10) + np.arccos(q2 / 10)
        ),
    ),
    (
        "log(abs(q1) + 1) * pi - 1e-3*q3 + .5*q2 + 2.5E+1",
        lambda q1, q2, q3: np.log(abs(q1) + 1) * np.pi - 1e-3 * q3 + 0.5 * q2 + 25.0,
    ),
    (
        "((q1 + q2) * (q1 - q2)) / (1 + q3^2)^(1/2)",
        lambda q1, q2, q3: (q1 + q2) * (q1 - q2) / np.sqrt(1 + q3**2),
    ),
]


@pytest.mark.parametrize(("text", "reference"), FORMULAS)
def test_numeric_evaluation_matches_numpy(q, symbols, text, reference):
    expr = parse_expression(text, symbols)
    assert isinstance(expr, ca.SX)
    for values in RNG.uniform(-3.0, 3.0, size=(20, 3)):
        assert evaluate(expr, q, values) == pytest.approx(reference(*values), rel=1e-12)


def test_mx_symbols_give_mx():
    q = ca.MX.sym("q", 2)
    expr = parse_expression("q1*sin(q2) - 2", {"q1": q[0], "q2": q[1]})
    assert isinstance(expr, ca.MX)
    assert evaluate(expr, q, [2.0, 0.5]) == pytest.approx(2 * math.sin(0.5) - 2)


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("2^3^2", 512.0),
        ("2**3**2", 512.0),
        ("(2^3)^2", 64.0),
        ("-2^2", -4.0),
        ("(-2)^2", 4.0),
        ("2^-1", 0.5),
        ("-2^-2", -0.25),
        ("1-2-3", -4.0),
        ("8/4/2", 1.0),
        ("2*3^2", 18.0),
        ("1+2*3", 7.0),
        ("--3", 3.0),
        ("+-+3", -3.0),
        ("2*-3", -6.0),
        ("6/2*3", 9.0),
        ("1.5e1 + .25 + 3.", 18.25),
        ("2*pi", 2 * math.pi),
    ],
)
def test_precedence_and_associativity(text, expected):
    assert constant(parse_expression(text, {})) == pytest.approx(expected, rel=1e-15)


def test_constant_expression_has_symbol_type():
    sx = parse_expression("2", {"x": ca.SX.sym("x")})
    mx = parse_expression("2", {"x": ca.MX.sym("x")})
    assert isinstance(sx, ca.SX) and isinstance(mx, ca.MX)
    assert isinstance(parse_expression("2", {}), ca.SX)
    assert constant(mx) == 2.0


def test_symbols_shadow_builtin_names():
    s = ca.SX.sym("s")
    expr = parse_expression("pi + 1", {"pi": s})
    assert evaluate(expr, s, 3.0) == 4.0


def test_jacobian_matches_analytic(q, symbols):
    expr = parse_expression("1.89*cos(q3) + 2.4295*cos(2*q2) + q1^3*sin(q2)", symbols)
    jac = ca.Function("J", [q], [ca.jacobian(expr, q)])
    for q1, q2, q3 in RNG.uniform(-3.0, 3.0, size=(10, 3)):
        expected = [
            3 * q1**2 * np.sin(q2),
            -2 * 2.4295 * np.sin(2 * q2) + q1**3 * np.cos(q2),
            -1.89 * np.sin(q3),
        ]
        got = np.asarray(jac([q1, q2, q3])).ravel()
        np.testing.assert_allclose(got, expected, rtol=1e-12, atol=1e-12)


def test_parse_vector(q, symbols):
    vec = parse_vector(["q1", 2, 3.5, "-q2^2"], symbols)
    assert isinstance(vec, ca.SX) and vec.shape == (4, 1)
    got = np.asarray(ca.Function("v", [q], [vec])([1.5, 2.0, 0.0])).ravel()
    np.testing.assert_allclose(got, [1.5, 2.0, 3.5, -4.0])


def test_parse_vector_reports_entry_line(symbols):
    with pytest.raises(ExpressionError) as info:
        parse_vector(["q1", "q9"], symbols, source=SOURCE, lines=[4, 5])
    assert info.value.line == 5
    assert str(info.value).startswith(f"{SOURCE}, line 5, column 1:")


def test_error_message_format(symbols):
    with pytest.raises(ExpressionError) as info:
        parse_expression("cos(q4)", symbols, source=SOURCE, line=12)
    err = info.value
    assert (err.source, err.line, err.column, err.text) == (SOURCE, 12, 5, "cos(q4)")
    assert str(err) == f"{SOURCE}, line 12, column 5: unknown symbol 'q4' in 'cos(q4)'"
    assert isinstance(err, ValueError)


def test_error_message_omits_missing_parts():
    assert str(ExpressionError("bad", source="f.toml", column=3)) == "f.toml, column 3: bad"
    assert str(ExpressionError("bad", line=2, text="x")) == "<string>, line 2: bad in 'x'"


@pytest.mark.parametrize(
    ("text", "column", "words"),
    [
        ("cos(q4)", 5, ["unknown symbol", "'q4'"]),
        ("foo(q1)", 1, ["unknown function", "'foo'"]),
        ("2 q1", 3, ["implicit multiplication", "'q1'"]),
        ("2(q1)", 2, ["implicit multiplication", "'('"]),
        ("q1(q2)", 3, ["implicit multiplication", "'('"]),
        ("(q1 + 2", 1, ["unbalanced parentheses", "'('"]),
        ("sin(q1", 4, ["unbalanced parentheses", "'('"]),
        ("q1 + 2)", 7, ["unbalanced parentheses", "')'"]),
        ("q1 +", 5, ["syntax error", "end of expression"]),
        ("q1 * / q2", 6, ["syntax error", "'/'"]),
        ("q1 + 2 ,", 8, ["syntax error", "','"]),
        ("()", 2, ["syntax error", "')'"]),
        ("q1 $ 2", 4, ["invalid character", "'$'"]),
        ("", 1, ["empty expression"]),
        ("   ", 1, ["empty expression"]),
        ("sin", 1, ["function 'sin'", "arguments"]),
        ("atan2(q1)", 1, ["'atan2'", "2 arguments", "got 1"]),
        ("sin(q1, q2)", 1, ["'sin'", "1 argument", "got 2"]),
        ("cos()", 1, ["'cos'", "got 0"]),
        ("__import__('os')", 1, ["unknown function", "'__import__'"]),
    ],
)
def test_error_kinds(symbols, text, column, words):
    with pytest.raises(ExpressionError) as info:
        parse_expression(text, symbols, source=SOURCE, line=7)
    err = info.value
    message = str(err)
    assert err.column == column
    assert message.startswith(f"{SOURCE}, line 7, column {column}: ")
    for word in words:
        assert word in message


def test_no_eval_of_python_syntax(symbols):
    for text in ["q1.real", "[q1]", "q1 if q1 else q2", "lambda: 1", "q1 // 2", "q1 % 2"]:
        with pytest.raises(ExpressionError):
            parse_expression(text, symbols)


def test_deep_nesting_is_an_expression_error():
    with pytest.raises(ExpressionError, match="nested too deeply"):
        parse_expression("(" * 5000 + "1" + ")" * 5000, {})


def test_non_string_input_rejected(symbols):
    with pytest.raises(TypeError):
        parse_expression(3.0, symbols)
    with pytest.raises(ValueError):
        parse_vector(["q1", "q2"], symbols, lines=[1])
