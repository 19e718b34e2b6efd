"""A channel of the learning model as an identified impulse response
(core.ilc.impulse_response, pure NumPy): its refusals by their whole line,
the re-timed taps, each operation of a trial's FIR model against its lifted
Toeplitz M[i, j] = h[i - j - 1] built by hand, and the least-squares fit on
cases small enough to solve by hand."""

import numpy as np
import pytest

from scilc_drake.core.ilc.impulse_response import (
    MAX_TAPS,
    DiscreteFir,
    FirChannel,
    identify_impulse_response,
)
from tests.helpers import check_lifted_operations, exactly

STEP = 0.01


def toeplitz_by_hand(taps, steps):
    """M, (T+1) x (T+1): h[i - j - 1] where 0 <= i - j - 1 < K."""
    lifted = np.zeros((steps + 1, steps + 1))
    for i in range(steps + 1):
        for j in range(i):
            if i - j - 1 < len(taps):
                lifted[i, j] = taps[i - j - 1]
    return lifted


def test_a_channel_holds_its_taps_and_refuses_each_bad_one_by_its_whole_line():
    held = FirChannel([[0.5, 0.25, 0.125]], STEP)
    np.testing.assert_array_equal(held.impulse_response, [0.5, 0.25, 0.125])
    assert not held.time_varying
    assert FirChannel([[2, 1]], STEP).impulse_response.dtype == float  # from ints
    assert FirChannel(np.ones(MAX_TAPS), STEP).impulse_response.size == MAX_TAPS
    for taps in ([], np.ones(MAX_TAPS + 1)):
        with pytest.raises(ValueError, match=exactly(
            f"an impulse response needs 1 to {MAX_TAPS} taps, got {len(taps)}"
        )):  # fmt: skip
            FirChannel(taps, STEP)
    for bad in (np.nan, np.inf):
        with pytest.raises(
            ValueError, match=exactly("the impulse response must be finite")
        ):
            FirChannel([0.5, bad], STEP)
    with pytest.raises(ValueError, match=exactly(
        "the impulse response is all zeros (the input would move nothing)"
    )):  # fmt: skip
        FirChannel([0.0, 0.0], STEP)
    for step in (0.0, -STEP, np.nan, np.inf):
        with pytest.raises(ValueError, match=exactly(
            f"the impulse response's step must be > 0, got {step}"
        )):  # fmt: skip
            FirChannel([1.0], step)
    scaled = held.scaled(-2.0)
    np.testing.assert_array_equal(scaled.impulse_response, [-1.0, -0.5, -0.25])
    assert scaled.step_s == STEP


def test_a_trial_reads_the_taps_on_its_own_grid_step_and_pace():
    channel = FirChannel([0.5, 0.25, 0.125], STEP)
    # its own step, to 1e-9 relative
    assert channel.discretise(STEP * (1 + 1e-10), 1.0, 4).steps == 4
    for step in (STEP * (1 + 1e-8), 2 * STEP):
        with pytest.raises(ValueError, match=exactly(
            f"the impulse response was identified on a grid step of {STEP} s, "
            f"the grid's is {step} s"
        )):  # fmt: skip
            channel.discretise(step, 1.0, 4)
    # at pace 1 the taps themselves, cut to the trial (at least one)
    np.testing.assert_array_equal(channel.discretise(STEP, 1.0, 5).taps,
                                  [0.5, 0.25, 0.125])  # fmt: skip
    np.testing.assert_array_equal(channel.discretise(STEP, 1.0, 2).taps, [0.5, 0.25])
    np.testing.assert_array_equal(channel.discretise(STEP, 1.0, 1).taps, [0.5])
    np.testing.assert_array_equal(channel.discretise(STEP, 1.0, 0).taps, [0.5])
    assert channel.discretise(STEP, 1.0, 0).steps == 0
    # at pace 1.5 the step response S = (0, 0.5, 0.75, 0.875) read at lags
    # k / 1.5, k = 0..5 (ceil(3 x 1.5) = 5 taps): linear between, S_3 after
    lags = np.arange(6) / 1.5
    sampled = np.interp(lags, [0, 1, 2, 3], [0.0, 0.5, 0.75, 0.875])
    faster = channel.discretise(STEP, 1.5, 10)
    np.testing.assert_allclose(faster.taps, np.diff(sampled), rtol=1e-12)
    np.testing.assert_allclose(faster.taps[:2], [0.5 / 1.5, 0.5 / 3 + 0.25 / 3])
    assert faster.steps == 10
    np.testing.assert_allclose(channel.discretise(STEP, 1.5, 2).taps,
                               np.diff(sampled)[:2])  # fmt: skip
    np.testing.assert_allclose(channel.discretise(STEP, 1.5, 0).taps,
                               np.diff(sampled)[:1])  # fmt: skip
    # at pace 2/3 each trial step spans 1.5 nominal ones: 2 taps (ceil(2))
    slower = channel.discretise(STEP, 2.0 / 3.0, 10)
    np.testing.assert_allclose(slower.taps, [0.5 + 0.25 / 2, 0.25 / 2 + 0.125])


@pytest.mark.parametrize("taps", [[0.5, -0.2, 0.1], np.exp(-0.05 * np.arange(80))])
@pytest.mark.parametrize("steps", [6, 100])
def test_each_operation_is_the_lifted_toeplitz(taps, steps):
    taps = np.asarray(taps, dtype=float)
    model = DiscreteFir(taps, steps)
    lifted = toeplitz_by_hand(taps, steps)
    z = np.random.default_rng(steps + taps.size).normal(size=steps + 1)
    np.testing.assert_allclose(model.dense(), lifted, atol=0.0)
    weight = 0.02 * np.linalg.norm(lifted, ord=2) ** 2
    check_lifted_operations(model, lifted, z, weight, atol=1e-12, inverse_atol=1e-9)
    np.testing.assert_array_equal(model.scaled(-3.0).taps, -3.0 * taps)
    assert model.scaled(-3.0).steps == steps


def test_a_trial_of_no_steps_is_one_point_that_nothing_moves():
    model = DiscreteFir(np.array([0.5, 0.25]), 0)
    for operation in (model.apply, model.adjoint, model.invert):
        np.testing.assert_array_equal(operation([3.0]), [0.0])
    np.testing.assert_array_equal(model.norm_optimal([3.0], 0.1), [0.0])
    np.testing.assert_array_equal(model.dense(), [[0.0]])
    assert model.norm() == 0.0
    # one step: M = [[0, 0], [h_0, 0]]; norm-optimal h_0 z_1 / (h_0^2 + w)
    one = DiscreteFir(np.array([0.5, 0.25]), 1)
    np.testing.assert_allclose(one.norm_optimal([3.0, 2.0], 0.75), [1.0, 1.0])
    np.testing.assert_allclose(one.invert([3.0, 2.0]), [4.0, 4.0])


def test_an_inverse_refuses_a_first_tap_this_small_relative_to_the_largest():
    message = exactly("the inverse law needs a model of relative degree 1 (h_0 != 0)")
    # (at a largest tap of 2: 1e-9 times it, not divided by it)
    for first in (2e-9, -2e-9, 0.0):
        with pytest.raises(ValueError, match=message):
            DiscreteFir(np.array([first, 2.0]), 4).invert(np.ones(5))
    inverse = DiscreteFir(np.array([2e-8, 2.0]), 2).invert([0.0, 2e-8, 0.0])
    np.testing.assert_allclose(inverse, [1.0, -1e8, -1e8], rtol=1e-12)


# ---- the fit ------------------------------------------------------------------------
def test_a_one_tap_fit_and_its_residual_by_hand():
    # two trials of 3 points, one tap: dz[t] = -h du[t - 1] at t = 1, 2, so
    # the regressor is (-du_0, -du_1) = (-1, 0) and dz = (-2, 3): h = 2, the
    # residual (0, 3), relative 3 / sqrt(13)
    inputs = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 7.0]])
    signals = np.array([[5.0, 1.0, 1.0], [4.0, -1.0, 4.0]])
    taps, residual = identify_impulse_response(inputs, signals, 1, ridge=0.0)
    np.testing.assert_allclose(taps, [2.0], rtol=1e-12)
    assert residual == pytest.approx(3.0 / np.sqrt(13.0), rel=1e-12)
    # the ridge: (X^T X + ridge trace / K) h = X^T dz, 1 / (1 + 0.5) of it
    ridged, _ = identify_impulse_response(inputs, signals, 1, ridge=0.5)
    np.testing.assert_allclose(ridged, [2.0 / 1.5], rtol=1e-12)
    default, _ = identify_impulse_response(inputs, signals, 1)
    np.testing.assert_allclose(default, [2.0 / (1.0 + 1e-9)], rtol=1e-15)
    # signals that repeat exactly: nothing to fit, no residual (0, not NaN)
    taps, residual = identify_impulse_response(inputs, np.ones((2, 3)), 1, ridge=0.0)
    assert taps.tolist() == [0.0] and residual == 0.0
    # more taps than lags: the extra ones see no data and stay 0 (the ridge)
    wide, _ = identify_impulse_response(inputs, signals, 4, ridge=1e-12)
    np.testing.assert_allclose(wide, [2.0, -3.0, 0.0, 0.0], rtol=1e-9, atol=1e-9)


def test_the_fit_over_several_trial_pairs_by_hand():
    # three trials of 3 points, one tap: pairs (0, 1) and (1, 2) give the
    # regressor rows -du_(t-1) = (-1, 0) and (0, -1), and dz = 0.1 (-2, 3)
    # and 0.1 (4, -2): h = 0.2, residuals 0.1 (0, 3) and 0.1 (4, 0); relative
    # sqrt(25 / 33) (summed over both pairs; the energy is below 1)
    inputs = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 7.0], [1.0, 1.0, 0.0]])
    signals = 0.1 * np.array([[5.0, 1.0, 1.0], [4.0, -1.0, 4.0], [0.0, 3.0, 2.0]])
    taps, residual = identify_impulse_response(inputs, signals, 1, ridge=0.0)
    np.testing.assert_allclose(taps, [0.2], rtol=1e-12)
    assert residual == pytest.approx(np.sqrt(25.0 / 33.0), rel=1e-12)
    # the last pair unreached past its first point: the first pair's fit
    cut = signals.copy()
    cut[2, 1:] = np.nan
    taps, residual = identify_impulse_response(inputs, cut, 1, ridge=0.0)
    np.testing.assert_allclose(taps, [0.2], rtol=1e-12)
    assert residual == pytest.approx(3.0 / np.sqrt(13.0), rel=1e-12)
    # one row in all: two trials of two points
    taps, residual = identify_impulse_response(
        np.array([[0.0, 0.0], [2.0, 0.0]]), np.array([[1.0, 1.0], [1.0, -1.0]]), 1
    )
    np.testing.assert_allclose(taps, [1.0 / (1.0 + 1e-9)], rtol=1e-15)
    assert residual == pytest.approx(1e-9, rel=1e-6)
    # two taps: X = -I, trace 2, so the ridge is relative to 2 / 2 = 1
    two = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 7.0]])
    taps, _ = identify_impulse_response(two, signals[:2] * 10, 2, ridge=0.5)
    np.testing.assert_allclose(taps, [2.0 / 1.5, -3.0 / 1.5], rtol=1e-12)


def test_each_refusal_of_the_fit_is_its_whole_line():
    good = np.arange(8.0).reshape(2, 4)
    for inputs, signals in ((good, good[:, :3]), (good[0], good[0])):
        with pytest.raises(ValueError, match=exactly(
            "inputs and signals must both be (trials, N), got "
            f"{inputs.shape} and {signals.shape}"
        )):  # fmt: skip
            identify_impulse_response(inputs, signals, 2)
    for taps in (0, MAX_TAPS + 1):
        with pytest.raises(ValueError, match=exactly(
            f"taps must be 1 to {MAX_TAPS}, got {taps}"
        )):  # fmt: skip
            identify_impulse_response(good, good, taps)
    with pytest.raises(
        ValueError, match=exactly("identification needs at least two trials")
    ):
        identify_impulse_response(good[:1], good[:1], 2)
    nothing = exactly("the trials' inputs do not change: nothing to identify from")
    with pytest.raises(ValueError, match=nothing):
        identify_impulse_response(np.ones((3, 4)), good[[0, 1, 1]], 2)
    # inputs that change, but no point reached after the first: no rows
    unreached = np.full((2, 4), np.nan)
    unreached[:, 0] = 0.0
    with pytest.raises(ValueError, match=nothing):
        identify_impulse_response(good, unreached, 2)


def test_the_fit_takes_up_to_max_taps(monkeypatch):
    import scilc_drake.core.ilc.impulse_response as impulse_response

    monkeypatch.setattr(impulse_response, "MAX_TAPS", 3)  # (2000: a 2000^2 solve)
    inputs = np.zeros((2, 5))
    inputs[1, 0] = 1.0
    taps, _ = identify_impulse_response(inputs, -inputs, 3)
    assert taps.shape == (3,)
    with pytest.raises(ValueError, match=exactly("taps must be 1 to 3, got 4")):
        identify_impulse_response(inputs, -inputs, 4)
