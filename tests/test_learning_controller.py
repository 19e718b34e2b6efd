"""The LearningImpedanceController on its own, for the paper's arm: its inputs
fixed, its outputs evaluated and compared with values derived by hand (the
impedance law of ImpedanceController's docstring, eq. 12's filter, the first
reference, the human's target X + Kh^-1 F_h), so a wrong connection inside it
(force and force rate swapped, a sign, the filter skipped) fails a test."""

import dataclasses

import numpy as np
import pytest
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import JacobianWrtVariable
from pydrake.systems.framework import Diagram
from scipy.linalg import expm

from scilc_drake.core.errors import InputError
from scilc_drake.experiments.scenario_fields import with_fields
from scilc_drake.experiments.scenarios import Sim2Settings
from scilc_drake.experiments.sim2 import (
    add_arm,
    build_sim2_diagram,
    make_controller,
    make_learner,
    make_learning_controller,
)
from scilc_drake.systems.learning_controller import LearningImpedanceController

Q = np.array([0.9, -1.6])  # shoulder, elbow (rad): away from singularities
V = np.array([0.3, -0.2])  # rad/s
FORCE = np.array([1.5, -2.0])  # F_h (N), in the task's x-z plane
FORCE_RATE = np.array([-4.0, 7.0])  # dF_h/dt (N/s), unlike F_h on purpose


def build(settings=None, force_filter_period_s=0.0):
    """(settings, the diagram, its plant, its robot) for the paper's arm."""
    settings = settings or Sim2Settings()
    plant = MultibodyPlant(0.0)
    robot, kinematics = add_arm(settings, plant)
    controller = make_learning_controller(
        settings, robot, kinematics, force_filter_period_s
    )
    return settings, controller, plant, robot


def fixed_context(controller, state=None, force=FORCE, force_rate=FORCE_RATE):
    context = controller.CreateDefaultContext()
    state = np.concatenate([Q, V]) if state is None else state
    controller.GetInputPort("estimated_state").FixValue(context, state)
    controller.GetInputPort("interaction_force").FixValue(context, force)
    controller.GetInputPort("interaction_force_rate").FixValue(context, force_rate)
    return context


def hand_motion(plant, robot):
    """X, Xdot, J, Jdot v at (Q, V) in the x-z plane, from the plant itself."""
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, Q)
    plant.SetVelocities(context, V)
    frame, world = robot.end_effector, plant.world_frame()
    offset = np.zeros(3) if robot.end_effector_offset_m is None else np.asarray(
        robot.end_effector_offset_m, dtype=float
    )  # fmt: skip
    rows = [0, 2]
    X = plant.CalcPointsPositions(context, frame, offset, world)[rows, 0]
    J = plant.CalcJacobianTranslationalVelocity(
        context, JacobianWrtVariable.kV, frame, offset, world, world
    )[rows]
    bias = plant.CalcBiasTranslationalAcceleration(
        context, JacobianWrtVariable.kV, frame, offset, world, world
    )[rows, 0]
    return context, X, J @ V, J, bias


def test_it_is_a_diagram_with_drakes_port_names():
    _, controller, _, _ = build()
    assert isinstance(controller, Diagram)
    inputs = [
        controller.get_input_port(i).get_name()
        for i in range(controller.num_input_ports())
    ]
    outputs = [
        controller.get_output_port(i).get_name()
        for i in range(controller.num_output_ports())
    ]
    assert inputs == ["estimated_state", "interaction_force", "interaction_force_rate"]
    assert outputs == [
        "generalized_force",
        "reference",
        "filtered_force",
        "trial_period",
    ]
    names = {system.get_name() for system in controller.GetSystems()}
    assert names == {"learner", "impedance_controller", "force_filter"}
    assert controller.phase_estimator() is None


def test_the_reference_at_t0_is_the_first_reference():
    settings, controller, _, _ = build()
    context = fixed_context(controller)
    reference = controller.GetOutputPort("reference").Eval(context)
    path = settings.task.first_reference
    np.testing.assert_allclose(reference[:2], path.position(0.0), atol=1e-12)
    # the grid's spline of it: its rate and acceleration close to the path's
    np.testing.assert_allclose(reference[2:4], path.velocity(0.0), atol=2e-3)
    np.testing.assert_allclose(reference[4:], path.acceleration(0.0), atol=2e-2)
    period = controller.GetOutputPort("trial_period").Eval(context)
    np.testing.assert_array_equal(period, [settings.periods.desired_period_s])


def test_generalized_force_is_the_impedance_law():
    """u = M vdot + C v - tau_g - J^T F_h with J vdot = X_r'' + e''_cmd - Jdot v,
    e''_cmd = Kv^-1 (dF_h/dt - Kp e' - Lambda z), z = Kv e' + Kp e - F_h
    (ImpedanceController's docstring; Lambda = constraint_rate at t = 0)."""
    settings, controller, plant, robot = build()
    context = fixed_context(controller)
    reference = controller.GetOutputPort("reference").Eval(context)
    X_r, Xdot_r, Xddot_r = reference[:2], reference[2:4], reference[4:]
    plant_context, X, Xdot, J, bias = hand_motion(plant, robot)
    Kp, Kv = settings.Kp, settings.Kv
    rate = settings.controller.constraint_rate
    e, edot = X - X_r, Xdot - Xdot_r
    z = Kv @ edot + Kp @ e - FORCE
    eddot = np.linalg.solve(Kv, FORCE_RATE - Kp @ edot - rate * z)
    vdot = np.linalg.solve(J, Xddot_r + eddot - bias)
    M = plant.CalcMassMatrix(plant_context)
    expected = (
        M @ vdot
        + plant.CalcBiasTerm(plant_context)
        - plant.CalcGravityGeneralizedForces(plant_context)
        - J.T @ FORCE
    )
    torque = controller.GetOutputPort("generalized_force").Eval(context)
    np.testing.assert_allclose(torque, expected, rtol=1e-9, atol=1e-9)


def test_the_force_filter_is_eq_12_and_feeds_the_learner():
    """Kv dF'/dt + Kp F' = F_h; F' is ``filtered_force`` and what the learner
    samples (``learning_signal``)."""
    settings, controller, _, _ = build()
    context = fixed_context(controller)
    force_filter = controller.force_filter()
    filter_context = controller.GetMutableSubsystemContext(force_filter, context)
    filtered = np.array([0.4, -0.7])
    filter_context.SetContinuousState(filtered)
    np.testing.assert_allclose(
        controller.GetOutputPort("filtered_force").Eval(context), filtered
    )
    learner = controller.learner()
    learner_context = controller.GetSubsystemContext(learner, context)
    np.testing.assert_allclose(
        learner.GetInputPort("learning_signal").Eval(learner_context), filtered
    )
    derivative = force_filter.EvalTimeDerivatives(filter_context).CopyToVector()
    Kp, Kv = settings.Kp, settings.Kv
    np.testing.assert_allclose(
        derivative, np.linalg.solve(Kv, FORCE - Kp @ filtered), rtol=1e-12
    )
    controller.reset_force_filter(context)
    np.testing.assert_array_equal(
        controller.GetOutputPort("filtered_force").Eval(context), [0.0, 0.0]
    )


def test_the_robots_force_filter_is_eq_12_held_over_a_tick():
    """The discrete filter of scilc hardware: F'_{k+1} = Ad F'_k + Bd F_h with
    Ad = e^{A h}, Bd = A^-1 (Ad - I) B (the zero-order hold's closed form)."""
    tick = 1e-3
    settings, controller, _, _ = build(force_filter_period_s=tick)
    context = fixed_context(controller)
    force_filter = controller.force_filter()
    filter_context = controller.GetMutableSubsystemContext(force_filter, context)
    filtered = np.array([0.4, -0.7])
    filter_context.SetDiscreteState(filtered)
    update = force_filter.EvalUniquePeriodicDiscreteUpdate(filter_context)
    A = -np.linalg.solve(settings.Kv, settings.Kp)
    B = np.linalg.inv(settings.Kv)
    Ad = expm(A * tick)
    Bd = np.linalg.solve(A, Ad - np.eye(2)) @ B
    np.testing.assert_allclose(
        update.get_vector().CopyToVector(), Ad @ filtered + Bd @ FORCE, rtol=1e-10
    )
    controller.reset_force_filter(context)
    np.testing.assert_array_equal(
        filter_context.get_discrete_state_vector().CopyToVector(), [0.0, 0.0]
    )


def test_the_phase_signal_is_the_humans_target_and_online_adds_the_estimator():
    """method phase: the learner's phase signal is X + Kh^-1 F_h; online: a
    phase estimator on it feeds the learner's ``phase`` (exported)."""
    settings = with_fields(Sim2Settings(), method="phase")
    settings.validate()
    _, controller, plant, robot = build(settings)
    assert controller.phase_estimator() is None
    assert not controller.HasOutputPort("phase")
    context = fixed_context(controller)
    _, X, _, _, _ = hand_motion(plant, robot)
    target = X + np.linalg.solve(settings.Kh, FORCE)
    learner = controller.learner()
    learner_context = controller.GetSubsystemContext(learner, context)
    np.testing.assert_allclose(
        learner.GetInputPort("phase_signal").Eval(learner_context), target, rtol=1e-12
    )
    online = with_fields(Sim2Settings(), period_knowledge="online")
    online.validate()
    _, controller, _, _ = build(online)
    estimator = controller.phase_estimator()
    assert estimator is not None and controller.HasOutputPort("phase")
    context = fixed_context(controller)
    estimator_context = controller.GetSubsystemContext(estimator, context)
    np.testing.assert_allclose(
        estimator.GetInputPort("measurement").Eval(estimator_context),
        target,
        rtol=1e-12,
    )
    learner = controller.learner()
    np.testing.assert_array_equal(
        learner.GetInputPort("phase").Eval(
            controller.GetSubsystemContext(learner, context)
        ),
        controller.GetOutputPort("phase").Eval(context),
    )


def test_a_phase_signal_without_kh_or_estimator_is_refused():
    settings = with_fields(Sim2Settings(), period_knowledge="online")
    settings.validate()
    plant = MultibodyPlant(0.0)
    robot, kinematics = add_arm(settings, plant)
    ilc = settings.make_ilc()
    reference = settings.task.first_reference.position(ilc.grid.points)

    def parts():
        learner = make_learner(settings, ilc, reference, phase_signal_size=2)
        return learner, make_controller(settings, robot, kinematics), kinematics

    with pytest.raises(InputError, match="needs human_stiffness"):
        LearningImpedanceController(*parts(), knowledge=settings.knowledge())
    with pytest.raises(InputError, match="phase input needs a period knowledge"):
        LearningImpedanceController(*parts(), human_stiffness=settings.Kh)


def test_what_is_learned_lives_in_the_context():
    """Two contexts of one diagram: a learning state set in one is not in the
    other (the learner keeps nothing of it in Python)."""
    _, controller, _, _ = build()
    learner = controller.learner()
    first, second = (fixed_context(controller) for _ in range(2))
    first_learner = controller.GetMutableSubsystemContext(learner, first)
    state = learner.learning_state(first_learner)
    moved = dataclasses.replace(state, signal_history=state.signal_history + 0.01)
    learner.set_learning_state(first_learner, moved)
    before = controller.GetOutputPort("reference").Eval(second).copy()
    shifted = controller.GetOutputPort("reference").Eval(first)
    np.testing.assert_allclose(shifted[:2], before[:2] + 0.01, atol=1e-12)
    np.testing.assert_array_equal(
        controller.GetOutputPort("reference").Eval(fixed_context(controller)), before
    )


def test_simulation_two_feeds_it_the_human_and_the_plant():
    """In scilc sim2's diagram the controller sees the plant's state and the
    human's force and rate, and its torque is the plant's generalized force."""
    parts = build_sim2_diagram(Sim2Settings())
    context = parts.diagram.CreateDefaultContext()
    plant_context = parts.plant.GetMyMutableContextFromRoot(context)
    parts.plant.SetPositions(plant_context, Q)
    parts.plant.SetVelocities(plant_context, V)
    controller = parts.learning_controller
    controller_context = controller.GetMyContextFromRoot(context)
    human_context = parts.human.GetMyContextFromRoot(context)
    for name in ("interaction_force", "interaction_force_rate"):
        np.testing.assert_array_equal(
            controller.GetInputPort(name).Eval(controller_context),
            parts.human.GetOutputPort(name).Eval(human_context),
        )
    np.testing.assert_array_equal(
        controller.GetInputPort("estimated_state").Eval(controller_context),
        np.concatenate([Q, V]),
    )
    np.testing.assert_array_equal(
        parts.plant.get_applied_generalized_force_input_port().Eval(plant_context),
        controller.GetOutputPort("generalized_force").Eval(controller_context),
    )
    assert parts.learner is controller.learner()
