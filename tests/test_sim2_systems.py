"""Simulation II's systems against hand computations and closed-form solutions."""

import numpy as np
import pytest
from pydrake.common.value import AbstractValue
from pydrake.multibody.math import SpatialForce
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import (
    ExternallyAppliedSpatialForce,
    MultibodyPlant,
)
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import BasicVector, LeafSystem
from pydrake.systems.primitives import ConstantVectorSource
from scipy.integrate import solve_ivp

from scilc_drake.core.ilc import Variation
from scilc_drake.core.task_space import TaskSpace
from scilc_drake.core.trajectories import EllipseTrajectory
from scilc_drake.experiments.builders import make_simulator
from scilc_drake.experiments.scenario_fields import with_fields
from scilc_drake.experiments.sim2 import (
    Sim2Settings,
    build_sim2_diagram,
    run_sim2,
    start_configuration,
)
from scilc_drake.systems.arm import ArmKinematics, plane_to_world
from scilc_drake.systems.human import HumanPartner
from scilc_drake.systems.impedance import ImpedanceController
from scilc_drake.systems.robot import BUNDLED_ARM, RobotSpec
from tests.helpers import (
    OFFSET,
    Kh,
    check_controller_eq7,
    hand_jacobian,
    hand_kinematics,
    hand_position,
    load,
    make_controller,
    make_plant,
    planar_chain,
)

Kp = np.diag([20.0, 30.0])
Kv = np.diag([6.8, 7.5])
M_LINK, L_LINK, LC_LINK, I_LINK, G = 2.0, 2.0, 1.0, 1.0, 9.81


def hand_mass_matrix(q):
    m, length, lc, inertia = M_LINK, L_LINK, LC_LINK, I_LINK
    c2 = np.cos(q[1])
    m11 = 2 * inertia + m * lc**2 + m * (length**2 + lc**2 + 2 * length * lc * c2)
    m12 = inertia + m * (lc**2 + length * lc * c2)
    return np.array([[m11, m12], [m12, inertia + m * lc**2]])


def hand_gravity_torque(q):
    # tau_g = -dV/dq with V = m g (heights of the two centres of mass).
    c1, c12 = np.cos(q[0]), np.cos(q[0] + q[1])
    return -np.array(
        [
            (M_LINK * LC_LINK + M_LINK * L_LINK) * G * c1 + M_LINK * LC_LINK * G * c12,
            M_LINK * LC_LINK * G * c12,
        ]
    )


def test_human_force_and_joint_torques_match_a_hand_computation():
    _, plant, end_effector = make_plant()
    path = EllipseTrajectory((0.4, 0.0), (0.2, 0.2), 0.2 * np.pi)
    human = HumanPartner(plant, end_effector, Kh, path, 10.0, Variation.SPEED)
    q, v = np.array([0.3, 0.5]), np.array([0.1, -0.2])
    context = human.CreateDefaultContext()
    context.SetTime(2.5)
    human.GetInputPort("estimated_state").FixValue(context, np.concatenate([q, v]))
    human.GetInputPort("trial_period").FixValue(context, [8.0])
    tau = 10.0 * 2.5 / 8.0  # speed variation: X_h(Td t / T_i)
    X_h = np.array(
        [0.2 * np.cos(0.2 * np.pi * tau) + 0.4, 0.2 * np.sin(0.2 * np.pi * tau)]
    )
    Xdot_h = (
        (10.0 / 8.0)
        * 0.2
        * 0.2
        * np.pi
        * np.array([-np.sin(0.2 * np.pi * tau), np.cos(0.2 * np.pi * tau)])
    )
    force = -Kh @ (hand_position(q) - X_h)  # eq. (5)
    force_rate = -Kh @ (hand_jacobian(q) @ v - Xdot_h)
    np.testing.assert_allclose(
        human.GetOutputPort("interaction_force").Eval(context), force, atol=1e-12
    )
    np.testing.assert_allclose(
        human.GetOutputPort("interaction_force_rate").Eval(context),
        force_rate,
        atol=1e-12,
    )
    np.testing.assert_allclose(
        human.GetOutputPort("desired_position").Eval(context), X_h, atol=1e-12
    )
    # Through the physics: with no actuation and v = 0 the plant accelerates by
    # M^-1 (tau_g + J^T F_h), every term by hand.
    spatial = human.GetOutputPort("applied_spatial_force").Eval(context)
    plant_context = plant.CreateDefaultContext()
    plant.SetPositions(plant_context, q)
    plant.get_actuation_input_port().FixValue(plant_context, np.zeros(2))
    plant.get_applied_spatial_force_input_port().FixValue(plant_context, spatial)
    accelerations = plant.EvalTimeDerivatives(plant_context).CopyToVector()[2:]
    joint_torque = hand_jacobian(q).T @ force
    expected = np.linalg.solve(
        hand_mass_matrix(q), hand_gravity_torque(q) + joint_torque
    )
    np.testing.assert_allclose(accelerations, expected, rtol=1e-10, atol=1e-12)
    assert np.linalg.norm(joint_torque) > 1e-3  # the force matters in this check


class KnownForce(LeafSystem):
    """F(t) = F0 + F1 sin(w t) at the end effector, with its rate."""

    def __init__(self, body_index, constant, amplitude, angular_rate):
        super().__init__()
        self._body_index = body_index
        self._constant = np.asarray(constant)
        self._amplitude = np.asarray(amplitude)
        self._w = angular_rate
        self.DeclareVectorOutputPort("force", 2, self._calc_force)
        self.DeclareVectorOutputPort("force_rate", 2, self._calc_rate)
        self.DeclareAbstractOutputPort(
            "applied_spatial_force",
            lambda: AbstractValue.Make([ExternallyAppliedSpatialForce()]),
            self._calc_spatial,
        )

    def force(self, t):
        return self._constant + self._amplitude * np.sin(self._w * t)

    def _calc_force(self, context, output: BasicVector):
        output.SetFromVector(self.force(context.get_time()))

    def _calc_rate(self, context, output: BasicVector):
        t = context.get_time()
        output.SetFromVector(self._amplitude * self._w * np.cos(self._w * t))

    def _calc_spatial(self, context, output):
        applied = ExternallyAppliedSpatialForce()
        applied.body_index = self._body_index
        applied.p_BoBq_B = np.zeros(3)
        applied.F_Bq_W = SpatialForce(
            np.zeros(3), plane_to_world(self.force(context.get_time()))
        )
        output.set_value([applied])


def closed_loop_with_known_force(constant, amplitude, angular_rate, duration):
    builder, plant, end_effector = make_plant()
    kinematics = ArmKinematics(plant, end_effector)
    q0 = kinematics.solve_positions([0.6, 0.0], [1.4, -2.8])
    X_r = kinematics.position(kinematics.set_positions(q0))
    controller = builder.AddSystem(ImpedanceController(plant, end_effector, Kp, Kv))
    source = builder.AddSystem(
        KnownForce(end_effector.body().index(), constant, amplitude, angular_rate)
    )
    # X_r constant: its rate and acceleration are zero
    reference = builder.AddSystem(
        ConstantVectorSource(np.concatenate([X_r, [0.0] * 4]))
    )
    builder.Connect(
        plant.get_state_output_port(), controller.GetInputPort("estimated_state")
    )
    builder.Connect(reference.get_output_port(), controller.GetInputPort("reference"))
    builder.Connect(
        source.GetOutputPort("force"), controller.GetInputPort("interaction_force")
    )
    builder.Connect(
        source.GetOutputPort("force_rate"),
        controller.GetInputPort("interaction_force_rate"),
    )
    builder.Connect(
        source.GetOutputPort("applied_spatial_force"),
        plant.get_applied_spatial_force_input_port(),
    )
    builder.Connect(
        controller.GetOutputPort("generalized_force"),
        plant.get_applied_generalized_force_input_port(),
    )
    diagram = builder.Build()
    simulator = Simulator(diagram)
    simulator.get_mutable_integrator().set_target_accuracy(1e-9)
    context = simulator.get_mutable_context()
    plant_context = plant.GetMyMutableContextFromRoot(context)
    # Start on the impedance model: e(0) = 0 and Kv e'(0) = F(0).
    Xdot0 = np.linalg.solve(Kv, source.force(0.0))
    v0 = np.linalg.solve(kinematics.jacobian(kinematics.set_positions(q0)), Xdot0)
    plant.SetPositions(plant_context, q0)
    plant.SetVelocities(plant_context, v0)
    times = np.linspace(0, duration, 41)
    errors = []
    for t in times:
        simulator.AdvanceTo(t)
        X = kinematics.position(
            kinematics.set_positions(plant.GetPositions(plant_context))
        )
        errors.append(X - X_r)
    return times, np.array(errors)


def test_controller_realises_eq7_under_a_constant_force():
    force = np.array([0.4, -0.3])
    times, errors = closed_loop_with_known_force(force, np.zeros(2), 0.0, 2.0)
    # Kv e' + Kp e = F, e(0) = 0:  e = Kp^-1 F (1 - exp(-Kp t / Kv)), per axis.
    rate = np.diag(Kp) / np.diag(Kv)
    expected = (force / np.diag(Kp)) * (1 - np.exp(-np.outer(times, rate)))
    np.testing.assert_allclose(errors, expected, atol=1e-4)
    assert np.abs(expected).max() > 1e-2  # a motion far larger than the tolerance


def test_controller_realises_eq7_under_a_sinusoidal_force():
    amplitude, w = np.array([0.5, 0.8]), 2.0
    times, errors = closed_loop_with_known_force(np.zeros(2), amplitude, w, 4.0)
    kp, kv = np.diag(Kp), np.diag(Kv)
    denominator = kp**2 + (kv * w) ** 2
    expected = (amplitude / denominator) * (
        kp * np.sin(w * times[:, None]) - kv * w * np.cos(w * times[:, None])
    ) + (amplitude * kv * w / denominator) * np.exp(-np.outer(times, kp / kv))
    np.testing.assert_allclose(errors, expected, atol=1e-4)
    assert np.abs(expected).max() > 1e-2


def test_first_trial_matches_an_independent_integration_of_the_impedance_loop():
    settings = Sim2Settings(iterations=1)
    summary, trajectories = run_sim2(settings)
    t = trajectories["time_001"]
    X = trajectories["X_001"]
    X_r, X_h = settings.task.first_reference, settings.human.path
    Lam0, Lam1 = settings.controller.constraint_rate, settings.controller.holding_rate
    settle_s = settings.controller.constraint_settle_s
    Kv_inv = np.linalg.inv(Kv)

    # The exact controller cancels the arm: what is left is e = X - X_r with
    #   Kv e'' = dF/dt - Kp e' - Lambda(t) (Kv e' + Kp e - F),  F = -Kh (X_r + e - X_h),
    #   Lambda(t) = Lambda_1 + (Lambda_0 - Lambda_1) exp(-t / settle).
    def realised(time, y):
        e, edot = y[:2], y[2:]
        force = -Kh @ (X_r.position(time) + e - X_h.position(time))
        force_rate = -Kh @ (X_r.velocity(time) + edot - X_h.velocity(time))
        residual = Kv @ edot + Kp @ e - force
        Lam = Lam1 + (Lam0 - Lam1) * np.exp(-time / settle_s)
        return np.concatenate(
            [edot, Kv_inv @ (force_rate - Kp @ edot - Lam * residual)]
        )

    y0 = np.concatenate([np.zeros(2), -X_r.velocity(0.0)])  # arm at rest at A
    exact = solve_ivp(realised, (0, 10), y0, t_eval=t, rtol=1e-10, atol=1e-12)
    X_model = X_r.position(t) + exact.y[:2].T
    # Integrator accuracy 1e-4 gives ~2e-6 m here; a controller off the model by
    # its Lambda schedule alone (constant Lambda = 100) would be 6e-5 m away.
    np.testing.assert_allclose(X, X_model, atol=2e-5)

    # And the first-order model (9) itself: Kv e' + (Kp + Kh) e = Kh (X_h - X_r).
    def first_order(time, e):
        return Kv_inv @ (Kh @ (X_h.position(time) - X_r.position(time)) - (Kp + Kh) @ e)

    model9 = solve_ivp(
        first_order, (0, 10), np.zeros(2), t_eval=t, rtol=1e-10, atol=1e-12
    )
    np.testing.assert_allclose(X, X_r.position(t) + model9.y.T, atol=1e-3)
    # The human pulls the arm off X_r(1) but the arm stays near it (Kh << Kp).
    assert summary["iterations"][0]["max_error"] > 0.1


def test_start_configuration_puts_the_end_effector_at_a():
    settings = Sim2Settings()
    parts = build_sim2_diagram(settings)
    q = start_configuration(settings, parts.kinematics)
    np.testing.assert_allclose(hand_position(q), [0.6, 0.0], atol=1e-12)
    make_simulator(settings, parts.diagram)  # a Simulator accepts the diagram


def test_unreachable_start_is_an_error():
    settings = with_fields(Sim2Settings(), start_point_m=(5.0, 0.0))
    parts = build_sim2_diagram(settings)
    with pytest.raises(ValueError, match="cannot reach"):
        start_configuration(settings, parts.kinematics)


def test_shared_kinematics_memo_never_returns_a_stale_state():
    # The human and the controller share one ArmKinematics; its memo must follow
    # the state asked for, also when positions were set in between (IK, logs).
    _, plant, end_effector = make_plant()
    kinematics = ArmKinematics(plant, end_effector)
    states = [np.array([0.3, 0.5, 0.1, -0.2]), np.array([1.1, -2.0, 0.0, 0.4])]
    for state in [states[0], states[1], states[0], states[0], states[1]]:
        X, J, Xdot = kinematics.motion(state)
        np.testing.assert_allclose(X, hand_position(state[:2]), atol=1e-12)
        np.testing.assert_allclose(J, hand_jacobian(state[:2]), atol=1e-12)
        np.testing.assert_allclose(
            Xdot, hand_jacobian(state[:2]) @ state[2:], atol=1e-12
        )
        # The scratch context is left at the state (the controller reads M there).
        np.testing.assert_allclose(
            plant.CalcMassMatrix(kinematics.scratch_context),
            hand_mass_matrix(state[:2]),
            atol=1e-12,
        )
        kinematics.set_positions([0.0, 1.0])  # someone else uses the context


def test_constraint_rate_fades_from_start_to_holding_value():
    _, plant, end_effector = make_plant()
    controller = ImpedanceController(
        plant, end_effector, Kp, Kv, 100.0, holding_rate=10.0, settle_time_s=0.1
    )
    assert controller.rate_at(0.0) == pytest.approx(100.0)
    assert controller.rate_at(0.1) == pytest.approx(10.0 + 90.0 / np.e)
    assert controller.rate_at(5.0) == pytest.approx(10.0, abs=1e-12)
    constant = ImpedanceController(plant, end_effector, Kp, Kv, 100.0)
    assert constant.rate_at(3.0) == 100.0


ONE_JOINT_URDF = """<?xml version="1.0"?>
<robot name="pendulum">
  <link name="base"/>
  <link name="arm">
    <inertial><mass value="1"/><inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/></inertial>
  </link>
  <joint name="shoulder" type="revolute">
    <parent link="base"/><child link="arm"/><axis xyz="0 -1 0"/>
  </joint>
  <transmission type="SimpleTransmission" name="shoulder_drive">
    <actuator name="shoulder_motor"/><joint name="shoulder"/>
    <mechanicalReduction>1</mechanicalReduction>
  </transmission>
</robot>
"""


def test_controller_refuses_an_arm_with_fewer_joints_than_task_coordinates():
    plant = MultibodyPlant(0.0)
    (model,) = Parser(plant).AddModelsFromString(ONE_JOINT_URDF, "urdf")
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("base", model))
    plant.Finalize()
    with pytest.raises(ValueError, match="1 task joints, fewer than the task's 2"):
        ImpedanceController(plant, plant.GetFrameByName("arm", model), Kp, Kv)


@pytest.mark.parametrize("law", ["impedance-inverse", "eq27"])
def test_the_diagram_learns_what_the_core_learns_from_the_logged_force(law):
    # The learner's state after three trials against the NumPy core run on the
    # logged force, filtered here independently (eq. 12: Kv dF'/dt + Kp F' = F_h,
    # solved by SciPy): a sign or a gain wrong where the diagram wires the
    # force, the filter or the learner moves the learned X_r.
    from scipy.interpolate import CubicSpline

    from scilc_drake.experiments.experiment import run_learning
    from scilc_drake.experiments.sim2 import Sim2Experiment

    settings = with_fields(
        Sim2Settings(), law=law, iterations=3, integrator_accuracy=1e-6
    )
    experiment = Sim2Experiment.build(settings)
    periods = settings.trial_periods()
    checkpoint = run_learning(experiment, periods, settings, {})
    trajectories = checkpoint.trajectories
    ilc = settings.make_ilc()
    state = ilc.initial_state(settings.task.first_reference.position(ilc.grid.points))
    Kv_inv = np.linalg.inv(Kv)
    for i, period_s in enumerate(periods, start=1):
        t, F_h = trajectories[f"time_{i:03d}"], trajectories[f"F_h_{i:03d}"]
        force = CubicSpline(t, F_h, axis=0)
        filtered = solve_ivp(
            lambda time, y, force=force: Kv_inv @ (force(time) - Kp @ y),
            (0.0, period_s),
            np.zeros(2),
            dense_output=True,
            rtol=1e-10,
            atol=1e-12,
            max_step=0.01,
        )
        state = ilc.update(state, t, filtered.sol(t).T, period_s)
    learned = checkpoint.learning_state
    change = state.signal_history[0] - settings.task.first_reference.position(
        ilc.grid.points
    )
    assert np.abs(change).max() > 1e-4  # three trials did move X_r (eq27: barely)
    np.testing.assert_allclose(
        learned.signal_history, state.signal_history, atol=0.01 * np.abs(change).max()
    )
    errors = [r["max_error"] for r in checkpoint.summary["iterations"]]
    assert errors[2] < errors[1] < errors[0]  # and the error falls


def test_sim2_holds_and_pushes_the_arm_at_the_robot_specs_offset():
    # robot.end_effector_offset_m through add_robot into the diagram: the
    # kinematics the controller and the human share, and where the human's
    # force acts on the arm (the world point of the applied force).
    chain = planar_chain(BUNDLED_ARM)
    parts = build_sim2_diagram(
        with_fields(Sim2Settings(), {"robot.end_effector_offset_m": OFFSET})
    )
    np.testing.assert_array_equal(parts.robot.end_effector_offset_m, OFFSET)
    q = np.array([0.9, -1.4])
    position, jacobian = hand_kinematics(chain, q, OFFSET)
    X, J, _ = parts.kinematics.motion(np.concatenate([q, [0.0, 0.0]]))
    np.testing.assert_allclose(X, position[[0, 2]], atol=1e-12)
    np.testing.assert_allclose(J, jacobian[[0, 2]], atol=1e-12)
    human_context = parts.human.CreateDefaultContext()
    parts.human.GetInputPort("estimated_state").FixValue(human_context, np.r_[q, 0, 0])
    parts.human.GetInputPort("trial_period").FixValue(human_context, [10.0])
    (applied,) = parts.human.GetOutputPort("applied_spatial_force").Eval(human_context)
    plant = parts.plant
    plant_context = plant.CreateDefaultContext()
    plant.SetPositions(plant_context, q)
    body = plant.get_body(applied.body_index)
    acting_at = plant.CalcPointsPositions(
        plant_context, body.body_frame(), applied.p_BoBq_B, plant.world_frame()
    )[:, 0]
    np.testing.assert_allclose(acting_at, position, atol=1e-12)


# The paper's arm turned so that its plane is the task's: the rotation by hand,
# the same one as roll-pitch-yaw (deg) for the robot spec.
TURNED = {
    "xz": ([0, 0, 0], np.eye(3)),
    "yz": ([0, 0, 90], np.array([[0, -1, 0], [1, 0, 0], [0, 0, 1]])),
    "xy": ([90, 0, 0], np.array([[1, 0, 0], [0, 0, -1], [0, 1, 0]])),
}


AXES = {"xz": [0, 2], "yz": [1, 2], "xy": [0, 1]}  # by hand, not from TASK_SPACES


@pytest.mark.parametrize("axes", list(TURNED))
def test_each_task_space_reads_drives_and_pushes_its_own_world_axes(axes):
    rpy_deg, R = TURNED[axes]
    base = [0.3, -0.2, 0.5]
    rows = AXES[axes]
    chain = planar_chain(BUNDLED_ARM)
    plant, robot = load(RobotSpec(base_position_m=base, base_rpy_deg=rpy_deg))
    task = TaskSpace(axes)
    assert task.world_indices == rows
    q, v = np.array([0.5, -1.3]), np.array([-0.4, 0.9])
    placement = {"R": R, "base": base}
    position, jacobian = hand_kinematics(chain, q, **placement)
    X, J = position[rows], jacobian[rows]
    kinematics = ArmKinematics(plant, robot.end_effector, task)
    motion = kinematics.motion(np.r_[q, v])
    np.testing.assert_allclose(motion[0], X, atol=1e-12)
    np.testing.assert_allclose(motion[1], J, atol=1e-12)

    # the human: F_h = -K_h (X - X_h) (eq. 5), pushing along the task's axes
    Kh = np.diag([30.0, 45.0])
    path = EllipseTrajectory(list(X + [0.2, -0.1]), [0.2, 0.1], 0.2 * np.pi)
    human = HumanPartner(
        plant, robot.end_effector, Kh, path, 10.0, Variation.SPEED, kinematics
    )
    context = human.CreateDefaultContext()
    context.SetTime(1.5)
    human.GetInputPort("estimated_state").FixValue(context, np.r_[q, v])
    human.GetInputPort("trial_period").FixValue(context, [10.0])
    force = -Kh @ (X - path.position(1.5))
    np.testing.assert_allclose(
        human.GetOutputPort("interaction_force").Eval(context), force, atol=1e-12
    )
    world_force = np.zeros(3)
    world_force[rows] = force
    (applied,) = human.GetOutputPort("applied_spatial_force").Eval(context)
    np.testing.assert_allclose(applied.F_Bq_W.translational(), world_force, atol=1e-12)

    # the controller (the paper's fast path: 2 joints, a 2-D task) realises (7)
    controller = make_controller(plant, robot, task)
    check_controller_eq7(chain, plant, robot, controller, q, v, rows, **placement)
