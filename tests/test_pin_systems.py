"""Pins of the Drake systems layer: edits the other tests let through.

The force sensor's derivative (its sign, its input with the low-pass on, its
start at the bias), the impedance controller's general path (N joints, a 2-D
task) and its dynamically consistent inverse, the robot spec's end-effector
offset and welded joints, and the task spaces' world axes.

Every expected value is computed here, independently of the code under test:
the closed-form step responses of first-order filters; a planar forward
kinematics read off the URDF's joint origins, its Jacobian from the pivots
(v = omega x r), Jdot v by central differences; J# = M^-1 J^T (J M^-1 J^T)^-1
by NumPy on Drake's mass matrix; and Drake's forward dynamics (the plant's
accelerations under the controller's torques and the human's force) as the
judge of the law: eq. (7) realised as d/dt z = -Lambda(t) z,
z = Kv e' + Kp e - F_h (the module's docstring; z = 0 is eq. 7 itself).
"""

import math
import xml.etree.ElementTree as ElementTree

import numpy as np
import pytest
from pydrake.multibody.math import SpatialForce
from pydrake.multibody.plant import ExternallyAppliedSpatialForce
from pydrake.systems.analysis import Simulator

from scilc_drake.core.ilc import Variation
from scilc_drake.core.task_space import TaskSpace
from scilc_drake.core.trajectories import EllipseTrajectory
from scilc_drake.experiments.scenarios import with_fields
from scilc_drake.experiments.sim2 import Sim2Settings, build_sim2_diagram
from scilc_drake.systems.arm import ArmKinematics
from scilc_drake.systems.force_sensor import ForceSensor
from scilc_drake.systems.human import HumanPartner
from scilc_drake.systems.impedance import ImpedanceController
from scilc_drake.systems.robot import BUNDLED_ARM, RobotSpec
from tests.helpers import hand_jacobian, hand_position, load

# ---------------------------------------------------------------- the force sensor

BIAS = np.array([0.4, -0.25])
STEP = np.array([1.5, -0.8])  # the true force, constant from t = 0


def sensor_run(force, lowpass_hz, derivative_hz=20.0, rate_hz=1000.0):
    """A noiseless sensor alone, its input fixed, its trial started and reset."""
    sensor = ForceSensor(2, 0.0, BIAS, rate_hz, lowpass_hz, derivative_hz)
    simulator = Simulator(sensor)
    simulator.get_mutable_integrator().set_target_accuracy(1e-10)
    context = simulator.get_mutable_context()
    sensor.GetInputPort("interaction_force").FixValue(context, force)
    sensor.start_trial(context, seed=0, iteration=1, period_s=1.0)
    sensor.reset(context)
    simulator.Initialize()  # the initialization event samples F_h(0)
    return sensor, simulator, context


def readings(sensor, simulator, context, times):
    measured, rates = [], []
    for t in times:
        simulator.AdvanceTo(t)
        measured.append(sensor.GetOutputPort("measured_force").Eval(context))
        rates.append(sensor.GetOutputPort("measured_force_rate").Eval(context))
    return np.array(measured), np.array(rates)


TIMES = np.array([0.0, 0.002, 0.01, 0.03, 0.08])


def test_sensor_rate_of_a_step_is_the_filtered_derivatives_closed_form():
    # No low-pass: F_meas = bias + F (held), z(0) = bias, dz/dt = w (F_meas - z):
    # the rate w (F_meas - z) = w F exp(-w t), positive for a positive step.
    w = 2 * np.pi * 20.0
    sensor, simulator, context = sensor_run(STEP, lowpass_hz=0.0)
    measured, rates = readings(sensor, simulator, context, TIMES)
    np.testing.assert_allclose(measured, np.tile(BIAS + STEP, (len(TIMES), 1)))
    expected = w * np.outer(np.exp(-w * TIMES), STEP)
    np.testing.assert_allclose(rates, expected, rtol=1e-6, atol=1e-6)
    assert rates[0, 0] > 100.0  # w F: a step reads as a large positive rate


def test_sensor_rate_with_a_low_pass_is_the_cascades_closed_form():
    # Low-pass a, derivative w in cascade, from the bias: y = b + F (1 - e^-at),
    # rate = L^-1[w s / (s + w) Y] = F a w / (w - a) (e^-at - e^-wt): zero at t = 0
    # (the derivative of the low-passed reading, not of the raw held step).
    a, w = 2 * np.pi * 5.0, 2 * np.pi * 20.0
    sensor, simulator, context = sensor_run(STEP, lowpass_hz=5.0)
    measured, rates = readings(sensor, simulator, context, TIMES)
    np.testing.assert_allclose(
        measured, BIAS + np.outer(1 - np.exp(-a * TIMES), STEP), rtol=1e-7, atol=1e-7
    )
    shape = a * w / (w - a) * (np.exp(-a * TIMES) - np.exp(-w * TIMES))
    np.testing.assert_allclose(rates, np.outer(shape, STEP), rtol=1e-6, atol=1e-6)
    assert np.abs(rates[2]).min() > 1.0


@pytest.mark.parametrize("lowpass_hz", [0.0, 5.0])
def test_sensor_filters_and_their_rates_through_the_context(lowpass_hz):
    # State [y (low-pass, if any); z], discrete state the held reading h:
    #   y' = a (h - y),  z' = w (F_meas - z),  rate = w (F_meas - z),
    # F_meas = y with the low-pass, h without.
    a, w = 2 * np.pi * lowpass_hz, 2 * np.pi * 20.0
    sensor = ForceSensor(2, 0.0, BIAS, 1000.0, lowpass_hz, 20.0)
    context = sensor.CreateDefaultContext()
    held, y, z = np.array([3.0, -2.0]), np.array([1.0, 0.5]), np.array([-0.5, 2.0])
    context.SetDiscreteState(held)
    context.SetContinuousState(np.concatenate([y, z]) if lowpass_hz else z)
    measured = y if lowpass_hz else held
    np.testing.assert_allclose(
        sensor.GetOutputPort("measured_force").Eval(context), measured
    )
    np.testing.assert_allclose(
        sensor.GetOutputPort("measured_force_rate").Eval(context),
        w * (measured - z),
        rtol=1e-14,
    )
    derivatives = sensor.AllocateTimeDerivatives()
    sensor.CalcTimeDerivatives(context, derivatives)
    expected = [w * (measured - z)]
    if lowpass_hz:
        expected.insert(0, a * (held - y))
    np.testing.assert_allclose(
        derivatives.CopyToVector(), np.concatenate(expected), rtol=1e-14
    )


@pytest.mark.parametrize("lowpass_hz", [0.0, 5.0])
def test_sensor_starts_at_the_bias_a_zero_force_reads_steadily(lowpass_hz):
    sensor, simulator, context = sensor_run(np.zeros(2), lowpass_hz)
    filters = 2 if lowpass_hz else 1
    np.testing.assert_array_equal(
        context.get_continuous_state_vector().CopyToVector(), np.tile(BIAS, filters)
    )
    measured, rates = readings(sensor, simulator, context, TIMES)
    np.testing.assert_allclose(measured, np.tile(BIAS, (len(TIMES), 1)), atol=1e-12)
    np.testing.assert_allclose(rates, 0.0, atol=1e-9)  # no start transient


# ------------------------------------------------ planar arms, kinematics by hand


def rotation(angle):
    """A rotation about world -y by ``angle`` on (x, z): turns +x towards +z."""
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s], [s, c]])


def planar_chain(urdf_path):
    """[(joint name, origin (x, z) in its parent, moves?)] from the base outwards.

    Checks the URDF is a planar chain of joints about -y (what the hand
    kinematics below assumes): no rotated origins, no offsets along y.
    """
    root = ElementTree.parse(urdf_path).getroot()
    by_parent = {
        joint.find("parent").get("link"): joint for joint in root.findall("joint")
    }
    chain, link = [], "base"
    while link in by_parent:
        joint = by_parent[link]
        origin = joint.find("origin")
        xyz = [
            float(v)
            for v in (
                origin.get("xyz", "0 0 0") if origin is not None else "0 0 0"
            ).split()
        ]
        rpy = origin.get("rpy", "0 0 0") if origin is not None else "0 0 0"
        assert all(float(v) == 0 for v in rpy.split()) and xyz[1] == 0
        moves = joint.get("type") != "fixed"
        if moves:
            assert [float(v) for v in joint.find("axis").get("xyz").split()] == [
                0,
                -1,
                0,
            ]
        chain.append((joint.get("name"), np.array([xyz[0], xyz[2]]), moves))
        link = joint.find("child").get("link")
    return chain


def hand_kinematics(chain, q, point=(0.0, 0.0, 0.0), R=None, base=(0, 0, 0)):
    """World position (3,) of ``point`` (fixed in the last link) and J (3 x N).

    q: one angle per moving joint of the chain. The base is placed at
    ``base`` with rotation ``R``. J's column k is omega_k x (P - pivot_k).
    """
    R = np.eye(3) if R is None else R
    angles = iter(q)
    theta, position, pivots = 0.0, np.zeros(2), []
    for _, origin, moves in chain:
        position = position + rotation(theta) @ origin
        if moves:
            pivots.append(position)
            theta += next(angles)
    x_offset, y_offset, z_offset = point
    tip = position + rotation(theta) @ np.array([x_offset, z_offset])
    planar = np.array([[-(tip - p)[1], (tip - p)[0]] for p in pivots]).T  # (2, N)
    jacobian = np.zeros((3, len(pivots)))
    jacobian[[0, 2]] = planar
    local = np.array([tip[0], y_offset, tip[1]])
    return R @ local + np.asarray(base, float), R @ jacobian


def hand_bias(chain, q, v, **placement):
    """Jdot v = d/dt (J(q) v) at fixed v, by central differences along v."""
    h = 1e-5
    _, ahead = hand_kinematics(chain, np.asarray(q) + h * np.asarray(v), **placement)
    _, behind = hand_kinematics(chain, np.asarray(q) - h * np.asarray(v), **placement)
    return (ahead - behind) @ v / (2 * h)


def test_the_hand_kinematics_is_the_papers_arm():
    # The URDF-read chain against the paper's l1 = l2 = 2 m written out by hand.
    chain = planar_chain(BUNDLED_ARM)
    assert [origin[0] for _, origin, _ in chain] == [0.0, 2.0, 2.0]
    for q in ([0.3, 0.5], [-1.2, 2.1]):
        position, jacobian = hand_kinematics(chain, q)
        np.testing.assert_allclose(position[[0, 2]], hand_position(q), atol=1e-14)
        np.testing.assert_allclose(jacobian[[0, 2]], hand_jacobian(q), atol=1e-14)


# ------------------------------------------------------- the end-effector offset

OFFSET = [0.3, 0.2, -0.15]  # m, in the end-effector frame


def test_arm_kinematics_follows_the_point_the_human_holds():
    chain = planar_chain(BUNDLED_ARM)
    plant, robot = load(RobotSpec())
    kinematics = ArmKinematics(plant, robot.end_effector, TaskSpace("xyz"), OFFSET)
    q, v = np.array([0.4, -1.1]), np.array([0.7, -0.3])
    position, jacobian = hand_kinematics(chain, q, OFFSET)
    X, J, Xdot = kinematics.motion(np.concatenate([q, v]))
    np.testing.assert_allclose(X, position, atol=1e-12)
    np.testing.assert_allclose(J, jacobian, atol=1e-12)
    np.testing.assert_allclose(Xdot, jacobian @ v, atol=1e-12)
    np.testing.assert_allclose(
        kinematics.bias_acceleration(kinematics.scratch_context),
        hand_bias(chain, q, v, point=OFFSET),
        atol=1e-8,
    )
    assert np.linalg.norm(position - hand_kinematics(chain, q)[0]) > 0.2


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


# ------------------------------------------------------------ welded joints


@pytest.mark.parametrize(
    "task_joints, fixed, welded_at",
    [
        (["shoulder", "wrist"], {"elbow": 0.7}, {"elbow": 0.7}),
        (["shoulder", "elbow"], {}, {"wrist": 0.0}),  # not named: welded at 0
    ],
)
def test_joints_outside_the_task_are_welded_where_the_spec_says(
    three_link, task_joints, fixed, welded_at
):
    chain = planar_chain(three_link)
    plant, robot = load(
        RobotSpec(
            model=str(three_link),
            end_effector_frame="grip",
            task_joints=task_joints,
            fixed_joint_positions=fixed,
        )
    )
    assert plant.num_positions() == plant.num_velocities() == 2
    assert robot.joint_names == task_joints
    kinematics = ArmKinematics(plant, robot.end_effector)
    names = [name for name, _, moves in chain if moves]
    columns = [names.index(name) for name in task_joints]
    for q in ([0.3, -0.9], [1.2, 0.4]):
        every = dict(zip(task_joints, q, strict=True)) | welded_at
        position, jacobian = hand_kinematics(chain, [every[name] for name in names])
        context = kinematics.set_positions(q)
        np.testing.assert_allclose(
            kinematics.position(context), position[[0, 2]], atol=1e-12
        )
        np.testing.assert_allclose(
            kinematics.jacobian(context), jacobian[[0, 2]][:, columns], atol=1e-12
        )


# ------------------------------------------------------- the impedance law

# positive definite (symmetric parts), neither diagonal nor symmetric: a gain
# transposed or an axis swapped anywhere in the law shows
KP = np.array([[40.0, 6.0], [2.0, 25.0]])
KV = np.array([[9.0, -1.5], [-0.5, 7.0]])
LAMBDA_0, LAMBDA_1, SETTLE_S, T = 80.0, 8.0, 0.1, 0.07
POSTURE_KP, POSTURE_KD = 25.0, 10.0


def plant_accelerations(
    plant, robot, controller, state, inputs, world_force, time_s, posture=None
):
    """vdot of the plant under the controller's torques and the human's force at P."""
    context = controller.CreateDefaultContext()
    context.SetTime(time_s)
    controller.GetInputPort("estimated_state").FixValue(context, state)
    for name, value in inputs.items():
        controller.GetInputPort(name).FixValue(context, value)
    if posture is not None:
        controller.set_nominal_posture(context, posture)
    torque = controller.GetOutputPort("generalized_force").Eval(context)
    plant_context = plant.CreateDefaultContext()
    plant.SetPositionsAndVelocities(plant_context, state)
    if plant.num_actuators():
        plant.get_actuation_input_port().FixValue(
            plant_context, np.zeros(plant.num_actuators())
        )
    plant.get_applied_generalized_force_input_port().FixValue(plant_context, torque)
    applied = ExternallyAppliedSpatialForce()
    applied.body_index = robot.end_effector.body().index()
    applied.p_BoBq_B = robot.end_effector.GetFixedPoseInBodyFrame().multiply(
        np.asarray(robot.end_effector_offset_m, float)
    )
    applied.F_Bq_W = SpatialForce(np.zeros(3), world_force)
    plant.get_applied_spatial_force_input_port().FixValue(plant_context, [applied])
    return plant.EvalTimeDerivatives(plant_context).CopyToVector()[
        plant.num_positions() :
    ]


def constraint_rate(time_s):
    return LAMBDA_1 + (LAMBDA_0 - LAMBDA_1) * math.exp(-time_s / SETTLE_S)


def make_controller(plant, robot, task):
    kinematics = ArmKinematics(
        plant, robot.end_effector, task, robot.end_effector_offset_m
    )
    return ImpedanceController(
        plant,
        robot.end_effector,
        KP,
        KV,
        LAMBDA_0,
        kinematics,
        holding_rate=LAMBDA_1,
        settle_time_s=SETTLE_S,
        posture_stiffness=POSTURE_KP,
        posture_damping=POSTURE_KD,
    )


def law_inputs(X, Xdot, on_model):
    """A reference near X, a force and its rate; on_model: Kv e' + Kp e = F (z = 0)."""
    X_r, Xdot_r, Xddot_r = X + [0.03, -0.02], Xdot + [0.1, 0.05], np.array([0.4, -0.7])
    force, force_rate = np.array([1.2, -0.6]), np.array([-3.0, 2.5])
    if on_model:
        force = KV @ (Xdot - Xdot_r) + KP @ (X - X_r)
    return {
        "reference": np.concatenate([X_r, Xdot_r, Xddot_r]),
        "interaction_force": force,
        "interaction_force_rate": force_rate,
    }


def check_eq7(X, Xdot, Xddot, inputs, time_s):
    """Kv e'' + Kp e' - dF/dt = -Lambda(t) z, z = Kv e' + Kp e - F (z = 0: eq. 7)."""
    reference = inputs["reference"]
    force, force_rate = inputs["interaction_force"], inputs["interaction_force_rate"]
    e, de, dde = X - reference[:2], Xdot - reference[2:4], Xddot - reference[4:]
    z = KV @ de + KP @ e - force
    np.testing.assert_allclose(
        KV @ dde + KP @ de - force_rate,
        -constraint_rate(time_s) * z,
        rtol=1e-8,
        atol=1e-8,
    )


@pytest.mark.parametrize("on_model", [False, True])
def test_general_path_realises_eq7_with_the_dynamically_consistent_inverse(
    three_link, on_model
):
    # 3 joints, the x-z task (n = 2): the general path, redundant. The plant's
    # accelerations under the controller's torques must be
    #   vdot = a_0 + J# (X''_cmd - Jdot v - J a_0),  J# = M^-1 J^T (J M^-1 J^T)^-1,
    # a_0 = -k_p (q - q_0) - k_d v, and X'' = J vdot + Jdot v must obey (7).
    chain = planar_chain(three_link)
    offset = [0.1, 0.0, 0.05]
    plant, robot = load(
        RobotSpec(
            model=str(three_link),
            end_effector_frame="grip",
            end_effector_offset_m=offset,
        )
    )
    controller = make_controller(plant, robot, TaskSpace("xz"))
    q, v = np.array([0.4, 0.9, -0.6]), np.array([0.3, -0.5, 0.8])
    q_0 = np.array([0.2, 1.1, -0.3])
    position, jacobian = hand_kinematics(chain, q, offset)
    X, J = position[[0, 2]], jacobian[[0, 2]]
    bias = hand_bias(chain, q, v, point=offset)[[0, 2]]
    inputs = law_inputs(X, J @ v, on_model)
    force = inputs["interaction_force"]
    vdot = plant_accelerations(
        plant, robot, controller, np.r_[q, v], inputs, [force[0], 0.0, force[1]], T, q_0
    )
    Xddot = J @ vdot + bias
    check_eq7(X, J @ v, Xddot, inputs, T)
    # the joint accelerations, by NumPy
    plant_context = plant.CreateDefaultContext()
    plant.SetPositions(plant_context, q)
    M_inverse = np.linalg.inv(plant.CalcMassMatrix(plant_context))
    J_sharp = M_inverse @ J.T @ np.linalg.inv(J @ M_inverse @ J.T)
    a_0 = -POSTURE_KP * (q - q_0) - POSTURE_KD * v
    expected = a_0 + J_sharp @ (Xddot - bias - J @ a_0)
    np.testing.assert_allclose(vdot, expected, rtol=1e-8, atol=1e-8)
    # the plain pseudo-inverse (M = I) gives other joint accelerations here
    J_plus = np.linalg.pinv(J)
    assert np.abs(a_0 + J_plus @ (Xddot - bias - J @ a_0) - expected).max() > 0.1


# --------------------------------------------------------------- task spaces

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
    inputs = law_inputs(X, J @ v, on_model=False)
    world_force[rows] = inputs["interaction_force"]
    vdot = plant_accelerations(
        plant, robot, controller, np.r_[q, v], inputs, world_force, T
    )
    bias = hand_bias(chain, q, v, **placement)[rows]
    check_eq7(X, J @ v, J @ vdot + bias, inputs, T)
