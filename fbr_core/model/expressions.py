"""Rate and yield expressions of a model file, read without ``eval``.

An expression is Python's arithmetic on names and numbers::

    mu0 * S / (KS * X + S + S**2 / KI) * X

It is parsed by :func:`ast.parse` and kept only when every node is one of a
short list (numbers, names, ``+ - * / **``, unary ``+ -`` and calls of the
functions in :data:`FUNCTIONS`); attributes, subscripts, comparisons,
keywords, strings and any other call are refused.  The tree is then walked
by :func:`evaluate` with a *backend*: sympy symbols (the expression that is
differentiated and compiled to NumPy) or pint quantities (the unit check).
Nothing of the text is executed.
"""

from __future__ import annotations

import ast
import operator
from typing import Callable, Mapping

__all__ = ["Expression", "ExpressionError", "parse_expression", "evaluate", "FUNCTIONS", "MAX_EXPRESSION_TEXT"]

#: the functions an expression may call, and how many arguments each takes (None: two or more)
FUNCTIONS = {"exp": 1, "log": 1, "sqrt": 1, "min": None, "max": None}

#: longest expression text read, characters
MAX_EXPRESSION_TEXT = 2000

_BINARY = {ast.Add: operator.add, ast.Sub: operator.sub, ast.Mult: operator.mul, ast.Div: operator.truediv,
           ast.Pow: operator.pow}
_UNARY = {ast.UAdd: operator.pos, ast.USub: operator.neg}


class ExpressionError(ValueError):
    """An expression that is not arithmetic on known names (the message says what is wrong, in words)."""


class Expression:
    """A checked expression: its text, its syntax tree and the names it reads.

    Attributes
    ----------
    text : str
        The text as written.
    tree : ast.AST
        The body of the parsed expression (only whitelisted nodes).
    names : frozenset of str
        The names it reads (components and parameters).
    """

    def __init__(self, text: str, tree: ast.AST):
        self.text, self.tree = text, tree
        self.names = frozenset(n.id for n in ast.walk(tree) if isinstance(n, ast.Name)
                               and not _is_function_name(n, tree))

    def __repr__(self) -> str:
        return f"Expression({self.text!r})"


def _is_function_name(node: ast.Name, tree: ast.AST) -> bool:
    return any(isinstance(c, ast.Call) and c.func is node for c in ast.walk(tree))


def parse_expression(text) -> Expression:
    """Parse ``text`` (a string, or a number) into an :class:`Expression`; :class:`ExpressionError` if refused."""
    if isinstance(text, bool) or not isinstance(text, (str, int, float)):
        raise ExpressionError(f"an expression is a string or a number, not {type(text).__name__}")
    text = str(text)
    if len(text) > MAX_EXPRESSION_TEXT:
        raise ExpressionError(f"an expression of at most {MAX_EXPRESSION_TEXT} characters ({len(text)} given)")
    if not text.strip():
        raise ExpressionError("an empty expression")
    try:
        body = ast.parse(text.strip(), mode="eval").body
    except SyntaxError as exc:
        raise ExpressionError(f"not an arithmetic expression ({exc.msg} at character {exc.offset})") from None
    except (ValueError, RecursionError, MemoryError):
        raise ExpressionError("not an arithmetic expression (nested too deep or not text)") from None
    for node in ast.walk(body):
        _check_node(node)
    return Expression(text, body)


def _check_node(node: ast.AST) -> None:
    if isinstance(node, (ast.BinOp, ast.UnaryOp, ast.Name, ast.Load)) or type(node) in _BINARY or type(node) in _UNARY:
        if isinstance(node, ast.BinOp) and type(node.op) not in _BINARY:
            raise ExpressionError(f"the operator {type(node.op).__name__} (only + - * / ** are allowed)")
        if isinstance(node, ast.UnaryOp) and type(node.op) not in _UNARY:
            raise ExpressionError(f"the operator {type(node.op).__name__} (only unary + and - are allowed)")
        return
    if isinstance(node, ast.Constant):
        if isinstance(node.value, bool) or not isinstance(node.value, (int, float)):
            raise ExpressionError(f"the constant {node.value!r} (only numbers are allowed)")
        return
    if isinstance(node, ast.Call):
        name = node.func.id if isinstance(node.func, ast.Name) else None
        if name not in FUNCTIONS or node.keywords:
            shown = name or ast.unparse(node.func)
            raise ExpressionError(f"a call of {shown} (the functions are {', '.join(FUNCTIONS)}, "
                                  "with positional arguments)")
        arity, count = FUNCTIONS[name], len(node.args)
        if (arity is not None and count != arity) or (arity is None and count < 2):
            want = f"{arity} argument" + ("s" if arity != 1 else "") if arity is not None else "two or more arguments"
            raise ExpressionError(f"{name} takes {want}, {count} given")
        if any(isinstance(a, ast.Starred) for a in node.args):
            raise ExpressionError(f"a starred argument of {name}")
        return
    raise ExpressionError(f"the syntax {type(node).__name__} (an expression is arithmetic on names and numbers)")


def evaluate(expr: Expression, env: Mapping[str, object], functions: Mapping[str, Callable]):
    """The value of ``expr`` with names from ``env`` and the functions of a backend.

    Parameters
    ----------
    expr : Expression
        A parsed expression.
    env : mapping
        name -> value (a sympy symbol, a pint quantity, a number).
    functions : mapping
        ``exp``, ``log``, ``sqrt``, ``min``, ``max`` of the backend.
    """
    return _walk(expr.tree, env, functions)


#: largest power of a number an expression may write (9**9**9 would be an integer of 370 million digits)
MAX_POWER = 1000


def _numbers(op, left, right):
    """An operation on two numbers, done in floating point (exact integers would grow without bound)."""
    if op is ast.Pow and abs(right) > MAX_POWER:
        raise ExpressionError(f"the power {left!r}**{right!r} (exponents of numbers are at most {MAX_POWER})")
    try:
        return _BINARY[op](float(left), float(right))
    except (OverflowError, ZeroDivisionError) as exc:
        raise ExpressionError(f"the numbers {left!r} and {right!r} give no finite value ({exc})") from None


def _walk(node, env, functions):
    if isinstance(node, ast.Constant):
        return node.value
    if isinstance(node, ast.Name):
        return env[node.id]
    if isinstance(node, ast.BinOp):
        left, right = _walk(node.left, env, functions), _walk(node.right, env, functions)
        if isinstance(left, (int, float)) and isinstance(right, (int, float)):
            return _numbers(type(node.op), left, right)
        return _BINARY[type(node.op)](left, right)
    if isinstance(node, ast.UnaryOp):
        return _UNARY[type(node.op)](_walk(node.operand, env, functions))
    if isinstance(node, ast.Call):
        return functions[node.func.id](*(_walk(a, env, functions) for a in node.args))
    raise ExpressionError(f"the syntax {type(node).__name__}")  # unreachable after parse_expression's check
