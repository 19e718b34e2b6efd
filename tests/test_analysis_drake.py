"""`scilc analyze`'s model against Drake's own simulation: the lifted LTV
model from the linearisation along the task equals the impulse response the
diagram simulates; the command's output and its bad input."""

import dataclasses
import json
from typing import ClassVar

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import Adder, TrajectorySource
from pydrake.trajectories import PiecewisePolynomial

from scilc_drake.core.errors import InputError
from scilc_drake.core.ilc.laws import DTypeLaw, LawEntry, register_law, unregister_law
from scilc_drake.experiments.analysis import (
    analyze_sim1,
    analyze_sim2,
    sim1_lifted_model,
)
from scilc_drake.experiments.scenario_fields import with_fields
from scilc_drake.experiments.scenarios import Sim1Settings
from scilc_drake.experiments.sim1 import sim1_desired_output, sim1_symbolic_plant


def _nominal_input(settings, times):
    """u_d(t) that holds the plant on x_d = y_d / C exactly (eq. 15 solved
    for u, y_d' by hand)."""
    plant = settings.plant
    state = sim1_desired_output(times) / plant.output_gain
    rate = (
        0.5 * np.pi * np.cos(0.5 * np.pi * times)
        + (2 * np.pi / 7) * np.cos(2 * np.pi * times / 7)
    ) / plant.output_gain
    drift = plant.sin_coefficient * np.sin(state) + plant.cos_coefficient * np.cos(
        state
    )
    return (rate - drift) / plant.input_gain


def _simulate(settings, times, pulse):
    """y at ``times`` of Simulation I's plant (Drake) under u_d (a fine
    first-order hold) plus ``pulse`` held over each step (ZOH)."""
    builder = DiagramBuilder()
    fine = np.linspace(0.0, times[-1], 20 * (times.size - 1) + 1)
    nominal = builder.AddSystem(
        TrajectorySource(
            PiecewisePolynomial.FirstOrderHold(
                fine, _nominal_input(settings, fine)[None, :]
            )
        )
    )
    pulsed = builder.AddSystem(
        TrajectorySource(PiecewisePolynomial.ZeroOrderHold(times, pulse[None, :]))
    )
    adder = builder.AddSystem(Adder(2, 1))
    plant = builder.AddSystem(sim1_symbolic_plant(settings))
    builder.Connect(nominal.get_output_port(), adder.get_input_port(0))
    builder.Connect(pulsed.get_output_port(), adder.get_input_port(1))
    builder.Connect(adder.get_output_port(), plant.get_input_port(0))
    simulator = Simulator(builder.Build())
    simulator.get_mutable_integrator().set_target_accuracy(1e-10)
    context = simulator.get_mutable_context()
    plant_context = plant.GetMyContextFromRoot(context)
    outputs = []
    for time_s in times:
        simulator.AdvanceTo(time_s)
        outputs.append(plant.get_output_port(0).Eval(plant_context)[0])
    return np.array(outputs)


def test_the_lifted_model_is_the_impulse_response_drake_simulates():
    settings = Sim1Settings()
    lifted = sim1_lifted_model(settings)  # the nominal pace, Td = 10 s
    step = settings.make_ilc().grid.step_s
    times = np.arange(lifted.shape[0] + 1) * step
    base = _simulate(settings, times, np.zeros(times.size))
    # the plant stays on the task it was linearised along
    np.testing.assert_allclose(base, sim1_desired_output(times), atol=1e-5)
    pulse_at, size = 200, 1e-5
    pulse = np.zeros(times.size)
    pulse[pulse_at] = size
    response = (_simulate(settings, times, pulse) - base) / size
    # row i of H is y_{i+1}: the response at t_{i+1} to u_j held over [t_j, t_j+1)
    window = slice(pulse_at, pulse_at + 300)
    expected = lifted[window, pulse_at]
    measured = response[pulse_at + 1 : pulse_at + 301]
    assert np.abs(expected).max() > 1e-3
    np.testing.assert_allclose(measured, expected, rtol=0.01)


def test_the_expected_models_diagonal_is_the_lifted_ones():
    from scilc_drake.experiments.analysis import (
        _lifted,
        _markov_diagonal,
        sim1_linearisation,
    )

    a, b, c = sim1_linearisation(Sim1Settings())
    for rate in (0.8, 1.0, 1.25):
        np.testing.assert_allclose(
            _markov_diagonal(a, b, c, 0.01, rate),
            np.diag(_lifted(a, b, c, 0.01, rate)),
            rtol=1e-13,
        )


def test_analyze_sim1_says_what_the_lifted_analysis_predicts():
    figures = analyze_sim1(Sim1Settings())
    # the paper's bound (24) for C B = 0.6 and its beta: sum |1/5 - 0.6 beta_j|
    assert figures["bound_24"] == pytest.approx(0.52)
    # converges in expectation (the measured error falls to its pace floor)
    assert 0.5 < figures["expected_spectral_radius"] < 1.0
    # not monotone in the lifted 2-norm, and the D-type law's |1 - L P| is
    # above 1 near Nyquist (measured 2.46 at 49.95 Hz)
    assert figures["worst_monotonic_norm"] > 1.0
    assert figures["frequency_peak"] > 1.0 and figures["frequency_peak_hz"] > 49.0
    for key in ("expected_spectral_radius", "worst_monotonic_norm", "worst_length_s",
                "frequency_peak", "frequency_peak_hz"):  # fmt: skip
        assert np.isfinite(figures[key])


def test_scilc_analyze_prints_json_and_refuses_what_it_cannot_analyze(tmp_path, capsys):
    from tests.helpers import run_cli

    status, out, _ = run_cli(["analyze", "sim1", "--json"], capsys)
    assert status == 0
    printed = json.loads(out)
    assert printed["bound_24"] == pytest.approx(0.52)
    assert {"expected_spectral_radius", "worst_monotonic_norm", "worst_length_s",
            "frequency_peak", "frequency_peak_hz"} <= set(printed)  # fmt: skip
    status, out, _ = run_cli(["analyze", "sim1"], capsys)
    assert status == 0 and "expected spectral radius" in out
    scenario = tmp_path / "paced.yaml"
    scenario.write_text("ilc: {pace_basis: rate}\n")
    status, _, err = run_cli(["analyze", "sim1", "--scenario", scenario], capsys)
    assert status == 2 and "does not cover a pace basis" in err
    assert len(err.strip().splitlines()) == 1
    for text, message in (
        ("periods: {variation: warp, warp_size: 0.3}", "covers periods.variation"),
        ("period_knowledge: {kind: predicted}", "assumes period_knowledge 'oracle'"),
        ("ilc: {q_filter_cutoff_hz: 2.0}", "does not cover the ilc filters"),
        # 100,001 grid points: refused before an N x N matrix is allocated
        ("ilc: {grid_step_s: 0.0001}", "at most 4001 grid points, the scenario has"),
    ):
        scenario.write_text(text + "\n")
        status, _, err = run_cli(["analyze", "sim1", "--scenario", scenario], capsys)
        assert status == 2 and message in err, err
        assert len(err.strip().splitlines()) == 1


def test_an_analysis_that_overflows_is_one_line_and_nothing_on_stdout(tmp_path, capfd):
    # beta = 1e200: the lifted operators overflow (LAPACK printed "On entry to
    # DLASCL parameter number 4 had an illegal value" on stdout, to the byte
    # level a JSON reader sees: capfd, not capsys); 1e20 is finite, exit 0
    from scilc_drake.app.cli import main

    scenario = tmp_path / "coarse.yaml"
    scenario.write_text("ilc: {grid_step_s: 0.05}\n")
    common = ["analyze", "sim1", "--scenario", str(scenario), "--json"]
    assert main([*common, "--learning-rates", "1e200"]) == 2
    out, err = capfd.readouterr()
    assert out == ""
    assert err == (
        "scilc: error: the analysis overflowed (the lifted operators not finite): "
        "ilc.learning_rates [1e+200] are too large for this plant\n"
    )
    assert main([*common, "--learning-rates", "1e20"]) == 0
    out, err = capfd.readouterr()
    assert json.loads(out)["bound_24"] == pytest.approx(0.6e20) and err == ""
    # the refusal is the analysis' own, from Python as from the command line
    coarse = with_fields(
        Sim1Settings(), grid_step_s=0.05, memory_m=0, learning_rates=[1e200]
    )
    with pytest.raises(InputError, match=r"^the analysis overflowed \(the lifted"):
        analyze_sim1(coarse)


def test_analyze_sim2_the_impedance_inverse_law_is_the_per_sample_polynomial():
    # L G = I under the impedance model: z^(m+1) = sum_j (1/(m+1) - beta_j)
    # z^(m-j) per sample, and the window norm is bound (24) itself
    from scilc_drake.experiments.analysis import analyze_sim2
    from scilc_drake.experiments.sim2 import Sim2Settings

    settings = Sim2Settings()
    rates = np.array(settings.ilc.learning_rates)
    figures = analyze_sim2(settings)
    root = np.max(np.abs(np.roots([1.0, *-(1 / rates.size - rates)])))
    assert figures["expected_spectral_radius"] == pytest.approx(root, rel=1e-9)
    assert figures["worst_monotonic_norm"] == pytest.approx(
        np.sum(np.abs(1 / rates.size - rates))
    )
    assert figures["bound_24"] == pytest.approx(figures["worst_monotonic_norm"])
    # eq27 (the D-type law on F'): C B = Kh / Kv per axis; on the paper's
    # arm it barely learns (radius ~0.995), on the Panda bound (24) fails
    # (1.325) while it converges in expectation, not monotonically
    from scilc_drake.experiments.scenario_files import load_scenario

    paper = analyze_sim2(with_fields(settings, law="eq27"))
    assert 0.99 < paper["expected_spectral_radius"] < 1.0
    panda = analyze_sim2(with_fields(load_scenario("sim2", "panda_circle"), law="eq27"))
    assert panda["bound_24"] > 1.0 and panda["expected_spectral_radius"] < 1.0
    assert panda["worst_monotonic_norm"] > 1.0 and panda["frequency_peak"] > 1.0
    with pytest.raises(Exception, match="not zero-fill"):
        analyze_sim2(with_fields(settings, method="zero-fill"))


# ---- closed forms: an integrator (Simulation I) and eq. (13) (Simulation II) ------
PERIODS = [8.0, 9.0, 10.0, 11.0, 12.5]  # T_i around Td = 10 s
COARSE = 0.05  # the grid's step (s): 200 steps, an analysis in about a second
FREQUENCIES = np.linspace(0.0, np.pi, 2048)  # the frequency view's w (rad/sample)
SIM1_MODEL = "Drake's FirstOrderTaylorApproximation along y_d, per grid point"
SIM2_MODEL = "the impedance model of eq. (13) per task axis (the scenario's gains)"
REPORT = {"simulation", "method", "law", "bound_24", "expected_spectral_radius",
          "worst_monotonic_norm", "worst_length_s", "frequency_peak",
          "frequency_peak_hz", "task_frequency_factor", "model"}  # fmt: skip


def integrator(**settings):
    """Simulation I with a = b = 0 in eq. (15): dx/dt = 12 u, y = 0.05 x (C B
    = 0.6), an integrator (its linearisation is itself), T_i listed, a 0.05 s
    grid. On the grid H_r = (C B / r) dt (ones on and below the diagonal) and
    the D-type L = (I - shift) / dt: H_r L = (C B / r) I, r = Td / T_i."""
    fields = {"plant.sin_coefficient": 0.0, "plant.cos_coefficient": 0.0,
              "periods.listed_s": PERIODS, "ilc.grid_step_s": COARSE}  # fmt: skip
    return with_fields(Sim1Settings(), {**fields, **settings}, iterations=len(PERIODS))


def paper_arm(**settings):
    """Simulation II's paper arm, T_i listed, a 0.05 s grid: per axis eq. (13),
    a = -(Kp + Kh) / Kv, b = Kh / Kv, c = 1 (x: Kh 0.12, Kp 20, Kv 6.8; z:
    Kh 0.14, Kp 30, Kv 7.5)."""
    from scilc_drake.experiments.sim2 import Sim2Settings

    fields = {"periods.listed_s": PERIODS, "ilc.grid_step_s": COARSE}
    return with_fields(Sim2Settings(), {**fields, **settings}, iterations=len(PERIODS))


def axis_gains(settings):
    """(a, b) of eq. (13) per task axis, from the scenario's gains."""
    return [
        (-(kp + kh) / kv, kh / kv)
        for kh, kp, kv in zip(settings.human.stiffness, settings.controller.stiffness,
                              settings.controller.damping, strict=True)
    ]  # fmt: skip


def test_analyze_sim1_on_an_integrator_is_the_per_sample_polynomial():
    from tests.helpers import memory_root

    settings = integrator()
    rates = np.array(settings.ilc.learning_rates)  # the paper's 0.2 .. 0.12
    cb = 0.6
    figures = analyze_sim1(settings, curve=True)
    curve = figures.pop("frequency_curve")
    assert set(figures) == REPORT
    assert figures["simulation"] == "sim1" and figures["method"] == "stretch"
    assert figures["law"] == "d-type" and figures["model"] == SIM1_MODEL
    # bound (24): sum_j |1/5 - beta_j C B| = 0.52
    assert figures["bound_24"] == pytest.approx(np.sum(np.abs(0.2 - rates * cb)))
    # in expectation, per sample: z^5 = sum_j (1/5 - beta_j C B E[T/Td]) z^(4-j)
    radius = memory_root(cb * np.mean(PERIODS) / 10.0, rates)
    assert figures["expected_spectral_radius"] == pytest.approx(radius, rel=1e-9)
    # the window norm at T is sum_j |1/5 - beta_j C B T / Td| (H_r L is
    # diagonal): at the periods' min, median and max, the fastest trial's
    norms = {p: np.sum(np.abs(0.2 - rates * cb * p / 10.0)) for p in (8.0, 10.0, 12.5)}
    assert figures["worst_monotonic_norm"] == pytest.approx(norms[8.0], rel=1e-12)
    assert figures["worst_length_s"] == 8.0 and norms[8.0] > max(
        norms[10.0], norms[12.5]
    )
    # the frequency view: L P = C B (1 - e^-jw) sum_{k=1..N} e^-jwk
    # = C B (e^-jw - e^-jw(N+1)), N = 200 steps
    loop = cb * (np.exp(-1j * FREQUENCIES) - np.exp(-1j * FREQUENCIES * 201))
    magnitude = np.array([memory_root(g, rates) for g in loop])
    np.testing.assert_allclose(curve["magnitude"], magnitude, rtol=1e-9)
    hertz = FREQUENCIES / (2 * np.pi * COARSE)
    np.testing.assert_allclose(curve["frequency_hz"], hertz)
    peak = int(np.argmax(magnitude))
    assert figures["frequency_peak"] == pytest.approx(magnitude[peak], rel=1e-9)
    assert figures["frequency_peak_hz"] == pytest.approx(hertz[peak])
    assert "frequency_curve" not in analyze_sim1(settings)
    # the phase method re-times the model to each trial's pace as stretch does
    phase = analyze_sim1(with_fields(settings, method="phase"))
    assert phase["method"] == "phase"
    for key in ("expected_spectral_radius", "worst_monotonic_norm", "worst_length_s"):
        assert phase[key] == pytest.approx(figures[key], rel=1e-12)


def test_analyze_sim1_zero_fill_on_an_integrator_learns_where_trials_reach():
    from tests.helpers import memory_root

    settings = integrator(**{"ilc.method": "zero-fill"})
    rates = np.array(settings.ilc.learning_rates)
    cb = 0.6
    figures = analyze_sim1(settings)
    assert figures["method"] == "zero-fill"
    # trials fill round(T / dt) of the 200 samples: 160, 180, 200 and two cut
    # to 200; sample t is reached with p_t = 1, 4/5, 3/5
    radius = max(memory_root(cb * p, rates) for p in (1.0, 0.8, 0.6))
    assert figures["expected_spectral_radius"] == pytest.approx(radius, rel=1e-9)
    assert radius > memory_root(cb, rates)  # the cut trials slow it
    # the 8 s trial leaves samples 160 .. 199 as they were: there the
    # window's factor is sum_j 1/5 = 1
    assert figures["worst_monotonic_norm"] == pytest.approx(1.0, rel=1e-12)
    assert figures["worst_length_s"] == 8.0
    # trials at or above Td fill the grid: the window norm is bound (24)
    longer = with_fields(
        settings, {"periods.listed_s": [10.0, 11.0, 12.5]}, iterations=3
    )
    full = analyze_sim1(longer)
    bound = np.sum(np.abs(0.2 - rates * cb))
    assert full["worst_monotonic_norm"] == pytest.approx(bound, rel=1e-12)
    assert full["worst_length_s"] == 10.0
    assert full["expected_spectral_radius"] == pytest.approx(
        memory_root(cb, rates), rel=1e-9
    )


def test_analyze_sim2_impedance_inverse_on_a_coarse_grid_is_the_memorys_root():
    from scilc_drake.experiments.analysis import analyze_sim2
    from tests.helpers import memory_root

    settings = paper_arm()
    rates = np.array(settings.ilc.learning_rates)  # 0.25, 0.2, 0.18, 0.16, 0.14
    figures = analyze_sim2(settings, curve=True)
    curve = figures.pop("frequency_curve")
    assert set(figures) == REPORT | {"axis"}
    assert figures["simulation"] == "sim2" and figures["method"] == "stretch"
    assert figures["law"] == "impedance-inverse" and figures["model"] == SIM2_MODEL
    # L G = I at every pace: z^5 = sum_j (1/5 - beta_j) z^(4-j) on every axis
    root = memory_root(1.0, rates)
    assert figures["expected_spectral_radius"] == pytest.approx(root, rel=1e-9)
    window = np.sum(np.abs(0.2 - rates))
    assert figures["worst_monotonic_norm"] == pytest.approx(window, rel=1e-12)
    assert figures["bound_24"] == pytest.approx(window, rel=1e-12)
    # every pace alike: the first of the periods' min, median and max, the
    # first axis
    assert figures["worst_length_s"] == 8.0 and figures["axis"] == "x"
    # and every frequency alike: the peak is the root, at 0 Hz
    assert figures["frequency_peak"] == pytest.approx(root, rel=1e-9)
    assert figures["frequency_peak_hz"] == 0.0
    assert figures["task_frequency_factor"] == pytest.approx(root, rel=1e-9)
    np.testing.assert_allclose(curve["magnitude"], np.full(2048, root), rtol=1e-9)
    np.testing.assert_allclose(curve["frequency_hz"], np.linspace(0.0, 10.0, 2048))
    assert "frequency_curve" not in analyze_sim2(settings)


def eq27_by_hand(settings, axis):
    """eq27's figures on one axis: (expected radius, {T: window norm}, the
    frequency view's |.| on FREQUENCIES), from eq. (13)'s closed form."""
    from scipy.linalg import toeplitz

    from tests.helpers import first_order_lifted, first_order_response, memory_root

    rates = np.array(settings.ilc.learning_rates)
    a, b = axis_gains(settings)[axis]
    n, dt, td = 200, COARSE, 10.0
    # E[C B_d(r)] / dt, r = Td / T: the D-type law's diagonal of E[L G]
    gains = [(b / a) * np.expm1(a * dt * p / td) for p in PERIODS]
    radius = memory_root(np.mean(gains) / dt, rates)
    differences = toeplitz(np.r_[1.0, -1.0, np.zeros(n - 2)], np.zeros(n)) / dt
    norms = {}
    for p in (8.0, 10.0, 12.5):
        product = differences @ first_order_lifted(a * p / td, b * p / td, 1.0, dt, n)
        norms[p] = sum(
            np.linalg.norm(np.eye(n) / rates.size - beta * product, ord=2)
            for beta in rates
        )
    w = FREQUENCIES
    loop = (1.0 - np.exp(-1j * w)) / dt * first_order_response(a, b, 1.0, dt, n, w)
    magnitude = np.array([memory_root(g, rates) for g in loop])
    return radius, norms, magnitude


def test_analyze_sim2_eq27_is_the_d_type_law_on_the_impedance_models_closed_form():
    from scilc_drake.experiments.analysis import analyze_sim2
    from tests.helpers import first_order_response, memory_root

    for gains, slowest in (({}, 0), ({"human.stiffness": [0.2, 0.1]}, 1)):
        settings = paper_arm(law="eq27", **gains)
        rates = np.array(settings.ilc.learning_rates)
        figures = analyze_sim2(settings, curve=True)
        curve = figures.pop("frequency_curve")
        by_hand = [eq27_by_hand(settings, k) for k in (0, 1)]
        radii = [radius for radius, _, _ in by_hand]
        # the axis whose C B = Kh / Kv is smaller learns slower: the one reported
        assert int(np.argmax(radii)) == slowest
        assert figures["axis"] == "xz"[slowest] and figures["law"] == "eq27"
        assert figures["expected_spectral_radius"] == pytest.approx(
            radii[slowest], rel=1e-9
        )
        _, norms, magnitude = by_hand[slowest]
        worst = max(norms, key=norms.get)
        assert figures["worst_length_s"] == worst
        assert figures["worst_monotonic_norm"] == pytest.approx(norms[worst], rel=1e-7)
        np.testing.assert_allclose(curve["magnitude"], magnitude, rtol=1e-9)
        peak = int(np.argmax(magnitude))
        assert figures["frequency_peak"] == pytest.approx(magnitude[peak], rel=1e-9)
        assert figures["frequency_peak_hz"] == pytest.approx(peak / 2047 * 10.0)
        # at 1/Td: w = 2 pi dt / Td
        a, b = axis_gains(settings)[slowest]
        w = 2 * np.pi * COARSE / 10.0
        task = memory_root(
            (1 - np.exp(-1j * w))
            / COARSE
            * first_order_response(a, b, 1.0, COARSE, 200, w),
            rates,
        )
        assert figures["task_frequency_factor"] == pytest.approx(task, rel=1e-5)
        # bound (24) with C B = Kh Kv^-1: sum_j max over the axes |1/5 - beta_j b|
        cb = np.array([b for _, b in axis_gains(settings)])
        assert figures["bound_24"] == pytest.approx(
            sum(np.max(np.abs(0.2 - beta * cb)) for beta in rates), rel=1e-12
        )
    with pytest.raises(
        InputError,
        match=r"^scilc analyze sim2 covers stretch and phase, not zero-fill \(yet\)$",
    ):
        analyze_sim2(paper_arm(method="zero-fill"))


GRADIENT = {"ilc.law": "gradient", "ilc.memory_m": 0, "ilc.learning_rates": [1.0]}


def test_a_gradient_laws_analysis_on_an_integrator_is_the_closed_form():
    # P_r L_r on points 1 .. N-1 is gamma (T / Td)^2 J J^T / ||J||^2, J the
    # n x n ones on and below the diagonal (n = 200 steps; the model law at
    # each trial's pace): its eigenvalues are gamma (T / Td)^2 s_k^2 / s_1^2,
    # s_k = 1 / (2 sin((2k - 1) pi / (4n + 2))) the singular values of J
    n = 200
    k = np.arange(1, n + 1)
    angle = np.pi / (4 * n + 2)
    ratios = (np.sin(angle) / np.sin((2 * k - 1) * angle)) ** 2
    for factor in (1.0, 2.0):
        settings = integrator(
            **GRADIENT,
            **{"model_law.gradient_step": 1.8, "model_law.model_gain_factor": factor},
        )
        figures = analyze_sim1(settings, curve=True)
        curve = figures.pop("frequency_curve")
        assert set(figures) == REPORT | {"model_gain_factor"}
        assert figures["law"] == "gradient" and figures["model"] == SIM1_MODEL
        assert figures["simulation"] == "sim1" and figures["method"] == "stretch"
        assert figures["bound_24"] is None and figures["model_gain_factor"] == factor
        # a model f times the truth: L is 1/f of the exact model's gradient
        gamma = 1.8 / factor
        # in expectation over the periods' deciles 0.1 .. 0.9 (here all five):
        # E[(T / Td)^2]
        mean_square = np.mean(np.square(PERIODS)) / 100.0
        radius = np.max(np.abs(1.0 - gamma * mean_square * ratios))
        assert figures["expected_spectral_radius"] == pytest.approx(radius, rel=1e-7)
        norms = {
            p: np.max(np.abs(1.0 - gamma * (p / 10.0) ** 2 * ratios))
            for p in (8.0, 10.0, 12.5)
        }
        worst = max(norms, key=norms.get)
        assert figures["worst_length_s"] == worst
        assert figures["worst_monotonic_norm"] == pytest.approx(norms[worst], rel=1e-7)
        # the frequency view: L P = gamma |P|^2 / sigma^2, |P|^2 = (C B dt)^2
        # sin^2(n w / 2) / sin^2(w / 2) (n^2 at 0), sigma = C B dt s_1
        w = FREQUENCIES[1:]
        shape = np.r_[n**2, (np.sin(n * w / 2) / np.sin(w / 2)) ** 2]
        magnitude = np.abs(1.0 - gamma * 4 * np.sin(angle) ** 2 * shape)
        np.testing.assert_allclose(curve["magnitude"], magnitude, rtol=1e-7)
        peak = int(np.argmax(magnitude))
        assert figures["frequency_peak"] == pytest.approx(magnitude[peak], rel=1e-7)
        assert figures["frequency_peak_hz"] == pytest.approx(peak / 2047 * 10.0)
        if factor == 1.0:  # the slowest trial overshoots: |1 - 1.8 (12.5 / 10)^2|
            assert worst == 12.5 and norms[12.5] == pytest.approx(1.8 * 1.5625 - 1.0)


def strictly_lower(a, b, dt, n):
    """M, (n+1) x (n+1): the model's fall at grid points 0 .. n to the input
    at 0 .. n (none at the first point, none from the last input)."""
    from tests.helpers import first_order_lifted

    lifted = np.zeros((n + 1, n + 1))
    lifted[1:, :-1] = first_order_lifted(a, b, 1.0, dt, n)
    return lifted


def gradient_by_hand(settings, axis, gamma=1.0, zero_fill=False):
    """The gradient law's (expected radius, {T: window norm}) on one axis of
    eq. (13), m = 0 and beta 1: L_r = (gamma / sigma^2) M_r^T with sigma =
    ||M|| at pace 1, P_r L_r on points 1 .. n. Zero-fill: pace 1, L zero past
    the trial's round(T / dt) + 1 points."""
    a, b = axis_gains(settings)[axis]
    n, dt, td = 200, COARSE, 10.0
    nominal = strictly_lower(a, b, dt, n)
    sigma = np.linalg.norm(nominal, ord=2)

    def product(period):
        if zero_fill:
            count = min(round(period / dt) + 1, n + 1)
            law = np.zeros((n + 1, n + 1))
            law[:count, :count] = gamma / sigma**2 * nominal[:count, :count].T
            return (nominal @ law)[1:, 1:]
        paced = strictly_lower(a * period / td, b * period / td, dt, n)
        return (gamma / sigma**2 * paced @ paced.T)[1:, 1:]

    identity = np.eye(n)
    expected = np.mean([product(p) for p in PERIODS], axis=0)
    radius = np.max(np.abs(np.linalg.eigvals(identity - expected)))
    norms = {p: np.linalg.norm(identity - product(p), ord=2) for p in (8.0, 10.0, 12.5)}
    return radius, norms


def test_a_model_laws_analysis_reports_the_slowest_axis_of_eq13():
    for method in ("stretch", "zero-fill"):
        settings = paper_arm(**GRADIENT, method=method)
        figures = analyze_sim2(settings, curve=True)
        assert len(figures.pop("frequency_curve")["magnitude"]) == 2048
        assert set(figures) == REPORT | {"model_gain_factor", "axis"}
        # the curve only when asked (it was always there: the loop's own
        # curve hid the caller's curve=False)
        assert "frequency_curve" not in analyze_sim2(settings)
        assert figures["simulation"] == "sim2" and figures["method"] == method
        assert figures["model"] == SIM2_MODEL and figures["bound_24"] is None
        by_hand = [gradient_by_hand(settings, k, zero_fill=method == "zero-fill")
                   for k in (0, 1)]  # fmt: skip
        slowest = int(np.argmax([radius for radius, _ in by_hand]))
        assert figures["axis"] == "xz"[slowest]
        radius, norms = by_hand[slowest]
        assert figures["expected_spectral_radius"] == pytest.approx(radius, rel=1e-7)
        worst = max(norms, key=norms.get)
        assert figures["worst_length_s"] == worst
        assert figures["worst_monotonic_norm"] == pytest.approx(norms[worst], rel=1e-7)
    # the z axis made the slower one: the model law's radius is set by the
    # pole (Kp + Kh) / Kv (its gain normalised), the axes' gains swapped
    swapped = {"controller.stiffness": [30.0, 20.0], "controller.damping": [7.5, 6.8]}
    settings = paper_arm(**GRADIENT, **swapped)
    radii = [gradient_by_hand(settings, k)[0] for k in (0, 1)]
    figures = analyze_sim2(settings)
    assert radii[1] > radii[0] and figures["axis"] == "z"
    assert figures["expected_spectral_radius"] == pytest.approx(radii[1], rel=1e-7)


def test_the_model_laws_frequency_views_are_their_closed_forms():
    from tests.helpers import first_order_lifted, first_order_response

    # two axes alike (the second's figures are the first's), a model 1.25
    # times the truth, beta 0.8: |1 - 0.8 L P| with L from the model
    same = {"human.stiffness": [0.12, 0.12], "controller.stiffness": [20.0, 20.0],
            "controller.damping": [6.8, 6.8], "ilc.memory_m": 0,
            "ilc.learning_rates": [0.8], "model_law.model_gain_factor": 1.25}  # fmt: skip
    a, b = -20.12 / 6.8, 0.12 / 6.8
    w = FREQUENCIES
    plant = first_order_response(a, b, 1.0, COARSE, 200, w)
    sigma = np.linalg.norm(first_order_lifted(a, b, 1.0, COARSE, 200), ord=2)
    power = np.abs(plant) ** 2
    # Butterworth of order 2 at 2 Hz through the bilinear transform
    butterworth = 1.0 / (1.0 + (np.tan(w / 2) / np.tan(np.pi * 2.0 * COARSE)) ** 4)
    loops = {
        # conj(M) / (|M|^2 + w sigma^2) of the model M = 1.25 P, w = 0.01
        "norm-optimal": power / (1.25 * (power + 0.01 * sigma**2)),
        # (step / sigma_M^2) conj(M), step 1
        "gradient": power / (1.25 * sigma**2),
        # Q / M, Q = |H|^2
        "inverse": butterworth / 1.25,
    }
    for law, loop in loops.items():
        settings = paper_arm(law=law, **same)
        figures = analyze_sim2(settings, curve=True)
        curve = figures.pop("frequency_curve")
        magnitude = np.abs(1.0 - 0.8 * loop)
        np.testing.assert_allclose(curve["magnitude"], magnitude, rtol=1e-7, atol=1e-12)
        np.testing.assert_allclose(curve["frequency_hz"], w / (2 * np.pi * COARSE))
        peak = int(np.argmax(magnitude))
        assert figures["frequency_peak"] == pytest.approx(magnitude[peak], rel=1e-7)
        assert figures["frequency_peak_hz"] == pytest.approx(peak / 2047 * 10.0)
        task = np.interp(0.1, curve["frequency_hz"], magnitude)
        assert figures["task_frequency_factor"] == pytest.approx(task, rel=1e-7)
        assert figures["axis"] == "x" and figures["model_gain_factor"] == 1.25
        assert figures["law"] == law
    # the inverse: 1 - 0.8 / 1.25 at 0 Hz, 1 - 0.4 / 1.25 at its cutoff (|H|^2 is
    # 1/2 there), 1 at Nyquist
    shown = np.asarray(curve["magnitude"])
    assert shown[0] == pytest.approx(1 - 0.64) and shown[-1] == pytest.approx(1.0)
    assert np.interp(2.0, curve["frequency_hz"], shown) == pytest.approx(
        1 - 0.32, abs=1e-3
    )
    # the axes alike: the first's figures, by hand
    alike = paper_arm(
        **GRADIENT, **{k: v for k, v in same.items() if k.startswith(("human", "con"))}
    )
    radius, norms = gradient_by_hand(alike, 0)
    figures = analyze_sim2(alike)
    assert figures["axis"] == "x"
    assert figures["expected_spectral_radius"] == pytest.approx(radius, rel=1e-7)
    assert figures["worst_monotonic_norm"] == pytest.approx(
        max(norms.values()), rel=1e-7
    )


def test_a_model_laws_analysis_refuses_a_grid_or_a_companion_too_large(monkeypatch):
    from scilc_drake.experiments import analysis

    # the limits, at a coarse grid's 201 points: at the limit it is analysed
    monkeypatch.setattr(analysis, "MAX_MODEL_LAW_POINTS", 201)
    assert analyze_sim2(paper_arm(**GRADIENT))["law"] == "gradient"
    monkeypatch.setattr(analysis, "MAX_MODEL_LAW_POINTS", 200)
    with pytest.raises(
        InputError,
        match=r"^scilc analyze: a model-based law's analysis forms N x N products per "
        r"pace: at most 200 grid points, the scenario has 201 \(raise "
        r"ilc.grid_step_s\)$",
    ):
        analyze_sim2(paper_arm(**GRADIENT))
    monkeypatch.setattr(analysis, "MAX_MODEL_LAW_POINTS", 1201)
    # memory m = 1 on 201 points: its recursion's companion is 402-square
    memory = {**GRADIENT, "ilc.memory_m": 1, "ilc.learning_rates": [0.6, 0.4]}
    monkeypatch.setattr(analysis, "MAX_COMPANION_SIZE", 402)
    assert analyze_sim2(paper_arm(**memory))["expected_spectral_radius"] < 1.0
    monkeypatch.setattr(analysis, "MAX_COMPANION_SIZE", 401)
    with pytest.raises(
        InputError,
        match=r"^scilc analyze: a model-based law with memory m = 1 on 201 grid points "
        r"needs a 402-square companion matrix \(at most 401\): use memory_m 0 or a "
        r"coarser grid$",
    ):
        analyze_sim2(paper_arm(**memory))
    # m = 0 has no companion: its N x N is the recursion
    monkeypatch.setattr(analysis, "MAX_COMPANION_SIZE", 100)
    assert analyze_sim2(paper_arm(**GRADIENT))["law"] == "gradient"


NOT_COVERED = [
    ({"ilc.pace_basis": "rate"},
     r"^scilc analyze does not cover a pace basis yet \(ilc.pace_basis\)$"),
    ({"periods.variation": "warp", "periods.warp_size": 0.3},
     r"^scilc analyze covers periods.variation 'speed', not 'warp' \(yet\)$"),
    ({"period_knowledge": "predicted"},
     r"^scilc analyze assumes period_knowledge 'oracle' \(T_i known\), not "
     r"'predicted'$"),
    ({"ilc.q_filter_cutoff_hz": 2.0},
     r"^scilc analyze does not cover the ilc filters yet$"),
    ({"ilc.derivative_filter_cutoff_hz": 2.0},
     r"^scilc analyze does not cover the ilc filters yet$"),
]  # fmt: skip


@pytest.mark.parametrize(("fields", "message"), NOT_COVERED)
def test_what_the_analysis_does_not_model_is_refused_in_one_sentence(fields, message):
    # for every law it analyses, before any matrix
    for analyze, settings in (
        (analyze_sim1, integrator(**fields)),
        (analyze_sim1, integrator(**GRADIENT, **fields)),
        (analyze_sim2, paper_arm(**fields)),
        (analyze_sim2, paper_arm(**GRADIENT, **fields)),
    ):
        with pytest.raises(InputError, match=message):
            analyze(settings)


def test_a_grid_too_fine_for_the_analysis_is_refused_before_its_matrices():
    from scilc_drake.experiments.analysis import _check_covered

    # Td / step + 1 points: 4001 are analysed, 4002 are not
    assert _check_covered(with_fields(Sim1Settings(), grid_step_s=10.0 / 4000)) is None
    with pytest.raises(
        InputError,
        match=r"^scilc analyze builds N x N matrices of the grid: at most 4001 grid "
        r"points, the scenario has 4002 \(raise ilc.grid_step_s\)$",
    ):
        _check_covered(with_fields(Sim1Settings(), grid_step_s=10.0 / 4001))


@dataclasses.dataclass(frozen=True)
class HalvedLaw(DTypeLaw):
    """A law a user adds: half the D-type term."""

    def learning_term(self, grid, aligned_signal, valid, grid_rate):
        return 0.5 * super().learning_term(grid, aligned_signal, valid, grid_rate)


@dataclasses.dataclass
class Halved:
    """Its variant (``ilc.law: halved``), for both simulations."""

    name: ClassVar[str] = "halved"

    def validate(self, block, grid_step_s):
        """Nothing of its own to check."""

    def build(self, context):
        return HalvedLaw(context.learning_rates)


@pytest.fixture
def halved_law():
    register_law(LawEntry(Halved, ("error", "force")))
    yield
    unregister_law("halved")


def test_a_law_the_analysis_does_not_know_is_refused(halved_law):
    with pytest.raises(
        InputError, match=r"^scilc analyze covers the d-type law, not 'halved'$"
    ):
        analyze_sim1(integrator(law="halved"))
    # (Simulation II analysed it as eq27, the D-type law on F', under its name)
    with pytest.raises(
        InputError,
        match=r"^scilc analyze sim2 covers the impedance-inverse and eq27 laws, not "
        r"'halved'$",
    ):
        analyze_sim2(paper_arm(law="halved"))


def test_tied_window_norms_name_the_shortest_length_whatever_the_rounding():
    # trials at or above Td fill the grid alike: their norms agree to ARPACK's
    # tolerance, and the one rounding makes largest must not be named
    from scilc_drake.experiments.analysis import _worst

    tied = {10.0: 1.0, 11.0: 1.0 + 1e-12, 12.5: 1.0 - 1e-12}
    assert _worst(tied) == (1.0 + 1e-12, 10.0)
    assert _worst({8.0: 0.5, 10.0: 1.0, 11.0: 1.0 - 1e-3}) == (1.0, 10.0)


def test_the_largest_singular_value_is_the_same_on_every_call():
    # ARPACK starts from a fixed vector: the same matrix, the same bits (and
    # the dense SVD's value to its tolerance)
    from scilc_drake.experiments.analysis import _largest_singular_value

    matrix = np.tril(np.random.default_rng(3).standard_normal((60, 60)))
    values = {_largest_singular_value(matrix) for _ in range(5)}
    assert len(values) == 1
    assert values.pop() == pytest.approx(np.linalg.norm(matrix, ord=2), rel=1e-8)
