"""Reference trajectories: the paper's five experiments (docs/model.md), the
constructors, the evaluation kernel and the randomised training family."""

import math

import numpy as np
import pytest

from pam_gym import references as refs
from pam_gym.references import (
    MAX_REF_ACCEL_M_S2,
    MAX_REF_SPEED_M_S,
    MAX_STEP_M,
    PAPER_AMPLITUDE_M,
    PAPER_HIGH_M,
    PAPER_LOW_M,
    PAPER_OFFSET_M,
    PAPER_REFERENCE_IDS,
    PAPER_STEP_TIME_S,
    REFERENCE_IDS,
    WORKSPACE_MAX_M,
    WORKSPACE_MIN_M,
    Reference,
    evaluate_reference,
    make_reference,
    poly7_moves,
    poly7_transition_coefs,
    random_reference,
    smooth_spline,
)

MM = 1e-3


def _random_refs(n: int, seed0: int = 0) -> list[Reference]:
    return [random_reference(np.random.default_rng(seed0 + s)) for s in range(n)]


def test_the_paper_levels_are_the_printed_ones() -> None:
    # offset 15.88 mm, amplitude 12.7 mm, moves between 3.18 and 28.58 mm, step at 0.5 s
    assert (PAPER_OFFSET_M, PAPER_AMPLITUDE_M) == (15.88e-3, 12.7e-3)
    assert (PAPER_LOW_M, PAPER_HIGH_M, PAPER_STEP_TIME_S) == (3.18e-3, 28.58e-3, 0.5)
    assert PAPER_LOW_M == pytest.approx(PAPER_OFFSET_M - PAPER_AMPLITUDE_M, abs=1e-9)
    assert PAPER_HIGH_M == pytest.approx(PAPER_OFFSET_M + PAPER_AMPLITUDE_M, abs=1e-9)


def test_reference_ids_are_the_five_paper_experiments_plus_random() -> None:
    assert PAPER_REFERENCE_IDS == ("sine_0.5hz", "sine_1hz", "poly7", "poly7_rest", "step")
    assert REFERENCE_IDS == PAPER_REFERENCE_IDS + ("random",)


@pytest.mark.parametrize(("ref_id", "freq_hz"), [("sine_0.5hz", 0.5), ("sine_1hz", 1.0)])
def test_sine_0_5hz_matches_formula_and_derivatives(ref_id: str, freq_hz: float) -> None:
    ref = make_reference(ref_id)
    w = 2 * math.pi * freq_hz
    for t in [0.0, 0.13, 0.5, 1.7, 3.33, ref.duration_s]:
        expected = (
            PAPER_OFFSET_M + PAPER_AMPLITUDE_M * math.sin(w * t),
            PAPER_AMPLITUDE_M * w * math.cos(w * t),
            -PAPER_AMPLITUDE_M * w**2 * math.sin(w * t),
            -PAPER_AMPLITUDE_M * w**3 * math.cos(w * t),
        )
        np.testing.assert_allclose(ref(t), expected, rtol=1e-12, atol=1e-15)


def _check_derivatives_by_finite_differences(ref: Reference) -> None:
    h = 1e-4
    t = np.linspace(0.0, ref.duration_s, 97)[1:-1] + 0.00123
    t = t[np.min(np.abs(t[:, None] - ref.breaks[None, :]), axis=1) > 3 * h]
    lo, mid, hi = ref.evaluate(t - h), ref.evaluate(t), ref.evaluate(t + h)
    fd = (hi[:, :3] - lo[:, :3]) / (2 * h)
    for col in range(3):  # x -> v, v -> a, a -> j
        scale = np.abs(mid[:, col + 1]).max() + 1e-3
        np.testing.assert_allclose(fd[:, col], mid[:, col + 1], rtol=0, atol=1e-5 * scale)


@pytest.mark.parametrize("ref_id", PAPER_REFERENCE_IDS)
def test_derivatives_match_finite_differences(ref_id: str) -> None:
    _check_derivatives_by_finite_differences(make_reference(ref_id))


def test_random_reference_derivatives_match_finite_differences() -> None:
    for ref in _random_refs(12):
        _check_derivatives_by_finite_differences(ref)


def test_poly7_transition_has_zero_velocity_acceleration_jerk_at_ends() -> None:
    T = 2.5
    c = poly7_transition_coefs(PAPER_LOW_M, PAPER_HIGH_M, T)
    ref = Reference("one", [0.0, T], c[None, :], np.zeros((0, 3)))
    np.testing.assert_allclose(ref(0.0), (PAPER_LOW_M, 0, 0, 0), atol=1e-15)
    np.testing.assert_allclose(ref(T), (PAPER_HIGH_M, 0, 0, 0), atol=1e-14)
    u = 0.3
    s = 35 * u**4 - 84 * u**5 + 70 * u**6 - 20 * u**7
    assert ref(u * T)[0] == pytest.approx(PAPER_LOW_M + 25.4 * MM * s, rel=1e-12)
    assert ref(T / 2)[1] == pytest.approx(35 / 16 * 25.4 * MM / T, rel=1e-12)


def test_paper_experiment_lengths() -> None:
    lengths = {"sine_0.5hz": 10.0, "sine_1hz": 6.0, "poly7": 10.5, "poly7_rest": 25.5, "step": 6.0}
    for ref_id, length in lengths.items():
        assert make_reference(ref_id).duration_s == length


def test_paper_experiment_key_values() -> None:
    poly7 = make_reference("poly7")
    np.testing.assert_allclose(poly7.breaks, [0.0, 0.5, 3.0, 5.5, 8.0, 10.5])
    low, high = PAPER_LOW_M, PAPER_HIGH_M
    for t, x in [(0.0, low), (0.5, low), (3.0, high), (5.5, low), (8.0, high)]:
        assert poly7(t)[0] == pytest.approx(x, abs=1e-15)
    assert poly7(10.5)[0] == pytest.approx(low, abs=1e-14)
    rest = make_reference("poly7_rest")
    np.testing.assert_allclose(rest.breaks, [0.0, 0.5, 3.0, 13.0, 15.5, 25.5])
    assert rest(12.0)[0] == pytest.approx(high, abs=1e-15)
    assert rest(13.0)[0] == pytest.approx(high, abs=1e-15)
    assert rest(25.5)[0] == pytest.approx(low, abs=1e-15)
    step = make_reference("step")
    assert step(0.4999)[0] == pytest.approx(PAPER_OFFSET_M)
    assert step(0.5001)[0] == pytest.approx(high)
    assert step(5.2) == pytest.approx((high, 0.0, 0.0, 0.0))


def test_kernel_is_right_continuous_at_breaks() -> None:
    step = refs.step(1.0, 2.0, 0.5, 6.0)
    assert evaluate_reference(step.breaks, step.coefs, step.sines, 0.5) == (2.0, 0.0, 0.0, 0.0)
    assert step(np.nextafter(0.5, 0.0))[0] == 1.0
    assert step(-1.0)[0] == 1.0 and step(7.0)[0] == 2.0
    assert make_reference("step")(0.5)[0] == pytest.approx(PAPER_HIGH_M, abs=1e-15)


def test_poly7_moves_omits_zero_length_segments() -> None:
    ref = poly7_moves([0.0, 1.0, 0.0], transition_s=1.0)
    np.testing.assert_array_equal(ref.breaks, [0.0, 1.0, 2.0])
    ref = poly7_moves([0.0, 1.0], transition_s=1.0, rest_s=2.0, hold_start_s=0.5)
    np.testing.assert_array_equal(ref.breaks, [0.0, 0.5, 1.5, 3.5])


def test_smooth_spline_is_c3_through_knots() -> None:
    knots_t = [0.0, 1.0, 2.5, 4.0]
    knots_x = [0.01, 0.02, 0.005, 0.015]
    knots_v = [0.0, 0.01, -0.02, 0.0]
    ref = smooth_spline(knots_t, knots_x, knots_v)
    for tk, xk, vk in zip(knots_t, knots_x, knots_v, strict=True):
        left, right = ref(tk - 1e-9), ref(tk)
        np.testing.assert_allclose(right, (xk, vk, 0.0, 0.0), atol=1e-12)
        np.testing.assert_allclose(left, right, atol=1e-6)


def test_table_samples_every_dt_including_the_end() -> None:
    ref = make_reference("poly7")
    table = ref.table(1e-3)
    assert table.shape == (10501, 4)
    np.testing.assert_array_equal(table[1234], ref(1.234))


def test_reference_arrays_are_read_only_copies() -> None:
    breaks = np.array([0.0, 1.0])
    ref = Reference("c", breaks, np.zeros((1, 8)), np.zeros((0, 3)))
    breaks[1] = 5.0
    assert ref.duration_s == 1.0
    with pytest.raises(ValueError):
        ref.coefs[0, 0] = 1.0


def test_random_reference_is_reproducible_from_seed() -> None:
    for seed in range(20):
        a = random_reference(np.random.default_rng(seed))
        b = random_reference(np.random.default_rng(seed))
        assert a.name == b.name
        for field in ("breaks", "coefs", "sines"):
            assert np.array_equal(getattr(a, field), getattr(b, field))
    a, b = random_reference(np.random.default_rng(1)), random_reference(np.random.default_rng(2))
    assert not (np.array_equal(a.coefs, b.coefs) and np.array_equal(a.sines, b.sines))


def test_random_references_cover_every_kind() -> None:
    names = {ref.name for ref in _random_refs(60)}
    assert names == {"random_sine", "random_moves", "random_steps", "random_spline"}


def test_random_references_stay_in_workspace_and_speed_limits() -> None:
    for ref in _random_refs(200):
        assert ref.duration_s == pytest.approx(10.0, abs=1e-12)
        samples = ref.table(1e-3)
        x = samples[:, 0]
        assert WORKSPACE_MIN_M <= x.min() and x.max() <= WORKSPACE_MAX_M, ref
        if ref.name == "random_steps":
            assert np.all(samples[:, 1:] == 0.0)
            assert np.abs(np.diff(ref.coefs[:, 0])).max() <= MAX_STEP_M
        else:
            assert np.abs(samples[:, 1]).max() <= MAX_REF_SPEED_M_S, ref
            assert np.abs(samples[:, 2]).max() <= MAX_REF_ACCEL_M_S2, ref


def test_random_reference_is_none_of_the_paper_experiments() -> None:
    paper = [make_reference(i) for i in PAPER_REFERENCE_IDS]
    for ref in _random_refs(40):
        for p in paper:
            same = ref.breaks.shape == p.breaks.shape and np.array_equal(ref.breaks, p.breaks)
            assert not (same and np.array_equal(ref.coefs, p.coefs))


def test_unknown_reference_id_lists_valid_ids() -> None:
    with pytest.raises(ValueError, match="unknown reference 'sin'") as err:
        make_reference("sin")
    assert "sine_0.5hz, sine_1hz, poly7, poly7_rest, step, random" in str(err.value)
    assert "Reference(name, breaks, coefs, sines)" in str(err.value)


def test_make_reference_random_requires_rng_and_passes_references_through() -> None:
    with pytest.raises(ValueError, match="needs rng"):
        make_reference("random")
    ref = make_reference("random", np.random.default_rng(3))
    assert ref.name.startswith("random_")
    assert make_reference(ref) is ref
    with pytest.raises(TypeError, match="Reference"):
        make_reference(3)  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ("build", "match"),
    [
        (lambda: refs.sine(0.0, 0.01, 1.0, -1.0), "duration_s = -1.0 must be > 0"),
        (lambda: refs.sine(0.0, 0.01, float("nan"), 1.0), "freq_hz = nan must be a finite"),
        (lambda: refs.hold(0.01, 0.0), "duration_s = 0.0 must be > 0"),
        (lambda: refs.step(0.0, 0.01, 2.0, 1.0), "t_step_s = 2.0 must lie in"),
        (lambda: poly7_moves([0.01], 1.0), "at least 2"),
        (lambda: poly7_moves([0.0, 0.01], 1.0, rest_s=-1.0), "rest_s = -1.0 must be >= 0"),
        (lambda: poly7_transition_coefs(0.0, 0.01, 0.0), "T = 0.0 must be > 0"),
        (lambda: smooth_spline([0.0, 1.0, 1.0], [0.0, 0.0, 0.0]), "strictly increasing"),
        (lambda: Reference("r", [0.0, 1.0, 1.0], np.zeros((2, 8)), []), "strictly increasing"),
        (lambda: Reference("r", [0.5, 1.0], np.zeros((1, 8)), []), "must start at 0.0"),
        (lambda: Reference("r", [0.0, 1.0], np.zeros((2, 8)), []), r"shape \(K, 8\)"),
        (lambda: Reference("r", [0.0, np.nan], np.zeros((1, 8)), []), "NaN or inf"),
        (lambda: Reference("r", [0.0, 1.0], np.zeros((1, 8)), np.zeros((1, 2))), r"\(S, 3\)"),
        (lambda: refs.random_reference(np.random.default_rng(0), -2.0), "must be > 0"),
    ],
)
def test_invalid_constructor_arguments_raise(build, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        build()
