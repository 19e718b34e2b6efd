"""A channel of the learning model as a state-space model (core.ilc.state_space,
pure NumPy): the model's refusals by their whole line, its ZOH discretisation
in closed form (one or two independent modes), and each operation of a
trial's lifted model (apply, adjoint, norm-optimal, invert, dense, norm) on
each of its code paths (scalar, time-invariant filter, time-varying loop;
orders 1, 2, 3) against the lifted M built from its definition,
M[i, j] = C a_(i-1) ... a_(j+1) b_j below the diagonal."""

import numpy as np
import pytest

from scilc_drake.core.ilc.state_space import ChannelModel, DiscreteChannel, lifted_norm
from tests.helpers import check_lifted_operations, exactly

STEP = 0.05
RNG = np.random.default_rng(11)


def lifted_by_definition(a, b, C):
    """M, (T+1) x (T+1): M[i, j] = C a_(i-1) ... a_(j+1) b_j for i > j,
    by the products themselves."""
    steps = a.shape[0]
    lifted = np.zeros((steps + 1, steps + 1))
    for j in range(steps):
        state = b[j]
        for i in range(j + 1, steps + 1):
            lifted[i, j] = (C @ state)[0, 0]
            if i < steps:
                state = a[i] @ state
    return lifted


def varying(order, steps, seed):
    """A time-varying model of ``order`` states: (a, b, C) of a DiscreteChannel."""
    rng = np.random.default_rng(seed)
    a = 0.6 * np.eye(order) + 0.2 * rng.normal(size=(steps, order, order))
    b = rng.normal(size=(steps, order, 1))
    C = rng.normal(size=(1, order))
    return a, b, C


def invariant(order, steps, seed):
    """A time-invariant model (broadcast a and b, as discretise makes it)."""
    a, b, C = varying(order, 1, seed)
    return (np.broadcast_to(a, (steps, order, order)),
            np.broadcast_to(b, (steps, order, 1)), C)  # fmt: skip


CASES = {
    "scalar invariant": invariant(1, 9, 1),
    "scalar varying": varying(1, 9, 2),
    "order 2 invariant": invariant(2, 9, 3),
    "order 2 varying": varying(2, 9, 4),
    "order 3 invariant": invariant(3, 9, 5),
    "order 3 varying": varying(3, 9, 6),
}


# ---- the continuous model ----------------------------------------------------------
def test_a_model_holds_its_matrices_in_their_shapes():
    scalar = ChannelModel(-2.0, 3.0, 1.5)
    assert scalar.A.shape == (1, 1) and scalar.B.shape == (1, 1)
    assert scalar.C.shape == (1, 1) and scalar.order == 1
    assert not scalar.time_varying
    assert scalar.A.dtype == float and scalar.A[0, 0] == -2.0
    two = ChannelModel([[0, 1], [-4, -1]], [0, 2], [1, 0])
    np.testing.assert_array_equal(two.B, [[0.0], [2.0]])
    np.testing.assert_array_equal(two.C, [[1.0, 0.0]])
    assert two.order == 2
    assert two.A.dtype == two.B.dtype == two.C.dtype == float  # from ints
    # time-varying: B (T, n) or (T, n, 1) held as (T, n, 1)
    steps = 4
    tv = ChannelModel(np.zeros((steps, 2, 2)), np.ones((steps, 2)), [1.0, 0.0])
    assert tv.time_varying and tv.B.shape == (steps, 2, 1) and tv.order == 2
    # scaled: B times the gain, A and C kept
    half = two.scaled(0.5)
    np.testing.assert_array_equal(half.B, [[0.0], [1.0]])
    np.testing.assert_array_equal(half.A, two.A)
    np.testing.assert_array_equal(half.C, two.C)


def test_each_refusal_of_a_model_is_its_whole_line():
    C = [1.0, 0.0]
    for A, B in (
        (np.zeros((4, 2, 3)), np.zeros((4, 2, 1))),
        (np.zeros((4, 3, 3)), np.zeros((4, 2, 1))),
        (np.zeros((4, 2, 2)), np.zeros((4, 3, 1))),
    ):
        with pytest.raises(ValueError, match=exactly(
            "a time-varying model needs A (T, 2, 2) and B (T, 2, 1), got "
            f"{A.shape} and {B.shape}"
        )):  # fmt: skip
            ChannelModel(A, B, C)
    with pytest.raises(
        ValueError, match=exactly("A must be (n, n) or (T, n, n), got (1, 1, 1, 1)")
    ):
        ChannelModel(np.zeros((1, 1, 1, 1)), [1.0], [1.0])
    good = {"A": [[-1.0]], "B": [1.0], "C": [1.0]}
    for name in ("A", "B", "C"):
        for bad in (np.nan, np.inf):
            values = dict(good, **{name: [[bad]]})
            with pytest.raises(
                ValueError, match=exactly(f"the model's {name} must be finite")
            ):
                ChannelModel(**values)
    short = ChannelModel(np.full((3, 1, 1), -1.0), np.ones((3, 1, 1)), [1.0])
    with pytest.raises(ValueError, match=exactly(
        "the time-varying model covers 3 steps, the trial needs 4"
    )):  # fmt: skip
        short.discretise(STEP, 1.0, 4)
    assert short.discretise(STEP, 1.0, 3).steps == 3  # exactly covered


def test_the_discretisation_is_the_closed_form_of_each_mode():
    # scalar: a_d = e^(a h), b_d = (e^(a h) - 1) / a b, h = step / rate
    rate = 1.25
    h = STEP / rate
    scalar = ChannelModel([[-3.0]], [2.0], [1.5]).discretise(STEP, rate, 5)
    assert scalar.steps == 5 and scalar.invariant and scalar.scalar
    np.testing.assert_allclose(scalar.a[:, 0, 0], np.exp(-3.0 * h), rtol=1e-14)
    np.testing.assert_allclose(
        scalar.b[:, 0, 0], 2.0 * np.expm1(-3.0 * h) / -3.0, rtol=1e-14
    )
    np.testing.assert_array_equal(scalar.C, [[1.5]])
    # two independent modes (the block exponential): the same per mode
    modes, gains = np.array([-3.0, 0.5]), np.array([2.0, -1.0])
    two = ChannelModel(np.diag(modes), gains, [1.0, 1.0]).discretise(STEP, rate, 5)
    assert two.invariant and not two.scalar and two.a.shape == (5, 2, 2)
    np.testing.assert_allclose(two.a[3], np.diag(np.exp(modes * h)), atol=1e-15)
    np.testing.assert_allclose(
        two.b[3, :, 0], gains * np.expm1(modes * h) / modes, rtol=1e-13
    )
    # time-varying: step k's own matrices, the first ``steps`` of them
    rates = np.array([-1.0, -2.0, 0.5, 3.0])
    tv = ChannelModel(rates[:, None, None], np.full((4, 1, 1), 2.0), [1.0])
    cut = tv.discretise(STEP, 1.0, 3)
    assert not cut.invariant and cut.steps == 3
    np.testing.assert_allclose(cut.a[:, 0, 0], np.exp(rates[:3] * STEP), rtol=1e-14)
    np.testing.assert_allclose(
        cut.b[:, 0, 0], 2.0 * np.expm1(rates[:3] * STEP) / rates[:3], rtol=1e-13
    )
    A2 = np.zeros((4, 2, 2))
    A2[:, 0, 0], A2[:, 1, 1] = rates, -rates
    B2 = np.tile([[1.0], [2.0]], (4, 1, 1))
    tv2 = ChannelModel(A2, B2, [1.0, 1.0]).discretise(STEP, 2.0, 3)
    assert not tv2.invariant
    np.testing.assert_allclose(
        tv2.a[:, 1, 1], np.exp(-rates[:3] * STEP / 2.0), rtol=1e-13
    )
    np.testing.assert_allclose(
        tv2.b[:, 1, 0], 2.0 * np.expm1(-rates[:3] * STEP / 2.0) / -rates[:3],
        rtol=1e-12,
    )  # fmt: skip


# ---- a trial's lifted model --------------------------------------------------------
@pytest.mark.parametrize("case", CASES)
def test_each_operation_is_the_lifted_models(case):
    a, b, C = CASES[case]
    model = DiscreteChannel(a, b, C)
    assert model.invariant == ("invariant" in case)
    assert model.scalar == ("scalar" in case)
    lifted = lifted_by_definition(a, b, C)
    size = model.steps + 1
    assert size == 10
    z = RNG.normal(size=size)
    np.testing.assert_allclose(model.dense(), lifted, rtol=1e-10, atol=1e-14)
    weight = 0.05 * np.linalg.norm(lifted, ord=2) ** 2
    check_lifted_operations(model, lifted, z, weight, atol=1e-13, inverse_atol=1e-10)
    # scaled: M times the factor
    np.testing.assert_allclose(
        model.scaled(-0.5).dense(), -0.5 * lifted, rtol=1e-10, atol=1e-14
    )
    assert model.scaled(-0.5).invariant == model.invariant


def test_a_scalar_model_with_a_negative_or_zero_pole_is_lifted_exactly():
    # a_t <= 0 (no logarithm): the Toeplitz of the impulse response when
    # invariant, column by column otherwise
    for a_values in ([-0.5] * 6, [0.0] * 6, [0.9, -0.5, 0.3, 0.0, 0.7, 1.1]):
        a = np.array(a_values)[:, None, None]
        b = np.linspace(1.0, 2.0, 6)[:, None, None]
        for bs in (b, np.broadcast_to(b[:1], b.shape)):
            model = DiscreteChannel(a, bs, np.array([[0.7]]))
            np.testing.assert_allclose(
                model.dense(), lifted_by_definition(a, bs, model.C), atol=1e-15
            )
    # an order-2 model equal at every step (not broadcast) is one too
    a2, b2, C2 = invariant(2, 6, 8)
    copied = DiscreteChannel(a2.copy(), b2.copy(), C2)
    assert not copied.invariant
    np.testing.assert_allclose(
        copied.dense(), lifted_by_definition(a2, b2, C2), rtol=1e-12, atol=1e-15
    )


@pytest.mark.parametrize("order", [1, 2, 3])
def test_a_trial_of_no_steps_is_one_point_that_nothing_moves(order):
    a, b, C = invariant(order, 1, order)
    model = DiscreteChannel(a[:0], b[:0], C)
    assert model.steps == 0
    np.testing.assert_array_equal(model.dense(), [[0.0]])
    np.testing.assert_array_equal(model.apply([1.0]), [0.0])
    np.testing.assert_array_equal(model.adjoint([1.0]), [0.0])
    if order == 1:  # (the sweep of order > 1 runs on trials of one step or more)
        np.testing.assert_array_equal(model.norm_optimal([1.0], 0.1), [0.0])
    assert model.norm() == 0.0
    # one step: M = [[0, 0], [C b_0, 0]]
    one = DiscreteChannel(a, b, C)
    first = (C @ b[0])[0, 0]
    np.testing.assert_allclose(one.apply([2.0, 5.0]), [0.0, 2.0 * first])
    np.testing.assert_allclose(one.adjoint([5.0, 2.0]), [2.0 * first, 0.0])
    np.testing.assert_allclose(one.invert([5.0, 2.0]), [2.0 / first] * 2)
    weight = 0.3
    np.testing.assert_allclose(
        one.norm_optimal([5.0, 2.0], weight),
        [first * 2.0 / (first * first + weight)] * 2,
        rtol=1e-12,
    )
    assert one.norm() == pytest.approx(abs(first), rel=1e-12)
    # a time-invariant (broadcast) model of one step scales as one
    broadcast = DiscreteChannel(np.broadcast_to(a[0], a.shape),
                                np.broadcast_to(b[0], b.shape), C)  # fmt: skip
    assert broadcast.invariant
    scaled = broadcast.scaled(3.0)
    assert scaled.invariant
    np.testing.assert_allclose(scaled.dense(), [[0.0, 0.0], [3.0 * first, 0.0]])


def test_an_inverse_refuses_a_first_markov_parameter_this_small_relative():
    message = exactly("the inverse law needs a model of relative degree 1 (C B != 0)")
    a = np.full((2, 1, 1), 0.5)
    C = np.array([[1.0]])
    # C b_t of 1e-9 relative to the largest: refused; 1e-8: inverted
    tiny = DiscreteChannel(a, np.array([[[2.0]], [[2e-9]]]), C)
    with pytest.raises(ValueError, match=message):
        tiny.invert([0.0, 1.0, 1.0])
    small = DiscreteChannel(a, np.array([[[2.0]], [[2e-8]]]), C)
    assert np.all(np.isfinite(small.invert([0.0, 1.0, 1.0])))
    zero = DiscreteChannel(a, np.zeros((2, 1, 1)), C)
    with pytest.raises(ValueError, match=message):
        zero.invert([0.0, 1.0, 1.0])
    a2, b2, C2 = invariant(2, 4, 9)
    orthogonal = DiscreteChannel(a2, b2, np.array([[b2[0, 1, 0], -b2[0, 0, 0]]]))
    with pytest.raises(ValueError, match=message):
        orthogonal.invert(np.ones(5))


def test_the_norm_falls_back_to_power_iteration_without_arpack(monkeypatch):
    import scipy.sparse.linalg

    def no_convergence(*args, **kwargs):
        raise scipy.sparse.linalg.ArpackNoConvergence("no convergence", [], [])

    # well separated singular values: 30 iterations converge
    a = np.full((20, 1, 1), 0.9)
    model = DiscreteChannel(a, np.ones((20, 1, 1)), np.array([[1.0]]))
    exact = np.linalg.norm(lifted_by_definition(a, model.b, model.C), ord=2)
    assert lifted_norm(model) == pytest.approx(exact, rel=1e-10)
    monkeypatch.setattr(scipy.sparse.linalg, "eigsh", no_convergence)
    assert lifted_norm(model) == pytest.approx(exact, rel=1e-6)
    # a model that moves nothing: 0, not a division by zero
    still = DiscreteChannel(a, np.zeros((20, 1, 1)), np.array([[1.0]]))
    assert lifted_norm(still) == 0.0
    # three points or fewer: the dense norm, ||[[1, 0], [0.9, 1]]||_2 (its
    # squares sum to F = 2.81, its det is 1: sigma^2 = (F + sqrt(F^2 - 4)) / 2)
    short = DiscreteChannel(a[:2], np.ones((2, 1, 1)), np.array([[1.0]]))
    assert lifted_norm(short) == pytest.approx(
        np.sqrt((2.81 + np.sqrt(2.81**2 - 4.0)) / 2.0), rel=1e-12
    )
