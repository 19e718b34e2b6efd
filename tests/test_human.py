"""The human partner (systems.human.HumanPartner): the force it pushes with
(a full stiffness in 2-D and 3-D), the warp it follows, its input checks.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from scilc_drake.core.errors import InputError
from scilc_drake.core.ilc import (
    Variation,
)
from scilc_drake.core.task_space import TaskSpace
from scilc_drake.core.trajectories import EllipseTrajectory
from scilc_drake.systems.arm import (
    ArmKinematics,
)
from scilc_drake.systems.human import HumanPartner
from tests.helpers import (
    Kh,
    hand_jacobian,
    hand_position,
    make_plant,
)


def human_at(variation=Variation.WARP, time_s=2.0, period_s=8.0, **options):
    _, plant, end_effector = make_plant()
    path = EllipseTrajectory((0.4, 0.0), (0.2, 0.2), 0.2 * np.pi)
    human = HumanPartner(plant, end_effector, Kh, path, 10.0, variation, **options)
    context = human.CreateDefaultContext()
    context.SetTime(time_s)
    q, v = np.array([0.3, 0.5]), np.array([0.1, -0.2])
    human.GetInputPort("estimated_state").FixValue(context, np.concatenate([q, v]))
    human.GetInputPort("trial_period").FixValue(context, [period_s])
    return human, context, path, q, v


def test_human_follows_the_warp_set_after_an_evaluation():
    # s(t) = Td (x + b sin(pi x) / pi), ds/dt = (Td / T_i)(1 + b cos(pi x)), x = t / T_i.
    # The warp is a parameter: setting it must invalidate what the ports cached.
    human, context, path, q, v = human_at()
    human.GetOutputPort("interaction_force").Eval(context)  # cached, no warp
    human.GetOutputPort("desired_position").Eval(context)
    human.set_warp(context, [0.4])
    x = 2.0 / 8.0
    s = 10.0 * (x + 0.4 * math.sin(math.pi * x) / math.pi)
    rate = 10.0 / 8.0 * (1 + 0.4 * math.cos(math.pi * x))
    X_h = np.asarray(path.position(s))
    Xdot_h = rate * np.asarray(path.velocity(s))
    np.testing.assert_allclose(
        human.GetOutputPort("desired_position").Eval(context), X_h, atol=1e-12
    )
    np.testing.assert_allclose(
        human.GetOutputPort("interaction_force").Eval(context),
        -Kh @ (hand_position(q) - X_h),
        atol=1e-12,
    )
    np.testing.assert_allclose(
        human.GetOutputPort("interaction_force_rate").Eval(context),
        -Kh @ (hand_jacobian(q) @ v - Xdot_h),
        atol=1e-12,
    )


def test_human_force_with_a_full_stiffness_in_2d_and_3d():
    # eq. (5) with off-diagonal K_h (the per-element float arithmetic), 2-D and
    # 3-D (the point P at an offset), against Drake's kinematics by hand
    K2 = np.array([[0.3, 0.07], [-0.05, 0.2]])
    K3 = np.array([[0.3, 0.07, 0.02], [-0.05, 0.2, 0.04], [0.01, -0.03, 0.25]])
    offset = [0.3, 0.2, -0.15]
    q, v = np.array([0.3, 0.5]), np.array([0.1, -0.2])
    for task, K, center, point in (
        ("xz", K2, [0.4, 0.0], None),
        ("xyz", K3, [0.4, 0.1, 0.2], offset),
    ):
        _, plant, end_effector = make_plant()
        kinematics = ArmKinematics(plant, end_effector, TaskSpace(task), point)
        path = EllipseTrajectory(center, (0.2, 0.1), 0.2 * np.pi)
        human = HumanPartner(
            plant, end_effector, K, path, 10.0, Variation.SPEED, kinematics
        )
        context = human.CreateDefaultContext()
        context.SetTime(2.5)
        human.GetInputPort("estimated_state").FixValue(context, np.r_[q, v])
        human.GetInputPort("trial_period").FixValue(context, [8.0])
        X, J, Xdot = ArmKinematics(plant, end_effector, TaskSpace(task), point).motion(
            np.r_[q, v]
        )
        s = 10.0 * 2.5 / 8.0
        X_h, Xdot_h = path.position(s), (10.0 / 8.0) * path.velocity(s)
        force = -K @ (X - X_h)
        np.testing.assert_allclose(
            human.GetOutputPort("interaction_force").Eval(context), force, atol=1e-12
        )
        np.testing.assert_allclose(
            human.GetOutputPort("interaction_force_rate").Eval(context),
            -K @ (Xdot - Xdot_h),
            atol=1e-12,
        )
        np.testing.assert_allclose(
            human.GetOutputPort("desired_position").Eval(context), X_h, atol=1e-12
        )
        (applied,) = human.GetOutputPort("applied_spatial_force").Eval(context)
        world = np.zeros(3)
        world[TaskSpace(task).rows] = force
        np.testing.assert_allclose(applied.F_Bq_W.translational(), world, atol=1e-12)
        np.testing.assert_array_equal(applied.F_Bq_W.rotational(), np.zeros(3))
        assert applied.body_index == end_effector.body().index()
        X_BE = end_effector.GetFixedPoseInBodyFrame()
        expected_point = X_BE.multiply(np.asarray(point or [0, 0, 0], float))
        np.testing.assert_allclose(applied.p_BoBq_B, expected_point, atol=1e-15)
        # the vectorised force of a logged trial is the same expression
        np.testing.assert_allclose(
            human.interaction_force_at(np.array([2.5]), 8.0, X[None]),
            force[None],
            atol=1e-12,
        )


@pytest.mark.parametrize(
    "stiffness, center, message",
    [
        (
            np.eye(3),
            [0.4, 0.0],
            "human stiffness must be 2 x 2 for the xz task, got (3, 3)",
        ),
        (np.eye(2), [0.4, 0.0, 0.1], "a 3-D desired path for a 2-D task"),
    ],
)
def test_human_refuses_a_stiffness_or_path_of_another_dimension(
    stiffness, center, message
):
    _, plant, end_effector = make_plant()
    path = EllipseTrajectory(center, (0.2, 0.1), 0.2 * np.pi)
    with pytest.raises(InputError) as raised:
        HumanPartner(plant, end_effector, stiffness, path, 10.0, Variation.SPEED)
    assert str(raised.value) == message
