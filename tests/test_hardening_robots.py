"""Robots: every serial arm example-robot-data ships loads and learns;
URDFs Drake would refuse, assert on or diverge with are repaired or refused
in one line (InputError, exit 2) before anything is simulated.
"""

import logging
import os
import xml.etree.ElementTree as ElementTree
from pathlib import Path

import numpy as np
import pytest
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph, MultibodyPlant
from pydrake.systems.framework import DiagramBuilder

from scilc_drake.core.errors import InputError
from scilc_drake.core.task_space import TaskSpace
from scilc_drake.experiments.scenarios import parse_scenario
from scilc_drake.experiments.sim2 import run_sim2
from scilc_drake.systems.arm import ArmKinematics
from scilc_drake.systems.robot import (
    RobotSpec,
    add_robot,
    example_robot_data_folder,
)
from scilc_drake.systems.robot_model import prepared_model_text
from tests.helpers import expect_bad_input, scenario_file

ROBOTS_FOLDER = example_robot_data_folder()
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
periods:
  listed_s: {[period_s] * iterations}
  desired_period_s: {period_s}
ilc:
  grid_step_s: 0.02
task:
  space: {space}
  first_reference: {ellipse(0.6 * radius)}
  start_point_m: {start.tolist()}
human:
  stiffness: {gains(300.0)}
  path: {ellipse(radius)}
controller:
  stiffness: {gains(600.0)}
  damping: {gains(120.0)}
robot:
  model: {spec.model}
  base_frame: {spec.base_frame}
  end_effector_frame: {spec.end_effector_frame}
  end_effector_offset_m: {offset.tolist()}
  task_joints: {spec.task_joints}
  start_joint_guess: {q0.tolist()}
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
    radius = settings.human.path.semi_axes_m[0]
    assert 300.0 * 0.3 * radius < forces[0] < 300.0 * 0.8 * radius
    # the arm learns the human's circle: force and error fall at every trial,
    # to under 15 % in six (the impedance model's response, whatever the arm)
    assert np.all(np.diff(forces) < 0) and np.all(np.diff(errors) < 0)
    assert forces[-1] < 0.15 * forces[0] and errors[-1] < 0.15 * errors[0]


# --- URDFs made in the test: no wheel needed -----------------------------------

PAPER_ARM = Path(__file__).resolve().parent.parent / "urdf" / "two_link_arm.urdf"
LINK = (
    '<inertial><origin xyz="0.5 0 0"/><mass value="1"/>'
    '<inertia ixx="0.01" iyy="0.1" izz="0.1" ixy="0" ixz="0" iyz="0"/></inertial>'
)
REPAIRED_URDF = f"""<robot name="repaired">
  <material name="paint"><color rgba="1 0 0 1"/></material>
  <link name="base"><visual><geometry><sphere radius="0.1"/></geometry>
    <material name="paint"><color rgba="1 0 0 1"/></material></visual></link>
  <link name="link1">{LINK}
    <visual><geometry><box size="0.1 0.1 0.1"/></geometry>
      <material name="paint"><color rgba="0 0 1 1"/></material></visual></link>
  <link name="link2">{LINK}
    <visual><geometry><box size="0.2 0.2 0.2"/></geometry>
      <material name="paint"/></visual>
    <visual><geometry><box size="0.3 0.3 0.3"/></geometry>
      <material name="nowhere"/></visual></link>
  <link name="tip"/>
  <joint name="j1" type="revolute"><parent link="base"/><child link="link1"/>
    <axis xyz="0 1 0"/><limit lower="-3" upper="3" effort="1" velocity="1"/></joint>
  <joint name="j2" type="revolute"><parent link="link1"/><child link="link2"/>
    <origin xyz="1 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-3" upper="3" effort="1" velocity="1"/></joint>
  <joint name="gripper" type="fixed"><parent link="link2"/><child link="tip"/>
    <origin xyz="1 0 0"/><mimic joint="j2"/></joint>
  <transmission name="ghost_transmission"><type>SimpleTransmission</type>
    <joint name="ghost"/><actuator name="ghost_motor"/></transmission>
</robot>"""


def illustration_colours(scene_graph) -> dict:
    """The colour of each illustration geometry, by its box size (spheres: 0)."""
    from pydrake.geometry import Role

    inspector = scene_graph.model_inspector()
    colours = {}
    for geometry in inspector.GetAllGeometryIds(Role.kIllustration):
        shape = inspector.GetShape(geometry)
        size = shape.width() if hasattr(shape, "width") else 0.0
        properties = inspector.GetIllustrationProperties(geometry)
        rgba = properties.GetPropertyOrDefault("phong", "diffuse", None)
        colours[round(size, 3)] = None if rgba is None else list(rgba.rgba)
    return colours


def test_what_drake_refuses_in_a_urdf_is_repaired_and_logged(tmp_path, caplog):
    # Kinova's material clash, TALOS's <mimic> on a fixed joint and its
    # transmission of a joint the file lacks, a material used but not defined:
    # Drake refuses each with a SceneGraph attached; here the arm loads, the
    # colours are the ones each visual asked for, and each repair is one line.
    urdf = tmp_path / "repaired.urdf"
    urdf.write_text(REPAIRED_URDF)
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, 0.0)
    spec = RobotSpec(model=str(urdf), end_effector_frame="tip")
    with caplog.at_level(logging.WARNING, logger="scilc_drake.systems.robot"):
        robot = add_robot(plant, spec)
    plant.Finalize()
    assert robot.joint_names == ["j1", "j2"] and plant.num_constraints() == 0
    assert illustration_colours(scene_graph) == {
        0.0: [1.0, 0.0, 0.0, 1.0],  # the base: the first 'paint'
        0.1: [0.0, 0.0, 1.0, 1.0],  # link1: its own 'paint', renamed 'paint_2'
        0.2: [1.0, 0.0, 0.0, 1.0],  # link2's reference: the first definition
        0.3: None,  # 'nowhere': dropped, Drake's default colour
    }
    lines = [
        r.getMessage() for r in caplog.records if r.name == "scilc_drake.systems.robot"
    ]
    assert lines == [
        "robot model repaired.urdf: material 'paint' is defined twice with different "
        "colours: the later one is renamed 'paint_2'",
        "robot model repaired.urdf: material 'nowhere' is used but never defined: "
        "dropped (Drake's default colour)",
        "robot model repaired.urdf: <mimic> of joint 'gripper' removed: joint "
        "'gripper' is fixed",
        "robot model repaired.urdf: <transmission> 'ghost_transmission' removed: it "
        "names joint 'ghost', which the file does not hold",
    ]
    # a file Drake takes as it is is passed on unchanged, with no warning
    caplog.clear()
    with caplog.at_level(logging.WARNING, logger="scilc_drake.systems.robot"):
        text, mimics = prepared_model_text(PAPER_ARM, drop_collision_geometry=True)
    assert not caplog.records and mimics == {}
    assert text.count("<material") == PAPER_ARM.read_text().count("<material")


def test_a_relative_mesh_path_loads(tmp_path):
    # README: relative mesh paths are made absolute. Drake takes only file://
    # URIs in a string; a bare absolute path was "invalid when parsing a string".
    folder = tmp_path / "my arm"  # a space in the path, too
    (folder / "meshes").mkdir(parents=True)
    (folder / "meshes" / "tet.obj").write_text(
        "v 0 0 0\nv 0.1 0 0\nv 0 0.1 0\nv 0 0 0.1\nf 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\n"
    )
    urdf = folder / "arm.urdf"  # the paper arm, its tip drawn as that mesh
    urdf.write_text(
        PAPER_ARM.read_text().replace(
            '<sphere radius="0.05"/>', '<mesh filename="meshes/tet.obj"/>'
        )
    )
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, 0.0)
    add_robot(plant, RobotSpec(model=str(urdf)))
    plant.Finalize()
    from pydrake.geometry import Mesh, Role

    inspector = scene_graph.model_inspector()
    meshes = [
        inspector.GetShape(g)
        for g in inspector.GetAllGeometryIds(Role.kIllustration)
        if isinstance(inspector.GetShape(g), Mesh)
    ]
    assert [Path(m.source().path()) for m in meshes] == [folder / "meshes" / "tet.obj"]
    # a relative mesh that is not there: one line naming it
    urdf.write_text(urdf.read_text().replace("tet.obj", "gone.obj"))
    builder = DiagramBuilder()
    plant, _ = AddMultibodyPlantSceneGraph(builder, 0.0)
    with pytest.raises(InputError, match=r"meshes/gone\.obj.* does not exist"):
        add_robot(plant, RobotSpec(model=str(urdf)))


def paper_arm_variant(tmp_path, old: str, new: str) -> Path:
    text = PAPER_ARM.read_text()
    assert old in text
    path = tmp_path / "variant.urdf"
    path.write_text(text.replace(old, new, 1))
    return path


ELBOW = '<joint name="elbow" type="continuous">'
LINK2_MASS = '<mass value="2.0"/>\n      <inertia ixx="0.01" ixy="0" ixz="0" iyy="1.0" iyz="0" izz="1.0"/>'


@pytest.mark.parametrize(
    "old, new, fragment",
    [
        (  # Drake asserted (joint.h: pos_lower_limits <= pos_upper_limits)
            ELBOW,
            '<joint name="elbow" type="revolute">'
            '<limit lower="1" upper="-1" effort="1" velocity="1"/>',
            "robot model variant.urdf: joint 'elbow' has its lower limit 1 above "
            "its upper limit -1",
        ),
        (  # ran to the end (exit 0)
            '<mass value="2.0"/>',
            '<mass value="-2.0"/>',
            "link 'link1' has mass -2 kg; a mass must be finite and >= 0",
        ),
        (  # a singular mass matrix: "diverged" at iteration 1 (exit 1)
            '<mass value="2.0"/>\n      <inertia ixx="0.01" ixy="0" ixz="0" '
            'iyy="1.0" iyz="0" izz="1.0"/>\n    </inertial>\n    <visual>\n      '
            '<origin xyz="1 0 0" rpy="0 1.5707963267948966 0"/>\n      '
            '<geometry><cylinder radius="0.04"',
            '<mass value="0.0"/>\n      <inertia ixx="0" ixy="0" ixz="0" '
            'iyy="0" iyz="0" izz="0"/>\n    </inertial>\n    <visual>\n      '
            '<origin xyz="1 0 0" rpy="0 1.5707963267948966 0"/>\n      '
            '<geometry><cylinder radius="0.04"',
            "the mass matrix is singular: what joint 'elbow' moves has no mass or "
            "inertia (massless links: end_effector, link2)",
        ),
    ],
)
def test_a_urdf_value_drake_would_fail_on_is_one_line(
    tmp_path, capsys, old, new, fragment
):
    urdf = paper_arm_variant(tmp_path, old, new)
    path = scenario_file(
        tmp_path,
        "sim2",
        f"iterations: 1\nperiods: {{listed_s: [1.0]}}\nrobot: {{model: {urdf}}}\n",
    )
    out = tmp_path / "out"
    expect_bad_input(["sim2", "--scenario", path, "--out", out], capsys, fragment)
    assert not out.exists() or not any(out.iterdir())


def test_a_welded_joint_with_a_transmission_is_welded(tmp_path):
    # The paper arm has a <transmission> per joint: welding the elbow raised
    # "RemoveJoint: joint ... has the following dependent model elements".
    plant = MultibodyPlant(0.0)
    spec = RobotSpec(task_joints=["shoulder"], fixed_joint_positions={"elbow": 0.5})
    robot = add_robot(plant, spec)
    plant.Finalize()
    assert robot.joint_names == ["shoulder"] and plant.num_positions() == 1
    (actuator,) = [plant.get_joint_actuator(i) for i in plant.GetJointActuatorIndices()]
    assert actuator.name() == "shoulder_motor"  # the task joint keeps its own
    kinematics = ArmKinematics(plant, robot.end_effector, TaskSpace("xz"))
    np.testing.assert_allclose(
        kinematics.position(kinematics.set_positions([0.0])),
        [2 + 2 * np.cos(0.5), 2 * np.sin(0.5)],
        atol=1e-12,
    )


def test_a_start_point_at_a_singular_configuration_is_refused(tmp_path, capsys):
    # The paper arm (l1 = l2 = 2 m) reaches its base only folded, q2 = pi, where
    # J loses rank: the run "diverged" at iteration 1 (exit 1); now it is bad
    # input before anything is simulated.
    plant = MultibodyPlant(0.0)
    robot = add_robot(plant, RobotSpec())
    plant.Finalize()
    kinematics = ArmKinematics(plant, robot.end_effector, TaskSpace("xz"))
    with pytest.raises(InputError, match=r"reaches \[0.0, 0.0\] m only at a singular"):
        kinematics.solve_positions([0.0, 0.0], [1.4, -2.8])
    q = kinematics.solve_positions([0.6, 0.0], [1.4, -2.8])  # the paper's A: fine
    np.testing.assert_allclose(
        kinematics.position(kinematics.set_positions(q)), [0.6, 0.0], atol=1e-12
    )
    path = scenario_file(
        tmp_path,
        "sim2",
        "iterations: 1\nperiods: {listed_s: [1.0]}\ntask: {start_point_m: [0.0, 0.0]}\n",
    )
    out = tmp_path / "out"
    expect_bad_input(["sim2", "--scenario", path, "--out", out], capsys, "start point")
    assert not out.exists() or not any(out.iterdir())


def test_a_model_that_is_not_a_regular_file_or_too_large_is_refused(
    tmp_path, monkeypatch
):
    import scilc_drake.systems.robot_model as robot_module

    fifo = tmp_path / "arm.urdf"
    os.mkfifo(fifo)  # reading it would wait for a writer for ever
    with pytest.raises(InputError, match="is a FIFO"):
        prepared_model_text(fifo, drop_collision_geometry=True)
    monkeypatch.setattr(robot_module, "MAX_MODEL_BYTES", 1000)
    with pytest.raises(InputError, match=r"bytes; at most 1,000"):
        prepared_model_text(PAPER_ARM, drop_collision_geometry=True)
