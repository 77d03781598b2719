"""Read rl-zoo3's Python-expression strings as data, never as code.

rl-zoo3 hyperparameter files carry strings such as
``"dict(log_std_init=-2, ortho_init=False, activation_fn=nn.Tanh, net_arch=dict(pi=[64, 64]))"``
for ``policy_kwargs`` and ``"{'norm_obs': True, 'norm_reward': False}"`` for
``normalize``, which rl-zoo3 itself hands to ``eval``. A config file is data: here such a
string is parsed with :mod:`ast` and only this grammar is accepted:

==========================  ================================================================
form                        value
==========================  ================================================================
``1``, ``-2.5``, ``'x'``     numbers, strings, ``True``/``False``/``None`` (``-`` on numbers)
``[...]``, ``(...)``         lists and tuples of accepted forms
``{'k': v}``                 dicts with string keys
``dict(k=v, ...)``           keyword-only ``dict`` calls
``nn.<Name>``                a ``torch.nn`` activation class from :data:`ACTIVATIONS`
==========================  ================================================================

Anything else (another name, call, attribute, operator, subscript, lambda, comprehension)
is refused with a :class:`~pam_gym.baselines.config.ConfigError` that names the construct.
"""

from __future__ import annotations

import ast
from typing import Any

__all__ = ["ACTIVATIONS", "UnsafeExpressionError", "literal"]

#: The ``torch.nn`` activation classes a config may name as ``nn.<Name>``.
ACTIVATIONS: frozenset[str] = frozenset({
    "CELU", "ELU", "GELU", "GLU", "Hardshrink", "Hardsigmoid", "Hardswish", "Hardtanh",
    "Identity", "LeakyReLU", "LogSigmoid", "Mish", "PReLU", "ReLU", "ReLU6", "RReLU", "SELU",
    "SiLU", "Sigmoid", "Softplus", "Softshrink", "Softsign", "Tanh", "Tanhshrink",
})


class UnsafeExpressionError(ValueError):
    """A config string uses a construct outside the accepted grammar (module table)."""


def literal(text: str) -> Any:
    """The value of one config expression, evaluated by the grammar of the module table.

    :param text: the expression, e.g. ``"dict(net_arch=[64, 64], activation_fn=nn.Tanh)"``
    :returns: plain Python data; ``nn.<Name>`` becomes the ``torch.nn`` class itself
        (torch is imported only then)
    :raises UnsafeExpressionError: a syntax error or a construct outside the grammar, named
    """
    try:
        tree = ast.parse(text.strip(), mode="eval")
    except SyntaxError as err:
        raise UnsafeExpressionError(f"not an expression ({err.msg})") from None
    return _value(tree.body)


def _value(node: ast.AST) -> Any:
    if isinstance(node, ast.Constant) and isinstance(
            node.value, (int, float, str, bool, type(None))):
        return node.value
    if (isinstance(node, ast.UnaryOp) and isinstance(node.op, (ast.USub, ast.UAdd))
            and isinstance(node.operand, ast.Constant)
            and type(node.operand.value) in (int, float)):
        return -node.operand.value if isinstance(node.op, ast.USub) else node.operand.value
    if isinstance(node, ast.List):
        return [_value(item) for item in node.elts]
    if isinstance(node, ast.Tuple):
        return tuple(_value(item) for item in node.elts)
    if isinstance(node, ast.Dict):
        out: dict[str, Any] = {}
        for key, item in zip(node.keys, node.values, strict=True):
            if not (isinstance(key, ast.Constant) and isinstance(key.value, str)):
                raise UnsafeExpressionError(f"dict keys must be strings, got {_show(key)}")
            out[key.value] = _value(item)
        return out
    if isinstance(node, ast.Call):
        if not (isinstance(node.func, ast.Name) and node.func.id == "dict"):
            raise UnsafeExpressionError(f"call {_show(node.func)}(...) is not allowed; only "
                                   "dict(key=value, ...)")
        if node.args or any(kw.arg is None for kw in node.keywords):
            raise UnsafeExpressionError("dict(...) takes keyword arguments only")
        return {kw.arg: _value(kw.value) for kw in node.keywords}
    if (isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name)
            and node.value.id == "nn"):
        if node.attr not in ACTIVATIONS:
            raise UnsafeExpressionError(f"nn.{node.attr} is not an allowed activation; use one "
                                   f"of nn.{', nn.'.join(sorted(ACTIVATIONS))}")
        import torch.nn

        return getattr(torch.nn, node.attr)
    raise UnsafeExpressionError(f"{_show(node)} is not allowed; a config holds numbers, strings, "
                           "booleans, lists, dicts, dict(...) and nn.<activation> only")


def _show(node: ast.AST) -> str:
    text = ast.unparse(node)
    return repr(text if len(text) <= 60 else text[:57] + "...")
