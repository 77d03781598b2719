"""A trained SB3 policy's deterministic action as a compiled kernel, row by row.

:class:`pam_gym.baselines.policy.PolicyController` must give rig i of a batch, bit for
bit, the action that rig gets alone. ``model.predict`` on an (n, 9) batch cannot: torch's
matrix products sum in an order that depends on the batch size (:func:`batch_dependence`
measures it; for the shipped agents at n = 1024 it is up to a few 1e-6, the last column
of ``python -m pam_gym.controllers.speed``). :func:`compile_actor` therefore reads
the actor's layers out of the policy once and :class:`CompiledActor` evaluates them in
numba, one row after another with one fixed summation order (each output starts at 0,
adds ``x_k W_jk`` for k = 0, 1, ... in float32, then the bias), so a row's result cannot
depend on the other rows, on the batch size or on the thread count. It agrees with
``model.predict`` to float32 rounding (``tests/test_baselines.py`` states the bound).

What is compiled, per algorithm (deterministic actions, SB3 2.x):

=========  ==================================================================  ==========
algorithm  layers                                                              then
=========  ==================================================================  ==========
PPO, A2C   ``mlp_extractor.policy_net``, ``action_net`` (the Gaussian's mean)   clip
SAC        ``actor.latent_pi``, ``actor.mu``, then tanh (the squashed mode)    unscale
TD3        ``actor.mu`` (ends in tanh)                                         unscale
=========  ==================================================================  ==========

behind a flatten feature extractor, with layers ``Linear``, ``ReLU``, ``Tanh``,
``Hardtanh`` and ``Identity``; "then" is what ``predict`` does afterwards (clip to the
action space, or map [-1, 1] onto it as the policy's ``unscale_action`` does). Any other
architecture gives None, and the controller falls back to ``model.predict`` one row at a
time (exact per rig, slower).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numba import njit
from numpy.typing import NDArray

__all__ = ["CompiledActor", "batch_dependence", "compile_actor"]

_LINEAR, _RELU, _TANH, _HARDTANH = 0, 1, 2, 3


@njit(cache=True)
def _forward(x: np.ndarray, ops: np.ndarray, weights: np.ndarray, width: int,
             unscale: bool, low: np.ndarray, high: np.ndarray, out: np.ndarray) -> None:
    """Run the layer list ``ops`` (rows: code, inputs, outputs, offset into ``weights``)
    on every row of ``x`` (float32), then ``predict``'s clip or unscale (float32, as
    SB3 computes them), writing ``out``; one row at a time."""
    a = np.empty(width, np.float32)
    b = np.empty(width, np.float32)
    zero, one, half = np.float32(0.0), np.float32(1.0), np.float32(0.5)
    for i in range(x.shape[0]):
        dim = x.shape[1]
        for j in range(dim):
            a[j] = x[i, j]
        for o in range(ops.shape[0]):
            code, k_in, k_out, off = ops[o, 0], ops[o, 1], ops[o, 2], ops[o, 3]
            if code == _LINEAR:  # weights: W^T (k_in x k_out) row-major, then the bias
                w = weights[off:off + k_in * k_out].reshape((k_in, k_out))
                bias = weights[off + k_in * k_out:off + k_in * k_out + k_out]
                for j in range(k_out):
                    b[j] = zero
                for k in range(k_in):
                    xk = a[k]
                    for j in range(k_out):
                        b[j] += xk * w[k, j]
                for j in range(k_out):
                    a[j] = b[j] + bias[j]
                dim = k_out
            elif code == _RELU:
                for j in range(dim):
                    if a[j] < zero:
                        a[j] = zero
            elif code == _TANH:
                for j in range(dim):
                    a[j] = math.tanh(a[j])
            else:  # _HARDTANH: weights[off], weights[off + 1] are min and max
                lo, hi = weights[off], weights[off + 1]
                for j in range(dim):
                    if a[j] < lo:
                        a[j] = lo
                    elif a[j] > hi:
                        a[j] = hi
        for j in range(dim):
            if unscale:  # BasePolicy.unscale_action: low + 0.5 (a + 1) (high - low)
                out[i, j] = low[j] + half * (a[j] + one) * (high[j] - low[j])
            else:  # np.clip(a, low, high)
                out[i, j] = min(max(a[j], low[j]), high[j])


class CompiledActor:
    """The deterministic action of a policy as a compiled layer list (module docstring).

    :param layers: ``(code, parameters)`` pairs: ``("linear", (W, b))`` with W of shape
        (outputs, inputs), ``("relu", ())``, ``("tanh", ())``, ``("hardtanh", (lo, hi))``.
    :param in_dim: observation size.
    :param post: ``"clip"`` or ``"unscale"``: what ``predict`` does to the raw output
        (clip to the action space, or ``BasePolicy.unscale_action``'s map of [-1, 1] onto
        it, computed in float32 as numpy computes it there).
    :param action_space: the policy's action space (a Box).
    """

    def __init__(self, layers: list[tuple[str, tuple[Any, ...]]], in_dim: int, post: str,
                 action_space: Any) -> None:
        ops, chunks, offset, dim, width = [], [], 0, in_dim, in_dim
        codes = {"linear": _LINEAR, "relu": _RELU, "tanh": _TANH, "hardtanh": _HARDTANH}
        for kind, params in layers:
            if kind == "linear":
                w, bias = (np.asarray(t, np.float32) for t in params)
                if w.shape[1] != dim:
                    raise ValueError(f"a linear layer takes {w.shape[1]} inputs after a "
                                     f"layer of {dim} outputs")
                chunk = np.concatenate([np.ascontiguousarray(w.T).ravel(), bias.ravel()])
                ops.append((_LINEAR, dim, w.shape[0], offset))
                dim = w.shape[0]
                width = max(width, dim)
            elif kind == "hardtanh":
                chunk = np.asarray(params, np.float32)
                ops.append((_HARDTANH, dim, dim, offset))
            else:
                chunk = np.zeros(0, np.float32)
                ops.append((codes[kind], dim, dim, offset))
            chunks.append(chunk)
            offset += chunk.size
        self.ops = np.array(ops, np.int64)
        self.weights = np.concatenate(chunks).astype(np.float32)
        self.width = width
        self.in_dim = in_dim
        self.out_dim = dim
        self.post = post
        self._low = np.ascontiguousarray(action_space.low, np.float32)
        self._high = np.ascontiguousarray(action_space.high, np.float32)

    def __call__(self, obs: NDArray[np.float32]) -> NDArray[np.float32]:
        """What ``model.predict(obs, deterministic=True)`` returns for each row of
        ``obs`` ((n, in_dim) float32), float32 (n, out_dim)."""
        out = np.empty((obs.shape[0], self.out_dim), np.float32)
        _forward(obs, self.ops, self.weights, self.width, self.post == "unscale",
                 self._low, self._high, out)
        return out


def _layers_of(modules: Any) -> list[tuple[str, tuple[Any, ...]]] | None:
    """The supported layer list of a module sequence, or None."""
    from torch import nn

    seq = list(modules) if isinstance(modules, nn.Sequential) else [modules]
    layers: list[tuple[str, tuple[Any, ...]]] = []
    for m in seq:
        if isinstance(m, nn.Linear):
            w = m.weight.detach().cpu().numpy()
            b = (m.bias.detach().cpu().numpy() if m.bias is not None
                 else np.zeros(w.shape[0], np.float32))
            layers.append(("linear", (w, b)))
        elif isinstance(m, nn.ReLU):
            layers.append(("relu", ()))
        elif isinstance(m, nn.Tanh):
            layers.append(("tanh", ()))
        elif isinstance(m, nn.Hardtanh):
            layers.append(("hardtanh", (float(m.min_val), float(m.max_val))))
        elif isinstance(m, nn.Identity):
            continue
        elif isinstance(m, nn.Sequential):
            inner = _layers_of(m)
            if inner is None:
                return None
            layers += inner
        else:
            return None
    return layers


def compile_actor(model: Any) -> CompiledActor | None:
    """The deterministic actor of an SB3 ``model`` (PPO, A2C, SAC, TD3) as a
    :class:`CompiledActor`, or None when its architecture is not one the module
    docstring lists."""
    from gymnasium import spaces
    from stable_baselines3.common.distributions import (
        DiagGaussianDistribution,
        SquashedDiagGaussianDistribution,
        StateDependentNoiseDistribution,
    )
    from stable_baselines3.common.policies import ActorCriticPolicy
    from stable_baselines3.common.torch_layers import FlattenExtractor

    policy = model.policy
    obs_space, act_space = policy.observation_space, policy.action_space
    if not (isinstance(obs_space, spaces.Box) and len(obs_space.shape) == 1
            and isinstance(act_space, spaces.Box) and len(act_space.shape) == 1):
        return None
    post = "unscale" if policy.squash_output else "clip"

    def squashed(dist: Any) -> bool | None:
        """True: the mode is tanh(mean); False: the mean; None: not a Gaussian."""
        if isinstance(dist, SquashedDiagGaussianDistribution):
            return True
        if isinstance(dist, StateDependentNoiseDistribution):
            return dist.bijector is not None
        if isinstance(dist, DiagGaussianDistribution):
            return False
        return None

    if isinstance(policy, ActorCriticPolicy):  # PPO, A2C
        extractor = (policy.features_extractor if policy.share_features_extractor
                     else policy.pi_features_extractor)
        head = [policy.mlp_extractor.policy_net, policy.action_net]
        tanh = squashed(policy.action_dist)
    elif hasattr(policy, "actor") and hasattr(policy.actor, "latent_pi"):  # SAC
        actor = policy.actor
        extractor = actor.features_extractor
        head = [actor.latent_pi, actor.mu]
        tanh = squashed(actor.action_dist)
    elif hasattr(policy, "actor") and hasattr(policy.actor, "mu"):  # TD3
        extractor = policy.actor.features_extractor
        head = [policy.actor.mu]
        tanh = False
    else:
        return None
    if not isinstance(extractor, FlattenExtractor) or tanh is None:
        return None
    layers: list[tuple[str, tuple[Any, ...]]] = []
    for part in head:
        got = _layers_of(part)
        if got is None:
            return None
        layers += got
    if tanh:
        layers.append(("tanh", ()))
    if not layers or layers[0][0] != "linear":
        return None
    try:
        actor_fn = CompiledActor(layers, obs_space.shape[0], post, act_space)
    except ValueError:
        return None
    return actor_fn if actor_fn.out_dim == act_space.shape[0] else None


def batch_dependence(model: Any, n: int = 4096, seed: int = 0) -> float:
    """How far ``model.predict`` on a batch of ``n`` random observations (standard
    normal, float32) lies from the same observations one at a time: the largest
    absolute difference of the actions (0.0 if torch happened to agree)."""
    rng = np.random.default_rng(seed)
    shape = model.policy.observation_space.shape
    obs = rng.standard_normal((n, *shape)).astype(np.float32)
    together, _ = model.predict(obs, deterministic=True)
    alone = np.concatenate([model.predict(o[None], deterministic=True)[0] for o in obs])
    return float(np.max(np.abs(np.asarray(together, np.float64) - alone)))
