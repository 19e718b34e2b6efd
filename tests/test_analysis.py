"""The lifted convergence analysis for trials of varying length (core, pure
NumPy): closed forms of a first-order plant, and a counterexample of a law
monotone at full length and not once trials are cut."""

import numpy as np
import pytest

from scilc_drake.core.ilc.analysis import (
    expected_spectral_radius,
    frequency_peak,
    law_frequency_response,
    lifted_law,
    lifted_matrix,
    reach_probabilities,
    worst_monotonic_norm,
    zoh_impulse_response,
)

DT, N = 0.01, 300
# P = 2 / (s + 4): dx/dt = -4 x + 2 u, y = x
A, B, C = [[-4.0]], [[2.0]], [[1.0]]
H_RESPONSE = zoh_impulse_response(A, B, C, DT, N)
H = lifted_matrix(H_RESPONSE)
POLE = np.exp(-4.0 * DT)
GAIN = 0.5 * (1.0 - POLE)  # C B_d = (2 / 4) (1 - e^(-4 dt))


def test_the_zoh_impulse_response_is_the_first_order_closed_form():
    np.testing.assert_allclose(H_RESPONSE, GAIN * POLE ** np.arange(N), rtol=1e-12)
    assert H[0, 0] == H_RESPONSE[0] and H[5, 2] == H_RESPONSE[3] and H[2, 5] == 0.0


def test_the_p_type_expected_radius_is_one_minus_gamma_cb_p_per_sample():
    # I - gamma H diag(p) is lower triangular: its eigenvalues are its
    # diagonal 1 - gamma h_0 p_t (its closed form)
    lengths = range(180, 301)
    reach = reach_probabilities(N, lengths)
    assert reach[0] == 1.0 and reach[179] == 1.0 and reach[-1] == pytest.approx(1 / 121)
    for gamma in (0.5 / GAIN, 1.0 / GAIN, 1.8 / GAIN):
        law = lifted_law("p-type", gamma, H, DT)
        closed = np.max(np.abs(1.0 - gamma * GAIN * reach))
        assert expected_spectral_radius(H, law, reach) == pytest.approx(
            closed, rel=1e-9
        )
    # a flipped sign: every sample's factor above 1
    flipped = lifted_law("p-type", -0.5 / GAIN, H, DT)
    assert expected_spectral_radius(H, flipped, reach) > 1.0


def test_the_d_type_laws_high_frequency_limit_is_its_closed_form():
    # at Nyquist L = 2 gamma / dt and P(-1) = sum_k h_k (-1)^(k+1) = -h_0 / (1 + a)
    gamma = 0.05
    law = law_frequency_response("d-type", gamma, H_RESPONSE, DT)
    peak, where = frequency_peak(H_RESPONSE, law, DT)
    closed = abs(1.0 + (2.0 * gamma / DT) * GAIN / (1.0 + POLE))
    assert where == pytest.approx(0.5 / DT)  # the D-type law is worst at Nyquist
    assert peak == pytest.approx(closed, rel=1e-6)
    # the P-type law converges in the lifted sense (|1 - gamma h_0| < 1) but
    # not monotonically: near Nyquist |1 - gamma P| = 1 + gamma h_0 / (1 + a)
    gamma = 0.1
    p_law = law_frequency_response("p-type", gamma, H_RESPONSE, DT)
    peak, where = frequency_peak(H_RESPONSE, p_law, DT)
    assert peak == pytest.approx(1.0 + gamma * GAIN / (1.0 + POLE), rel=1e-5)
    assert peak > 1.0 and where > 0.99 * 0.5 / DT
    law = lifted_law("p-type", gamma, H, DT)
    assert expected_spectral_radius(H, law, np.ones(N)) == pytest.approx(
        1 - gamma * GAIN
    )


def test_a_gradient_law_monotone_at_full_length_is_not_once_trials_are_cut():
    # the counterexample: P = 2 / (s + 4), dt 0.01 s, N on 180-300,
    # L = 2 H^T: ||I - H L|| = 0.9998 at full length; cut to 180 samples,
    # ||I - H L S_180|| = 1.0229 (this ZOH; a figure of 1.0243 came from a
    # discretisation not stated: sampled impulses give 1.0239)
    law = lifted_law("gradient", 2.0, H, DT)
    full, _ = worst_monotonic_norm(H, law, [N])
    worst, where = worst_monotonic_norm(H, law, range(180, 301))
    assert full == pytest.approx(0.9998, abs=5e-5) and full < 1.0
    assert worst == pytest.approx(1.0229, abs=5e-5) and where == 180
    # in expectation it still converges (the lengths' average is benign)
    reach = reach_probabilities(N, range(180, 301))
    assert expected_spectral_radius(H, law, reach) < 1.0
    # a flipped sign is not monotone even at full length
    assert worst_monotonic_norm(H, -law, [N])[0] > 1.0


def test_bad_inputs_are_refused():
    with pytest.raises(ValueError, match="SISO system needs"):
        zoh_impulse_response([[1.0, 0.0]], B, C, DT, 3)
    with pytest.raises(ValueError, match="dt must be positive"):
        zoh_impulse_response(A, B, C, 0.0, 3)
    with pytest.raises(ValueError, match="law must be one of"):
        lifted_law("q-type", 1.0, H, DT)
    with pytest.raises(ValueError, match="lengths must lie in"):
        reach_probabilities(N, [400])
    with pytest.raises(ValueError, match="one probability"):
        reach_probabilities(N, [10, 20], [1.0])


def test_the_law_summary_for_both_alignments():
    from scilc_drake.core.ilc.analysis import analyze_law

    common = {
        "grid_step_s": DT,
        "desired_period_s": 2.99,
        "law": "gradient",
        "gain": 2.0,
    }
    # every trial at Td: stretch and zero-fill are the same operator
    at_td = [analyze_law(A, B, C, periods_s=[2.99] * 3, alignment=a, **common)
             for a in ("stretch", "zero-fill")]  # fmt: skip
    for key in ("expected_spectral_radius", "worst_monotonic_norm"):
        assert at_td[0][key] == pytest.approx(at_td[1][key], rel=1e-12)
    assert at_td[0]["worst_monotonic_norm"] < 1.0
    # zero-fill with trials cut to 1.79-2.99 s: the counterexample above
    cut = analyze_law(A, B, C, periods_s=np.linspace(1.79, 2.99, 121),
                      alignment="zero-fill", **common)  # fmt: skip
    assert cut["worst_monotonic_norm"] == pytest.approx(1.0229, abs=5e-5)
    assert cut["worst_length_s"] == pytest.approx(1.79)
    assert cut["expected_spectral_radius"] < 1.0
    # stretch re-times the model instead: a slower trial (r < 1) sees a
    # faster plant on the s-grid, a larger gain; the worst is the extreme pace
    paced = analyze_law(A, B, C, periods_s=[2.5, 2.99, 3.5], alignment="stretch",
                        **common)  # fmt: skip
    assert paced["worst_length_s"] in (2.5, 3.5)
    with pytest.raises(ValueError, match="alignment must be"):
        analyze_law(A, B, C, periods_s=[1.0], alignment="phase", **common)
    with pytest.raises(ValueError, match="periods must be positive"):
        analyze_law(A, B, C, periods_s=[-1.0], alignment="stretch", **common)


def test_the_memory_law_recursion_is_the_per_sample_polynomials_and_bound_24():
    # eq. (22)-(23) with the P-type law on a lower-triangular H: the block
    # recursion splits per sample into z^(m+1) = sum_j c_j,t z^(m-j),
    # c_j,t = 1/(m+1) - beta_j gamma h_0 p_t: its radius is theirs
    from scilc_drake.core.ilc.analysis import (
        memory_law_blocks,
        memory_law_norm_bound,
        memory_law_radius,
    )

    n = 40
    h = lifted_matrix(H_RESPONSE[:n])
    rates = np.array([0.2, 0.18, 0.16, 0.14, 0.12])  # the paper's
    reach = reach_probabilities(n, range(25, 41))
    gamma = 0.6 / GAIN  # gamma h_0 = 0.6, the paper's C B
    law = lifted_law("p-type", gamma, h, DT)
    blocks = memory_law_blocks(h, law, rates, reach)
    roots = [
        np.max(np.abs(np.roots([1.0, *-(1 / 5 - rates * gamma * GAIN * p)])))
        for p in np.unique(reach)
    ]
    assert memory_law_radius(blocks) == pytest.approx(max(roots), rel=1e-6)
    # bound (24) of the paper for C B = 0.6: sum |1/5 - beta_j 0.6| = 0.52
    full = memory_law_blocks(h, law, rates)
    diagonal = sum(abs(block[0, 0]) for block in full)
    assert diagonal == pytest.approx(sum(abs(0.2 - rates * 0.6)), rel=1e-12)
    assert memory_law_radius(full) < 1.0
    # the lifted norm bound sees the off-diagonal coupling bound (24) ignores
    assert memory_law_norm_bound(full) > diagonal
    # rates too large: the recursion diverges (the closed form says so too)
    big = np.array([4.0, 0.0, 0.0, 0.0, 0.0])  # beta_0 C B = 2.4
    root = np.max(np.abs(np.roots([1.0, *-(1 / 5 - big * gamma * GAIN)])))
    assert root > 1.0
    assert memory_law_radius(memory_law_blocks(h, law, big)) == pytest.approx(root)


def test_the_causal_shortcut_equals_the_companions_eigenvalues_where_they_are_reliable():
    # 4 samples with 4 distinct reaches: distinct eigenvalues, so a general
    # eigensolver is accurate; the per-sample roots must be its spectrum
    from scilc_drake.core.ilc.analysis import memory_law_blocks, memory_law_radius

    n = 4
    h = lifted_matrix(H_RESPONSE[:n])
    rates = np.array([0.9, 0.5, 0.3])
    reach = np.array([1.0, 0.8, 0.55, 0.3])
    law = lifted_law("p-type", 3.0 / GAIN, h, DT)
    blocks = memory_law_blocks(h, law, rates, reach)
    companion = np.zeros((3 * n, 3 * n))
    companion[:n] = np.hstack(blocks)
    companion[n:, :-n] = np.eye(2 * n)
    general = np.max(np.abs(np.linalg.eigvals(companion)))
    assert memory_law_radius(blocks) == pytest.approx(general, rel=1e-9)
    assert general > 1.0  # gamma h_0 = 3 with these rates: it diverges
    operator_radius = expected_spectral_radius(h, law, reach)
    assert operator_radius == pytest.approx(
        np.max(np.abs(np.linalg.eigvals(np.eye(n) - h @ law * reach))), rel=1e-9
    )


def test_the_time_varying_lifting_is_the_lti_one_for_a_constant_model():
    from scilc_drake.core.ilc.analysis import ltv_lifted_matrix

    n = 50
    constant = ltv_lifted_matrix(
        np.full((n, 1, 1), -4.0), np.full((n, 1, 1), 2.0), np.ones((n + 1, 1, 1)), DT
    )
    np.testing.assert_allclose(constant, lifted_matrix(H_RESPONSE[:n]), rtol=1e-12)
    # two states (the general path) against the same plant in a
    # non-minimal form: x2 follows nothing, y = x1
    A2 = np.tile([[-4.0, 0.0], [0.0, -1.0]], (n, 1, 1))
    B2 = np.tile([[2.0], [1.0]], (n, 1, 1))
    C2 = np.tile([[1.0, 0.0]], (n + 1, 1, 1))
    np.testing.assert_allclose(ltv_lifted_matrix(A2, B2, C2, DT), constant, rtol=1e-12)
    # time-varying: the scalar fast path equals the general loop
    rates = -4.0 + np.sin(np.arange(n) * 0.3)
    scalar = ltv_lifted_matrix(rates[:, None, None], np.full((n, 1, 1), 2.0),
                               np.ones((n + 1, 1, 1)), DT)  # fmt: skip
    A3 = np.zeros((n, 2, 2))
    A3[:, 0, 0], A3[:, 1, 1] = rates, -1.0
    np.testing.assert_allclose(ltv_lifted_matrix(A3, B2, C2, DT), scalar, rtol=1e-10)
    with pytest.raises(ValueError, match="are needed"):
        ltv_lifted_matrix(A2, B2, C2[:-1], DT)


def test_the_frequency_view_sees_the_learning_rates_and_the_memory():
    from scilc_drake.core.ilc.analysis import (
        memory_frequency_factor,
        memory_law_radius,
    )

    gains = np.array([0.2 + 0.1j, 1.0, 1.5 - 0.5j])
    # m = 0: |1 - beta_0 c| (it printed |1 - c| whatever beta was)
    np.testing.assert_allclose(
        memory_frequency_factor(gains, [0.5]), np.abs(1 - 0.5 * gains)
    )
    np.testing.assert_allclose(memory_frequency_factor(gains, [0.0]), 1.0)
    # memory: at L P = 1 the factor is the per-sample recursion's radius
    rates = [0.25, 0.2, 0.18, 0.16, 0.14]
    blocks = [np.eye(3) / 5 - beta * np.eye(3) for beta in rates]
    assert memory_frequency_factor(np.ones(1), rates)[0] == pytest.approx(
        memory_law_radius(blocks), rel=1e-9
    )


# ---- scilc analyze's own pieces (experiments.analysis), still pure NumPy ------------
def test_the_analyzed_model_at_a_pace_is_the_first_order_closed_form():
    from types import SimpleNamespace

    from scilc_drake.experiments import analysis
    from tests.helpers import first_order_lifted

    n, dt, a, b, c = 40, 0.01, -4.0, 2.0, 1.5
    steps_a, steps_b = np.full(n, a), np.full(n, b)
    for rate in (1.0, 0.5, 2.0):
        # a trial at pace r on the s-grid: dx/ds = (a x + b u) / r
        expected = first_order_lifted(a / rate, b / rate, c, dt, n)
        lifted = analysis._lifted(steps_a, steps_b, c, dt, rate)
        np.testing.assert_allclose(lifted, expected, rtol=1e-12)
        # its diagonal is C B_d(r) = c (b / a) (e^(a dt / r) - 1)
        diagonal = analysis._markov_diagonal(steps_a, steps_b, c, dt, rate)
        gain = c * (b / a) * np.expm1(a * dt / rate)
        np.testing.assert_allclose(diagonal, np.full(n, gain), rtol=1e-12)
    # Simulation I's lifted model: the linearisation's, on the scenario's grid,
    # at pace 1 unless told
    settings = SimpleNamespace(
        linearisation=lambda: (steps_a, steps_b, c),
        grid=lambda: SimpleNamespace(step_s=dt),
    )
    assert analysis.sim1_linearisation(settings)[2] == c
    np.testing.assert_allclose(
        analysis.sim1_lifted_model(settings), first_order_lifted(a, b, c, dt, n),
        rtol=1e-12,
    )  # fmt: skip
    np.testing.assert_allclose(
        analysis.sim1_lifted_model(settings, 2.0),
        first_order_lifted(a / 2.0, b / 2.0, c, dt, n),
        rtol=1e-12,
    )
    # time-varying: H[i, j] = c exp((dt / r) sum_{k=j+1..i} a_k) b_d,j, with
    # b_d,j = (b_j / a_j) (e^(a_j dt / r) - 1)
    varying_a = -4.0 + np.sin(np.arange(12.0))
    varying_b = 2.0 + 0.1 * np.arange(12.0)
    rate = 0.8
    by_hand = np.zeros((12, 12))
    for i in range(12):
        for j in range(i + 1):
            b_d = varying_b[j] / varying_a[j] * np.expm1(varying_a[j] * dt / rate)
            by_hand[i, j] = c * np.exp(varying_a[j + 1 : i + 1].sum() * dt / rate) * b_d
    np.testing.assert_allclose(
        analysis._lifted(varying_a, varying_b, c, dt, rate), by_hand, rtol=1e-12
    )
    np.testing.assert_allclose(
        analysis._markov_diagonal(varying_a, varying_b, c, dt, rate),
        np.diag(by_hand),
        rtol=1e-12,
    )


def _upper_block_norm(alpha, x):
    """||[[alpha, x], [0, alpha]]||_2 = (|x| + sqrt(x^2 + 4 alpha^2)) / 2."""
    return (abs(x) + np.sqrt(x * x + 4.0 * alpha * alpha)) / 2.0


def test_the_window_norm_sums_each_rates_largest_singular_value(monkeypatch):
    from scipy.linalg import block_diag

    from scilc_drake.experiments.analysis import _largest_singular_value, _window_norm

    rates = [0.5, 0.3]
    # P L block diagonal, blocks [[d, u], [0, d]]: I/2 - beta P L has blocks
    # [[1/2 - beta d, -beta u], [0, 1/2 - beta d]]
    blocks = [(0.6, 0.8), (1.5, -0.2), (-0.4, 0.3)]
    product = block_diag(*[[[d, u], [0.0, d]] for d, u in blocks])
    expected = sum(
        max(_upper_block_norm(0.5 - beta * d, beta * u) for d, u in blocks)
        for beta in rates
    )
    assert _window_norm(product, rates) == pytest.approx(expected, rel=1e-9)
    # a diagonal P L (the impedance-inverse law's): the largest |entry|, exactly
    values = [0.2, 1.9, -0.5, 1.0]
    expected = sum(max(abs(0.5 - beta * p) for p in values) for beta in rates)
    assert _window_norm(np.diag(values), rates) == pytest.approx(expected, rel=1e-15)
    assert _largest_singular_value(np.diag([1.0, -3.0, 2.0])) == 3.0
    # off the diagonal only: the norm is the largest off-diagonal entry's here
    shift = np.diag([0.0, 2.5, -4.0], k=1)
    assert _largest_singular_value(shift) == pytest.approx(4.0, rel=1e-9)
    # when ARPACK does not converge, the dense SVD gives the same norm
    import scipy.sparse.linalg

    def no_convergence(*args, **kwargs):
        raise scipy.sparse.linalg.ArpackNoConvergence("no convergence", [], [])

    monkeypatch.setattr(scipy.sparse.linalg, "svds", no_convergence)
    assert _largest_singular_value(shift) == pytest.approx(4.0, rel=1e-12)
    assert _window_norm(product, rates) == pytest.approx(
        sum(
            max(_upper_block_norm(0.5 - beta * d, beta * u) for d, u in blocks)
            for beta in rates
        ),
        rel=1e-12,
    )


def test_the_d_type_frequency_view_is_the_first_order_closed_form():
    from scilc_drake.experiments.analysis import _d_type_curve
    from tests.helpers import first_order_response, memory_root

    a, b, c, dt, n = -4.0, 2.0, 1.5, 0.01, 300
    w = np.linspace(0.0, np.pi, 2048)
    # L(e^jw) = (1 - e^-jw) / dt, first differences
    loop = (1.0 - np.exp(-1j * w)) / dt * first_order_response(a, b, c, dt, n, w)
    for rates in ([0.5], [0.4, 0.3, 0.2]):
        curve = _d_type_curve(a, b, c, dt, n, rates)
        np.testing.assert_allclose(curve["frequency_hz"], w / (2 * np.pi * dt))
        np.testing.assert_allclose(
            curve["magnitude"], [memory_root(g, rates) for g in loop], rtol=1e-9
        )
    # m = 0 at Nyquist: L = 2 / dt, P(-1) = -h_0 (1 - q^N) / (1 + q) (N even)
    q = np.exp(a * dt)
    h0 = c * (b / a) * (q - 1.0)
    nyquist = abs(1.0 + 0.5 * (2.0 / dt) * h0 * (1.0 - q**n) / (1.0 + q))
    curve = _d_type_curve(a, b, c, dt, n, [0.5])
    assert curve["magnitude"][-1] == pytest.approx(nyquist, rel=1e-9)
    assert curve["frequency_hz"][-1] == pytest.approx(0.5 / dt)
    # at 0 Hz the derivative learns nothing: every rate leaves the error
    assert curve["magnitude"][0] == pytest.approx(1.0, abs=1e-12)


def test_the_reports_peak_task_frequency_and_curve():
    import json
    from types import SimpleNamespace

    from scilc_drake.experiments.analysis import _at_task_frequency, _peak, _with_curve

    curve = {
        "frequency_hz": np.array([0.0, 0.5, 1.0, 1.5]),
        "magnitude": np.array([0.4, 1.3, 0.7, 0.9]),
    }
    peak = _peak(curve)
    assert peak == (1.3, 0.5) and all(type(v) is float for v in peak)
    # 1 / Td = 0.625 Hz, a quarter of the way from 0.5 Hz (1.3) to 1 Hz (0.7)
    task = _at_task_frequency(curve, SimpleNamespace(desired_period_s=1.6))
    assert task == pytest.approx(1.3 + 0.25 * (0.7 - 1.3), rel=1e-12)
    assert type(task) is float
    figures = {"law": "d-type"}
    assert _with_curve(dict(figures), curve, False) == figures
    assert _with_curve(dict(figures), None, True) == figures
    shown = _with_curve(dict(figures), curve, True)
    assert shown == {
        "law": "d-type",
        "frequency_curve": {
            "frequency_hz": [0.0, 0.5, 1.0, 1.5],
            "magnitude": [0.4, 1.3, 0.7, 0.9],
        },
    }
    # lists (for --figure; the rest prints as JSON)
    assert type(shown["frequency_curve"]["magnitude"]) is list
    assert json.loads(json.dumps(shown)) == shown
