"""What ``reset`` and ``step`` of ``PAM-Track-v0`` accept: seeds, reset options, actions.

The scalar env (:class:`pam_gym.env.PAMTrackEnv`) and the vector env
(:class:`pam_gym.vector_env.PAMTrackVectorEnv`) check their call arguments here, before
anything changes: a refused call leaves the env exactly as it was. Each check returns the
value in the one form the env uses or raises ``TypeError`` (the wrong kind of value) or
``ValueError`` (the right kind, a wrong value: range, shape, finiteness), naming the
value, the constraint and the fix. Nothing is coerced silently: a bool is not a number,
a string is not a number and a float is not a seed.

- Seeds (:func:`check_seed`, :func:`vector_seeds`): an integer (Python ``int`` or a
  numpy integer, not a bool) in [0, 2**63) (:data:`SEED_LIMIT`), or None. Gymnasium
  itself takes any Python int >= 0 (bools included) and refuses numpy integers; pam-gym
  takes both kinds of integer and keeps every seed in the int64 range, so any array or
  file can hold it. A vector env takes one seed s (env i gets s + i, so s + num_envs - 1 must
  stay below the limit) or a list, tuple or 1-D array of ``num_envs`` seeds or Nones.
- Reset options (:func:`check_reset_options`): None or a dict whose only key is
  ``"reference"``.
- Actions (:func:`scalar_action`, :func:`vector_actions`): real numbers, i.e. Python or
  numpy ints and floats (not bools, complex numbers or strings), as a numpy array, a
  list or tuple, a plain number, or anything with ``__array__`` (a torch tensor). The
  scalar env takes shape (1,) (its action space) or a single number, shape (); the
  vector env takes (num_envs, 1) or (num_envs,). NaN and inf are refused by the kernel
  (``ValueError``), finite values outside [-1, 1] are clipped.

The scalar env's ``step`` tries a fast path first (``action.item()`` is a Python float and
``action.ndim`` is 1: a float array of shape (1,)) and calls :func:`scalar_action` only
for anything else, so the common case pays two cheap checks and no conversion
(``pam-bench`` measures the step).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from pam_gym.references import REFERENCE_IDS

__all__ = [
    "SEED_LIMIT",
    "check_reset_options",
    "check_seed",
    "scalar_action",
    "vector_actions",
    "vector_seeds",
]

#: Seeds lie in [0, SEED_LIMIT): every seed fits an int64.
SEED_LIMIT = 2**63

# How messages about a refused action end: the action space and what to pass.
_SCALAR_FIX = ("PAM-Track-v0's action space is Box(-1.0, 1.0, (1,), float32): pass a float "
               "array of shape (1,), a list of one number or a plain number")

_REAL_KINDS = "iuf"  # numpy dtype kinds of real numbers: signed, unsigned, float
_MAX_DEPTH = 32  # nesting of lists deeper than this is refused (numpy allows 64 dims)


def _show(value: Any, limit: int = 80) -> str:
    """``repr(value)``, cut to ``limit`` characters (a refused array may be huge)."""
    try:
        text = repr(value)
    except Exception:  # noqa: BLE001 - a broken __repr__ must not hide the real error
        text = f"<{type(value).__name__} object>"
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _is_real(value: Any) -> bool:
    """A Python or numpy int or float; bools (Python and numpy) are not numbers here."""
    return isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(
        value, bool
    )


# --- seeds ----------------------------------------------------------------------------
def check_seed(seed: Any, name: str = "seed", others: str = "") -> int | None:
    """``seed`` as a Python int in [0, SEED_LIMIT), or None.

    :param seed: an int or numpy integer (not a bool), or None.
    :param name: what messages call it (``"seed"``, ``"seed[3]"``).
    :param others: the other accepted forms, for the message (``", a list of 4 ..."``).
    :raises TypeError: not an integer. :raises ValueError: outside [0, 2**63).
    """
    if seed is None:
        return None
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)):
        raise TypeError(
            f"{name} = {_show(seed)} ({type(seed).__name__}) must be an integer in "
            f"[0, 2**63){others} or None, e.g. seed=0"
        )
    value = int(seed)
    if not 0 <= value < SEED_LIMIT:
        raise ValueError(f"{name} = {value} must lie in [0, 2**63), e.g. seed=0")
    return value


def vector_seeds(seed: Any, num_envs: int) -> list[int | None] | None:
    """One seed per env of a vector env: s -> [s, s + 1, ...]; a sequence is checked.

    :param seed: None, an integer s (env i gets s + i), or a list, tuple or 1-D array of
        ``num_envs`` integers or Nones.
    :param num_envs: the number of envs.
    :return: the list of seeds, or None for no seeding.
    :raises TypeError: a seed that is not an integer, or a seed container of the wrong
        kind. :raises ValueError: out of range, or a sequence of the wrong length.
    """
    if seed is None:
        return None
    if (isinstance(seed, np.ndarray) and seed.ndim == 1) or (
        isinstance(seed, Sequence) and not isinstance(seed, (str, bytes))
    ):
        if len(seed) != num_envs:
            raise ValueError(
                f"seed is a sequence of {len(seed)} seeds; pass one per env ({num_envs}) "
                "or one integer s (env i gets s + i)"
            )
        return [check_seed(s, f"seed[{i}]") for i, s in enumerate(seed)]
    first = check_seed(seed, others=f", a list of {num_envs} such integers or Nones,")
    if first + num_envs - 1 >= SEED_LIMIT:
        raise ValueError(
            f"seed = {first} gives env {num_envs - 1} the seed {first + num_envs - 1}, "
            f"outside [0, 2**63); pass a seed <= {SEED_LIMIT - num_envs}"
        )
    return [first + i for i in range(num_envs)]


# --- reset options --------------------------------------------------------------------
def check_reset_options(options: Any) -> Mapping[str, Any]:
    """The reset options as a mapping (empty for None); only ``"reference"`` is known.

    :param options: None or a dict such as ``{"reference": "step"}``.
    :raises TypeError: not a dict. :raises ValueError: unknown keys.
    """
    if options is None:
        return {}
    if not isinstance(options, Mapping):
        raise TypeError(
            f"options = {_show(options)} ({type(options).__name__}) must be a dict or None; "
            "the only option is 'reference', e.g. options={'reference': 'step'}"
        )
    unknown = sorted(_show(key) for key in options if key != "reference")
    if unknown:
        raise ValueError(
            f"unknown reset option(s) {', '.join(unknown)}; the only option is "
            "'reference' (an id of " + ", ".join(REFERENCE_IDS) + " or a Reference)"
        )
    return options


# --- actions --------------------------------------------------------------------------
# ``fix`` below is the end of every action message: the action space and what to pass.
def _not_real(what: str, value: Any, fix: str) -> TypeError:
    return TypeError(f"{what} = {_show(value)} ({type(value).__name__}) is not a real "
                     f"number; {fix}")


def _check_leaves(value: Any, what: str, fix: str, depth: int = 0) -> None:
    """Every element of a nested list/tuple/array is a real number (not a bool)."""
    if isinstance(value, (list, tuple)):
        if depth > _MAX_DEPTH:
            raise ValueError(f"{what} is nested more than {_MAX_DEPTH} lists deep; {fix}")
        for element in value:
            _check_leaves(element, what, fix, depth + 1)
    elif isinstance(value, np.ndarray):
        _check_dtype(value, value, what, fix)
    elif not _is_real(value):
        raise TypeError(f"{what} holds {_show(value)} ({type(value).__name__}), not a real "
                        f"number; {fix}")


def _check_dtype(arr: np.ndarray, shown: Any, what: str, fix: str) -> None:
    """``arr`` holds real numbers: a real dtype, or an object array of real numbers."""
    kind = arr.dtype.kind
    if kind in _REAL_KINDS:
        return
    if kind == "O":
        for element in arr.flat:
            if not _is_real(element):
                raise TypeError(f"{what} holds {_show(element)} ({type(element).__name__}), "
                                f"not a real number; {fix}")
        return
    raise TypeError(f"{what} = {_show(shown)} has dtype {arr.dtype}, which is not a real "
                    f"number type; {fix}")


def _real_array(value: Any, what: str, fix: str) -> np.ndarray:
    """``value`` as an ndarray of real numbers (ints, floats; object arrays checked)."""
    if isinstance(value, np.ndarray):
        _check_dtype(value, value, what, fix)
        return value
    if _is_real(value):
        return np.asarray(value)
    if isinstance(value, (list, tuple)):
        _check_leaves(value, what, fix)
    elif not hasattr(value, "__array__"):  # numpy scalars and tensors have __array__
        raise _not_real(what, value, fix)
    try:
        arr = np.asarray(value)
    except Exception as err:  # noqa: BLE001 - e.g. ragged lists, a tensor with grad
        raise ValueError(f"{what} = {_show(value)} is not an array of numbers ({err}); "
                         f"{fix}") from None
    _check_dtype(arr, value, what, fix)
    return arr


def _to_float(value: Any, what: str) -> float:
    try:
        return float(value)
    except OverflowError:  # a Python int beyond float range (10**400)
        raise ValueError(
            f"{what} = {_show(value)} is too large for a float; pass a number in [-1, 1] "
            "(finite values outside are clipped)"
        ) from None


def scalar_action(action: Any) -> float:
    """The scalar env's action as a float (the slow path of ``PAMTrackEnv.step``).

    :param action: a real number, or an array / list / tuple of one, shape (1,) or ().
    :raises TypeError: not a real number (bool, complex, string, None, dict, ...).
    :raises ValueError: a shape other than (1,) or ().
    """
    if _is_real(action):
        return _to_float(action, "action")
    arr = _real_array(action, "action", _SCALAR_FIX)
    if arr.shape not in ((1,), ()):
        raise ValueError(f"action = {_show(action)} has shape {arr.shape}; {_SCALAR_FIX}")
    return _to_float(arr.reshape(1)[0], "action")


def vector_actions(actions: Any, num_envs: int) -> np.ndarray:
    """The vector env's actions as a float64 array of shape (num_envs,).

    :param actions: real numbers of shape (num_envs, 1) (the action space) or (num_envs,).
    :raises TypeError: not real numbers. :raises ValueError: another shape.
    """
    if type(actions) is np.ndarray and actions.dtype.kind in _REAL_KINDS:
        arr = actions
    else:
        arr = _real_array(actions, "actions", _vector_fix(num_envs))
    if arr.shape != (num_envs,):
        if arr.shape != (num_envs, 1):
            raise ValueError(f"actions have shape {arr.shape}; {_vector_fix(num_envs)}")
        arr = arr.reshape(num_envs)
    try:
        return np.asarray(arr, dtype=np.float64)
    except OverflowError:  # Python ints beyond float range, in an object array
        raise ValueError(
            f"actions = {_show(actions)} hold an integer too large for a float; pass "
            "numbers in [-1, 1] (finite values outside are clipped)"
        ) from None


def _vector_fix(num_envs: int) -> str:
    return (f"the vector env's action space is Box(-1.0, 1.0, ({num_envs}, 1), float32): "
            f"pass a float array of shape ({num_envs}, 1) or ({num_envs},)")
