"""What every experiment's diagram and simulator are built with.

The learner with the scenario's sampling and phase inputs
(:func:`make_learner`), the phase signal wired into it and through the period
knowledge's estimator (:func:`connect_phase_signal`), the loggers that sample
when the learner does (:func:`add_loggers`), and the one Simulator with the
scenario's integrator (:func:`make_simulator`). Simulation I, II, the output
tracking and the hardware's diagrams are built with these; the trial loop
that runs them is :mod:`scilc_drake.experiments.experiment`.
"""

from __future__ import annotations

from pydrake.systems.analysis import ApplySimulatorConfig, Simulator, SimulatorConfig
from pydrake.systems.framework import Diagram, DiagramBuilder, TriggerType
from pydrake.systems.primitives import LogVectorOutput

from scilc_drake.core.ilc import PeriodVaryingILC
from scilc_drake.experiments.scenarios import CommonScenario
from scilc_drake.systems.learner import IterativeLearner
from scilc_drake.systems.phase_estimator import PhaseEstimator


def make_learner(
    scenario: CommonScenario,
    ilc: PeriodVaryingILC,
    initial_signal,
    phase_signal_size: int = 0,
    phase_template=None,
    trajectory_playback: bool = False,
) -> IterativeLearner:
    """The IterativeLearner for ``ilc`` with the scenario's sampling; with a
    ``phase_signal`` input of ``phase_signal_size`` when the scenario uses one
    (method phase, period knowledge online) and a ``phase`` input when its
    period knowledge estimates the phase online; ``trajectory_playback``: the
    per-step path in C++ (see IterativeLearner)."""
    uses_phase = scenario.uses_phase_signal
    return IterativeLearner(
        ilc,
        initial_signal,
        sample_period_s=scenario.ilc.sample_period_s,
        phase_signal_size=phase_signal_size if uses_phase else 0,
        phase_template=phase_template if uses_phase else None,
        online_phase=scenario.knowledge().online,
        trajectory_playback=trajectory_playback,
        warp_harmonics=(
            scenario.periods.warp_harmonics if scenario.knowledge().knows_phase else 0
        ),
    )


def connect_phase_signal(
    scenario: CommonScenario,
    builder: DiagramBuilder,
    learner: IterativeLearner,
    phase_signal,
) -> PhaseEstimator | None:
    """Wire the phase signal (an output port) into the learner, and through the
    period knowledge's estimator (online: a PhaseEstimator) into its ``phase``.

    Returns the estimator (None unless online): the trial loop starts it with
    the learner (``run_trials``' ``phase_estimator``). Nothing is added when
    the scenario uses no phase signal.
    """
    if not scenario.uses_phase_signal:
        return None
    builder.Connect(phase_signal, learner.GetInputPort("phase_signal"))
    estimator = scenario.knowledge().add_estimator(
        builder, learner.ilc.grid, phase_signal
    )
    if estimator is not None:
        builder.Connect(estimator.GetOutputPort("phase"), learner.GetInputPort("phase"))
    return estimator


def add_loggers(scenario: CommonScenario, builder: DiagramBuilder, ports: dict) -> dict:
    """Loggers on ``ports`` (name -> output port) that record when the learner
    samples (every period, or every step) and on forced publish (t = T_i)."""
    sampling = (
        TriggerType.kPeriodic
        if scenario.ilc.sample_period_s > 0
        else TriggerType.kPerStep
    )
    triggers = {sampling, TriggerType.kForced}
    return {
        name: LogVectorOutput(port, builder, triggers, scenario.ilc.sample_period_s)
        for name, port in ports.items()
    }


def make_simulator(scenario: CommonScenario, diagram: Diagram) -> Simulator:
    """A Simulator for ``diagram`` with the scenario's ``simulator`` (Drake's
    SimulatorConfig: error-controlled RK3 unless the scenario says otherwise)."""
    simulator = Simulator(diagram)
    apply_simulator_config(scenario.simulator, simulator)
    return simulator


def apply_simulator_config(config: SimulatorConfig, simulator: Simulator) -> None:
    """Drake's ApplySimulatorConfig, leaving an integrator that can be read back.

    An error-controlled scheme run with fixed steps (``use_error_control:
    false``) gets no accuracy from Apply, and Drake 1.51.1's
    ExtractSimulatorConfig then aborts the whole process (its accuracy in use is
    NaN). Fixed steps ignore the accuracy, so setting the config's is harmless.
    """
    ApplySimulatorConfig(config, simulator)
    integrator = simulator.get_mutable_integrator()
    if integrator.get_fixed_step_mode():
        try:
            integrator.set_target_accuracy(config.accuracy)
        except RuntimeError:  # a scheme without error estimation: nothing to read
            pass
