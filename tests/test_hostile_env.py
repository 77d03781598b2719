"""PAM-Track-v0 under careless and hostile ``reset``/``step`` input (issue 9, the env side).

Every bad seed, reset option or action is refused with a ``TypeError`` (the wrong kind of
value) or a ``ValueError`` (the right kind, a wrong value) naming it, before anything
changes; a step after the episode ended raises Gymnasium's ``ResetNeeded`` until reset.
The replays come first, then hypothesis fuzzes of both envs that hold every refusal and
every acceptance to an oracle written out here from the manual (the docstring of
``PAMTrackEnv``), not from ``pam_gym.inputs``.
"""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.error import ResetNeeded
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

import pam_gym  # noqa: F401 - registers PAM-Track-v0
from pam_gym import kernel
from pam_gym.env import PAMTrackEnv
from pam_gym.references import REFERENCE_IDS, hold
from pam_gym.vector_env import PAMTrackVectorEnv

N = 3  # envs of the vector env under test
U_MAX_V = 2.5  # valve command at action 1, V (PAMParams.u_max)


def _env(**kwargs: Any) -> PAMTrackEnv:
    env = PAMTrackEnv(reference="step", **kwargs)
    env.reset(seed=0)
    return env


def _venv(**kwargs: Any) -> PAMTrackVectorEnv:
    venv = PAMTrackVectorEnv(num_envs=N, reference="step", **kwargs)
    venv.reset(seed=0)
    return venv


# --- item 6: seeds are integers in [0, 2**63) -----------------------------------------
@pytest.mark.parametrize("seed", [1.5, 1.0, True, np.bool_(False), "1", {1: 2}, np.float64(2.0)])
def test_a_seed_that_is_not_an_integer_is_refused_by_both_envs(seed: Any) -> None:
    with pytest.raises(TypeError, match=r"seed = .* must be an integer in \[0, 2\*\*63\)"):
        PAMTrackEnv().reset(seed=seed)
    with pytest.raises(TypeError, match=r"seed.* must be an integer in \[0, 2\*\*63\)"):
        PAMTrackVectorEnv(num_envs=N).reset(seed=seed)


def test_a_vector_seed_of_1_5_is_refused_instead_of_becoming_1() -> None:
    with pytest.raises(TypeError, match=r"seed\[1\] = 1.5 \(float\) must be an integer"):
        PAMTrackVectorEnv(num_envs=N).reset(seed=[0, 1.5, 2])
    with pytest.raises(TypeError, match=r"seed = 1.5 \(float\)"):
        PAMTrackVectorEnv(num_envs=N).reset(seed=1.5)


@pytest.mark.parametrize("seed", [-1, 2**63, 2**64 + 5])
def test_a_seed_outside_0_to_2_pow_63_is_refused_by_both_envs(seed: int) -> None:
    with pytest.raises(ValueError, match=rf"seed = {seed} must lie in \[0, 2\*\*63\)"):
        PAMTrackEnv().reset(seed=seed)
    with pytest.raises(ValueError, match=rf"seed = {seed} must lie in \[0, 2\*\*63\)"):
        PAMTrackVectorEnv(num_envs=N).reset(seed=seed)


def test_the_vector_envs_last_seed_s_plus_n_minus_1_must_stay_below_2_pow_63() -> None:
    venv = PAMTrackVectorEnv(num_envs=N)
    with pytest.raises(ValueError, match=rf"gives env {N - 1} the seed {2**63}"):
        venv.reset(seed=2**63 - N + 1)
    venv.reset(seed=2**63 - N)  # the largest that fits


def test_numpy_integer_seeds_give_the_episode_of_the_same_python_int() -> None:
    # Gymnasium's own seeding refuses numpy integers; pam-gym takes them as the int.
    a, b = PAMTrackEnv(), PAMTrackEnv()
    assert np.array_equal(a.reset(seed=np.int64(7))[0], b.reset(seed=7)[0])
    assert a.reference.name == b.reference.name
    va, vb = PAMTrackVectorEnv(num_envs=N), PAMTrackVectorEnv(num_envs=N)
    assert np.array_equal(va.reset(seed=np.arange(4, 4 + N))[0], vb.reset(seed=4)[0])
    assert np.array_equal(va.reset(seed=np.uint8(4))[0], vb.reset(seed=[4, 5, 6])[0])


def test_a_seed_list_needs_one_integer_or_none_per_env() -> None:
    venv = PAMTrackVectorEnv(num_envs=N)
    with pytest.raises(ValueError, match=rf"sequence of 2 seeds; pass one per env \({N}\)"):
        venv.reset(seed=[1, 2])
    with pytest.raises(TypeError, match=r"seed\[0\] = True \(bool\)"):
        venv.reset(seed=(True, 1, 2))
    venv.reset(seed=[1, None, 2])


@pytest.mark.parametrize("action", ["0.5", b"0.5", np.array(["0.5"]), ["0.5"], np.str_("0.5")])
def test_a_string_action_is_refused_instead_of_read_as_a_number(action: Any) -> None:
    env = _env()
    with pytest.raises(TypeError, match=r"action.*not a real number.*action space is "
                                        r"Box\(-1.0, 1.0, \(1,\), float32\)"):
        env.step(action)
    venv = _venv()
    with pytest.raises(TypeError, match=r"actions.*not a real number.*action space is "
                                        rf"Box\(-1.0, 1.0, \({N}, 1\), float32\)"):
        venv.step([action] * N if isinstance(action, (str, bytes)) else np.repeat(action, N))


@pytest.mark.parametrize("action", [True, np.array([False]), [True], np.bool_(True)])
def test_a_boolean_action_is_refused_not_read_as_0_or_1(action: Any) -> None:
    with pytest.raises(TypeError, match="not a real number"):
        _env().step(action)


@pytest.mark.parametrize(
    "action",
    [0.25, np.float16(0.25), np.float32(0.25), np.float64(0.25), [0.25],
     (0.25,), np.array(0.25), np.array([0.25]), np.array([0.25], np.float16),
     np.array([0.25], dtype=object), 1, np.int8(1), np.array([1], np.uint8), [np.float32(1)]],
    ids=repr,
)
def test_numbers_lists_tuples_and_arrays_of_any_real_dtype_are_the_same_action(
        action: Any) -> None:
    env, twin = _env(), _env()
    obs, rew, _, _, info = env.step(action)
    value = float(np.asarray(action, dtype=np.float64).reshape(-1)[0])
    obs2, rew2, _, _, info2 = twin.step(np.array([value], np.float32))
    assert info["voltage"] == value * U_MAX_V
    assert np.array_equal(obs, obs2) and rew == rew2 and info == info2


class _ArrayLike:
    """Any object with ``__array__`` (a torch tensor, a pandas Series) is an array."""

    def __init__(self, values: list) -> None:
        self.values = values

    def __array__(self, dtype: Any = None, copy: Any = None) -> np.ndarray:
        return np.asarray(self.values, dtype=dtype)


def test_objects_with_dunder_array_are_actions_checked_like_arrays() -> None:
    assert _env().step(_ArrayLike([0.5]))[4]["voltage"] == 1.25
    assert np.array_equal(_venv().step(_ArrayLike([[0.5]] * N))[4]["voltage"], [1.25] * N)
    with pytest.raises(TypeError, match="has dtype bool, which is not a real number type"):
        _env().step(_ArrayLike([True]))
    with pytest.raises(TypeError, match="has dtype <U3"):
        _venv().step(_ArrayLike(["0.5"] * N))


@pytest.mark.parametrize("shape", [(1, 1), (2,), (0,), (1, 1, 1)])
def test_an_action_of_another_shape_than_1_or_scalar_is_refused(shape: tuple) -> None:
    with pytest.raises(ValueError, match=rf"has shape \({shape[0]},"):
        _env().step(np.zeros(shape, np.float32))


@pytest.mark.parametrize("shape", [(1, N), (N, 2), (N, 1, 1), (), (2 * N,)])
def test_vector_actions_must_have_shape_n_1_or_n(shape: tuple) -> None:
    venv = _venv()
    with pytest.raises(ValueError, match=r"actions have shape"):
        venv.step(np.zeros(shape, np.float32))
    venv.step(np.zeros((N, 1), np.float32))
    venv.step([0.0] * N)
    venv.step([[0.1]] * N)


# --- item 10: tracebacks become messages ----------------------------------------------
@pytest.mark.parametrize("options", [["reference"], 42, "reference", ("reference", "step")])
def test_reset_options_that_are_not_a_dict_say_so(options: Any) -> None:
    for env in (PAMTrackEnv(), PAMTrackVectorEnv(num_envs=N)):
        with pytest.raises(TypeError, match=r"options = .* must be a dict or None; the only "
                                            r"option is 'reference'"):
            env.reset(options=options)


def test_reset_options_with_mixed_key_types_name_the_unknown_keys() -> None:
    with pytest.raises(ValueError, match=r"unknown reset option\(s\) 'x', 1"):
        PAMTrackEnv().reset(options={1: "a", "x": 2, "reference": "step"})


def test_a_reference_option_of_none_is_refused_not_ignored() -> None:
    with pytest.raises(ValueError, match="reference must be an id"):
        PAMTrackEnv().reset(options={"reference": None})


@pytest.mark.parametrize("action", [1j, np.complex128(0.5), np.array([0.5 + 0j]),
                                    {"valve": 0.5}, {0.5}, object()])
def test_complex_and_dict_actions_are_refused_naming_the_type_and_the_action_space(
        action: Any) -> None:
    with pytest.raises(TypeError, match=r"\((complex|dict|set|object)\) is not a real number"
                                        r"|dtype complex128, which is not a real"):
        _env().step(action)
    with pytest.raises(TypeError, match=rf"Box\(-1.0, 1.0, \({N}, 1\), float32\)"):
        _venv().step([action] * N)


def test_a_refused_reset_or_step_changes_nothing() -> None:
    env, twin = _env(randomize=True), _env(randomize=True)
    env.step(np.array([0.3], np.float32))
    twin.step(np.array([0.3], np.float32))
    for bad in ({"seed": 5, "options": 42}, {"seed": 5, "options": {"reference": "nope"}},
                {"seed": 1.5}):
        with pytest.raises((TypeError, ValueError)):
            env.reset(**bad)  # a seeded reset that fails must not reseed np_random
    for bad in ("0.5", None, [0.1, 0.2], np.array([math.nan])):
        with pytest.raises((TypeError, ValueError)):
            env.step(bad)
    assert env.unwrapped.np_random.bit_generator.state == twin.np_random.bit_generator.state
    for _ in range(600):  # past a noise-block refill: the generators stayed in step
        a, b = env.step(np.array([0.3], np.float32)), twin.step(np.array([0.3], np.float32))
        assert np.array_equal(a[0], b[0]) and a[1:] == b[1:]
    venv, vtwin = _venv(randomize=True), _venv(randomize=True)
    with pytest.raises(TypeError):
        venv.reset(seed=9, options=["reference"])
    with pytest.raises(ValueError):
        venv.reset(seed=9, options={"reference": ["step", "nope", "step"]})
    for _ in range(3):
        a, b = venv.step(np.full((N, 1), 0.3)), vtwin.step(np.full((N, 1), 0.3))
        assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])


@pytest.mark.parametrize("num_envs", [0, -3, True, 2.0, 2.5, "4", None])
@pytest.mark.parametrize("mode", [None, "vector_entry_point"])
def test_make_vec_of_the_native_env_refuses_a_bad_num_envs(num_envs: Any,
                                                           mode: str | None) -> None:
    # ("sync" and "async" are built by Gymnasium itself, which calls no pam-gym code for
    # num_envs = 0; see the report of issue 9.)
    with pytest.raises(ValueError, match=rf"num_envs = {num_envs!r} must be an integer >= 1"):
        gym.make_vec("PAM-Track-v0", num_envs=num_envs, vectorization_mode=mode)


# --- item 11: a missing action is named, not reported as "nan" ------------------------
def test_action_none_is_a_type_error_naming_none() -> None:
    with pytest.raises(TypeError, match=r"action = None \(NoneType\) is not a real number"):
        _env().step(None)
    with pytest.raises(TypeError, match=r"actions = None \(NoneType\) is not a real number"):
        _venv().step(None)
    with pytest.raises(TypeError, match=r"actions holds None"):
        _venv().step([0.0, None, 0.0])


# --- item 12: no step after the episode ended -----------------------------------------
def test_a_step_after_truncation_raises_reset_needed_until_reset() -> None:
    env = PAMTrackEnv(reference=hold(0.01, 0.005), fidelity="ideal")  # 5 steps at 1 kHz
    env.reset(seed=0)
    for k in range(1, 6):
        _, _, terminated, truncated, info = env.step(np.zeros(1, np.float32))
        assert truncated == (k == 5) and not terminated
    assert info["t"] == 0.005
    for _ in range(2):  # and it stays refused
        with pytest.raises(ResetNeeded, match=r"call reset\(\) before step\(\): the episode "
                                              r"ended at t = 0.005 s \(truncated"):
            env.step(np.zeros(1, np.float32))
    assert env.unwrapped._sim[kernel.TIME] == 0.005  # time did not run past the end
    env.reset()
    assert env.step(np.zeros(1, np.float32))[4]["t"] == 0.001


def test_a_step_after_termination_raises_reset_needed() -> None:
    env = _env(fidelity="ideal")
    env._sim[kernel.X] = -6e-3  # below the physical range: the next step terminates
    assert env.step(np.zeros(1, np.float32))[2]
    with pytest.raises(ResetNeeded, match=r"ended at t = 0.001 s \(terminated"):
        env.step(np.zeros(1, np.float32))


def test_gym_make_wrappers_pass_the_reset_needed_through() -> None:
    env = gym.make("PAM-Track-v0", reference=hold(0.01, 0.002))
    env.reset(seed=0)
    env.step(np.zeros(1, np.float32))
    assert env.step(np.zeros(1, np.float32))[3]
    with pytest.raises(ResetNeeded, match=r"call reset\(\)"):
        env.step(np.zeros(1, np.float32))


@pytest.mark.parametrize("mode", ["sync", "native"])
def test_vector_envs_autoreset_so_time_never_runs_past_the_reference(mode: str) -> None:
    ref = hold(0.01, 0.004)  # 4 steps at 1 kHz
    if mode == "native":
        venv = PAMTrackVectorEnv(num_envs=2, reference=ref)
    else:  # Gymnasium's SyncVectorEnv over the scalar env: it resets after the end
        venv = gym.make_vec("PAM-Track-v0", num_envs=2, vectorization_mode="sync",
                            reference=ref)
    venv.reset(seed=0)
    times, ends = [], 0
    for _ in range(14):  # three episodes and a bit
        _, _, term, trunc, info = venv.step(np.zeros((2, 1), np.float32))
        times.append(info["t"].copy())
        ends += int(trunc.sum() + term.sum())
    assert ends == 6 and np.max(times) == 0.004
    assert [t[0] for t in times[:6]] == [0.001, 0.002, 0.003, 0.004, 0.0, 0.001]
    venv.close()


# --- fuzz: anything goes in, only clear errors come out -------------------------------
_SCALARS = st.one_of(
    st.none(), st.booleans(), st.integers(), st.integers(-2, 2),
    st.floats(allow_nan=True, allow_infinity=True), st.floats(-1.5, 1.5), st.text(max_size=4),
    st.binary(max_size=3), st.complex_numbers(max_magnitude=2.0),
    st.sampled_from([np.float32(0.5), np.int64(-1), np.bool_(True), np.complex64(1j),
                     np.str_("0.1"), np.uint8(1), np.float16(-0.75), np.float64("nan")]),
)
_DTYPES = st.sampled_from([np.float16, np.float32, np.float64, np.int8, np.int64, np.uint16,
                           np.bool_, np.complex128, "U3", "S2", "M8[s]"])
_ARRAYS = st.one_of(
    hnp.arrays(_DTYPES, hnp.array_shapes(min_dims=0, max_dims=3, min_side=0, max_side=4)),
    hnp.arrays(_DTYPES, st.sampled_from([(1,), (), (N,), (N, 1)])),
    hnp.arrays(object, st.sampled_from([(1,), (N,), (N, 1)]),
               elements=st.one_of(st.floats(-2, 2), st.none(), st.text(max_size=2),
                                  st.booleans(), st.integers(-3, 3))),
)
_ANYTHING = st.recursive(
    st.one_of(_SCALARS, _ARRAYS),
    lambda inner: st.one_of(st.lists(inner, max_size=4),
                            st.lists(inner, max_size=4).map(tuple),
                            st.dictionaries(st.text(max_size=3), inner, max_size=2)),
    max_leaves=6,
)
_CLEAR_ERRORS = (TypeError, ValueError)


def _real_scalar(x: Any) -> bool:
    """The manual's "real number": a Python or numpy int or float, not a bool."""
    return isinstance(x, (int, float, np.integer, np.floating)) and not isinstance(x, bool)


def _action_values(x: Any, shapes: tuple[tuple[int, ...], ...]) -> list[float] | None:
    """What the manual says ``step`` must accept as float values, or None for a refusal.

    Real numbers only (dtypes int/uint/float, object arrays and lists of real numbers),
    a shape in ``shapes``, finite.
    """
    def leaves_real(v: Any) -> bool:
        if isinstance(v, (list, tuple)):
            return all(leaves_real(e) for e in v)
        if isinstance(v, np.ndarray):
            return v.dtype.kind in "iuf" or (
                v.dtype.kind == "O" and all(_real_scalar(e) for e in v.flat))
        return _real_scalar(v)

    if not leaves_real(x):
        return None
    try:
        arr = np.asarray(x, dtype=np.float64)
    except (ValueError, OverflowError):  # ragged, or an int beyond float range
        return None
    if arr.shape not in shapes or not np.all(np.isfinite(arr)):
        return None
    return arr.reshape(-1).tolist()


def _assert_clear(err: BaseException) -> None:
    assert isinstance(err, _CLEAR_ERRORS), f"{type(err).__name__}: {err}"
    assert len(str(err)) > 20


@settings(max_examples=300, deadline=None)
@given(action=_ANYTHING)
def test_fuzz_scalar_step_accepts_exactly_the_documented_actions(action: Any) -> None:
    env = _FUZZ_ENV
    env.reset(seed=0)
    expected = _action_values(action, ((1,), ()))
    try:
        _, _, _, _, info = env.step(action)
    except Exception as err:  # noqa: BLE001 - the type is what is under test
        _assert_clear(err)
        assert expected is None, f"refused a valid action {action!r}: {err}"
        assert env._sim[kernel.TIME] == 0.0  # nothing was stepped
        return
    assert expected is not None, f"silently accepted {action!r}"
    assert info["t"] == 0.001
    assert info["voltage"] == min(max(expected[0], -1.0), 1.0) * U_MAX_V


@settings(max_examples=300, deadline=None)
@given(actions=st.one_of(_ANYTHING, hnp.arrays(_DTYPES, st.sampled_from([(N,), (N, 1)]))))
def test_fuzz_vector_step_accepts_exactly_the_documented_actions(actions: Any) -> None:
    venv = _FUZZ_VENV  # no reset needed: it autoresets, and the voltage is the action's
    expected = _action_values(actions, ((N,), (N, 1)))
    try:
        _, _, _, _, info = venv.step(actions)
    except Exception as err:  # noqa: BLE001
        _assert_clear(err)
        assert expected is None, f"refused valid actions {actions!r}: {err}"
        return
    assert expected is not None, f"silently accepted {actions!r}"
    assert np.array_equal(info["voltage"], np.clip(expected, -1.0, 1.0) * U_MAX_V)


_SEEDS = st.one_of(_ANYTHING, st.integers(-5, 2**64), st.integers(0, 2**63 - 1),
                   st.sampled_from([np.int64(3), np.uint64(2**63), np.int32(-1)]))
_OPTIONS = st.one_of(
    _ANYTHING,
    st.dictionaries(st.sampled_from(["reference", "x_init", "Reference"]),
                    st.one_of(st.sampled_from(REFERENCE_IDS), _SCALARS), max_size=2),
)


def _seed_ok(s: Any) -> bool:
    return s is None or (isinstance(s, (int, np.integer)) and not isinstance(s, bool)
                         and 0 <= s < 2**63)


def _options_ok(o: Any) -> bool:
    return o is None or (isinstance(o, dict) and set(o) <= {"reference"} and all(
        isinstance(v, str) and v in REFERENCE_IDS for v in o.values()))


@settings(max_examples=300, deadline=None)
@given(seed=_SEEDS, options=_OPTIONS)
def test_fuzz_scalar_reset_accepts_exactly_integer_seeds_and_reference_options(
        seed: Any, options: Any) -> None:
    env = _FUZZ_ENV
    env.reset(seed=0, options={"reference": "step"})
    state = env.np_random.bit_generator.state
    try:
        env.reset(seed=seed, options=options)
    except Exception as err:  # noqa: BLE001
        _assert_clear(err)
        assert not (_seed_ok(seed) and _options_ok(options)), f"refused valid: {err}"
        assert env.np_random.bit_generator.state == state  # nothing changed
        assert env.reference.name == "step"
        return
    assert _seed_ok(seed) and _options_ok(options), f"accepted {seed!r}, {options!r}"


@settings(max_examples=300, deadline=None)
@given(seed=st.one_of(_SEEDS, st.lists(_SEEDS, min_size=N, max_size=N),
                      st.lists(st.integers(0, 9), max_size=N + 1)),
       options=_OPTIONS)
def test_fuzz_vector_reset_accepts_exactly_integer_seeds_and_reference_options(
        seed: Any, options: Any) -> None:
    venv = _FUZZ_VENV
    one_per_env = isinstance(seed, (list, tuple)) or (
        isinstance(seed, np.ndarray) and seed.ndim == 1)
    seeds_ok = (one_per_env and len(seed) == N and all(map(_seed_ok, seed))) or (
        not isinstance(seed, (list, tuple, np.ndarray)) and _seed_ok(seed)
        and (seed is None or seed + N - 1 < 2**63))
    try:
        venv.reset(seed=seed, options=options)
    except Exception as err:  # noqa: BLE001
        _assert_clear(err)
        assert not (seeds_ok and _options_ok(options)), f"refused valid: {err}"
        return
    assert seeds_ok and _options_ok(options), f"accepted {seed!r}, {options!r}"


_FUZZ_ENV = PAMTrackEnv(reference="step")
_FUZZ_VENV = PAMTrackVectorEnv(num_envs=N, reference="step")
_FUZZ_VENV.reset(seed=0)
