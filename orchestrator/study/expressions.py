"""Plot expressions of a study file, as data: parsed once, evaluated without Python.

A ``[[plot]]``'s ``y``/``value`` (a number per row) and ``where`` (a condition per row) are
expressions over the store's columns. They are parsed by :func:`parse` into a tree that may
hold only

- column names (``J_diagonal_nonneg``), numbers, strings (``'wave'``), ``true``/``false``;
- arithmetic ``+ - * / // % **`` and the signs ``+x``, ``-x``;
- comparisons ``== != < <= > >=`` (chained, ``0 < x < 1``) and ``in``/``not in`` a list of
  literals (``design in ['wave', 'direct']``);
- ``and``, ``or``, ``not``, row by row (with Python's precedence: ``not`` binds looser than a
  comparison, ``and`` tighter than ``or``; ``&``, ``|``, ``~`` are refused, as in Python they
  bind tighter than a comparison and ``a > 1 & b < 2`` would not mean what it reads);
- the functions of :data:`FUNCTIONS` (those of ``pandas.eval``), e.g. ``log10(J)``.

Anything else (an attribute, a subscript, a call of any other name, a lambda, a comprehension,
``@``) is an :class:`ExpressionError` when the study is read, before any point is computed.
:func:`evaluate` computes a tree with numpy on the columns' arrays: it never reaches Python
objects, so ``@pd.io.common.os.system('id')`` is refused, not run. Numbers are floats (``9**9**9``
is ``inf``, not a computation without end); the text of an expression is at most
:data:`MAX_LENGTH` characters, its tree at most :data:`MAX_DEPTH` deep.
"""

from __future__ import annotations

import ast

import numpy as np

#: The functions an expression may call (each element-wise; ``arctan2`` takes two arguments).
FUNCTIONS = {name: getattr(np, name) for name in (
    "sin", "cos", "tan", "arcsin", "arccos", "arctan", "sinh", "cosh", "tanh", "arcsinh",
    "arccosh", "arctanh", "exp", "expm1", "log", "log1p", "log10", "sqrt", "abs", "arctan2")}
#: The longest expression text (a plot expression is a formula, not a program).
MAX_LENGTH = 1000
#: The deepest nesting of an expression's tree (``-(-(-x))`` is 3 deep).
MAX_DEPTH = 100

_BINARY = {ast.Add: np.add, ast.Sub: np.subtract, ast.Mult: np.multiply, ast.Div: np.true_divide,
           ast.FloorDiv: np.floor_divide, ast.Mod: np.mod, ast.Pow: np.power}
_UNARY = {ast.USub: np.negative, ast.UAdd: np.positive, ast.Not: np.logical_not}
_COMPARE = {ast.Eq: np.equal, ast.NotEq: np.not_equal, ast.Lt: np.less, ast.LtE: np.less_equal,
            ast.Gt: np.greater, ast.GtE: np.greater_equal}
_WORDS = {"true": True, "false": False, "True": True, "False": False}


class ExpressionError(ValueError):
    """An expression that is not one of the allowed forms, or names an unknown column."""


def parse(text) -> ast.Expression:
    """The checked tree of an expression.

    Raises
    ------
    ExpressionError
        When ``text`` is not a string, too long, not an expression, or holds anything but the
        forms of the module docstring (the message names the first such part).
    """
    if not isinstance(text, str) or not text.strip():
        raise ExpressionError(f"an expression must be a non-empty string, got {text!r}")
    if len(text) > MAX_LENGTH:
        raise ExpressionError(f"the expression has {len(text)} characters, more than {MAX_LENGTH}")
    try:
        tree = ast.parse(text.strip(), mode="eval")
    except SyntaxError as exc:
        raise ExpressionError(f"not an expression: {exc.msg}") from None
    except (RecursionError, MemoryError, ValueError):  # nested beyond the parser's depth, NUL bytes
        raise ExpressionError("not an expression the parser can read (nested too deep?)") from None
    lists = {id(right) for node in ast.walk(tree) if isinstance(node, ast.Compare)
             for op, right in zip(node.ops, node.comparators) if isinstance(op, (ast.In, ast.NotIn))}
    stack = [(tree, 0)]
    while stack:  # (iteratively: the depth is checked before anything recurses)
        node, depth = stack.pop()
        if depth > MAX_DEPTH:
            raise ExpressionError(f"the expression is nested more than {MAX_DEPTH} deep")
        _check_node(node, lists)
        stack.extend((child, depth + 1) for child in ast.iter_child_nodes(node))
    return tree


def names(tree: ast.Expression) -> set:
    """The column names an expression reads."""
    functions = {id(n.func) for n in ast.walk(tree) if isinstance(n, ast.Call)}
    return {n.id for n in ast.walk(tree) if isinstance(n, ast.Name) and n.id not in _WORDS
            and id(n) not in functions}


def evaluate(tree: ast.Expression, columns, length: int) -> np.ndarray:
    """The expression's value per row: an array of ``length`` elements.

    Parameters
    ----------
    tree : ast.Expression
        From :func:`parse`.
    columns : mapping
        Column name -> array of ``length`` values (a pandas DataFrame will do).
    length : int
        The number of rows (a constant expression is broadcast to it).

    Raises
    ------
    ExpressionError
        When the expression names a column that is not in ``columns``, or combines values
        numpy cannot (a string plus a number).
    """
    missing = sorted(names(tree) - set(columns))
    if missing:
        raise ExpressionError(f"no store column {missing[0]!r}")
    try:
        with np.errstate(all="ignore"):  # 1/0 is inf, log(-1) nan: a grey cell, not an error
            value = _value(tree.body, columns)
    except (TypeError, ValueError) as exc:  # (numpy's UFuncTypeError is a TypeError)
        raise ExpressionError(f"cannot compute it: {exc}") from None
    return np.broadcast_to(np.asarray(value), (length,))


def _check_node(node, lists) -> None:
    allowed = (ast.Expression, ast.BinOp, ast.UnaryOp, ast.BoolOp, ast.Compare, ast.Name,
               ast.Constant, ast.Call, ast.List, ast.Tuple, ast.Load, ast.And, ast.Or,
               *_BINARY, *_UNARY, *_COMPARE, ast.In, ast.NotIn)
    if not isinstance(node, allowed):
        raise ExpressionError(f"{_describe(node)} is not allowed (only column names, numbers, "
                              "arithmetic, comparisons, and/or/not and the functions "
                              f"{', '.join(FUNCTIONS)})")
    if isinstance(node, ast.Constant) and not isinstance(node.value, (int, float, str)):
        raise ExpressionError(f"the constant {node.value!r} is not allowed (numbers and strings only)")
    if isinstance(node, ast.Call):
        if not isinstance(node.func, ast.Name) or node.func.id not in FUNCTIONS:
            called = node.func.id if isinstance(node.func, ast.Name) else ast.unparse(node.func)
            raise ExpressionError(f"the function {called!r} is not allowed (use one of "
                                  f"{', '.join(FUNCTIONS)})")
        if node.keywords or any(isinstance(a, ast.Starred) for a in node.args) or \
                len(node.args) != (2 if node.func.id == "arctan2" else 1):
            raise ExpressionError(f"{node.func.id} takes {'two arguments' if node.func.id == 'arctan2' else 'one argument'}")
    if isinstance(node, ast.Compare):
        for op, right in zip(node.ops, node.comparators):
            if isinstance(op, (ast.In, ast.NotIn)) != isinstance(right, (ast.List, ast.Tuple)):
                raise ExpressionError("`in` takes a list of literals, e.g. design in ['wave', 'direct']")
    if isinstance(node, (ast.List, ast.Tuple)) and (id(node) not in lists or not all(
            isinstance(e, ast.Constant) for e in node.elts)):
        raise ExpressionError("a list is allowed only of numbers and strings on the right of `in`")


def _describe(node) -> str:
    text = ast.unparse(node) if isinstance(node, ast.expr) else ""
    kind = {ast.Attribute: "an attribute", ast.Subscript: "a subscript", ast.Lambda: "a lambda",
            ast.MatMult: "the operator @", ast.NamedExpr: "an assignment", ast.BitAnd: "& (write and)",
            ast.BitOr: "| (write or)", ast.Invert: "~ (write not)"}.get(type(node),
                                                                            type(node).__name__)
    return f"{kind} ({text})" if text else kind


def _value(node, columns):
    if isinstance(node, ast.Constant):
        return float(node.value) if isinstance(node.value, (int, float)) else node.value
    if isinstance(node, ast.Name):
        if node.id in _WORDS and node.id not in columns:
            return _WORDS[node.id]
        return np.asarray(columns[node.id])
    if isinstance(node, ast.BinOp):
        return _BINARY[type(node.op)](_value(node.left, columns), _value(node.right, columns))
    if isinstance(node, ast.UnaryOp):
        return _UNARY[type(node.op)](_value(node.operand, columns))
    if isinstance(node, ast.BoolOp):
        combine = np.logical_and if isinstance(node.op, ast.And) else np.logical_or
        values = [_value(v, columns) for v in node.values]
        result = values[0]
        for value in values[1:]:
            result = combine(result, value)
        return result
    if isinstance(node, ast.Compare):
        left, result = _value(node.left, columns), True
        for op, right in zip(node.ops, node.comparators):
            if isinstance(op, (ast.In, ast.NotIn)):
                found = np.isin(left, [_value(e, columns) for e in right.elts])
                result = np.logical_and(result, found if isinstance(op, ast.In) else ~found)
                continue
            value = _value(right, columns)
            result = np.logical_and(result, _COMPARE[type(op)](left, value))
            left = value
        return result
    # ast.Call (checked by parse: a function of FUNCTIONS with its arguments)
    return FUNCTIONS[node.func.id](*(_value(a, columns) for a in node.args))
