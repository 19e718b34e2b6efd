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
