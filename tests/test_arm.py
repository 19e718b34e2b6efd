"""The arm's kinematics (systems.arm.ArmKinematics): the point the human holds,
its Jacobian and bias acceleration against hand computations, the paper's
plane, welded joints, and the inverse kinematics of a start point.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from scilc_drake.core.errors import InputError
from scilc_drake.core.task_space import TaskSpace
from scilc_drake.systems.arm import (
    MAX_CONDITION,
    PLANE_SLICE,
    ArmKinematics,
    plane_to_world,
)
from scilc_drake.systems.robot import BUNDLED_ARM, RobotSpec
from tests.helpers import (
    OFFSET,
    hand_bias,
    hand_jacobian,
    hand_kinematics,
    hand_position,
    load,
    make_plant,
    planar_chain,
)


def test_the_hand_kinematics_is_the_papers_arm():
    # The URDF-read chain against the paper's l1 = l2 = 2 m written out by hand.
    chain = planar_chain(BUNDLED_ARM)
    assert [origin[0] for _, origin, _ in chain] == [0.0, 2.0, 2.0]
    for q in ([0.3, 0.5], [-1.2, 2.1]):
        position, jacobian = hand_kinematics(chain, q)
        np.testing.assert_allclose(position[[0, 2]], hand_position(q), atol=1e-14)
        np.testing.assert_allclose(jacobian[[0, 2]], hand_jacobian(q), atol=1e-14)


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


def paper_arm():
    _, plant, end_effector = make_plant()
    return plant, ArmKinematics(plant, end_effector)


def test_the_papers_plane_is_the_world_x_z_plane():
    np.testing.assert_array_equal(plane_to_world([1.5, -2.0]), [1.5, 0.0, -2.0])
    assert list(np.arange(3)[PLANE_SLICE]) == [0, 2]
    assert MAX_CONDITION == 1e4


def test_bias_acceleration_is_jdot_v_by_central_differences():
    plant, kinematics = paper_arm()
    q, v = np.array([0.4, -1.1]), np.array([0.7, 0.3])
    context = kinematics.set_state(np.r_[q, v])
    h = 1e-6
    Jdot_v = (hand_jacobian(q + h * v) - hand_jacobian(q - h * v)) @ v / (2 * h)
    np.testing.assert_allclose(kinematics.bias_acceleration(context), Jdot_v, atol=1e-7)
    np.testing.assert_allclose(
        kinematics.position(context), hand_position(q), atol=1e-12
    )
    np.testing.assert_allclose(
        kinematics.jacobian(context), hand_jacobian(q), atol=1e-12
    )


def test_motion_puts_the_scratch_context_back_at_its_state():
    # memoised motion: after set_positions moved the scratch context elsewhere,
    # motion(state) must put it back there (callers read further quantities)
    plant, kinematics = paper_arm()
    state = np.array([0.4, -1.1, 0.7, 0.3])
    kinematics.motion(state)
    kinematics.set_positions(np.array([1.0, 1.0]))
    X, J, Xdot = kinematics.motion(state)
    np.testing.assert_array_equal(
        plant.GetPositionsAndVelocities(kinematics.scratch_context), state
    )
    np.testing.assert_allclose(X, hand_position(state[:2]), atol=1e-12)
    np.testing.assert_allclose(Xdot, hand_jacobian(state[:2]) @ state[2:], atol=1e-12)
    other = np.array([0.1, 0.2, 0.0, 0.0])
    np.testing.assert_allclose(
        kinematics.motion(other)[0], hand_position(other[:2]), atol=1e-12
    )


@pytest.mark.parametrize("guess, elbow_sign", [((0.3, 1.0), 1), ((1.5, -1.0), -1)])
def test_solve_positions_reaches_the_target_on_the_guessed_branch(guess, elbow_sign):
    _, kinematics = paper_arm()
    target = np.array([1.0, 2.5])
    q = kinematics.solve_positions(target, guess)
    np.testing.assert_allclose(hand_position(q), target, atol=1e-11)
    # |X|^2 = 8 + 8 cos q2 (two links of 2 m): q2 = +-acos(|X|^2 / 8 - 1)
    assert q[1] == pytest.approx(elbow_sign * math.acos(target @ target / 8 - 1))


def test_solve_positions_refuses_an_ill_conditioned_or_unreachable_target():
    _, kinematics = paper_arm()
    target = np.array([1.0, 2.5])
    q = kinematics.solve_positions(target, (0.3, 1.0))
    singular_values = np.linalg.svd(hand_jacobian(q), compute_uv=False)
    condition = singular_values[0] / singular_values[1]
    assert 1.5 < condition < 1e4
    with pytest.raises(InputError) as raised:
        kinematics.solve_positions(target, (0.3, 1.0), max_condition=1.5)
    assert str(raised.value) == (
        "the arm reaches [1.0, 2.5] m only at a singular configuration (the task "
        f"Jacobian's condition number {condition:.3g} > 1.5): move the point away "
        "from the arm's base and its reach"
    )
    kinematics.solve_positions(target, (0.3, 1.0), max_condition=condition * 1.01)
    with pytest.raises(InputError) as raised:
        kinematics.solve_positions([5.0, 0.0], (0.3, 1.0))
    assert str(raised.value) == "the arm cannot reach [5.0, 0.0] m"
    with pytest.raises(InputError, match="cannot reach"):  # too few steps
        kinematics.solve_positions(target, (0.3, 1.0), max_steps=1)
    # a loose tolerance stops early: not on the target to 1e-11
    loose = kinematics.solve_positions(target, (0.3, 1.0), tolerance_m=0.5)
    assert np.linalg.norm(hand_position(loose) - target) > 1e-11
