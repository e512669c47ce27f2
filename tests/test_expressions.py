"""The safe regressor-expression parser: what it admits, what it rejects, and the token it names."""

from __future__ import annotations

from pathlib import Path

import pytest
import sympy

from ptac_cosim.core.errors import ExpressionError, ParameterError
from ptac_cosim.synthesis import ControllerSpec, parse_expression
from ptac_cosim.synthesis.expressions import state_symbol
from ptac_cosim.synthesis.syntax import MAX_DEPTH, MAX_LENGTH

x1, x2, x3 = (state_symbol(i) for i in (1, 2, 3))

ACCEPTED = [
    ("x1", x1),
    ("x1 + x2", x1 + x2),
    ("x1 - x2", x1 - x2),
    ("x1 * x2", x1 * x2),
    ("x1 / x2", x1 / x2),
    ("x1 ** 3", x1**3),
    ("x1 ** x2", x1**x2),
    ("-x1", -x1),
    ("+x1", x1),
    ("(x1 + 1) * x2", (x1 + 1) * x2),
    ("3", sympy.Integer(3)),
    ("1/3", sympy.Rational(1, 3)),
    ("2 ** -1 * x1", x1 / 2),
    ("0.25 * x1", sympy.Float(0.25) * x1),
    ("1e-3", sympy.Float(1e-3)),
    ("sin(x1)", sympy.sin(x1)),
    ("cos(x1)", sympy.cos(x1)),
    ("tan(x1)", sympy.tan(x1)),
    ("exp(x1)", sympy.exp(x1)),
    ("log(x1)", sympy.log(x1)),
    ("sqrt(x1)", sympy.sqrt(x1)),
    ("tanh(x1)", sympy.tanh(x1)),
    ("abs(x1)", sympy.Abs(x1)),
    ("sign(x1)", sympy.sign(x1)),
    ("sin(x1) * x2 ** 2 - exp(-x3) / 2", sympy.sin(x1) * x2**2 - sympy.exp(-x3) / 2),
    ("sqrt(2) * x1", sympy.sqrt(2) * x1),
]


@pytest.mark.parametrize(("text", "expected"), ACCEPTED, ids=[t for t, _ in ACCEPTED])
def test_accepted_parses_to_expected_sympy(text: str, expected: sympy.Expr) -> None:
    result = parse_expression(text, 3)
    assert result == expected, f"{text!r} parsed to {result!r}, expected {expected!r}"


def test_numbers_keep_their_kind_and_states_are_real() -> None:
    assert parse_expression("3", 1).is_Integer
    assert isinstance(parse_expression("1/3", 1), sympy.Rational)
    assert isinstance(parse_expression("0.1", 1), sympy.Float)
    assert float(parse_expression("0.1", 1)) == 0.1
    (symbol,) = parse_expression("x1", 1).free_symbols
    assert symbol.is_real


REJECTED = [
    # (text, n, expected token, fragment of the reason)
    ("__import__('os')", 2, "__import__", "whitelist"),
    ("__import__('builtins').exit()", 2, "__import__('builtins').exit", "plain function name"),
    ("x1.real", 2, "x1.real", "Attribute"),
    ("x1[0]", 2, "x1[0]", "Subscript"),
    ("foo(x1)", 2, "foo", "whitelist"),
    ("lambda: 1", 2, "lambda: 1", "Lambda"),
    ("x1 if x1 else 2", 2, "x1 if x1 else 2", "IfExp"),
    ("x1 < 2", 2, "x1 < 2", "Compare"),
    ("x1 and x2", 2, "x1 and x2", "BoolOp"),
    ("x1 // 2", 2, "x1 // 2", "operator //"),
    ("x1 % 2", 2, "x1 % 2", "operator %"),
    ("x1 @ x2", 2, "x1 @ x2", "operator @"),
    ("x1 ^ 2", 2, "x1 ^ 2", "operator ^"),
    ("x1 << 2", 2, "x1 << 2", "operator <<"),
    ("~x1", 2, "~x1", "unary"),
    ("not x1", 2, "not x1", "unary"),
    ("sin(x1, x2)", 2, "sin(x1, x2)", "exactly one"),
    ("sin()", 2, "sin()", "exactly one"),
    ("sin(x=x1)", 2, "x=x1", "keyword"),
    ("sin(*x1)", 2, "*x1", "starred"),
    ("'a'", 2, "'a'", "str"),
    ("b'a'", 2, "b'a'", "bytes"),
    ("f'{x1}'", 2, "f'{x1}'", "JoinedStr"),
    ("x0", 2, "x0", "x1..x2"),
    ("x3", 2, "x3", "x1..x2"),
    ("x01", 2, "x01", "unknown name"),
    ("pi", 2, "pi", "unknown name"),
    ("sin", 2, "sin", "without a call"),
    ("True", 2, "True", "bool"),
    ("None", 2, "None", "NoneType"),
    ("1j", 2, "1j", "complex"),
    ("[x1]", 2, "[x1]", "List"),
    ("(x1, x2)", 2, "(x1, x2)", "Tuple"),
    ("{x1}", 2, "{x1}", "Set"),
    ("(y := 2)", 2, "y := 2", "NamedExpr"),
    ("x1 + * 2", 2, "*", "syntax error"),
    ("x1 +", 2, "end of input", "syntax error"),
    ("1e999", 2, "1e999", "finite"),
    ("1/0", 2, "1/0", "finite real"),
    ("x1/0", 2, "x1/0", "finite real"),
    ("log(0)", 2, "log(0)", "finite real"),
    ("sqrt(-1)", 2, "sqrt(-1)", "finite real"),
    ("exp(1000)", 2, "exp(1000)", "float range"),
    ("1e308 * 10 * x1", 2, "1e308 * 10", "float range"),
    ("9 ** 9 ** 9", 2, "9 ** 9 ** 9", "exponent"),
    ("x1 ** 5000", 2, "x1 ** 5000", "exponent"),
    ("(-2) ** x1", 2, "(-2) ** x1", "negative constant base"),
    ("(-8) ** (1/3)", 2, "(-8) ** (1/3)", "negative constant base"),
    ("x1**" * (MAX_DEPTH + 5) + "x1", 2, "x1**" * 4 + "x1", "nesting"),  # at depth MAX_DEPTH + 1
]


@pytest.mark.parametrize(("text", "n", "token", "reason"), REJECTED, ids=[r[0][:30] for r in REJECTED])
def test_rejected_names_the_offending_token(text: str, n: int, token: str, reason: str) -> None:
    with pytest.raises(ExpressionError) as info:
        parse_expression(text, n)
    err = info.value
    assert err.token == token, f"{text!r}: token {err.token!r}, expected {token!r}"
    assert repr(token) in str(err), str(err)
    assert reason in err.reason, f"{text!r}: reason {err.reason!r} lacks {reason!r}"
    assert err.expression == text


def test_long_flat_sums_and_sign_chains_are_fine() -> None:
    """Depth counts as sympy nests: a 350-term sum or 1000 unary signs is one level."""
    text = "+".join(f"{c}*x1" for c in range(1, 150)) + "-" + "-".join(["x2"] * 200)
    assert len(text) <= MAX_LENGTH
    assert parse_expression(text, 2) == 11175 * x1 - 200 * x2
    assert parse_expression("-" * 1000 + "x1", 1) == x1
    for nested in (
        "sin(" * (MAX_DEPTH + 2) + "x1" + ")" * (MAX_DEPTH + 2),  # innermost sin at depth + 1
        "sin(-" * (MAX_DEPTH // 2 + 1) + "x1" + ")" * (MAX_DEPTH // 2 + 1),  # signs between calls count
    ):
        with pytest.raises(ExpressionError, match="nesting"):
            parse_expression(nested, 1)


def test_too_long_input_is_rejected_before_parsing() -> None:
    text = "+".join(["x1"] * 700)  # 2099 characters, valid syntax
    assert len(text) > MAX_LENGTH
    with pytest.raises(ExpressionError) as info:
        parse_expression(text, 1)
    assert f"{len(text)} characters" in str(info.value)
    assert str(MAX_LENGTH) in info.value.reason


def test_non_string_and_bad_order_are_rejected() -> None:
    with pytest.raises(ExpressionError, match="must be a str"):
        parse_expression(1.5, 1)  # type: ignore[arg-type]
    with pytest.raises(ParameterError, match="n = 0"):
        parse_expression("x1", 0)
    with pytest.raises(ParameterError, match="n = True"):
        parse_expression("x1", True)  # type: ignore[arg-type]


def test_rejected_expression_is_never_evaluated(tmp_path: Path) -> None:
    target = tmp_path / "pwned"
    with pytest.raises(ExpressionError):
        parse_expression(f"__import__('os').makedirs({str(target)!r})", 1)
    with pytest.raises(ExpressionError):
        ControllerSpec("strict-feedback", 1, ((f"x1 + __import__('os').makedirs({str(target)!r})",),))
    assert not target.exists(), "the rejected expression was executed"


def test_strict_feedback_entry_using_later_state_is_rejected() -> None:
    with pytest.raises(ExpressionError) as info:
        ControllerSpec("strict-feedback", 3, (("x1",), ("x1*x3",), ("x3",)))
    err = info.value
    assert err.token == "x3"
    assert err.expression == "x1*x3"
    assert "phi[1]" in err.reason and "x1..x2" in err.reason


def test_spec_validates_every_component_with_the_whitelist() -> None:
    with pytest.raises(ExpressionError) as info:
        ControllerSpec("strict-feedback", 2, (("x1", "x1"), ("0", "__import__('os')")))
    assert info.value.token == "__import__"
    with pytest.raises(ExpressionError) as info:
        ControllerSpec("normal", 2, (("0",), ("x1 % 2",)))
    assert info.value.token == "x1 % 2"
