"""The checks a whole scenario passes before a run, across its blocks.

Each block checks its own fields (:mod:`scilc_drake.experiments.scenario_blocks`);
what needs more than one block is here, called by
:meth:`~scilc_drake.experiments.scenarios.CommonScenario.validate` in this
order: the shared fields and how they combine (:func:`validate_common`), the
settings another one would silently switch off (:func:`check_ignored_settings`),
what the run would cost this machine, estimated before it allocates anything
(:func:`check_resources`: integrator steps, memory, events) and every trial's
period (:func:`check_trial_periods`). Each raises ScenarioError in one line
naming the field. ``scenario`` is a
:class:`~scilc_drake.experiments.scenarios.CommonScenario`; its simulation's
hooks (``fastest_rate``, ``logged_columns``, ``check_own_ignored``, ...) give
what differs between the simulations.
"""

import numpy as np

from scilc_drake.core.files import physical_memory_bytes
from scilc_drake.experiments.checks import (
    MAX_STEPS_PER_TRIAL,
    MEMORY_FRACTION,
    MIN_PERIOD_S,
    MIN_SAMPLES_PER_TRIAL,
    RK3_STABILITY,
    SEED_LIMIT,
    ScenarioError,
)
from scilc_drake.experiments.scenario_blocks import (
    IMPLICIT_SCHEMES,
    check_integer,
    validate_simulator,
)


def validate_common(scenario) -> None:
    """Checks shared by both simulations; raises ScenarioError naming the field."""
    check_integer("iterations", scenario.iterations, 1)
    check_integer("seed", scenario.seed, 0, SEED_LIMIT - 1)
    if (
        not np.isfinite(scenario.divergence_max_error)
        or scenario.divergence_max_error <= 0
    ):
        raise ScenarioError(
            f"divergence_max_error must be positive, got {scenario.divergence_max_error}"
        )
    # every time first: the checks below divide by them
    scenario.periods.validate()
    desired = scenario.periods.desired_period_s
    scenario.ilc.validate("ilc", desired, scenario.LEARNING_SIGNAL)
    validate_simulator(scenario.simulator)
    scenario.knowledge().validate("period_knowledge", scenario.ilc.grid_step_s)
    if scenario.knowledge().knows_phase and scenario.ilc.method == "phase":
        raise ScenarioError(
            "ilc.method 'phase' estimates the phase map that "
            "period_knowledge !OraclePhase gives: use method stretch "
            "with oracle-phase, or another period_knowledge"
        )
    if scenario.ilc.sample_period_s > desired / MIN_SAMPLES_PER_TRIAL:
        raise ScenarioError(
            f"ilc.sample_period_s {scenario.ilc.sample_period_s} s gives fewer than "
            f"{MIN_SAMPLES_PER_TRIAL} samples in a trial of Td = {desired} s: the "
            "learning signal would not be seen"
        )


def check_ignored_settings(scenario) -> None:
    """Refuse the one setting no variant can hold apart: a seed when nothing
    is random (the variants carry only their own fields, so no other
    field can be given and ignored); and the simulation's own
    (its ``check_own_ignored``). One line: which, why."""
    if scenario.seed != type(scenario)().seed and not scenario.uses_seed():
        raise ScenarioError(
            f"seed would be ignored: nothing is random (the "
            f"{scenario.schedule_name()}, no warp, no sensor noise); remove it or "
            "change that setting"
        )
    scenario.check_own_ignored()


def check_trial_periods(scenario) -> None:
    """Every trial's period (listed, drawn or the schedule's) in range."""
    try:
        periods = scenario.trial_periods()
    except ValueError as error:  # the core's draw is the schedule's verdict
        raise ScenarioError(f"the period schedule: {error}") from None
    short = periods[~(periods >= MIN_PERIOD_S)]
    if short.size:
        raise ScenarioError(
            f"a trial period of {short[0]:.4g} s ({scenario.schedule_name()}) is below "
            f"{MIN_PERIOD_S:g} s; lower periods.schedule.std_s or raise the periods"
        )


def check_resources(scenario) -> None:
    """Refuse a scenario whose run cannot fit this machine (one line, the numbers).

    Raises:
        ScenarioError: too many integrator steps per trial, or too much memory
            (the learning grid, the samples of a trial, the run's arrays).
    """
    longest = scenario.longest_period_s()
    rate = scenario.fastest_rate()
    max_step = scenario.fixed_step_s(longest) or scenario.simulator.max_step_size
    stable = 0.0 if scenario.simulator.integration_scheme in IMPLICIT_SCHEMES else 1.0
    steps = longest * max(1.0 / max_step, stable * rate / RK3_STABILITY)
    if steps > MAX_STEPS_PER_TRIAL:
        raise ScenarioError(
            f"a trial of {longest:.4g} s needs ~{steps:.3g} integrator steps "
            f"(the loop's fastest rate {rate:.3g} 1/s allows steps of "
            f"{RK3_STABILITY / rate:.3g} s); at most {MAX_STEPS_PER_TRIAL:,} "
            "are allowed: lower the rate or shorten the trial"
        )
    sample_period = scenario.ilc.sample_period_s
    samples = steps + (longest / sample_period if sample_period else 0)
    grid_points = scenario.periods.desired_period_s / scenario.ilc.grid_step_s + 1
    dim = scenario.signal_dimension()
    depth = scenario.ilc.memory_m + 1
    # learner: 2 histories (depth), the spline (4) and its nested lists (~128 B
    # a coefficient); a trial's sample log (~32 B a float); the run's arrays
    learner = grid_points * dim * (16 * depth + 32 + 128)
    trial = samples * (dim + 1) * 32
    run = scenario.iterations * (8 + samples * scenario.logged_columns() * 8)
    needed = learner + trial + run
    available = MEMORY_FRACTION * physical_memory_bytes()
    if needed > available:
        raise ScenarioError(
            f"this run needs ~{needed / 1e9:.3g} GB (a grid of {grid_points:.3g} "
            f"points, ~{samples:.3g} samples a trial, {scenario.iterations:,} "
            f"iterations); at most {available / 1e9:.3g} GB (half this machine's "
            "memory) are allowed"
        )
    # periodic events end an integrator step each: the learner's samples and
    # the online phase estimate's updates
    events = {"ilc.sample_period_s": sample_period}
    if scenario.knowledge().online:
        events["period_knowledge.estimator.update_period_s"] = (
            scenario.knowledge().estimator.update_period_s
        )
    counts = {name: longest / period for name, period in events.items() if period}
    if counts and steps + sum(counts.values()) > MAX_STEPS_PER_TRIAL:
        name = max(counts, key=counts.get)
        raise ScenarioError(
            f"{name} {events[name]:g} s makes a trial of {longest:.4g} s take "
            f"~{steps + sum(counts.values()):.3g} steps (an event each); at "
            f"most {MAX_STEPS_PER_TRIAL:,} are allowed: raise {name}"
        )
