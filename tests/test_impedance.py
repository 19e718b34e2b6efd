"""The impedance controller (systems.impedance): its settings, the general
path's eq. (7) with the dynamically consistent inverse, the fast path's
computed torque, singular configurations, and solve_2x2.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from scilc_drake.core.errors import InputError
from scilc_drake.core.task_space import TaskSpace
from scilc_drake.systems.arm import ArmKinematics
from scilc_drake.systems.impedance import (
    ImpedanceController,
    SingularConfigurationError,
    _task_acceleration_3d,
    solve_2x2,
)
from scilc_drake.systems.robot import RobotSpec
from tests.helpers import (
    POSTURE_KD,
    POSTURE_KP,
    THREE_LINK_URDF,
    check_controller_eq7,
    hand_jacobian,
    hand_position,
    load,
    make_controller,
    make_plant,
    planar_chain,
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
    J, bias, vdot = check_controller_eq7(
        chain, plant, robot, controller, q, v, [0, 2], on_model, q_0, point=offset
    )
    Xddot = J @ vdot + bias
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


KP_GOOD, KV_GOOD = np.diag([20.0, 30.0]), np.diag([6.8, 7.5])


def controller(**options):
    _, plant, end_effector = make_plant()
    settings = dict(stiffness=KP_GOOD, damping=KV_GOOD) | options
    return ImpedanceController(plant, end_effector, **settings)


@pytest.mark.parametrize(
    "options, message",
    [
        (
            dict(stiffness=np.eye(3)),
            "impedance stiffness must be 2 x 2 for the xz task, got (3, 3)",
        ),
        (
            dict(damping=np.eye(3)),
            "impedance damping must be 2 x 2 for the xz task, got (3, 3)",
        ),
        (
            dict(stiffness=np.diag([1.0, 0.0])),
            "impedance stiffness must be positive definite",
        ),
        (
            dict(damping=np.diag([1.0, -1.0])),
            "impedance damping must be positive definite",
        ),
        (dict(constraint_rate=0.0), "constraint rate must be positive, got 0.0"),
        (dict(constraint_rate=-1.0), "constraint rate must be positive, got -1.0"),
        (dict(holding_rate=0.0), "holding_rate must be in (0, constraint_rate]"),
        (dict(holding_rate=100.5), "holding_rate must be in (0, constraint_rate]"),
        (dict(settle_time_s=0.0), "settle_time_s must be positive, got 0.0"),
        (dict(posture_stiffness=-1.0), "posture_stiffness must be >= 0, got -1.0"),
        (dict(posture_stiffness=np.inf), "posture_stiffness must be >= 0, got inf"),
        (dict(posture_damping=-0.5), "posture_damping must be >= 0, got -0.5"),
        (dict(posture_damping=np.nan), "posture_damping must be >= 0, got nan"),
    ],
)
def test_impedance_controller_refuses_bad_settings_in_one_line(options, message):
    with pytest.raises(InputError) as raised:
        controller(**options)
    assert str(raised.value) == message


def test_impedance_controller_accepts_its_edge_values_and_keeps_them_as_floats():
    # the symmetric part decides definiteness; holding == constraint is valid
    skew = np.array([[2.0, 3.0], [-3.0, 2.0]])  # x^T A x = 2 |x|^2 > 0
    system = controller(
        stiffness=skew,
        constraint_rate=50,
        holding_rate=50,
        settle_time_s=1e-3,
        posture_stiffness=0,
        posture_damping=0,
    )
    assert (system.constraint_rate, system.holding_rate) == (50.0, 50.0)
    assert (system.posture_stiffness, system.posture_damping) == (0.0, 0.0)
    assert isinstance(system.constraint_rate, float)
    assert isinstance(system.holding_rate, float)
    assert isinstance(system.settle_time_s, float)
    default = controller()
    assert default.constraint_rate == 100.0 == default.holding_rate
    assert default.settle_time_s == 0.1
    assert (default.posture_stiffness, default.posture_damping) == (25.0, 10.0)
    assert default.GetInputPort("reference").size() == 6
    assert default.GetOutputPort("generalized_force").size() == 2


def test_impedance_rate_fades_from_the_constraint_to_the_holding_rate():
    system = controller(constraint_rate=80.0, holding_rate=8.0, settle_time_s=0.2)
    for t in (0.0, 0.2, 0.5, 3.0):
        assert system.rate_at(t) == pytest.approx(
            8.0 + 72.0 * math.exp(-t / 0.2), rel=1e-15
        )
    assert controller(constraint_rate=30.0).rate_at(5.0) == 30.0


def test_impedance_nominal_posture_is_checked_and_kept():
    system = controller()
    context = system.CreateDefaultContext()
    system.set_nominal_posture(context, [0.1, -0.2])
    np.testing.assert_array_equal(
        context.get_numeric_parameter(0).get_value(), [0.1, -0.2]
    )
    for bad in ([0.1], [0.1, np.nan], [0.1, 0.2, 0.3]):
        with pytest.raises(InputError) as raised:
            system.set_nominal_posture(context, bad)
        assert str(raised.value) == "nominal posture must be 2 finite values"


def test_solve_2x2_is_cramers_rule_and_refuses_a_singular_matrix():
    A = [[2.0, -1.0], [0.5, 3.0]]
    b = [1.5, -2.0]  # no entry 1: a product by it is not a quotient
    np.testing.assert_allclose(solve_2x2(A, b), np.linalg.solve(A, b), rtol=1e-15)
    with pytest.raises(ValueError) as raised:
        solve_2x2([[1.0, 2.0], [2.0, 4.0]], b)
    assert str(raised.value) == "the arm is at a singular configuration (det J = 0)"


def law_context(system, state, time_s=0.07, force=(0.5, -0.3)):
    n = system.GetInputPort("interaction_force").size()
    context = system.CreateDefaultContext()
    context.SetTime(time_s)
    system.GetInputPort("estimated_state").FixValue(context, state)
    system.GetInputPort("reference").FixValue(context, np.linspace(0.1, 0.9, 3 * n))
    system.GetInputPort("interaction_force").FixValue(context, np.resize(force, n))
    system.GetInputPort("interaction_force_rate").FixValue(context, np.ones(n))
    return context


def test_fast_path_at_a_singular_configuration_raises_the_documented_error():
    # The paper's arm stretched out (q2 = 0): det J = 4 sin q2 = 0. The class
    # documents SingularConfigurationError (a RuntimeError: the trial loop stops
    # the run, naming the iteration), as the general path raises.
    system = controller()
    context = law_context(system, np.zeros(4))
    with pytest.raises(SingularConfigurationError) as raised:
        system.GetOutputPort("generalized_force").Eval(context)
    assert str(raised.value) == (
        "the arm is at a singular configuration at t = 0.07 s (det J = 0)"
    )


def three_link_arm(tmp_path, task):
    path = tmp_path / "three_link.urdf"
    path.write_text(THREE_LINK_URDF)
    plant, robot = load(RobotSpec(model=str(path), end_effector_frame="grip"))
    kinematics = ArmKinematics(plant, robot.end_effector, TaskSpace(task))
    n = kinematics.task_space.dimension
    return plant, ImpedanceController(
        plant, robot.end_effector, np.eye(n) * 20, np.eye(n) * 7, kinematics=kinematics
    )


@pytest.mark.parametrize("task", ["xz", "xyz"])
def test_general_path_at_a_singular_configuration_raises(tmp_path, task):
    # "xz", redundant, stretched along x: J's x row is 0, J M^-1 J^T singular;
    # "xyz" with three joints: a square J of a planar arm (no y motion)
    plant, system = three_link_arm(tmp_path, task)
    state = np.zeros(6) if task == "xz" else np.r_[0.3, 0.6, -0.4, np.zeros(3)]
    context = law_context(system, state, time_s=1.25)
    with pytest.raises(SingularConfigurationError) as raised:
        system.GetOutputPort("generalized_force").Eval(context)
    assert str(raised.value) == (
        "the arm is at a singular configuration at t = 1.25 s "
        "(J M^-1 J^T cannot be inverted)"
    )


def test_task_acceleration_3d_is_the_commanded_error_acceleration():
    # X''_cmd - Jdot v = X_r'' + Kv^-1 (F' + L F) - Kv^-1 Kp (e' + L e) - L e' - b
    rng = np.random.default_rng(5)
    X, V, F, dF, b = rng.normal(size=(5, 3))
    reference = rng.normal(size=9)
    Kv = np.array([[7.0, 0.5, 0.1], [0.2, 6.0, -0.3], [0.0, 0.4, 8.0]])
    Kp = np.array([[20.0, 1.0, 0.0], [-2.0, 25.0, 0.5], [0.3, 0.0, 30.0]])
    rate = 37.0
    Kv_inv = np.linalg.inv(Kv)
    e, de = X - reference[:3], V - reference[3:6]
    expected = (
        reference[6:]
        + Kv_inv @ (dF + rate * F)
        - Kv_inv @ Kp @ (de + rate * e)
        - rate * de
        - b
    )
    got = _task_acceleration_3d(
        X.tolist(), V.tolist(), reference.tolist(), F.tolist(), dF.tolist(),
        b.tolist(), rate, Kv_inv.tolist(), (Kv_inv @ Kp).tolist(),
    )  # fmt: skip
    np.testing.assert_allclose(got, expected, rtol=1e-12, atol=1e-12)


def test_fast_path_torque_is_the_computed_torque_of_the_commanded_acceleration():
    # The paper's arm (no joint damping), full Kp, Kv, Lambda fading (t > 0):
    #   e''_cmd = Kv^-1 (dF - Kp e' - L z), z = Kv e' + Kp e - F,
    #   vdot = J^-1 (X_r'' + e''_cmd - Jdot v),
    #   u = M vdot + C v - tau_g - J^T F  (Drake's M, C v, tau_g; J by hand)
    Kp = np.array([[20.0, 3.0], [-2.0, 30.0]])
    Kv = np.array([[6.8, 0.9], [0.4, 7.5]])
    _, plant, end_effector = make_plant()
    system = ImpedanceController(
        plant, end_effector, Kp, Kv, 80.0, holding_rate=8.0, settle_time_s=0.1
    )
    q, v = np.array([0.4, -1.1]), np.array([0.7, 0.3])
    reference = np.array([2.1, 2.3, 0.2, -0.4, 0.5, -0.7])
    force, force_rate = np.array([1.2, -0.6]), np.array([-3.0, 2.5])
    context = system.CreateDefaultContext()
    context.SetTime(0.07)
    system.GetInputPort("estimated_state").FixValue(context, np.r_[q, v])
    system.GetInputPort("reference").FixValue(context, reference)
    system.GetInputPort("interaction_force").FixValue(context, force)
    system.GetInputPort("interaction_force_rate").FixValue(context, force_rate)
    torque = system.GetOutputPort("generalized_force").Eval(context)
    rate = 8.0 + 72.0 * math.exp(-0.07 / 0.1)
    J = hand_jacobian(q)
    h = 1e-6
    Jdot_v = (hand_jacobian(q + h * v) - hand_jacobian(q - h * v)) @ v / (2 * h)
    e, de = hand_position(q) - reference[:2], J @ v - reference[2:4]
    z = Kv @ de + Kp @ e - force
    command = np.linalg.solve(Kv, force_rate - Kp @ de - rate * z)
    vdot = np.linalg.solve(J, reference[4:] + command - Jdot_v)
    plant_context = plant.CreateDefaultContext()
    plant.SetPositionsAndVelocities(plant_context, np.r_[q, v])
    expected = (
        plant.CalcMassMatrix(plant_context) @ vdot
        + plant.CalcBiasTerm(plant_context)
        - plant.CalcGravityGeneralizedForces(plant_context)
        - J.T @ force
    )
    np.testing.assert_allclose(torque, expected, rtol=1e-7, atol=1e-7)
