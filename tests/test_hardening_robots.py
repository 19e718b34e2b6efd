"""Issue 18, robots: every serial arm example-robot-data ships loads and learns;
URDFs Drake would refuse, assert on or diverge with are repaired or refused
in one line (InputError, exit 2) before anything is simulated.
"""

import os
import xml.etree.ElementTree as ElementTree

import numpy as np
import pytest
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph, MultibodyPlant
from pydrake.systems.framework import DiagramBuilder

from scilc_drake.arm import ArmKinematics
from scilc_drake.robot import (
    RobotSpec,
    _example_robot_data_folder,
    add_robot,
)
from scilc_drake.scenarios import parse_scenario
from scilc_drake.sim2 import run_sim2
from scilc_drake.task_space import TaskSpace

ROBOTS_FOLDER = _example_robot_data_folder()
REQUIRE_ROBOTS = bool(os.environ.get("SCILC_REQUIRE_ROBOTS"))
if ROBOTS_FOLDER is None and REQUIRE_ROBOTS:
    raise RuntimeError("SCILC_REQUIRE_ROBOTS is set but example-robot-data is missing")
needs_robots = pytest.mark.skipif(
    ROBOTS_FOLDER is None, reason="the 'robots' extra is not installed"
)

# What the wheel ships that is not one serial arm on a fixed base, and why
# (paths under its robots/ folder). Every other .urdf there is an arm and must
# load and learn: a model a new wheel adds is tested until it is listed here.
QUADRUPED = "a quadruped (four legs on a floating base)"
HUMANOID = "a humanoid's whole body (legs, torso, two arms)"
NOT_ARMS = {
    "a1_description/urdf/a1.urdf": QUADRUPED,
    "alex_description/urdf/alex_nub_hands.urdf": "a humanoid's upper body, two arms",
    "alex_description/urdf/alex_psyonic_hands.urdf": "a humanoid's upper body, two arms",
    "alex_description/urdf/alex_sake_hands.urdf": "a humanoid's upper body, two arms",
    "alexander_description/urdf/alexander_v1.lowerBodyOnly.urdf": "a biped's legs",
    "allegro_hand_description/urdf/allegro_left_hand.urdf": "a hand (four fingers)",
    "allegro_hand_description/urdf/allegro_right_hand.urdf": "a hand (four fingers)",
    "anymal_b_simple_description/robots/anymal-kinova.urdf": "a quadruped with an arm",
    "anymal_b_simple_description/robots/anymal.urdf": QUADRUPED,
    "anymal_c_simple_description/urdf/anymal.urdf": QUADRUPED,
    "b1_description/urdf/b1-z1.urdf": "a quadruped with an arm",
    "b1_description/urdf/b1.urdf": QUADRUPED,
    "baxter_description/urdf/baxter.urdf": "two arms on a torso",
    "bolt_description/robots/bolt.urdf": "a biped",
    "borinot_description/urdf/borinot_flying_arm_2.urdf": "a drone with an arm",
    "centauro_description/urdf/centauro.urdf": "a four-legged robot with two arms",
    "g1_description/urdf/g1_29dof_rev_1_0.urdf": HUMANOID,
    "g1_description/urdf/g1_29dof_with_hand_rev_1_0.urdf": HUMANOID,
    "go1_description/urdf/go1.urdf": QUADRUPED,
    "go2_description/urdf/go2.urdf": QUADRUPED,
    "hector_description/robots/quadrotor_base.urdf": "a drone (no joints)",
    "hextilt_description/urdf/hextilt_flying_arm_5.urdf": "a drone with an arm",
    "human_description/robots/human.urdf": HUMANOID,
    "hyq_description/robots/hyq_no_sensors.urdf": QUADRUPED,
    "icub_description/robots/icub.urdf": HUMANOID,
    "icub_description/robots/icub_reduced.urdf": HUMANOID,
    "iris_description/robots/iris.urdf": "a drone (its joints spin rotors)",
    "iris_description/robots/iris_simple.urdf": "a drone (no joints)",
    "laikago_description/urdf/laikago.urdf": QUADRUPED,
    "pr2_description/urdf/pr2.urdf": "a mobile base with two arms",
    "quadruped_description/urdf/quadruped.urdf": QUADRUPED,
    "romeo_description/urdf/romeo.urdf": HUMANOID,
    "romeo_description/urdf/romeo_laas_small.urdf": HUMANOID,
    "romeo_description/urdf/romeo_small.urdf": HUMANOID,
    "simple_humanoid_description/urdf/simple_humanoid.urdf": HUMANOID,
    "simple_humanoid_description/urdf/simple_humanoid_classical.urdf": HUMANOID,
    "solo_description/robots/solo.urdf": QUADRUPED,
    "solo_description/robots/solo12.urdf": QUADRUPED,
    "talos_data/robots/talos_full_v2.urdf": HUMANOID,
    "talos_data/robots/talos_full_v2_box.urdf": HUMANOID,
    "talos_data/robots/talos_reduced.urdf": HUMANOID,
    "talos_data/robots/talos_reduced_box.urdf": HUMANOID,
    "talos_data/robots/talos_reduced_corrected.urdf": HUMANOID,
    "tiago_description/robots/tiago.urdf": "a mobile base with an arm",
    "tiago_description/robots/tiago_dual.urdf": "a mobile base with two arms",
    "tiago_description/robots/tiago_no_hand.urdf": "a mobile base with an arm",
    "tiago_pro_description/robots/tiago_pro.urdf": "a mobile base with two arms",
    "ur_description/urdf/ur3.urdf": "an empty <robot> (no links: a xacro stub)",
}


def wheel_models() -> list[str]:
    if ROBOTS_FOLDER is None:
        return []
    robots = ROBOTS_FOLDER / "robots"
    return sorted(str(path.relative_to(robots)) for path in robots.rglob("*.urdf"))


def arm_spec(model: str) -> RobotSpec:
    """Base, end effector and task joints of a serial arm, read from its URDF.

    The base is the root link (the one a 'world' link holds, if there is one);
    the chain follows the one child branch that holds moving joints, and stops
    where there are none or several (a gripper's fingers): that link is the
    end effector, the moving joints on the way the task joints.
    """
    root = ElementTree.parse(ROBOTS_FOLDER / "robots" / model).getroot()
    joints = root.findall("joint")
    children = {}  # link -> [(joint name, moves, child link)]
    for joint in joints:
        children.setdefault(joint.find("parent").get("link"), []).append(
            (
                joint.get("name"),
                joint.get("type") != "fixed",
                joint.find("child").get("link"),
            )
        )
    child_links = {joint.find("child").get("link") for joint in joints}
    (base,) = [
        link.get("name")
        for link in root.findall("link")
        if link.get("name") not in child_links
    ]
    if base == "world":
        (base,) = [child for _, _, child in children[base]]

    def moves(link: str) -> bool:
        return any(m or moves(c) for _, m, c in children.get(link, []))

    task, link = [], base
    while True:
        branches = [(j, m, c) for j, m, c in children.get(link, []) if m or moves(c)]
        if len(branches) != 1:
            break
        name, moving, link = branches[0]
        if moving:
            task.append(name)
    while not moves(link) and len(children.get(link, [])) == 1:  # to the tip
        link = children[link][0][2]
    return RobotSpec(
        model=f"package://example-robot-data/robots/{model}",
        base_frame=base,
        end_effector_frame=link,
        task_joints=task,
    )  # fmt: skip


def start_posture(plant: MultibodyPlant, kinematics: ArmKinematics) -> tuple:
    """A posture well inside the joint limits where J is best conditioned."""
    lower = np.maximum(plant.GetPositionLowerLimits(), -np.pi)
    upper = np.minimum(plant.GetPositionUpperLimits(), np.pi)
    middle, half = (lower + upper) / 2, (upper - lower) / 2
    rng = np.random.default_rng(0)
    best, best_condition = None, np.inf
    for k in range(100):
        q = middle + (0 if k == 0 else 0.6) * half * rng.uniform(-1, 1, middle.size)
        J = kinematics.jacobian(kinematics.set_positions(q))
        s = np.linalg.svd(J, compute_uv=False)
        if s[-1] > 1e-9 * s[0] and s[0] / s[-1] < best_condition:
            best, best_condition = q, s[0] / s[-1]
    return best, best_condition


def posture_and_point(plant, end_effector, space: str) -> tuple:
    """(q0, offset): the best conditioned start, the point held on the end effector.

    Its frame's origin, unless that lies on the last joint's axis (the double
    pendulum's): then its body's centre of mass, or a point 5 cm out.
    """
    offsets = [np.zeros(3), end_effector.body().default_com(), *(0.05 * np.eye(3))]
    best = (None, np.inf, None)
    for offset in offsets:
        kinematics = ArmKinematics(plant, end_effector, TaskSpace(space), offset)
        q, condition = start_posture(plant, kinematics)
        if condition < 0.5 * best[1]:
            best = (q, condition, offset)
    return best[0], best[2]


def arm_scenario(model: str, iterations: int, period_s: float):
    """A small circle the arm's end effector reaches, in a 3-D task (2-D for 2 joints)."""
    spec = arm_spec(model)
    builder = DiagramBuilder()
    plant, _ = AddMultibodyPlantSceneGraph(builder, 0.0)  # as sim2 loads it
    robot = add_robot(plant, spec)
    plant.Finalize()
    n_joints = plant.num_positions()
    assert n_joints == len(spec.task_joints) >= 2
    space = "xyz"
    if n_joints == 2:  # a planar arm: the world plane it moves in
        planes = [
            (posture_and_point(plant, robot.end_effector, p), p)
            for p in ("xy", "xz", "yz")
        ]
        space = next(p for (q, _), p in planes if q is not None)
    q0, offset = posture_and_point(plant, robot.end_effector, space)
    kinematics = ArmKinematics(plant, robot.end_effector, TaskSpace(space), offset)
    start = kinematics.position(kinematics.set_positions(q0))
    n = len(space)
    # the circle's size: 3 % of the end effector's distance from the base
    reach = np.linalg.norm(
        robot.end_effector.CalcPoseInWorld(kinematics.scratch_context).translation()
    )
    radius = 0.03 * max(reach, 0.1)
    u, v = np.eye(n)[0], np.eye(n)[1] if n == 2 else np.array([0.0, 0.6, 0.8])

    def ellipse(size):
        center = start - size * u
        return (
            f"{{center_m: {center.tolist()}, semi_axes_m: [{size}, {size}], "
            f"angular_rate: {2 * np.pi / period_s}, first_axis: {u.tolist()}, "
            f"second_axis: {v.tolist()}}}"
        )

    gains = lambda value: [value] * n  # noqa: E731
    text = f"""
iterations: {iterations}
periods_s: {[period_s] * iterations}
desired_period_s: {period_s}
grid_step_s: 0.02
task_space: {space}
human_stiffness: {gains(300.0)}
impedance_stiffness: {gains(600.0)}
impedance_damping: {gains(120.0)}
human_path: {ellipse(radius)}
first_reference: {ellipse(0.6 * radius)}
start_point_m: {start.tolist()}
start_joint_guess: {q0.tolist()}
robot:
  model: {spec.model}
  base_frame: {spec.base_frame}
  end_effector_frame: {spec.end_effector_frame}
  end_effector_offset_m: {offset.tolist()}
  task_joints: {spec.task_joints}
divergence_max_error: 1.0
"""
    return parse_scenario("sim2", text, model), n_joints


@needs_robots
@pytest.mark.parametrize("model", wheel_models())
def test_every_arm_the_wheel_ships_loads_and_learns(model):
    if model in NOT_ARMS:
        pytest.skip(f"{model} is not one serial arm: {NOT_ARMS[model]}")
    iterations = 6
    settings, n_joints = arm_scenario(model, iterations, period_s=3.0)
    summary, trajectories = run_sim2(settings)
    records = summary["iterations"]
    assert len(records) == iterations
    assert len(summary["joints"]) == n_joints
    assert trajectories[f"q_{iterations:03d}"].shape[1] == n_joints
    errors = np.array([r["max_error"] for r in records])
    forces = np.array([r["max_force"] for r in records])
    # the human pulls the arm off X_r(1), a circle 40 % smaller through the
    # same start: at most K_h times the widest gap, 300 N/m x 0.8 radius
    radius = settings.human_path.semi_axes_m[0]
    assert 300.0 * 0.3 * radius < forces[0] < 300.0 * 0.8 * radius
    # the arm learns the human's circle: force and error fall at every trial,
    # to under 15 % in six (the impedance model's response, whatever the arm)
    assert np.all(np.diff(forces) < 0) and np.all(np.diff(errors) < 0)
    assert forces[-1] < 0.15 * forces[0] and errors[-1] < 0.15 * errors[0]
