"""Output-tracking ILC on a user's own Drake system, and y_d given as data."""

import numpy as np
import pytest
from pydrake.systems.primitives import LinearSystem

from scilc_drake.experiments.scenario_fields import with_fields
from scilc_drake.experiments.scenarios import Sim1Settings
from scilc_drake.experiments.sim1 import run_sim1, sim1_desired_output
from scilc_drake.experiments.tracking import run_tracking
from tests.helpers import expect_bad_input, scenario_file

A_RATE, GAIN = 0.2, 1.0  # dy/dt = -a y + b u, y = x


def motor():
    return LinearSystem(A=[[-A_RATE]], B=[[GAIN]], C=[[1.0]], D=[[0.0]])


def desired(t):
    w = 2 * np.pi / 4.0
    return 0.3 * (np.sin(w * np.asarray(t)) + 0.5 * np.sin(2 * w * np.asarray(t)))


def settings(**changes):
    base = dict(
        desired_period_s=4.0,
        period_mean_s=4.0,
        period_std_s=0.2,
        iterations=2,
        integrator_accuracy=1e-8,
    )
    return with_fields(Sim1Settings(), **{**base, **changes})


def test_a_users_system_learns_what_the_core_learns_from_its_error():
    scenario = settings()
    summary, trajectories = run_tracking(
        motor(), desired, scenario, initial_state=[0.5], system_CB=GAIN
    )
    t1 = trajectories["time_001"]
    # trial 1 plays u = 0: the closed form y = 0.5 exp(-a t); y_d at its pace
    np.testing.assert_allclose(
        trajectories["output_001"], 0.5 * np.exp(-A_RATE * t1), atol=1e-6
    )
    np.testing.assert_allclose(
        trajectories["desired_001"],
        desired(4.0 * t1 / summary["iterations"][0]["period"]),
        atol=1e-12,
    )
    # the core on that error gives the input trial 2 played
    ilc = scenario.make_ilc()
    state = ilc.update(
        ilc.initial_state(0.0),
        t1,
        trajectories["desired_001"] - 0.5 * np.exp(-A_RATE * t1),
        summary["iterations"][0]["period"],
    )
    t2, period2 = trajectories["time_002"], summary["iterations"][1]["period"]
    expected = ilc.signal_at(state, t2, period2)[:, 0]
    assert np.abs(expected).max() > 0.05  # it learned something
    np.testing.assert_allclose(trajectories["input_002"], expected, atol=1e-4)
    assert summary["bound_24"] == pytest.approx(0.2)  # sum |1/5 - beta_j C B|


def test_stretch_converges_on_the_users_system_and_zero_fill_does_not():
    tails = {}
    for method in ("stretch", "zero-fill"):
        summary, _ = run_tracking(
            motor(),
            desired,
            settings(method=method, iterations=30, integrator_accuracy=1e-6),
            initial_state=[0.0],
        )
        errors = [r["max_error"] for r in summary["iterations"]]
        tails[method] = np.median(errors[-10:]) / errors[0]
    assert tails["stretch"] < 0.05 < tails["zero-fill"], tails


def test_desired_output_from_a_csv_matches_the_formula(tmp_path):
    times = np.linspace(0.0, 10.0, 1001)
    csv = tmp_path / "yd.csv"
    rows = "\n".join(f"{t:.6f},{sim1_desired_output(t):.12f}" for t in times)
    csv.write_text("time_s,y\n" + rows + "\n")
    formula, _ = run_sim1(Sim1Settings(iterations=3))
    data, _ = run_sim1(
        with_fields(Sim1Settings(), iterations=3, desired_output_csv=str(csv))
    )
    for a, b in zip(formula["iterations"], data["iterations"], strict=True):
        assert b["max_error"] == pytest.approx(a["max_error"], rel=1e-4)


@pytest.mark.parametrize(
    "text, fragment",
    [
        ("t,y\n0,1\n1,2\n", "header must be time_s"),
        ("time_s,y\n0,1\n0,2\n", "increase strictly"),
        ("time_s,y\n0,1\n5,nan\n10,1\n", "nan or infinite"),
        ("time_s,y\n0,1\n5,2\n", "before td"),
        ("time_s;y\n0;1\n10;2\n", "header must be time_s"),
    ],
)
def test_a_bad_desired_output_csv_is_one_line(tmp_path, capsys, text, fragment):
    csv = tmp_path / "yd.csv"
    csv.write_text(text)
    path = scenario_file(
        tmp_path, "sim1", "task: {desired_output_csv: yd.csv}\n"
    )  # relative
    expect_bad_input(
        ["sim1", "--scenario", path, "--out", tmp_path / "o"], capsys, fragment
    )


def test_a_plant_with_several_ports_must_name_them():
    from pydrake.systems.primitives import Multiplexer

    with pytest.raises(ValueError, match="has 2 input ports; name the one"):
        run_tracking(Multiplexer([1, 1]), desired, settings())
