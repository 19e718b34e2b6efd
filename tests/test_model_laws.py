"""The model-based laws (core.ilc.model_laws, pure NumPy): the recursions
against the dense least-squares / lifted solutions they replace, the model
re-timed and cut per trial, and a closed loop in which a right model
converges, a flipped one diverges and a gain error has its closed form."""

import numpy as np
import pytest

from scilc_drake.core.ilc import (
    LAWS,
    ChannelModel,
    GradientLaw,
    InverseLaw,
    LawContext,
    LearningGrid,
    LearningModel,
    NormOptimalLaw,
    make_law,
)
from scilc_drake.core.ilc.analysis import (
    lifted_matrix,
    ltv_lifted_matrix,
    zoh_impulse_response,
)
from scilc_drake.core.ilc.learning import zero_phase_lowpass

STEP = 0.01
GRID = LearningGrid.from_step(1.0, STEP)  # 101 points
SIZE = GRID.num_points
# the Simulation II axis: Kv dF/dt + (Kp + Kh) F = Kh e', Kh 0.12, Kp 20, Kv 6.8
KH, KP, KV = 0.12, 20.0, 6.8
FIRST_ORDER = ChannelModel([[-(KP + KH) / KV]], [KH / KV], [1.0])
SECOND_ORDER = ChannelModel([[0.0, 1.0], [-40.0, -3.0]], [0.0, 5.0], [1.0, 0.0])
RNG = np.random.default_rng(7)
SIGNAL = RNG.normal(size=SIZE)


def independent_lifted(channel: ChannelModel, rate: float, count: int) -> np.ndarray:
    """M from the analysis module's ZOH impulse response (another code path):
    row i = grid point i, column j = input j (one step of delay)."""
    response = zoh_impulse_response(
        channel.A / rate, channel.B / rate, channel.C, STEP, count - 1
    )
    lifted = np.zeros((count, count))
    lifted[1:, :-1] = lifted_matrix(response)
    return lifted


@pytest.mark.parametrize("channel", [FIRST_ORDER, SECOND_ORDER])
@pytest.mark.parametrize("rate", [1.0, 1.25, 0.8])
def test_the_trial_model_is_the_zoh_model_re_timed_to_the_pace(channel, rate):
    discrete = channel.discretise(STEP, rate, SIZE - 1)
    expected = independent_lifted(channel, rate, SIZE)
    np.testing.assert_allclose(discrete.dense(), expected, rtol=1e-9, atol=1e-15)
    # a faster trial (rate > 1) sees the plant slower on the s-grid: another M
    if rate != 1.0:
        assert not np.allclose(expected, independent_lifted(channel, 1.0, SIZE))


def test_a_time_varying_model_is_analysis_ltv_lifting():
    a = np.linspace(-2.0, 0.9, SIZE - 1)  # unstable in places, like Sim I's
    b = np.full(SIZE - 1, 12.0)
    channel = ChannelModel(a[:, None, None], b[:, None, None], [0.05])
    for rate in (1.0, 1.1):
        expected = ltv_lifted_matrix(
            (a / rate)[:, None, None],
            (b / rate)[:, None, None],
            np.full((SIZE, 1, 1), 0.05),
            STEP,
        )
        dense = channel.discretise(STEP, rate, SIZE - 1).dense()
        np.testing.assert_allclose(dense[1:, :-1], expected, rtol=1e-9)
        assert not dense[0].any() and not dense[:, -1].any()


@pytest.mark.parametrize("channel", [FIRST_ORDER, SECOND_ORDER])
def test_the_norm_optimal_update_is_the_least_squares_solution_of_its_cost(channel):
    rate, weight = 1.1, 0.003
    law = NormOptimalLaw((1.0,), LearningModel((channel,)), weight)
    term = law.learning_term(GRID, SIGNAL, np.ones(SIZE, bool), rate)
    model = independent_lifted(channel, rate, SIZE)
    sigma = np.linalg.norm(independent_lifted(channel, 1.0, SIZE), ord=2)
    # min ||z - M v||^2 + w sigma^2 ||v||^2, solved directly
    stacked = np.vstack([model, np.sqrt(weight) * sigma * np.eye(SIZE)])
    direct = np.linalg.lstsq(
        stacked, np.concatenate([SIGNAL, np.zeros(SIZE)]), rcond=None
    )[0]
    scale = np.abs(direct).max()
    np.testing.assert_allclose(term[:-1], direct[:-1], atol=1e-8 * scale)
    assert term[-1] == term[-2]  # the last input moves nothing: it holds
    matrix = law.lifted_matrices(GRID, rate)[0]
    np.testing.assert_allclose(matrix @ SIGNAL, term, atol=1e-8 * scale)


def test_the_gradient_law_is_its_step_over_sigma_squared_times_m_transpose():
    law = GradientLaw((1.0,), LearningModel((SECOND_ORDER,)), 0.7)
    term = law.learning_term(GRID, SIGNAL, np.ones(SIZE, bool), 0.9)
    model = independent_lifted(SECOND_ORDER, 0.9, SIZE)
    sigma = law.nominal_norms(GRID)[0]
    np.testing.assert_allclose(term, 0.7 / sigma**2 * model.T @ SIGNAL, rtol=1e-9)


def test_the_inverse_law_inverts_the_model_then_filters():
    law = InverseLaw((1.0,), LearningModel((FIRST_ORDER,)), 5.0)
    model = independent_lifted(FIRST_ORDER, 1.2, SIZE)
    raw = np.zeros(SIZE)
    raw[:-1] = np.linalg.solve(model[1:, :-1], SIGNAL[1:])
    raw[-1] = raw[-2]
    term = law.learning_term(GRID, SIGNAL, np.ones(SIZE, bool), 1.2)
    np.testing.assert_allclose(
        term, zero_phase_lowpass(raw, STEP, 5.0), rtol=1e-7, atol=1e-9 * abs(raw).max()
    )
    np.testing.assert_allclose(
        law.lifted_matrices(GRID, 1.2)[0] @ SIGNAL, term, atol=1e-8 * abs(raw).max()
    )


def test_an_inverse_needs_relative_degree_one():
    from scilc_drake.core.ilc.impulse_response import FirChannel

    # an impulse response whose first tap is 0 (a delay of one grid step):
    # its lifted model is singular, the inverse is refused
    fir = FirChannel([0.0, 0.5, 0.25], STEP)
    law = InverseLaw((1.0,), LearningModel((fir,)))
    with pytest.raises(ValueError, match="relative degree 1"):
        law.learning_term(GRID, SIGNAL, np.ones(SIZE, bool), 1.0)
    # (a continuous model of relative degree 2, a double integrator's
    # position, is not: its ZOH first Markov parameter is h^2 / 2)
    model = ChannelModel([[0.0, 1.0], [0.0, 0.0]], [0.0, 1.0], [1.0, 0.0])
    assert model.discretise(STEP, 1.0, 3).dense()[1, 0] == pytest.approx(STEP**2 / 2)
    # a model whose gain is zero is refused by every law
    zero = ChannelModel([[0.0, 1.0], [0.0, 0.0]], [0.0, 1.0], [0.0, 0.0])
    with pytest.raises(ValueError, match="gain is zero"):
        NormOptimalLaw((1.0,), LearningModel((zero,))).learning_term(
            GRID, SIGNAL, np.ones(SIZE, bool), 1.0
        )
    with pytest.raises(ValueError, match="all zeros"):
        FirChannel([0.0, 0.0], STEP)


def test_a_cut_trial_learns_on_its_prefix_with_the_model_cut_to_it():
    count = 60
    valid = np.arange(SIZE) < count
    law = NormOptimalLaw((1.0,), LearningModel((FIRST_ORDER,)), 0.01)
    term = law.learning_term(GRID, SIGNAL, valid, 1.0)
    assert not term[count:].any()
    sigma = law.nominal_norms(GRID)[0]  # the nominal (whole-grid) sigma
    model = independent_lifted(FIRST_ORDER, 1.0, count)
    direct = np.linalg.solve(
        model.T @ model + 0.01 * sigma**2 * np.eye(count), model.T @ SIGNAL[:count]
    )
    np.testing.assert_allclose(term[: count - 1], direct[:-1], rtol=1e-7, atol=1e-9)
    with pytest.raises(ValueError, match="prefix"):
        law.learning_term(GRID, SIGNAL, np.arange(SIZE) % 2 == 0, 1.0)


def closed_loop(law, truth: ChannelModel, trials: int, rate: float = 1.0):
    """z_{i+1} = z_i - M_true L(z_i), m = 0, beta = 1: the error norms."""
    model = independent_lifted(truth, rate, SIZE)
    z = np.sin(np.linspace(0, 2 * np.pi, SIZE)) + 0.1
    norms = [np.linalg.norm(z)]
    for _ in range(trials):
        z = z - model @ law.learning_term(GRID, z, np.ones(SIZE, bool), rate)
        norms.append(np.linalg.norm(z))
    return np.array(norms)


@pytest.mark.parametrize("name", ["norm-optimal", "gradient", "inverse"])
def test_a_right_model_converges_and_a_flipped_one_diverges(name):
    right = LearningModel((FIRST_ORDER,))
    flipped = LearningModel((FIRST_ORDER.scaled(-1.0),))
    variant = LAWS[name].variant()
    if name == "inverse":
        variant.inverse_filter_cutoff_hz = 10.0
    norms = closed_loop(
        make_law(variant, LawContext((1.0,), model=right)), FIRST_ORDER, 5
    )
    assert np.all(np.diff(norms) < 0)  # monotone
    flipped_norms = closed_loop(
        make_law(variant, LawContext((1.0,), model=flipped)), FIRST_ORDER, 5
    )
    assert flipped_norms[-1] > 2 * flipped_norms[0]
    if name != "gradient":  # the gradient law's slow directions take longer
        assert norms[-1] < 0.2 * norms[0]


def test_a_gain_error_leaves_the_closed_form_factor_on_the_top_singular_direction():
    # M_hat = f M, s = w sigma_hat^2: L = (1/f)(M^T M + w sigma^2)^-1 M^T, so
    # the error along M's top singular direction is scaled by 1 - 1/(f (1 + w))
    weight = 0.01
    model = independent_lifted(FIRST_ORDER, 1.0, SIZE)
    left, _, _ = np.linalg.svd(model)
    top = left[:, 0]
    for factor in (0.5, 0.8, 1.2, 2.0):
        law = NormOptimalLaw(
            (1.0,), LearningModel((FIRST_ORDER.scaled(factor),)), weight
        )
        after = top - model @ law.learning_term(GRID, top, np.ones(SIZE, bool), 1.0)
        # the hold of the last input adds a little along other directions
        assert float(top @ after) == pytest.approx(
            1.0 - 1.0 / (factor * (1.0 + weight)), abs=2e-3
        )


def test_the_registry_builds_each_model_law_and_refuses_one_without_a_model():
    model = LearningModel((FIRST_ORDER,))
    for name, cls in (
        ("norm-optimal", NormOptimalLaw),
        ("gradient", GradientLaw),
        ("inverse", InverseLaw),
    ):
        assert {"error", "force"} <= set(LAWS[name].signals)
        assert isinstance(make_law(name, LawContext((1.0,), model=model)), cls)
        with pytest.raises(ValueError, match="needs model"):
            make_law(name, LawContext((1.0,)))
    with pytest.raises(ValueError, match="> 0"):
        NormOptimalLaw((1.0,), model, 0.0)
    with pytest.raises(ValueError, match="channels"):
        NormOptimalLaw((1.0,), model).learning_term(
            GRID, np.zeros((SIZE, 2)), np.ones(SIZE, bool), 1.0
        )


# ---- an impulse response identified from logged trials (scilc learn) --------
def test_an_fir_channel_is_the_lifted_toeplitz_and_its_laws_the_dense_solutions():
    from scilc_drake.core.ilc.impulse_response import FirChannel

    truth = independent_lifted(FIRST_ORDER, 1.0, SIZE)[1:, 0]  # h_k = M[k+1, 0]
    channel = FirChannel(truth[:40], STEP)  # truncated: an FIR of 40 taps
    discrete = channel.discretise(STEP, 1.0, SIZE - 1)
    dense = discrete.dense()
    assert dense[1, 0] == truth[0] and dense[44, 4] == truth[39]
    np.testing.assert_allclose(dense[41:, 0], 0.0)
    np.testing.assert_allclose(dense[1:41, 0], truth[:40])
    np.testing.assert_allclose(discrete.apply(SIGNAL), dense @ SIGNAL, atol=1e-15)
    long = FirChannel(truth[:90], STEP).discretise(STEP, 1.0, SIZE - 1)  # by FFT
    np.testing.assert_allclose(long.apply(SIGNAL), long.dense() @ SIGNAL, atol=1e-12)
    np.testing.assert_allclose(
        long.adjoint(SIGNAL), long.dense().T @ SIGNAL, atol=1e-12
    )
    np.testing.assert_allclose(discrete.adjoint(SIGNAL), dense.T @ SIGNAL, atol=1e-15)
    weight = 1e-5
    direct = np.linalg.solve(dense.T @ dense + weight * np.eye(SIZE), dense.T @ SIGNAL)
    found = discrete.norm_optimal(SIGNAL, weight)
    np.testing.assert_allclose(found[:-1], direct[:-1], atol=1e-8 * abs(direct).max())
    inverse = discrete.invert(SIGNAL)
    np.testing.assert_allclose((dense @ inverse)[1:], SIGNAL[1:], atol=1e-9)
    assert discrete.norm() == pytest.approx(np.linalg.norm(dense, ord=2), rel=1e-6)
    # re-timed to pace r: the step response read at the trial's steps; at r
    # = 2 each nominal tap splits in two halves, the DC gain kept
    faster = channel.discretise(STEP, 2.0, SIZE - 1).taps
    np.testing.assert_allclose(faster[0::2], truth[:40] / 2.0)
    np.testing.assert_allclose(faster[1::2], truth[:40] / 2.0)
    # slower (r = 0.5): pairs of taps merge; r = 1/100 of a 40-tap response:
    # one tap, the whole DC gain (the trial's step is longer than the response)
    slower = channel.discretise(STEP, 0.5, SIZE - 1).taps
    np.testing.assert_allclose(slower, truth[:40].reshape(20, 2).sum(axis=1))
    (single,) = channel.discretise(STEP, 0.01, SIZE - 1).taps
    assert single == pytest.approx(truth[:40].sum())
    # a trial 1 % fast keeps its first tap (it was dropped: the inverse refused)
    assert channel.discretise(STEP, 1.01, SIZE - 1).taps[0] == pytest.approx(
        truth[0] / 1.01, rel=1e-3
    )
    with pytest.raises(ValueError, match="grid step"):
        channel.discretise(2 * STEP, 1.0, SIZE - 1)


def test_the_impulse_response_is_identified_from_trials_with_different_inputs():
    from scilc_drake.core.ilc.impulse_response import identify_impulse_response

    truth = independent_lifted(SECOND_ORDER, 1.0, SIZE)
    rng = np.random.default_rng(3)
    inputs = rng.normal(size=(4, SIZE))
    repeated = rng.normal(size=SIZE)  # what every trial shares (the task)
    signals = repeated - inputs @ truth.T  # z = z_task - M u
    taps, residual = identify_impulse_response(inputs, signals, SIZE - 1, ridge=0.0)
    np.testing.assert_allclose(taps, truth[1:, 0], atol=1e-9 * abs(truth).max())
    assert residual < 1e-12  # from the rows (the normal equations gave 1e-8)
    with pytest.raises(ValueError, match="do not change"):
        identify_impulse_response(np.ones((3, SIZE)), signals[:3], 10)
    with pytest.raises(ValueError, match="two trials"):
        identify_impulse_response(inputs[:1], signals[:1], 10)


@pytest.mark.parametrize("scale", [1e-200, 1e200])
def test_the_laws_do_not_depend_on_the_models_scale(scale):
    # the weight is relative to sigma^2: M x scale gives the same update / scale
    # (sigma^2 of 1e-200 underflowed to 0 and learned nothing)
    base = NormOptimalLaw((1.0,), LearningModel((FIRST_ORDER,)), 0.01)
    scaled = NormOptimalLaw((1.0,), LearningModel((FIRST_ORDER.scaled(scale),)), 0.01)
    valid = np.ones(SIZE, bool)
    expected = base.learning_term(GRID, SIGNAL, valid, 1.1)
    np.testing.assert_allclose(
        scaled.learning_term(GRID, SIGNAL, valid, 1.1) * scale, expected, rtol=1e-9
    )
    gradient = GradientLaw((1.0,), LearningModel((FIRST_ORDER.scaled(scale),)))
    np.testing.assert_allclose(
        gradient.learning_term(GRID, SIGNAL, valid, 1.1) * scale,
        GradientLaw((1.0,), LearningModel((FIRST_ORDER,))).learning_term(
            GRID, SIGNAL, valid, 1.1
        ),
        rtol=1e-9,
    )


@pytest.mark.parametrize("order", [2, 3])
def test_the_norm_optimal_sweep_of_time_varying_models_of_order_two_and_three(order):
    # the n = 2 sweep written out and the general n > 2 one, on a model that
    # changes at every step, against the dense least squares
    rng = np.random.default_rng(order)
    steps = SIZE - 1
    base = rng.normal(size=(order, order)) - 3 * np.eye(order)
    A = base[None] + 0.5 * np.sin(np.arange(steps))[:, None, None] * np.eye(order)
    B = rng.normal(size=(steps, order, 1))
    channel = ChannelModel(A, B, rng.normal(size=order))
    discrete = channel.discretise(STEP, 0.9, steps)
    dense = discrete.dense()
    weight = 1e-4 * np.linalg.norm(dense, ord=2) ** 2
    direct = np.linalg.solve(dense.T @ dense + weight * np.eye(SIZE), dense.T @ SIGNAL)
    found = discrete.norm_optimal(SIGNAL, weight)
    np.testing.assert_allclose(found[:-1], direct[:-1], atol=1e-8 * abs(direct).max())


def test_a_time_invariant_model_of_order_two_filters_exactly():
    # apply, adjoint and invert of a time-invariant n = 2 model run as
    # filters (scipy.signal.lfilter): the dense M built column by column
    discrete = SECOND_ORDER.discretise(STEP, 1.3, SIZE - 1)
    assert discrete.invariant
    columns = np.column_stack([discrete.apply(np.eye(SIZE)[j]) for j in range(SIZE)])
    np.testing.assert_allclose(columns, independent_lifted(SECOND_ORDER, 1.3, SIZE),
                               rtol=1e-9, atol=1e-15)  # fmt: skip
    np.testing.assert_allclose(discrete.adjoint(SIGNAL), columns.T @ SIGNAL, atol=1e-12)
    inverse = discrete.invert(SIGNAL)
    np.testing.assert_allclose((columns @ inverse)[1:], SIGNAL[1:], atol=1e-8)


def test_a_scaled_time_invariant_model_stays_time_invariant():
    # (scaling materialised the broadcast b: every update of a second-order
    # model then took the per-step loops, 5x slower)
    discrete = SECOND_ORDER.discretise(STEP, 1.0, SIZE - 1)
    scaled = discrete.scaled(0.5)
    assert scaled.invariant
    np.testing.assert_allclose(
        scaled.dense(), 0.5 * discrete.dense(), rtol=1e-9, atol=1e-15
    )


# ---- the mutation pass's survivors (each test failed on its mutant) -----------
def test_a_time_varying_scalar_models_adjoint_is_its_transpose():
    a = np.linspace(-2.0, 0.9, SIZE - 1)
    channel = ChannelModel(a[:, None, None], np.full((SIZE - 1, 1, 1), 12.0), [0.05])
    discrete = channel.discretise(STEP, 1.1, SIZE - 1)
    np.testing.assert_allclose(
        discrete.adjoint(SIGNAL), discrete.dense().T @ SIGNAL, rtol=1e-9, atol=1e-12
    )


def test_time_varying_order_two_adjoint_and_inverse_are_the_dense_ones():
    rng = np.random.default_rng(5)
    steps = SIZE - 1
    A = np.array([[0.0, 1.0], [-40.0, -3.0]])[None] + 0.3 * np.sin(np.arange(steps))[
        :, None, None
    ] * np.eye(2)
    channel = ChannelModel(A, np.tile([[0.0], [5.0]], (steps, 1, 1)), [1.0, 0.2])
    discrete = channel.discretise(STEP, 1.2, steps)
    assert not discrete.invariant
    dense = discrete.dense()
    z = rng.normal(size=SIZE)
    np.testing.assert_allclose(discrete.adjoint(z), dense.T @ z, atol=1e-12)
    inverse = discrete.invert(z)
    np.testing.assert_allclose((dense @ inverse)[1:], z[1:], atol=1e-7)


def test_an_inverse_of_a_model_whose_first_markov_parameter_is_zero_is_refused():
    # C orthogonal to the ZOH b_d: C b_d = 0 exactly (relative degree 2 on the grid)
    model = ChannelModel([[0.0, 1.0], [0.0, 0.0]], [0.0, 1.0], [1.0, 0.0])
    b_d = model.discretise(STEP, 1.0, 3).b[0, :, 0]
    orthogonal = ChannelModel(model.A, model.B, [b_d[1], -b_d[0]])
    with pytest.raises(ValueError, match="relative degree 1"):
        orthogonal.discretise(STEP, 1.0, SIZE - 1).invert(SIGNAL)


def test_an_fir_norm_optimal_update_holds_its_last_input():
    from scilc_drake.core.ilc.impulse_response import FirChannel

    taps = np.random.default_rng(2).normal(size=10)
    update = (
        FirChannel(taps, STEP)
        .discretise(STEP, 1.0, SIZE - 1)
        .norm_optimal(SIGNAL, 1e-3)
    )
    assert update[-1] == update[-2]


def test_the_identification_ridge_is_relative_and_unreached_points_are_left_out():
    from scilc_drake.core.ilc.impulse_response import (
        FirChannel,
        identify_impulse_response,
    )

    rng = np.random.default_rng(4)
    truth = np.exp(-np.arange(20) * 0.3)
    inputs = rng.normal(size=(3, SIZE))
    lifted = FirChannel(truth, STEP).discretise(STEP, 1.0, SIZE - 1).dense()
    signals = -(inputs @ lifted.T)
    # the ridge is relative to the regression's scale: inputs x 1e3 -> taps / 1e3
    small, _ = identify_impulse_response(inputs, signals, 20, ridge=1e-2)
    large, _ = identify_impulse_response(inputs * 1e3, signals, 20, ridge=1e-2)
    np.testing.assert_allclose(large * 1e3, small, rtol=1e-9)
    # a trial that did not reach the end (NaN there): the fit is still exact
    signals[2, 80:] = np.nan
    taps, residual = identify_impulse_response(inputs, signals, 20, ridge=0.0)
    np.testing.assert_allclose(taps, truth, atol=1e-9)
    assert residual < 1e-9


def test_each_channel_learns_with_its_own_sigma():
    valid = np.ones(SIZE, bool)
    two = NormOptimalLaw((1.0,), LearningModel((FIRST_ORDER, SECOND_ORDER)), 0.01)
    term = two.learning_term(GRID, np.column_stack([SIGNAL, SIGNAL]), valid, 1.0)
    one = NormOptimalLaw((1.0,), LearningModel((SECOND_ORDER,)), 0.01)
    np.testing.assert_allclose(
        term[:, 1], one.learning_term(GRID, SIGNAL, valid, 1.0), rtol=1e-9, atol=1e-12
    )
    # sigma is per grid: one law on two grids of one step, as a fresh one
    law = GradientLaw((1.0,), LearningModel((FIRST_ORDER,)))
    short = LearningGrid.from_step(0.5, STEP)
    whole, half = law.nominal_norms(GRID)[0], law.nominal_norms(short)[0]
    fresh = GradientLaw((1.0,), LearningModel((FIRST_ORDER,))).nominal_norms(short)
    assert half == fresh[0] and whole != half


def test_the_inverse_filters_from_sixteen_points_and_checks_its_cutoff_below():
    law = InverseLaw((1.0,), LearningModel((FIRST_ORDER,)), 5.0)
    grid = LearningGrid.from_step(0.15, STEP)
    size = grid.num_points
    assert size == 16  # MIN_FILTERED_POINTS: filtered
    raw = FIRST_ORDER.discretise(STEP, 1.0, size - 1).invert(SIGNAL[:size])
    np.testing.assert_allclose(
        law.learning_term(grid, SIGNAL[:size], np.ones(size, bool), 1.0),
        zero_phase_lowpass(raw, STEP, 5.0),
        rtol=1e-9,
    )
    # a cutoff above Nyquist (50 Hz) is refused even on a 10-point prefix
    # (too short to be filtered)
    above = InverseLaw((1.0,), LearningModel((FIRST_ORDER,)), 80.0)
    with pytest.raises(ValueError, match="cutoff"):
        above.learning_term(GRID, SIGNAL, np.arange(SIZE) < 10, 1.0)
    # one valid point: nothing to learn, zeros
    one = np.zeros(SIZE, bool)
    one[0] = True
    assert not law.learning_term(GRID, SIGNAL, one, 1.0).any()


def test_the_memory_frequency_factor_applies_the_q_filter():
    from scilc_drake.core.ilc.analysis import (
        frequency_curve,
        memory_frequency_factor,
    )

    gains = np.array([0.2 + 0.1j, 1.0, 1.5 - 0.5j])
    q = 0.5 * np.ones(3)
    np.testing.assert_allclose(
        memory_frequency_factor(gains, [0.5], q), 0.5 * np.abs(1 - 0.5 * gains)
    )
    response = zoh_impulse_response([[-4.0]], [[2.0]], [[1.0]], STEP, 50)
    law = lambda w: np.ones_like(w, dtype=complex)  # noqa: E731 (P-type, gain 1)
    with_q = frequency_curve(
        response, law, STEP, q_response=lambda w: 0.5 * np.ones_like(w),
        learning_rates=[1.0], points=64,
    )  # fmt: skip
    without = frequency_curve(response, law, STEP, points=64)
    np.testing.assert_allclose(with_q["magnitude"], 0.5 * without["magnitude"])


# ---- each piece by its closed form, each refusal by its whole line -----------------
def test_a_learning_models_refusals_and_its_scaled_channels():
    from scilc_drake.core.ilc.impulse_response import FirChannel
    from tests.helpers import exactly

    fir = FirChannel([0.5, 0.25], STEP)
    model = LearningModel([FIRST_ORDER, fir])
    assert model.channels == (FIRST_ORDER, fir)  # a tuple, from any sequence
    for channels in ((), (FIRST_ORDER, "gain")):
        with pytest.raises(ValueError, match=exactly(
            "a learning model needs one ChannelModel or FirChannel per channel"
        )):  # fmt: skip
            LearningModel(channels)
    doubled = model.scaled(2.0)
    np.testing.assert_array_equal(doubled.channels[0].B, 2.0 * FIRST_ORDER.B)
    np.testing.assert_array_equal(doubled.channels[1].impulse_response, [1.0, 0.5])
    for gain in (0.0, -1.0, np.nan, np.inf):
        with pytest.raises(ValueError, match=exactly(
            f"a model gain factor must be positive, got {gain}"
        )):  # fmt: skip
            model.scaled(gain)


def test_sigma_is_exactly_the_nominal_trials_norm_even_where_its_response_overflows():
    from scilc_drake.core.ilc.impulse_response import FirChannel
    from tests.helpers import exactly

    law = GradientLaw((1.0,), LearningModel((FIRST_ORDER, SECOND_ORDER)), 1.0)
    for found, channel in zip(
        law.nominal_norms(GRID), (FIRST_ORDER, SECOND_ORDER), strict=True
    ):
        exact = np.linalg.norm(independent_lifted(channel, 1.0, SIZE), ord=2)
        assert found == pytest.approx(exact, rel=1e-9)
    # taps of 1e308 over 3 points: M ones overflows (2e308), its first column
    # does not; M = 1e308 [[0, 0, 0], [1, 0, 0], [1, 1, 0]], the golden ratio
    huge = GradientLaw((1.0,), LearningModel((FirChannel([1e308, 1e308], STEP),)))
    (sigma,) = huge.nominal_norms(LearningGrid.from_step(0.02, STEP))
    assert sigma == pytest.approx((1 + np.sqrt(5)) / 2 * 1e308, rel=1e-12)
    # three taps of 6e307 over 4 points (Lanczos, not the dense norm): M is
    # 6e307 times the lower-triangular ones of 3 x 3, whose norm is
    # 1 / (2 sin(pi / 14))
    wide = GradientLaw((1.0,), LearningModel((FirChannel([6e307] * 3, STEP),)))
    (sigma,) = wide.nominal_norms(LearningGrid.from_step(0.03, STEP))
    assert sigma == pytest.approx(6e307 / (2 * np.sin(np.pi / 14)), rel=1e-9)
    # a time-varying model whose first input moves nothing (B_0 = 0): its
    # first column is zero, its response to ones is not
    b = np.full((SIZE - 1, 1, 1), 2.0)
    b[0] = 0.0
    late = ChannelModel(np.full((SIZE - 1, 1, 1), -3.0), b, [1.0])
    (sigma,) = GradientLaw((1.0,), LearningModel((late,))).nominal_norms(GRID)
    dense = late.discretise(STEP, 1.0, SIZE - 1).dense()
    assert not dense[:, 0].any()
    assert sigma == pytest.approx(np.linalg.norm(dense, ord=2), rel=1e-9)
    # a model that moves nothing learns nothing: refused
    still = ChannelModel(FIRST_ORDER.A, [0.0], [1.0])
    with pytest.raises(ValueError, match=exactly(
        "the model's gain is zero or not finite: the law would learn nothing"
    )):  # fmt: skip
        GradientLaw((1.0,), LearningModel((still,))).nominal_norms(GRID)


def test_each_laws_refusals_are_their_whole_lines():
    from tests.helpers import exactly

    model = LearningModel((FIRST_ORDER,))
    for weight in (0.0, -1.0, np.nan, np.inf):
        with pytest.raises(ValueError, match=exactly(
            f"the input-change weight must be > 0, got {weight}"
        )):  # fmt: skip
            NormOptimalLaw((1.0,), model, weight)
    for step in (0.0, -1.0, np.nan, np.inf):
        with pytest.raises(ValueError, match=exactly(
            f"the gradient step must be > 0, got {step}"
        )):  # fmt: skip
            GradientLaw((1.0,), model, step)
    for cls, name in ((NormOptimalLaw, "norm-optimal"), (GradientLaw, "gradient"),
                      (InverseLaw, "inverse")):  # fmt: skip
        with pytest.raises(
            ValueError, match=exactly(f"law {name} needs a LearningModel")
        ):
            cls((1.0,), (FIRST_ORDER,))
        law = cls([0.5, 0.3, 0.2], model)  # held as a tuple of floats
        assert law.name == name and law.memory == 2
        assert law.learning_rates == (0.5, 0.3, 0.2)
        assert cls([1, 0], model).learning_rates == (1.0, 0.0)
        assert np.isnan(law.bound(np.eye(1)))
        with pytest.raises(ValueError, match=exactly(
            "the model has 1 channels, the learning signal 2"
        )):  # fmt: skip
            law.learning_term(GRID, np.zeros((SIZE, 2)), np.ones(SIZE, bool), 1.0)
        with pytest.raises(ValueError, match=exactly(
            "the model-based laws need a trial's uniform pace (one grid rate), "
            f"got one per grid point ({SIZE},)"
        )):  # fmt: skip
            law.learning_term(GRID, SIGNAL, np.ones(SIZE, bool), np.ones(SIZE))
    with pytest.raises(ValueError, match="learning rate"):
        GradientLaw((), model)


@pytest.mark.parametrize("name", ["norm-optimal", "gradient", "inverse"])
def test_a_two_point_prefix_learns_and_its_matrix_is_zero_outside(name):
    # a trial that reached 2 points: M = [[0, 0], [h_0, 0]] (h_0 = C B_d),
    # sigma the nominal one; the last input holds the first
    law = {
        "norm-optimal": NormOptimalLaw((1.0,), LearningModel((FIRST_ORDER,)), 0.3),
        "gradient": GradientLaw((1.0,), LearningModel((FIRST_ORDER,)), 0.7),
        "inverse": InverseLaw((1.0,), LearningModel((FIRST_ORDER,)), 5.0),
    }[name]
    h0 = independent_lifted(FIRST_ORDER, 1.25, 2)[1, 0]
    sigma = law.nominal_norms(GRID)[0]
    z1 = SIGNAL[1]
    first = {
        "norm-optimal": h0 * z1 / (h0 * h0 + 0.3 * sigma**2),
        "gradient": 0.7 / sigma**2 * h0 * z1,
        "inverse": z1 / h0,  # (two points: too short to filter)
    }[name]
    valid = np.arange(SIZE) < 2
    term = law.learning_term(GRID, SIGNAL, valid, 1.25)
    expected = np.zeros(SIZE)
    expected[:2] = first if name != "gradient" else [first, 0.0]
    np.testing.assert_allclose(term, expected, rtol=1e-9)
    matrix = law.lifted_matrices(GRID, 1.25, count=2)[0]
    assert matrix.shape == (SIZE, SIZE) and not matrix[2:].any()
    assert not matrix[:, 2:].any()
    np.testing.assert_allclose(matrix @ SIGNAL, term, rtol=1e-9)
    # one point: nothing, in both forms
    assert not law.lifted_matrices(GRID, 1.25, count=1)[0].any()
    # all points by default
    full = law.lifted_matrices(GRID, 1.0)[0]
    np.testing.assert_allclose(
        full @ SIGNAL,
        law.learning_term(GRID, SIGNAL, np.ones(SIZE, bool), 1.0),
        rtol=1e-7,
        atol=1e-9 * np.abs(full @ SIGNAL).max(),
    )


def test_the_variants_check_their_ranges_and_build_their_law_on_the_scaled_model():
    from scilc_drake.core.errors import ConfigError
    from scilc_drake.core.ilc.model_laws import (
        MODEL_LAW_RANGES,
        Gradient,
        Inverse,
        ModelBased,
        NormOptimal,
    )
    from tests.helpers import exactly

    # the ranges scilc learn's options report (tests/test_learn_model.py)
    ranges = {
        "input_change_weight": (1e-12, 1e6),
        "gradient_step": (1e-9, 100.0),
        "model_gain_factor": (1e-6, 1e6),
    }
    assert MODEL_LAW_RANGES == ranges
    for cls, fields in (
        (NormOptimal, ["input_change_weight", "model_gain_factor"]),
        (Gradient, ["gradient_step", "model_gain_factor"]),
        (Inverse, ["model_gain_factor"]),
    ):
        variant = cls()
        variant.validate("ilc.law", STEP)  # the defaults are in range
        for name in fields:
            low, high = ranges[name]
            for value in (low, high):
                setattr(variant, name, value)
                variant.validate("ilc.law", STEP)
            for value in (low / 2, high * 2, np.nan, True, "1", None):
                setattr(variant, name, value)
                with pytest.raises(ConfigError, match=exactly(
                    f"ilc.law.{name} must be in [{low:g}, {high:g}], got {value!r}"
                )):  # fmt: skip
                    variant.validate("ilc.law", STEP)
            setattr(variant, name, 1)  # an int is a number
            variant.validate("ilc.law", STEP)
    inverse = Inverse(inverse_filter_cutoff_hz=80.0)
    with pytest.raises(ConfigError, match=exactly(
        "ilc.law.inverse_filter_cutoff_hz: filter cutoff must be in [5e-05, 50) Hz "
        "(from 1e-6 of the grid's Nyquist frequency 1/(2 grid step) = 50 Hz to "
        "below it), got 80.0"
    )):  # fmt: skip
        inverse.validate("ilc.law", STEP)
    # each variant's law, its settings and the model with its gain error
    model = LearningModel((FIRST_ORDER,))
    context = LawContext((0.6, 0.4), model=model)
    built = NormOptimal(model_gain_factor=1.5, input_change_weight=0.2).build(context)
    assert isinstance(built, NormOptimalLaw) and built.input_change_weight == 0.2
    assert built.learning_rates == (0.6, 0.4)
    np.testing.assert_array_equal(built.model.channels[0].B, 1.5 * FIRST_ORDER.B)
    gradient = Gradient(model_gain_factor=0.5, gradient_step=0.3).build(context)
    assert isinstance(gradient, GradientLaw) and gradient.step == 0.3
    np.testing.assert_array_equal(gradient.model.channels[0].B, 0.5 * FIRST_ORDER.B)
    inverted = Inverse(inverse_filter_cutoff_hz=7.0).build(context)
    assert isinstance(inverted, InverseLaw) and inverted.filter_cutoff_hz == 7.0
    np.testing.assert_array_equal(inverted.model.channels[0].B, FIRST_ORDER.B)
    with pytest.raises(ValueError, match=exactly("law gradient needs a LearningModel")):
        Gradient().model_for(None)
    with pytest.raises(NotImplementedError, match=exactly("ModelBased makes no law")):
        ModelBased().law_on((1.0,), model)


def test_the_inverse_laws_matrix_inverts_the_trials_model_then_filters_each_column():
    law = InverseLaw((1.0,), LearningModel((FIRST_ORDER,)), 5.0)
    model = independent_lifted(FIRST_ORDER, 0.9, SIZE)
    raw = np.zeros((SIZE, SIZE))
    raw[:-1, 1:] = np.linalg.inv(model[1:, :-1])
    raw[-1] = raw[-2]
    np.testing.assert_allclose(
        law.lifted_matrices(GRID, 0.9)[0],
        zero_phase_lowpass(raw, STEP, 5.0),
        rtol=1e-7,
        atol=1e-9 * np.abs(raw).max(),
    )
    above = InverseLaw((1.0,), LearningModel((FIRST_ORDER,)), 80.0)
    with pytest.raises(ValueError, match="cutoff"):
        above.lifted_matrices(GRID, 1.0)
    # norm-optimal's: (M^T M + w sigma^2 I)^-1 M^T, the last row the one before
    weight = 0.05
    optimal = NormOptimalLaw((1.0,), LearningModel((FIRST_ORDER,)), weight)
    sigma = np.linalg.norm(independent_lifted(FIRST_ORDER, 1.0, SIZE), ord=2)
    expected = np.linalg.solve(
        model.T @ model + weight * sigma**2 * np.eye(SIZE), model.T
    )
    expected[-1] = expected[-2]
    np.testing.assert_allclose(
        optimal.lifted_matrices(GRID, 0.9)[0], expected, rtol=1e-7,
        atol=1e-9 * np.abs(expected).max(),
    )  # fmt: skip
    gradient = GradientLaw((1.0,), LearningModel((FIRST_ORDER,)), 0.4)
    np.testing.assert_allclose(
        gradient.lifted_matrices(GRID, 0.9)[0], 0.4 / sigma**2 * model.T, rtol=1e-8
    )
