"""The model-based laws in the Drake diagrams: Simulation II's force falls
as the impedance model's closed form says, with the model right and with its
gain wrong; Simulation I's Drake linearisation is the plant's analytic
derivative; `scilc analyze` predicts the measured per-iteration factor; the
command line's options and bad input."""

import json

import numpy as np
import pytest

from scilc_drake.app.cli import main
from scilc_drake.experiments.analysis import analyze_sim2
from scilc_drake.experiments.scenario_fields import with_fields
from scilc_drake.experiments.scenario_files import load_scenario
from scilc_drake.experiments.sim2 import run_sim2
from scilc_drake.systems.linearisation import linearise_along
from scilc_drake.systems.scalar_plant import symbolic_scalar_plant

NORM_OPTIMAL = {
    "ilc.law": "norm-optimal",
    "ilc.memory_m": 0,
    "ilc.learning_rates": [1.0],
}


def force_ratios(extra: dict, iterations: int) -> np.ndarray:
    scenario = with_fields(
        load_scenario("sim2"), {**NORM_OPTIMAL, **extra}, iterations=iterations
    )
    summary, _ = run_sim2(scenario)
    forces = np.array([r["max_force"] for r in summary["iterations"]])
    return forces / forces[0]


def test_norm_optimal_cancels_the_force_of_simulation_two_in_one_trial():
    # the model is eq. (13) with the scenario's gains: the first update
    # leaves w / (1 + w) ~ 1 % of the force where the model's gain is largest
    ratios = force_ratios({}, 3)
    assert ratios[1] < 0.05 and ratios[2] < 0.05
    # the D-type law of the paper (eq27) is still at more than half after 2
    eq27 = with_fields(load_scenario("sim2"), {"ilc.law": "eq27"}, iterations=2)
    summary, _ = run_sim2(eq27)
    forces = [r["max_force"] for r in summary["iterations"]]
    assert forces[1] > 0.5 * forces[0]


def test_a_model_gain_half_the_truth_leaves_the_closed_form_factor():
    # M_hat = f M: the error along M's top (low-frequency) direction is scaled
    # by 1 - 1 / (f (1 + w)) each trial: f = 0.5, w = 0.01: -0.9802 (an
    # oscillation that barely decays); the circle's force is that direction
    factor = 1.0 - 1.0 / (0.5 * 1.01)
    ratios = force_ratios({"model_law.model_gain_factor": 0.5}, 4)
    steps = ratios[1:] / ratios[:-1]
    np.testing.assert_allclose(steps, abs(factor), rtol=2e-3)
    # and scilc analyze predicts it from the lifted model (spectral radius)
    scenario = with_fields(
        load_scenario("sim2"), {**NORM_OPTIMAL, "model_law.model_gain_factor": 0.5}
    )
    figures = analyze_sim2(scenario)
    assert figures["expected_spectral_radius"] == pytest.approx(abs(factor), rel=1e-3)
    assert figures["bound_24"] is None


def test_a_twenty_percent_model_error_still_converges_within_four_trials():
    # measured: 0.8 leaves 0.013 of trial 1's force at trial 4 (0.24 a step)
    first_steps = {}
    for factor in (0.8, 1.2):
        ratios = force_ratios({"model_law.model_gain_factor": factor}, 4)
        assert ratios[3] < 0.05, (factor, ratios)
        # the first step is the closed form's |1 - 1/(f (1 + w))| (0.24 / 0.17)
        assert ratios[1] == pytest.approx(abs(1 - 1 / (factor * 1.01)), rel=0.05), (
            factor
        )
        first_steps[factor] = ratios[1]
    # scilc analyze's |1 - L P| at the task's frequency is the measured step
    scenario = with_fields(
        load_scenario("sim2"), {**NORM_OPTIMAL, "model_law.model_gain_factor": 0.8}
    )
    assert analyze_sim2(scenario)["task_frequency_factor"] == pytest.approx(
        first_steps[0.8], rel=0.02
    )


def test_drakes_linearisation_of_simulation_one_is_the_analytic_derivative():
    scenario = load_scenario("sim1")
    plant = scenario.plant
    states = np.linspace(-3.0, 3.0, 7)
    system = symbolic_scalar_plant(
        plant.sin_coefficient,
        plant.cos_coefficient,
        plant.input_gain,
        plant.output_gain,
    )
    a, b, c, _ = linearise_along(system, states[:, None], 0.0)
    # d/dx (a sin x + b cos x + B u) = a cos x - b sin x, by hand
    expected = plant.sin_coefficient * np.cos(states) - plant.cos_coefficient * np.sin(
        states
    )
    np.testing.assert_allclose(a[:, 0, 0], expected, rtol=1e-12)
    np.testing.assert_allclose(b[:, 0, 0], plant.input_gain)
    np.testing.assert_allclose(c[:, 0, 0], plant.output_gain)
    model = scenario.learning_model()
    assert model.channels[0].time_varying
    assert model.channels[0].A.shape == (scenario.grid().num_points - 1, 1, 1)


def run_cli(args, capsys):
    status = main([str(a) for a in args])
    captured = capsys.readouterr()
    return status, captured.out, captured.err


def test_the_command_line_runs_a_model_law_and_writes_null_for_bound_24(
    tmp_path, capsys
):
    out = tmp_path / "run"
    status, _, err = run_cli(
        ["sim2", "--law", "norm-optimal", "--learning-rates", "1", "--iterations",
         "2", "--out", out, "--quiet"], capsys,
    )  # fmt: skip
    assert status == 0, err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["bound_24"] is None
    assert (
        summary["iterations"][1]["max_force"]
        < 0.05 * (summary["iterations"][0]["max_force"])
    )
    figure = tmp_path / "view.png"
    status, text, err = run_cli(
        ["analyze", "sim2", "--law", "gradient", "--learning-rates", "1",
         "--figure", figure], capsys,
    )  # fmt: skip
    assert status == 0, err
    assert "bound (24): none" in text and figure.stat().st_size > 1000


@pytest.mark.parametrize(
    ("args", "fragment"),
    [
        (["analyze", "sim2", "--learning-rates", "1,x"], "expected a number"),
        (["analyze", "sim2", "--learning-rates", "0.5,-1"], ">= 0"),
        (["analyze", "sim2", "--model-gain-factor", "0"], "must be > 0"),
        (["analyze", "sim2", "--figure", "view.svg"], "is a .png file"),
        (["sim1", "--law", "eq27"], "invalid choice"),
        (["analyze", "sim1", "--scenario", "COARSE", "--law", "gradient",
          "--learning-rates", "1", "--model-gain-factor", "2"],
         None),  # allowed: a model error is a model-based law's
        (["analyze", "sim2", "--law", "norm-optimal", "--learning-rates", "0.5,0.5"],
         "companion matrix"),
        (["analyze", "sim2", "--law", "norm-optimal", "--learning-rates", "1",
          "--model-gain-factor", "1e170"], "must be in [1e-06, 1e+06]"),
        (["analyze", "sim2", "--learning-rates", "1_0"], "expected a number"),
        (["analyze", "sim1", "--model-gain-factor", "2"],
         "ilc.law is 'd-type' (!DType), which has no field model_gain_factor"),
    ],
)  # fmt: skip
def test_bad_model_law_options_are_one_line_and_exit_two(
    args, fragment, capsys, tmp_path
):
    # COARSE: Simulation I on a 0.05 s grid (its analysis in ~1 s, not ~15)
    coarse = tmp_path / "coarse.yaml"
    coarse.write_text("ilc: {grid_step_s: 0.05}\n")
    args = [str(coarse) if a == "COARSE" else a for a in args]
    status, _, err = run_cli(args, capsys)
    if fragment is None:
        assert status == 0, err
        return
    assert status == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in err, err
    assert fragment in lines[0], lines[0]


def test_your_own_system_learns_with_its_drake_linearisation():
    from pydrake.systems.primitives import LinearSystem

    from scilc_drake.core.errors import InputError
    from scilc_drake.experiments.scenarios import Sim1Settings
    from scilc_drake.experiments.tracking import plant_learning_model, run_tracking
    from scilc_drake.systems.scalar_plant import ScalarNonlinearPlant

    # a motor, J dw/dt = -b w + u (examples/own_system.py): its model is itself
    motor = LinearSystem(A=[[-0.2]], B=[[1.0]], C=[[1.0]], D=[[0.0]])
    model = plant_learning_model(motor, None, None, [0.0], 0.0)
    (channel,) = model.channels
    np.testing.assert_allclose([channel.A[0, 0], channel.B[0, 0], channel.C[0, 0]],
                               [-0.2, 1.0, 1.0])  # fmt: skip
    scenario = with_fields(
        Sim1Settings(), NORM_OPTIMAL, iterations=3, desired_period_s=4.0,
        period_mean_s=4.0, period_std_s=0.0,
    )  # fmt: skip
    summary, _ = run_tracking(
        motor, lambda t: 0.3 * np.sin(2 * np.pi * np.asarray(t) / 4.0), scenario,
        initial_state=[0.0], system_CB=1.0,
    )  # fmt: skip
    errors = [r["max_error"] for r in summary["iterations"]]
    # trials of one length: the model is exact, what is left is w / (1 + w)
    # where the gain is largest, more at the task's frequency (0.25 Hz)
    assert errors[1] < 0.4 * errors[0] and errors[2] < 0.2 * errors[0], errors
    assert summary["bound_24"] is None
    # a Python LeafSystem Drake cannot differentiate: one line, what to do
    with pytest.raises(InputError, match="give run_tracking a learning_model="):
        plant_learning_model(ScalarNonlinearPlant(), None, "output", [0.0], 0.0)


def test_a_figure_through_a_link_to_another_kind_of_file_is_refused(tmp_path, capsys):
    notes = tmp_path / "notes.md"
    notes.write_text("my notes\n")
    link = tmp_path / "view.png"
    link.symlink_to(notes)
    status, _, err = run_cli(["analyze", "sim2", "--figure", link, "--force"], capsys)
    assert status == 2 and "not a .png file" in err, err
    assert notes.read_text() == "my notes\n"  # (it was replaced by a PNG)


def coarse(law: str, rates=(1.0,), **fields):
    """Simulation II on a 0.05 s grid (201 points): a model law's analysis in
    a fraction of a second."""
    settings = {"ilc.law": law, "ilc.memory_m": len(rates) - 1,
                "ilc.learning_rates": list(rates), "ilc.grid_step_s": 0.05}  # fmt: skip
    return with_fields(load_scenario("sim2"), {**settings, **fields})


def by_hand(scenario, zero_fill=False):
    """The analysis's operators rebuilt from the core's pieces: per period,
    P_r L_r on grid points 1 .. N-1 (slowest axis: x, the first)."""
    ilc = scenario.make_ilc()
    grid, law = ilc.grid, ilc.law
    step, size = grid.step_s, grid.num_points
    channel = scenario.learning_model().channels[0]

    def product(period):
        if zero_fill:
            rate, count = 1.0, min(int(round(period / step)) + 1, size)
        else:
            rate, count = grid.desired_period_s / period, size
        plant = channel.discretise(step, rate, size - 1).dense()
        return (plant @ law.lifted_matrices(grid, rate, count)[0])[1:, 1:]

    return product, np.asarray(scenario.trial_periods(), float), size


def test_the_model_law_analysis_is_its_operators_rebuilt_by_hand():
    from scilc_drake.core.ilc.analysis import memory_law_radius
    from scilc_drake.experiments.analysis import MODEL_LAW_QUANTILES, PACE_QUANTILES

    # memory m = 1 with the periods of Table I: the expected radius is the
    # companion's of I/2 - beta_j E[P_r L_r] (the mean over the quantiles)
    rates = (0.6, 0.4)
    scenario = coarse("norm-optimal", rates)
    product, periods, size = by_hand(scenario)
    quantiles = np.unique(np.quantile(periods, MODEL_LAW_QUANTILES, method="nearest"))
    expected = np.mean([product(p) for p in quantiles], axis=0)
    identity = np.eye(size - 1)
    blocks = [identity / 2 - beta * expected for beta in rates]
    figures = analyze_sim2(scenario)
    assert figures["expected_spectral_radius"] == pytest.approx(
        memory_law_radius(blocks), rel=1e-9
    )
    # the worst window norm is the largest over the periods' min, median, max
    picks = np.unique(np.quantile(periods, PACE_QUANTILES, method="nearest"))
    norms = [
        sum(np.linalg.norm(identity / 2 - b * product(p), ord=2) for b in rates)
        for p in picks
    ]
    assert figures["worst_monotonic_norm"] == pytest.approx(max(norms), rel=1e-6)
    # zero-fill: a trial of T fills round(T / step) + 1 points at pace 1
    zero = coarse("norm-optimal", method="zero-fill")
    product, periods, size = by_hand(zero, zero_fill=True)
    picks = np.unique(np.quantile(periods, PACE_QUANTILES, method="nearest"))
    worst = max(np.linalg.norm(np.eye(size - 1) - product(p), ord=2) for p in picks)
    assert analyze_sim2(zero)["worst_monotonic_norm"] == pytest.approx(worst, rel=1e-6)


def test_the_frequency_view_of_the_gradient_and_inverse_laws_by_hand():
    from scilc_drake.core.ilc.analysis import zoh_impulse_response

    scenario = coarse("gradient")
    ilc = scenario.make_ilc()
    step, grid = ilc.grid.step_s, ilc.grid
    channel = scenario.learning_model().channels[0]
    response = zoh_impulse_response(channel.A, channel.B, channel.C, step, 200)
    w = 2 * np.pi * step / grid.desired_period_s  # the task's frequency
    plant = np.sum(response * np.exp(-1j * w * np.arange(1, response.size + 1)))
    sigma = ilc.law.nominal_norms(grid)[0]
    factor = abs(1 - ilc.law.step / sigma**2 * abs(plant) ** 2)
    assert analyze_sim2(scenario)["task_frequency_factor"] == pytest.approx(
        factor, rel=1e-3
    )
    # the inverse with the exact model leaves 1 - |H|^2 of the Butterworth Q:
    # 1/2 at its cutoff
    inverse = coarse("inverse", **{"model_law.inverse_filter_cutoff_hz": 2.0})
    curve = analyze_sim2(inverse, curve=True)["frequency_curve"]
    assert np.interp(2.0, curve["frequency_hz"], curve["magnitude"]) == pytest.approx(
        0.5, abs=2e-3
    )


def test_a_plant_with_feedthrough_or_several_channels_is_refused_in_one_line():
    from pydrake.systems.primitives import LinearSystem

    from scilc_drake.core.errors import InputError
    from scilc_drake.experiments.tracking import plant_learning_model

    feedthrough = LinearSystem(A=[[-1.0]], B=[[1.0]], C=[[1.0]], D=[[0.5]])
    with pytest.raises(InputError, match="feeds its input straight through"):
        plant_learning_model(feedthrough, None, None, [0.0], 0.0)
    two = LinearSystem(A=-np.eye(2), B=np.eye(2), C=np.eye(2), D=np.zeros((2, 2)))
    with pytest.raises(InputError, match="SISO plants only"):
        plant_learning_model(two, None, None, [0.0, 0.0], 0.0)


def test_a_field_of_another_model_law_is_refused():
    from scilc_drake.experiments.scenarios import ScenarioError

    with pytest.raises(
        ScenarioError, match=r"ilc.law is 'norm-optimal' \(!NormOptimal\), which has no"
    ):
        with_fields(
            load_scenario("sim2"), {**NORM_OPTIMAL, "model_law.gradient_step": 0.5}
        )
    # and a model law's analysis on a grid finer than it forms N x N for
    fine = with_fields(
        load_scenario("sim2"), {**NORM_OPTIMAL, "ilc.grid_step_s": 0.004}
    )
    from scilc_drake.core.errors import InputError

    with pytest.raises(InputError, match="at most 1201 grid points"):
        analyze_sim2(fine)
