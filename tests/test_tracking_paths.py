"""The tracking experiments' two per-step paths: Drake's C++ (the default:
a SymbolicVectorSystem plant, the learned input in a TrajectorySource, the
error from one logger after the trial) and Python (the learner in the loop).

They must give the same numbers up to rounding: the Python path is the
reference (its parts are tested on their own in test_sim1_systems), the C++
path is what runs.
"""

import copy

import numpy as np
import pytest

from scilc_drake.core.errors import InputError
from scilc_drake.experiments.experiment import run_trials
from scilc_drake.experiments.scenario_fields import with_fields
from scilc_drake.experiments.scenarios import Sim1Settings
from scilc_drake.experiments.sim1 import build_sim1_diagram, run_sim1


def _errors(summary) -> np.ndarray:
    return np.array([record["max_error"] for record in summary["iterations"]])


def _both_paths(scenario):
    return run_sim1(scenario, per_step="python"), run_sim1(scenario, per_step="drake")


@pytest.mark.parametrize(
    "changes",
    [
        {},  # the paper's: stretch, speed
        {"variation": "warp", "warp_size": 0.3, "method": "phase"},
        {"period_knowledge": "predicted"},
        {"sample_period_s": 0.01},
    ],
    ids=["paper", "phase-warp", "predicted", "sampled"],
)
def test_the_cpp_path_gives_the_python_paths_numbers(changes):
    scenario = with_fields(Sim1Settings(), iterations=6, **changes)
    (python, python_arrays), (drake, drake_arrays) = _both_paths(scenario)
    # the same steps (error control sees the same signals up to rounding) ...
    for key in python_arrays:
        if key.startswith("time_"):
            assert python_arrays[key].shape == drake_arrays[key].shape, key
            np.testing.assert_allclose(
                drake_arrays[key], python_arrays[key], rtol=0, atol=1e-9
            )
    # ... and the same learning: max_error within 1e-9 relative, every array
    np.testing.assert_allclose(_errors(drake), _errors(python), rtol=1e-9)
    for name in ("output", "desired", "input"):
        for i in range(1, 7):
            key = f"{name}_{i:03d}"
            np.testing.assert_allclose(
                drake_arrays[key], python_arrays[key], rtol=0, atol=1e-9
            )
    assert _errors(drake)[-1] < 0.8 * _errors(drake)[0]  # and it learned


def test_zero_fill_agrees_to_rounding_with_fixed_steps():
    # zero-fill's learned input has sharp features near the short trials' ends,
    # where an error-controlled step sequence is sensitive to rounding (the
    # paths differ by ~1e-6 in y there, the integrator's own tolerance); with
    # fixed steps nothing depends on the error estimate and they agree
    scenario = with_fields(
        Sim1Settings(),
        iterations=6,
        method="zero-fill",
        variation="truncation",
        **{"simulator.use_error_control": False, "simulator.max_step_size": 0.01},
    )
    (python, _), (drake, _) = _both_paths(scenario)
    np.testing.assert_allclose(_errors(drake), _errors(python), rtol=1e-11)


def test_the_cpp_path_runs_no_python_system_in_a_trials_steps():
    from pydrake.systems.analysis import Simulator

    from scilc_drake.experiments.experiment import simulate_trial

    parts = build_sim1_diagram(Sim1Settings())
    python_systems = {
        system.get_name()
        for system in parts.diagram.GetSystems()
        if not type(system).__module__.startswith("pydrake")
    }
    # not even the learner: it takes no part in the steps and keeps a context
    # of its own (a diagram holding a Python system is never freed, #23161)
    assert python_systems == set()
    assert parts.learner.trajectory_playback and parts.learner_context is not None
    assert parts.desired is None and parts.playback is not None
    assert set(parts.loggers) == {"output"}
    # a trial leaves the learner's sample log empty (no sampling event), the
    # logger holds every step
    simulator = Simulator(parts.diagram)
    signals = simulate_trial(
        parts.diagram,
        simulator,
        parts.learner,
        parts.loggers,
        9.5,
        lambda context: parts.plant.GetMyMutableContextFromRoot(
            context
        ).SetContinuousState([0.0]),
        learner_context=parts.learner_context,
    )
    times, _ = parts.learner.trial_samples(parts.learner_context)
    assert times.size == 0
    assert signals["output"][0].size > 50 and signals["output"][0][-1] == 9.5


def test_the_python_path_and_the_online_phase_keep_the_learner_in_the_loop():
    for parts in (
        build_sim1_diagram(Sim1Settings(), per_step="python"),
        build_sim1_diagram(with_fields(Sim1Settings(), period_knowledge="online")),
    ):
        assert not parts.learner.trajectory_playback
        assert parts.playback is None and parts.desired is not None
    with pytest.raises(InputError, match="per_step must be one of drake, python"):
        build_sim1_diagram(Sim1Settings(), per_step="c++")


@pytest.mark.parametrize(
    ("method", "period_s", "playback_s"),
    [("stretch", 9.3, None), ("stretch", 10.7, 10.2), ("zero-fill", 11.5, None)],
)
def test_the_playback_trajectory_is_the_learned_spline_in_trial_time(
    method, period_s, playback_s
):
    # a learned signal with structure: the grid's own spline through it,
    # evaluated by the core (scipy), is what the TrajectorySource must hold
    scenario = with_fields(Sim1Settings(), method=method)
    parts = build_sim1_diagram(scenario)
    learner = parts.learner
    context = learner.CreateDefaultContext()
    ilc = learner.ilc
    state = ilc.initial_state(np.sin(ilc.grid.points) + 0.1 * ilc.grid.points**2)
    learner.set_learning_state(context, state)
    learner.start_trial(context, period_s, playback_s)
    trajectory = learner.playback_trajectory(context)
    times = np.linspace(0.0, period_s, 2001)
    played = np.array([trajectory.value(t)[0, 0] for t in times])
    expected = ilc.signal_at(state, times, playback_s or period_s)[:, 0]
    np.testing.assert_allclose(played, expected, rtol=0, atol=1e-12)
    if method == "zero-fill":  # past Td the grid's last value is held
        assert np.all(played[times > 10.0] == pytest.approx(expected[-1]))
    # the source the diagram plays is set at the trial's start
    source_value = parts.playback.get_output_port().Eval(
        parts.playback.CreateDefaultContext()
    )
    assert source_value.shape == (1,)


def test_the_learner_refuses_to_learn_without_the_trials_samples():
    parts = build_sim1_diagram(with_fields(Sim1Settings(), iterations=1))
    from pydrake.systems.analysis import Simulator

    simulator = Simulator(parts.diagram)

    def reset(context):
        parts.plant.GetMyMutableContextFromRoot(context).SetContinuousState([0.0])

    def one_trial(**hooks):
        return run_trials(
            parts.diagram,
            simulator,
            parts.learner,
            parts.loggers,
            [10.0],
            reset,
            learner_context=parts.learner_context,
            **hooks,
        )

    with pytest.raises(RuntimeError, match="handed no samples"):
        next(one_trial())
    (trial,) = one_trial(learning_samples=parts.learning_samples)
    assert "desired" in trial.signals  # y_d,i, computed from the logged times
    state = parts.learner.learning_state(parts.learner_context)
    assert state.iteration == 1


def test_the_learned_state_is_shared_not_deep_copied():
    # Drake clones abstract state with copy.deepcopy (the update's scratch
    # state, copying it back): the learner's state is immutable, so a copy is
    # the object itself and its arrays cannot be written
    parts = build_sim1_diagram(Sim1Settings())
    context = parts.learner.CreateDefaultContext()
    learned = context.get_abstract_state(0).get_value()
    assert copy.deepcopy(learned) is learned and copy.copy(learned) is learned
    state = parts.learner.learning_state(context)
    for array in (state.signal_history, state.term_history, learned.playback):
        assert not array.flags.writeable
    with pytest.raises(ValueError, match="read-only"):
        state.signal_history[0, 0, 0] = 1.0
    # a state handed in is copied, not frozen in the caller's hands
    ilc = parts.learner.ilc
    mine = ilc.initial_state(0.0)
    parts.learner.set_learning_state(context, mine)
    assert mine.signal_history.flags.writeable


@pytest.mark.parametrize("method", ["stretch", "zero-fill"])
def test_step_at_knots_steps_on_the_playbacks_knots(method):
    scenario = with_fields(
        Sim1Settings(), iterations=2, method=method, step_at_knots=True
    )
    scenario.validate()
    summary, arrays = run_sim1(scenario)
    for record in summary["iterations"]:
        period_s, i = record["period"], record["iteration"]
        times = arrays[f"time_{i:03d}"]
        # a sample per step: stretch's knots are Td's grid stretched to T_i
        # (1001 of them), zero-fill's the grid's own times up to T_i
        step_s = 0.01 * period_s / 10.0 if method == "stretch" else 0.01
        expected = np.arange(times.size) * step_s
        # (the step is a hair, 1e-10, longer: the last one ends at T_i)
        np.testing.assert_allclose(times[:-1], expected[:-1], rtol=2e-10, atol=1e-12)
        assert times[-1] == pytest.approx(period_s, abs=1e-12)
        if method == "stretch":
            assert times.size == 1001
        else:
            assert times.size == int(np.ceil(period_s / 0.01 - 1e-9)) + 1


def test_step_at_knots_refuses_the_simulator_fields_it_ignores():
    from scilc_drake.experiments.scenarios import ScenarioError

    with pytest.raises(
        ScenarioError,
        match=r"^simulator.accuracy would be ignored: step_at_knots is true",
    ):
        with_fields(
            Sim1Settings(), step_at_knots=True, **{"simulator.accuracy": 1e-7}
        ).validate()


def test_a_cells_diagram_is_freed_after_its_run():
    # pydrake 1.51.1 never frees a diagram that holds a Python LeafSystem
    # (Drake issue #23161); the C++ path's diagram holds none, so a sweep's
    # worker does not grow by a diagram per cell
    import gc
    import weakref

    import scilc_drake.experiments.tracking as tracking

    built = []
    original = tracking.make_simulator

    def spy(scenario, diagram):
        built.append(weakref.ref(diagram))
        return original(scenario, diagram)

    tracking.make_simulator = spy
    try:
        for seed in range(3):
            run_sim1(with_fields(Sim1Settings(), iterations=2, seed=seed))
    finally:
        tracking.make_simulator = original
    gc.collect()
    assert len(built) == 3 and all(ref() is None for ref in built)


def test_a_learners_first_state_is_one_signal_broadcast():
    # the abstract state's model value lives as long as the system (pydrake
    # never frees a Python LeafSystem): m+1 copies of u_1 and zero terms are
    # views of one signal, and they read as the full arrays
    parts = build_sim1_diagram(Sim1Settings())
    state = parts.learner.learning_state(parts.learner_context)
    for history in (state.signal_history, state.term_history):
        assert history.shape == (5, 1001, 1) and history.strides[0] == 0
    np.testing.assert_array_equal(state.term_history, np.zeros((5, 1001, 1)))
    # a learned state is not broadcast (its rows differ)
    ilc = parts.learner.ilc
    other = ilc.initial_state(0.0)
    other = type(other)(
        other.signal_history + np.arange(5)[:, None, None], other.term_history
    )
    parts.learner.set_learning_state(parts.learner_context, other)
    kept = parts.learner.learning_state(parts.learner_context).signal_history
    assert kept.strides[0] != 0
    np.testing.assert_array_equal(kept, other.signal_history)
