"""What ``step`` of ``PAM-Joint-v0`` accepts: the two valves' actions.

Seeds and reset options are checked as PAM-Track-v0's (:mod:`pam_gym.inputs`:
:func:`~pam_gym.inputs.check_seed`, :func:`~pam_gym.inputs.vector_seeds`,
:func:`~pam_gym.inputs.check_reset_options`); the actions here with the same rules on
another shape. An action is real numbers (Python or numpy ints and floats, not bools,
complex numbers or strings) as a numpy array, a list or tuple, or anything with
``__array__`` (a torch tensor): shape (2,) for the scalar env (valve 1, valve 2), (n, 2)
for a vector env of n. Anything else raises ``TypeError`` (not real numbers) or
``ValueError`` (another shape) before anything changes; NaN and inf are refused by the
kernel (``ValueError``), finite values outside [-1, 1] are clipped.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from pam_gym.inputs import _real_array, _show

__all__ = ["joint_action", "joint_vector_actions"]

_SCALAR_FIX = ("PAM-Joint-v0's action space is Box(-1.0, 1.0, (2,), float32) (valve 1, "
               "valve 2): pass a float array of shape (2,) or a list of two numbers")


def joint_action(action: Any) -> tuple[float, float]:
    """The scalar env's action as two floats (valve 1, valve 2).

    :param action: real numbers of shape (2,).
    :raises TypeError: not real numbers. :raises ValueError: another shape, or a number
        too large for a float.
    """
    arr = _real_array(action, "action", _SCALAR_FIX)
    if arr.shape != (2,):
        raise ValueError(f"action = {_show(action)} has shape {arr.shape}; {_SCALAR_FIX}")
    try:
        return float(arr[0]), float(arr[1])
    except OverflowError:
        raise ValueError(f"action = {_show(action)} holds an integer too large for a float; "
                         "pass numbers in [-1, 1] (finite values outside are clipped)") from None


def joint_vector_actions(actions: Any, num_envs: int) -> np.ndarray:
    """The vector env's actions as a float64 array of shape (num_envs, 2).

    :raises TypeError: not real numbers. :raises ValueError: another shape.
    """
    fix = (f"the vector env's action space is Box(-1.0, 1.0, ({num_envs}, 2), float32): pass "
           f"a float array of shape ({num_envs}, 2)")
    arr = _real_array(actions, "actions", fix)
    if arr.shape != (num_envs, 2):
        raise ValueError(f"actions have shape {arr.shape}; {fix}")
    try:
        return np.ascontiguousarray(arr, dtype=np.float64)
    except OverflowError:
        raise ValueError(f"actions = {_show(actions)} hold an integer too large for a float; "
                         "pass numbers in [-1, 1] (finite values outside are clipped)") from None
