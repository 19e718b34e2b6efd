"""`scilc analyze`'s model against Drake's own simulation: the lifted LTV
model from the linearisation along the task equals the impulse response the
diagram simulates; the command's output and its bad input."""

import json

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import Adder, TrajectorySource
from pydrake.trajectories import PiecewisePolynomial

from scilc_drake.experiments.analysis import analyze_sim1, sim1_lifted_model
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
    from scilc_drake.experiments.scenario_fields import with_fields
    from scilc_drake.experiments.scenario_files import load_scenario

    paper = analyze_sim2(with_fields(settings, law="eq27"))
    assert 0.99 < paper["expected_spectral_radius"] < 1.0
    panda = analyze_sim2(with_fields(load_scenario("sim2", "panda_circle"), law="eq27"))
    assert panda["bound_24"] > 1.0 and panda["expected_spectral_radius"] < 1.0
    assert panda["worst_monotonic_norm"] > 1.0 and panda["frequency_peak"] > 1.0
    with pytest.raises(Exception, match="not zero-fill"):
        analyze_sim2(with_fields(settings, method="zero-fill"))
