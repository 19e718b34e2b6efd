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


# ---- each function against a small case by hand (fast: the mutation pass's) --------
def _largest_singular_2x2(matrix):
    """||M||_2 of a 2 x 2 M: sigma^2 = (F + sqrt(F^2 - 4 det^2)) / 2, F the sum
    of its squared entries (the eigenvalues of M^T M from its trace and det)."""
    m = np.asarray(matrix, dtype=float)
    frobenius = float(np.sum(m * m))
    det = m[0, 0] * m[1, 1] - m[0, 1] * m[1, 0]
    return np.sqrt((frobenius + np.sqrt(frobenius**2 - 4.0 * det**2)) / 2.0)


def _quadratic_root(p, q):
    """The largest |z| of z^2 = p z + q (the quadratic formula)."""
    disc = np.sqrt(complex(p * p + 4.0 * q))
    return max(abs((p + disc) / 2.0), abs((p - disc) / 2.0))


def _two_mode_markov(dt, samples, c=(1.5, -0.5)):
    """h_k of dx/dt = diag(-4, -1) x + (2, 1) u, y = c x: the sum of two
    first-order modes' closed forms."""
    from tests.helpers import first_order_markov

    return first_order_markov(-4.0, 2.0, c[0], dt, samples) + first_order_markov(
        -1.0, 1.0, c[1], dt, samples
    )


def test_a_two_state_zoh_response_is_the_sum_of_its_modes():
    A2, B2, C2 = [[-4.0, 0.0], [0.0, -1.0]], [[2.0], [1.0]], [[1.5, -0.5]]
    np.testing.assert_allclose(
        zoh_impulse_response(A2, B2, C2, 0.05, 12), _two_mode_markov(0.05, 12),
        rtol=1e-12,
    )  # fmt: skip
    # one sample: h_0 = C B_d alone; a whole number of samples as a float
    (h0,) = zoh_impulse_response(A, B, C, DT, 1)
    assert h0 == pytest.approx(GAIN, rel=1e-12)
    assert zoh_impulse_response(A, B, C, DT, 3.0).shape == (3,)


def test_each_refusal_of_the_zoh_response_names_its_inputs():
    from tests.helpers import exactly

    two = [[-4.0, 0.0], [0.0, -1.0]]
    for bad, shapes in (
        ((two, B, [[1.0, 0.0]]), "(2, 2), (1, 1), (1, 2)"),  # B (1, 1), not (2, 1)
        ((two, [[2.0], [1.0]], C), "(2, 2), (2, 1), (1, 1)"),  # C (1, 1)
        (([[1.0, 0.0]], B, C), "(1, 2), (1, 1), (1, 1)"),  # A not square
    ):
        with pytest.raises(ValueError, match=exactly(
            f"a SISO system needs A (n, n), B (n, 1), C (1, n); got {shapes}"
        )):  # fmt: skip
            zoh_impulse_response(*bad, DT, 3)
    for dt, samples in ((0.0, 3), (-DT, 3), (np.inf, 3), (np.nan, 3), (DT, 0),
                        (DT, 2.5)):  # fmt: skip
        with pytest.raises(ValueError, match=exactly(
            f"dt must be positive and samples >= 1, got {dt}, {samples}"
        )):  # fmt: skip
            zoh_impulse_response(A, B, C, dt, samples)


def test_the_lifted_plant_and_laws_are_their_matrices_by_hand():
    from tests.helpers import exactly

    h = [1.0, 0.5, 0.25]
    lifted = lifted_matrix(h)
    np.testing.assert_array_equal(
        lifted, [[1.0, 0.0, 0.0], [0.5, 1.0, 0.0], [0.25, 0.5, 1.0]]
    )
    np.testing.assert_array_equal(lifted_matrix([2.0]), [[2.0]])
    for bad in ([], [[1.0, 2.0]]):
        with pytest.raises(ValueError, match=exactly(
            "the impulse response must be a non-empty 1-D array"
        )):  # fmt: skip
            lifted_matrix(bad)
    np.testing.assert_array_equal(
        lifted_law("p-type", 3.0, lifted, 0.5), 3.0 * np.eye(3)
    )
    # D-type: (gamma / dt) (e_t - e_(t-1)), e_(-1) = 0
    np.testing.assert_array_equal(
        lifted_law("d-type", 3.0, lifted, 0.5),
        [[6.0, 0.0, 0.0], [-6.0, 6.0, 0.0], [0.0, -6.0, 6.0]],
    )
    np.testing.assert_array_equal(lifted_law("gradient", 2.0, lifted, 0.5),
                                  2.0 * lifted.T)  # fmt: skip
    with pytest.raises(ValueError, match=exactly(
        "law must be one of p-type, d-type, gradient, got 'q-type'"
    )):  # fmt: skip
        lifted_law("q-type", 1.0, lifted, 0.5)


def test_a_length_selector_keeps_the_trials_first_samples():
    from scilc_drake.core.ilc.analysis import length_selector
    from tests.helpers import exactly

    np.testing.assert_array_equal(length_selector(4, 2), [1.0, 1.0, 0.0, 0.0])
    np.testing.assert_array_equal(length_selector(4, 0), [0.0] * 4)
    np.testing.assert_array_equal(length_selector(4, 4), [1.0] * 4)
    for bad in (-1, 5):
        with pytest.raises(ValueError, match=exactly(
            f"a trial length must be in [0, 4], got {bad}"
        )):  # fmt: skip
            length_selector(4, bad)


def test_reach_probabilities_weigh_each_length_by_its_probability():
    from tests.helpers import exactly

    # lengths 1 and 3 of 4 samples: sample 0 is in both, 1 and 2 only in the
    # longer, 3 in neither
    np.testing.assert_allclose(reach_probabilities(4, [1, 3]), [1.0, 0.5, 0.5, 0.0])
    np.testing.assert_allclose(
        reach_probabilities(4, [1, 3], [1.0, 3.0]), [1.0, 0.75, 0.75, 0.0]
    )
    # probabilities are normalised; lengths from any iterable, 0 and N allowed
    np.testing.assert_allclose(
        reach_probabilities(4, iter([0, 4]), [2.0, 6.0]), [0.75] * 4
    )
    # a length of probability 0 is allowed (and counts for nothing)
    np.testing.assert_allclose(
        reach_probabilities(4, [1, 3], [0.0, 2.0]), [1.0, 1.0, 1.0, 0.0]
    )
    for lengths in ([], [-1, 2], [5]):
        with pytest.raises(ValueError, match=exactly("lengths must lie in [0, 4]")):
            reach_probabilities(4, lengths)
    for probabilities in ([1.0], [1.0, -0.5], [[1.0, 1.0]]):
        with pytest.raises(
            ValueError, match=exactly("one probability >= 0 per length")
        ):
            reach_probabilities(4, [1, 3], probabilities)


def test_a_non_causal_operators_radius_is_its_eigenvalues_not_its_diagonal():
    # I - H L diag(p) with H = I, L = [[0.5, 0.3], [0.2, 0.5]], p = (1, 0.5):
    # [[0.5, -0.15], [-0.2, 0.75]], trace 1.25 and det 0.345: its largest
    # eigenvalue (1.25 + sqrt(1.25^2 - 4 0.345)) / 2 (its diagonal says 0.75)
    law = np.array([[0.5, 0.3], [0.2, 0.5]])
    radius = expected_spectral_radius(np.eye(2), law, [1.0, 0.5])
    assert radius == pytest.approx((1.25 + np.sqrt(1.25**2 - 1.38)) / 2.0, rel=1e-12)
    # lower triangular: its diagonal, 1 - gamma h_0 p_t, exactly
    h = lifted_matrix([0.5, 0.25, 0.125])
    radius = expected_spectral_radius(h, 3.0 * np.eye(3), [1.0, 0.5, 0.2])
    assert radius == 0.7  # max |1 - 1.5 p_t| = |1 - 0.3|


def test_the_worst_monotonic_norm_is_the_2_norm_at_each_length():
    h = lifted_matrix([1.0, 0.5])
    gamma = 0.6
    law = lifted_law("p-type", gamma, h, 1.0)
    # N = 2: [[1 - g, 0], [-g / 2, 1 - g]]; N = 1: [[1 - g, 0], [-g / 2, 1]]
    full = _largest_singular_2x2([[1 - gamma, 0.0], [-gamma / 2, 1 - gamma]])
    cut = _largest_singular_2x2([[1 - gamma, 0.0], [-gamma / 2, 1.0]])
    assert cut > 1.0 > full
    assert worst_monotonic_norm(h, law, [2]) == (pytest.approx(full, rel=1e-12), 2)
    assert worst_monotonic_norm(h, law, [2, 1]) == (pytest.approx(cut, rel=1e-12), 1)
    assert worst_monotonic_norm(h, law, np.array([1.0, 2.0]))[1] == 1
    # a law that learns nothing: every length's norm is 1, the first is named
    assert worst_monotonic_norm(h, 0.0 * law, [2, 1]) == (1.0, 2)


def test_the_frequency_views_pieces_are_their_closed_forms():
    from scilc_drake.core.ilc.analysis import frequency_curve, plant_response
    from tests.helpers import exactly, first_order_response

    n, dt = 30, 0.05
    h = zoh_impulse_response(A, B, C, dt, n)
    w = np.array([0.0, 0.3, 1.7, np.pi])
    response = first_order_response(-4.0, 2.0, 1.0, dt, n, w)
    np.testing.assert_allclose(plant_response(h, w), response, rtol=1e-12)
    p_law = law_frequency_response("p-type", 2.5, h, dt)(w)
    assert p_law.shape == (4,) and p_law.dtype == complex  # a value per frequency
    np.testing.assert_array_equal(p_law, np.full(4, 2.5 + 0j))
    np.testing.assert_allclose(
        law_frequency_response("d-type", 2.5, h, dt)(w),
        (2.5 / dt) * (1.0 - np.cos(w) + 1j * np.sin(w)),
        rtol=1e-12,
        atol=1e-12,
    )
    np.testing.assert_allclose(
        law_frequency_response("gradient", 2.5, h, dt)(w),
        2.5 * np.conj(response),
        rtol=1e-12,
    )
    with pytest.raises(ValueError, match=exactly(
        "law must be one of p-type, d-type, gradient, got 'pd'"
    )):  # fmt: skip
        law_frequency_response("pd", 1.0, h, dt)
    # the curve: |Q (1 - L P)| on [0, Nyquist], its peak and where
    q = lambda w: 0.5 + 0.25 * np.cos(w)  # noqa: E731
    law = law_frequency_response("p-type", 2.5, h, dt)
    curve = frequency_curve(h, law, dt, q, points=5)
    grid = np.linspace(0.0, np.pi, 5)
    np.testing.assert_allclose(curve["frequency_hz"], grid / (2.0 * np.pi * dt))
    expected = np.abs(q(grid) * (1.0 - 2.5 * first_order_response(-4.0, 2.0, 1.0,
                                                                  dt, n, grid)))  # fmt: skip
    np.testing.assert_allclose(curve["magnitude"], expected, rtol=1e-12)
    peak, where = frequency_peak(h, law, dt, q, points=5)
    assert peak == pytest.approx(expected.max(), rel=1e-12)
    assert where == pytest.approx(grid[np.argmax(expected)] / (2.0 * np.pi * dt))
    assert type(peak) is float and type(where) is float
    # by default 2048 frequencies from 0 to Nyquist; a resonant plant (20
    # rad/s) peaks between them, where another grid would find another peak
    resonant = zoh_impulse_response(
        [[0.0, 1.0], [-400.0, -2.0]], [[0.0], [400.0]], [[1.0, 0.0]], 0.01, 200
    )
    law = law_frequency_response("p-type", 0.05, resonant, 0.01)
    default = frequency_curve(resonant, law, 0.01)
    assert default["magnitude"].size == 2048
    np.testing.assert_allclose(
        default["frequency_hz"], np.linspace(0.0, 50.0, 2048), rtol=1e-12
    )
    top = int(default["magnitude"].argmax())
    assert 0 < top < 2047
    assert frequency_peak(resonant, law, 0.01) == (
        float(default["magnitude"][top]),
        float(default["frequency_hz"][top]),
    )


def test_the_memory_factor_is_the_quadratics_root_with_the_q_filter():
    from scilc_drake.core.ilc.analysis import frequency_curve, memory_frequency_factor

    # m = 1: z^2 = Q (1/2 - beta_0 c) z + Q (1/2 - beta_1 c)
    gains = np.array([0.4 + 0.3j, 1.2, 2.0 - 1.0j])
    rates = [0.6, 0.3]
    q = np.array([0.9, 0.5, 0.7 + 0.1j])
    expected = [
        _quadratic_root(qk * (0.5 - 0.6 * c), qk * (0.5 - 0.3 * c))
        for c, qk in zip(gains, q, strict=True)
    ]
    np.testing.assert_allclose(
        memory_frequency_factor(gains, rates, q), expected, rtol=1e-12
    )
    np.testing.assert_allclose(
        memory_frequency_factor(gains, rates),
        [_quadratic_root(0.5 - 0.6 * c, 0.5 - 0.3 * c) for c in gains],
        rtol=1e-12,
    )
    # the curve with memory: the factor of L P at each frequency, Q applied
    n, dt = 20, 0.05
    h = zoh_impulse_response(A, B, C, dt, n)
    law = law_frequency_response("p-type", 3.0, h, dt)
    curve = frequency_curve(
        h, law, dt, lambda w: 0.8 * np.ones_like(w), points=3, learning_rates=rates
    )
    grid = np.linspace(0.0, np.pi, 3)
    loop = 3.0 * plant_values(h, grid)
    np.testing.assert_allclose(
        curve["magnitude"],
        [_quadratic_root(0.8 * (0.5 - 0.6 * c), 0.8 * (0.5 - 0.3 * c)) for c in loop],
        rtol=1e-12,
    )


def plant_values(h, w):
    """P(e^jw) = sum_k h_k e^-jw(k+1), summed term by term."""
    return np.array(
        [sum(hk * np.exp(-1j * wk * (k + 1)) for k, hk in enumerate(h)) for wk in w]
    )


def test_the_memory_laws_radius_and_bound_on_blocks_by_hand():
    from scilc_drake.core.ilc.analysis import (
        memory_law_blocks,
        memory_law_norm_bound,
        memory_law_radius,
    )

    # blocks a_j I + b_j S, S = [[0, 1], [1, 0]] (eigenvalues +-1, not
    # causal): per eigenvalue s, z^2 = (a_0 + b_0 s) z + (a_1 + b_1 s)
    S = np.array([[0.0, 1.0], [1.0, 0.0]])
    (a0, b0), (a1, b1) = (0.3, 0.5), (0.4, -0.45)
    blocks = [a0 * np.eye(2) + b0 * S, a1 * np.eye(2) + b1 * S]
    expected = max(_quadratic_root(a0 + b0 * s, a1 + b1 * s) for s in (1.0, -1.0))
    assert memory_law_radius(blocks) == pytest.approx(expected, rel=1e-10)
    # ||a I + b S||_2 = max |a +- b|
    assert memory_law_norm_bound(blocks) == pytest.approx(0.8 + 0.85, rel=1e-12)
    # no memory (one block): its spectral radius, max |a_0 +- b_0|
    assert memory_law_radius(blocks[:1]) == pytest.approx(0.8, rel=1e-12)
    # three blocks: z^3 = (a_0 + b_0 s) z^2 + (a_1 + b_1 s) z + (a_2 + b_2 s)
    a2, b2 = 0.1, 0.2
    three = [*blocks, a2 * np.eye(2) + b2 * S]
    cubic = max(
        np.max(np.abs(np.roots([1.0, -(a0 + b0 * s), -(a1 + b1 * s), -(a2 + b2 * s)])))
        for s in (1.0, -1.0)
    )
    assert memory_law_radius(three) == pytest.approx(cubic, rel=1e-10)
    # causal (diagonal) blocks, rates in no order: per sample its own roots
    h = lifted_matrix([0.5, 0.25, 0.125])
    rates = [0.1, 0.5, 0.2]
    reach = [1.0, 0.6, 0.3]
    causal = memory_law_blocks(h, 2.0 * np.eye(3), rates, reach)
    for block, beta in zip(causal, rates, strict=True):
        # M_j = I / 3 - beta_j H L diag(p), H L = h_0 2 = 1 on the diagonal
        np.testing.assert_allclose(np.diag(block), 1 / 3 - beta * np.array(reach))
        # below it h_(i-j) 2 p_j: H L diag(p) scales the columns
        np.testing.assert_allclose(block[2, 0], -beta * 2.0 * 0.125 * 1.0)
        np.testing.assert_allclose(block[2, 1], -beta * 2.0 * 0.25 * 0.6)
        assert block[0, 2] == 0.0
    roots = [
        np.max(np.abs(np.roots([1.0, *-(1 / 3 - np.array(rates) * p)]))) for p in reach
    ]
    assert memory_law_radius(causal) == pytest.approx(max(roots), rel=1e-10)
    full = memory_law_blocks(h, 2.0 * np.eye(3), rates)
    np.testing.assert_allclose([np.diag(b) for b in full],
                               [np.full(3, 1 / 3 - beta) for beta in rates])  # fmt: skip


def test_the_scalar_zoh_input_gain_and_its_series_near_zero():
    from scilc_drake.core.ilc.analysis import scalar_zoh_input_gain

    a = np.array([-4.0, 3.0, 0.0, 1e-7, -2e-7])
    dt = 0.01
    gain = scalar_zoh_input_gain(a, [2.0, 1.0, 5.0, 3.0, 1.0], dt)
    # (e^(a dt) - 1) / a b, b dt at a = 0, b dt (1 + a dt / 2 + (a dt)^2 / 6)
    expected = [
        2.0 * np.expm1(-0.04) / -4.0,
        1.0 * np.expm1(0.03) / 3.0,
        5.0 * dt,
        3.0 * dt * (1.0 + 1e-9 / 2.0),
        1.0 * dt * (1.0 - 2e-9 / 2.0),
    ]
    np.testing.assert_allclose(gain, expected, rtol=1e-15)
    assert scalar_zoh_input_gain(-4.0, 2.0, dt) == pytest.approx(GAIN, rel=1e-12)


def test_a_time_varying_lifting_with_a_varying_output_by_hand():
    from scilc_drake.core.ilc.analysis import ltv_lifted_matrix

    steps, dt = 6, 0.1
    a = -2.0 + np.sin(np.arange(steps))
    b = 1.0 + 0.2 * np.arange(steps)
    c = 1.0 + 0.5 * np.cos(np.arange(steps + 1))
    b_d = b / a * np.expm1(a * dt)
    # H[i, j] = C_(i+1) exp(dt sum_(k=j+1..i) a_k) B_d,j
    by_hand = np.zeros((steps, steps))
    for i in range(steps):
        for j in range(i + 1):
            by_hand[i, j] = c[i + 1] * np.exp(dt * a[j + 1 : i + 1].sum()) * b_d[j]
    scalar = ltv_lifted_matrix(a[:, None, None], b[:, None, None],
                               c[:, None, None], dt)  # fmt: skip
    np.testing.assert_allclose(scalar, by_hand, rtol=1e-12)
    # two independent modes (the general path): the sum of their liftings
    a2 = -1.0 + 0.3 * np.cos(np.arange(steps))
    b2 = np.full(steps, 0.7)
    c2 = -0.4 + 0.1 * np.arange(steps + 1)
    second = ltv_lifted_matrix(a2[:, None, None], b2[:, None, None],
                               c2[:, None, None], dt)  # fmt: skip
    A2 = np.zeros((steps, 2, 2))
    A2[:, 0, 0], A2[:, 1, 1] = a, a2
    B2 = np.stack([b, b2], axis=1)[:, :, None]
    C2 = np.stack([c, c2], axis=1)[:, None, :]
    np.testing.assert_allclose(
        ltv_lifted_matrix(A2, B2, C2, dt), by_hand + second, rtol=1e-10
    )


def test_each_refusal_of_the_time_varying_lifting_names_its_shapes():
    from scilc_drake.core.ilc.analysis import ltv_lifted_matrix
    from tests.helpers import exactly

    A3, B3, C3 = np.zeros((3, 2, 2)), np.zeros((3, 2, 1)), np.zeros((4, 1, 2))
    for bad, shapes in (
        ((np.zeros((3, 2, 1)), B3, C3), "(3, 2, 1), (3, 2, 1), (4, 1, 2)"),
        ((A3, np.zeros((2, 2, 1)), C3), "(3, 2, 2), (2, 2, 1), (4, 1, 2)"),
        ((A3, B3, np.zeros((3, 1, 2))), "(3, 2, 2), (3, 2, 1), (3, 1, 2)"),
    ):
        with pytest.raises(ValueError, match=exactly(
            "A (N, n, n), B (N, n, 1) and C (N + 1, 1, n) are needed, got " + shapes
        )):  # fmt: skip
            ltv_lifted_matrix(*bad, 0.1)
    for dt in (0.0, -0.1, np.nan, np.inf):
        with pytest.raises(ValueError, match=exactly(f"dt must be positive, got {dt}")):
            ltv_lifted_matrix(A3, B3, C3, dt)


def test_a_laws_summary_on_a_short_grid_is_its_closed_forms():
    from scilc_drake.core.ilc.analysis import analyze_law
    from tests.helpers import exactly, first_order_lifted, first_order_response

    # a grid of 0.5 s at 0.1 s: 6 points; P-type gamma with gamma h_0 = 0.8
    step, size = 0.1, 6
    nominal = first_order_lifted(-4.0, 2.0, 1.0, step, size)
    h0 = nominal[0, 0]
    gamma = 0.8 / h0
    common = {"grid_step_s": step, "desired_period_s": 0.5, "law": "p-type",
              "gain": gamma}  # fmt: skip
    w = np.linspace(0.0, np.pi, 2048)
    curve = np.abs(1.0 - gamma * first_order_response(-4.0, 2.0, 1.0, step, size, w))

    def norm(operator):
        return np.linalg.norm(operator, ord=2)

    # zero-fill: trials of 0.3, 0.5, 0.5, 0.7 s fill 4, 6, 6 and 6 points (0.7 s
    # is cut to the grid); reach 1 up to point 3, then 3/4
    cut = analyze_law(A, B, C, periods_s=[0.3, 0.5, 0.5, 0.7],
                      alignment="zero-fill", **common)  # fmt: skip
    assert cut["expected_spectral_radius"] == pytest.approx(1 - 0.8 * 0.75, rel=1e-12)
    short = np.diag((np.arange(size) < 4).astype(float))
    worst = norm(np.eye(size) - gamma * nominal @ short)
    assert worst > norm(np.eye(size) - gamma * nominal) > 1.0
    assert cut["worst_monotonic_norm"] == pytest.approx(worst, rel=1e-12)
    assert cut["worst_length_s"] == 0.3
    assert cut["frequency_peak"] == pytest.approx(curve.max(), rel=1e-12)
    assert cut["frequency_peak_hz"] == pytest.approx(
        w[np.argmax(curve)] / (2 * np.pi * step), rel=1e-12
    )
    # gamma h_0 = 1.5: the whole grid is worst; its period is one of those
    # filling it
    strong = dict(common, gain=1.5 / h0)
    full = analyze_law(A, B, C, periods_s=[0.3, 0.5, 0.5, 0.7],
                       alignment="zero-fill", **strong)  # fmt: skip
    assert full["worst_monotonic_norm"] == pytest.approx(
        norm(np.eye(size) - (1.5 / h0) * nominal), rel=1e-12
    )
    assert full["worst_length_s"] in (0.5, 0.7)
    assert full["expected_spectral_radius"] == pytest.approx(0.5, rel=1e-12)
    # stretch: every trial fills the grid at its pace r = Td / T (0.4 s: r =
    # 1.25, a slower plant on the s-grid); the expected operator weighs each
    # period by its count and is lower triangular: 1 - gamma mean(h_0(r))
    fast = first_order_lifted(-4.0 / 1.25, 2.0 / 1.25, 1.0, step, size)
    paced = analyze_law(A, B, C, periods_s=iter([0.4, 0.5, 0.5]),
                        alignment="stretch", **common)  # fmt: skip
    mean_h0 = (fast[0, 0] + 2 * h0) / 3
    assert paced["expected_spectral_radius"] == pytest.approx(
        abs(1 - gamma * mean_h0), rel=1e-12
    )
    norms = {0.4: norm(np.eye(size) - gamma * fast),
             0.5: norm(np.eye(size) - gamma * nominal)}  # fmt: skip
    assert norms[0.5] > norms[0.4]
    assert paced["worst_monotonic_norm"] == pytest.approx(norms[0.5], rel=1e-12)
    assert paced["worst_length_s"] == 0.5
    assert paced["frequency_peak"] == cut["frequency_peak"]
    # a slower trial (0.625 s, r = 0.8) sees a faster plant: a larger norm
    slow = first_order_lifted(-4.0 / 0.8, 2.0 / 0.8, 1.0, step, size)
    slower = analyze_law(A, B, C, periods_s=[0.5, 0.625], alignment="stretch",
                         **common)  # fmt: skip
    assert slower["worst_length_s"] == 0.625
    assert slower["worst_monotonic_norm"] == pytest.approx(
        norm(np.eye(size) - gamma * slow), rel=1e-12
    )
    # a weak gain (gamma h_0 = 0.2): the fastest trial (0.4 s) is the worst,
    # not the last or the longest
    weak = dict(common, gain=0.2 / h0)
    fastest = analyze_law(A, B, C, periods_s=[0.5, 0.4, 0.625], alignment="stretch",
                          **weak)  # fmt: skip
    assert fastest["worst_length_s"] == 0.4
    assert fastest["worst_monotonic_norm"] == pytest.approx(
        norm(np.eye(size) - (0.2 / h0) * fast), rel=1e-12
    )
    # D-type, (gamma / dt) (e_t - e_(t-1)): H L's diagonal is (gamma / dt) h_0;
    # its frequency view |1 - (gamma / dt) (1 - e^-jw) P|
    d_gain = 0.8 * step / h0
    d_type = analyze_law(A, B, C, periods_s=[0.3, 0.5, 0.5, 0.7],
                         alignment="zero-fill", **dict(common, law="d-type",
                                                       gain=d_gain))  # fmt: skip
    assert d_type["expected_spectral_radius"] == pytest.approx(0.4, rel=1e-12)
    p_w = first_order_response(-4.0, 2.0, 1.0, step, size, w)
    d_curve = np.abs(1.0 - (d_gain / step) * (1.0 - np.exp(-1j * w)) * p_w)
    assert d_type["frequency_peak"] == pytest.approx(d_curve.max(), rel=1e-12)
    # gradient, beta H^T: the frequency view |1 - beta |P|^2|
    gradient = analyze_law(A, B, C, periods_s=[0.5], alignment="zero-fill",
                           **dict(common, law="gradient", gain=3.0))  # fmt: skip
    g_curve = np.abs(1.0 - 3.0 * np.abs(p_w) ** 2)
    assert gradient["frequency_peak"] == pytest.approx(g_curve.max(), rel=1e-12)
    assert gradient["worst_monotonic_norm"] == pytest.approx(
        norm(np.eye(size) - 3.0 * nominal @ nominal.T), rel=1e-12
    )
    with pytest.raises(ValueError, match=exactly(
        "alignment must be stretch or zero-fill, got 'phase'"
    )):  # fmt: skip
        analyze_law(A, B, C, periods_s=[0.5], alignment="phase", **common)
    for periods in ([], [0.5, np.nan], [0.5, 0.0], [-0.5]):
        with pytest.raises(
            ValueError, match=exactly("periods must be positive numbers")
        ):
            analyze_law(A, B, C, periods_s=periods, **common)
