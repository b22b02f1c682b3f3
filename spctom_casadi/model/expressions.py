"""Safe parser for the math expressions found in robot and path data files.

Expression strings such as ``"1.89*cos(q3) + 8.4455"`` are turned into CasADi
expressions by a small recursive-descent parser; ``eval`` is never used.

Grammar (lowest to highest precedence)::

    expr   := term (('+' | '-') term)*
    term   := unary (('*' | '/') unary)*
    unary  := ('+' | '-') unary | power
    power  := atom (('^' | '**') unary)?          # right-associative
    atom   := NUMBER | NAME | NAME '(' args ')' | '(' expr ')'

So ``-x^2`` is ``-(x^2)``, ``2^3^2`` is ``2^9`` and ``2^-1`` is allowed.
Numbers are ints, decimals (``.5``, ``2.``) and scientific (``1e-3``).  A NAME
is a key of ``symbols`` (which wins over the built-in names) or the constant
``pi``.  Functions: sin cos tan asin acos atan sqrt exp log abs and atan2(y, x).
Implicit multiplication (``2q1``) is an error.  Columns are 1-based positions
in the expression text.
"""

from __future__ import annotations

import math
import numbers
import re
from collections.abc import Callable, Mapping, Sequence
from typing import NamedTuple

import casadi as ca

__all__ = ["ExpressionError", "parse_expression", "parse_vector"]

_FUNCTIONS: dict[str, tuple[int, Callable[..., object]]] = {
    "sin": (1, ca.sin),
    "cos": (1, ca.cos),
    "tan": (1, ca.tan),
    "asin": (1, ca.asin),
    "acos": (1, ca.acos),
    "atan": (1, ca.atan),
    "atan2": (2, ca.atan2),
    "sqrt": (1, ca.sqrt),
    "exp": (1, ca.exp),
    "log": (1, ca.log),
    "abs": (1, ca.fabs),
}
_CONSTANTS = {"pi": math.pi}
_TOKEN_RE = re.compile(
    r"(?P<num>(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?)|(?P<name>[A-Za-z_]\w*)"
    r"|(?P<op>\*\*|[-+*/^(),])|(?P<ws>\s+)|(?P<bad>.)"
)
_OPERAND_END = {"num", "name", ")"}


class ExpressionError(ValueError):
    """An invalid expression; carries source (file name), line, column and text."""

    def __init__(
        self,
        message: str,
        *,
        source: str = "<string>",
        line: int | None = None,
        column: int | None = None,
        text: str = "",
    ) -> None:
        self.message, self.source, self.line = message, source, line
        self.column, self.text = column, text
        super().__init__(self._format())

    def _format(self) -> str:
        where = [str(self.source)] if self.source else []
        where += [f"line {self.line}"] if self.line is not None else []
        where += [f"column {self.column}"] if self.column is not None else []
        msg = f"{', '.join(where)}: {self.message}" if where else self.message
        text = self.text if len(self.text) <= 80 else self.text[:77] + "..."
        return f"{msg} in {text!r}" if text else msg


class _Token(NamedTuple):
    kind: str  # "num", "name", one of the operator strings, or "end"
    text: str
    column: int


def _tokenize(text: str) -> list[_Token]:
    """Split ``text`` into tokens (whitespace dropped, an "end" token appended)."""
    tokens = []
    for m in _TOKEN_RE.finditer(text):
        kind = m.lastgroup or "bad"
        if kind != "ws":
            tokens.append(_Token(m.group() if kind == "op" else kind, m.group(), m.start() + 1))
    tokens.append(_Token("end", "", len(text) + 1))
    return tokens


def _symbol_type(symbols: Mapping[str, object]) -> type:
    """Return ``ca.MX`` if the symbols are MX, else ``ca.SX``; mixing both is refused."""
    has_mx = any(isinstance(v, ca.MX) for v in symbols.values())
    if has_mx and any(isinstance(v, ca.SX) for v in symbols.values()):
        raise TypeError("symbols mix casadi.SX and casadi.MX")
    return ca.MX if has_mx else ca.SX


class _Parser:
    """Recursive-descent parser over the tokens of one expression."""

    def __init__(
        self, text: str, symbols: Mapping, kind: type, source: str, line: int | None
    ) -> None:
        self.text, self.symbols, self.kind = text, symbols, kind
        self.source, self.line = source, line
        self.tokens, self.pos = _tokenize(text), 0

    def error(self, message: str, token: _Token) -> ExpressionError:
        return ExpressionError(
            message, source=self.source, line=self.line, column=token.column, text=self.text
        )

    def peek(self) -> _Token:
        return self.tokens[self.pos]

    def advance(self) -> _Token:
        token = self.tokens[self.pos]
        self.pos += 1
        return token

    def unexpected(self, token: _Token) -> ExpressionError:
        """Describe why ``token`` cannot appear where it stands."""
        if token.kind == "bad":
            return self.error(f"syntax error: invalid character {token.text!r}", token)
        if token.kind == "end":
            return self.error("syntax error: unexpected end of expression", token)
        prev = self.tokens[self.pos - 1].kind if self.pos else None
        if prev in _OPERAND_END and token.kind in {"num", "name", "("}:
            return self.error(
                f"syntax error: missing operator before {token.text!r} "
                "(implicit multiplication is not allowed)",
                token,
            )
        return self.error(f"syntax error: unexpected {token.text!r}", token)

    def parse(self):
        """Parse the whole text; trailing input is an error."""
        if not self.text.strip():
            raise self.error("syntax error: empty expression", _Token("end", "", 1))
        try:
            result = self.expr()
        except RecursionError:
            raise self.error("expression nested too deeply", self.peek()) from None
        if self.peek().kind == ")":
            raise self.error("syntax error: unbalanced parentheses, unmatched ')'", self.peek())
        if self.peek().kind != "end":
            raise self.unexpected(self.peek())
        return result

    def expr(self):
        result = self.term()
        while self.peek().kind in ("+", "-"):
            op, rhs = self.advance().kind, self.term()
            result = result + rhs if op == "+" else result - rhs
        return result

    def term(self):
        result = self.unary()
        while self.peek().kind in ("*", "/"):
            op, rhs = self.advance().kind, self.unary()
            result = result * rhs if op == "*" else result / rhs
        return result

    def unary(self):
        if self.peek().kind in ("+", "-"):
            op, operand = self.advance().kind, self.unary()
            return operand if op == "+" else -operand
        return self.power()

    def power(self):
        base = self.atom()
        if self.peek().kind in ("^", "**"):
            self.advance()
            return base ** self.unary()
        return base

    def atom(self):
        token = self.advance()
        if token.kind == "num":
            return self.kind(float(token.text))
        if token.kind == "name":
            return self.name(token)
        if token.kind == "(":
            inner = self.expr()
            if self.peek().kind != ")":
                if self.peek().kind == "end":
                    raise self.error(
                        "syntax error: unbalanced parentheses, '(' never closed", token
                    )
                raise self.unexpected(self.peek())
            self.advance()
            return inner
        self.pos -= 1
        raise self.unexpected(token)

    def name(self, token: _Token):
        """A symbol, a constant, or a function call starting at ``token``."""
        if self.peek().kind == "(":
            return self.call(token)
        if token.text in self.symbols:
            return self.symbols[token.text]
        if token.text in _CONSTANTS:
            return self.kind(_CONSTANTS[token.text])
        if token.text in _FUNCTIONS:
            raise self.error(f"syntax error: function {token.text!r} needs arguments", token)
        raise self.error(f"unknown symbol {token.text!r}", token)

    def call(self, token: _Token):
        """A whitelisted function call; the current token is its '('."""
        if token.text not in _FUNCTIONS:
            if token.text in self.symbols or token.text in _CONSTANTS:
                raise self.unexpected(self.peek())
            raise self.error(f"unknown function {token.text!r}", token)
        arity, func = _FUNCTIONS[token.text]
        opening = self.advance()
        args = [] if self.peek().kind == ")" else [self.expr()]
        while self.peek().kind == ",":
            self.advance()
            args.append(self.expr())
        if self.peek().kind == "end":
            raise self.error("syntax error: unbalanced parentheses, '(' never closed", opening)
        if self.peek().kind != ")":
            raise self.unexpected(self.peek())
        self.advance()
        if len(args) != arity:
            raise self.error(
                f"function {token.text!r} takes {arity} argument"
                f"{'s' if arity > 1 else ''}, got {len(args)}",
                token,
            )
        return func(*args)


def parse_expression(
    text: str,
    symbols: Mapping[str, ca.SX | ca.MX],
    *,
    source: str = "<string>",
    line: int | None = None,
) -> ca.SX | ca.MX:
    """Parse ``text`` into a CasADi expression over ``symbols``.

    The result has the type of the symbols (SX when there are none), also for
    constant expressions.  Raises :class:`ExpressionError` on invalid input.
    """
    if not isinstance(text, str):
        raise TypeError(f"expression must be a string, not {type(text).__name__}")
    return _Parser(text, symbols, _symbol_type(symbols), source, line).parse()


def parse_vector(
    texts: Sequence[str | float | int],
    symbols: Mapping[str, ca.SX | ca.MX],
    *,
    source: str = "<string>",
    lines: Sequence[int | None] | None = None,
) -> ca.SX | ca.MX:
    """Parse each entry (expression string or plain number) into one column vector."""
    if lines is not None and len(lines) != len(texts):
        raise ValueError(f"got {len(lines)} line numbers for {len(texts)} entries")
    kind = _symbol_type(symbols)
    entries = []
    for i, item in enumerate(texts):
        if isinstance(item, numbers.Real) and not isinstance(item, bool):
            entries.append(kind(float(item)))
        else:
            line = lines[i] if lines is not None else None
            entries.append(parse_expression(item, symbols, source=source, line=line))
    return ca.vertcat(*entries) if entries else kind(0, 1)
