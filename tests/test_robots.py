"""Third-party arms (example-robot-data's Panda and UR5) in 3-D tasks.

Kinematics against Franka's published Denavit-Hartenberg table, the N-DOF
impedance controller against the closed-form solution of eq. (7), the whole
learning loop on the Panda and the UR5, and bad robot input through the CLI.
Every serial arm example-robot-data ships loads and learns a small circle;
URDFs Drake would refuse, assert on or diverge with are repaired (one warning
line each) or refused in one line before anything is simulated.
"""

import json
import logging
import math
import os
import xml.etree.ElementTree as ElementTree
from pathlib import Path

import numpy as np
import pytest
from pydrake.common.value import AbstractValue
from pydrake.multibody.math import SpatialForce
from pydrake.multibody.plant import (
    AddMultibodyPlantSceneGraph,
    ExternallyAppliedSpatialForce,
    MultibodyPlant,
)
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, LeafSystem
from pydrake.systems.primitives import ConstantVectorSource

from scilc_drake.app.cli import main
from scilc_drake.core.errors import InputError
from scilc_drake.core.task_space import TaskSpace
from scilc_drake.experiments.scenario_files import load_scenario, parse_scenario
from scilc_drake.experiments.sim2 import run_sim2
from scilc_drake.systems.arm import ArmKinematics
from scilc_drake.systems.impedance import ImpedanceController
from scilc_drake.systems.robot import (
    RobotSpec,
    add_robot,
    example_robot_data_folder,
)
from scilc_drake.systems.robot_model import prepared_model_text
from tests.helpers import READY, SCENARIOS, expect_bad_input, panda_spec, scenario_file

if example_robot_data_folder() is None:  # make test installs the 'robots' extra
    if os.environ.get("SCILC_REQUIRE_ROBOTS"):
        raise RuntimeError(
            "SCILC_REQUIRE_ROBOTS is set but example-robot-data is missing"
        )
    pytest.skip("the 'robots' extra is not installed", allow_module_level=True)

REPO_URDF = Path(__file__).resolve().parent.parent / "urdf" / "two_link_arm.urdf"


def modified_dh(a, d, alpha, theta) -> np.ndarray:
    """Craig's modified DH transform: RotX(alpha) TransX(a) RotZ(theta) TransZ(d)."""
    ca, sa, ct, st = math.cos(alpha), math.sin(alpha), math.cos(theta), math.sin(theta)
    return np.array(
        [
            [ct, -st, 0, a],
            [st * ca, ct * ca, -sa, -d * sa],
            [st * sa, ct * sa, ca, d * ca],
            [0, 0, 0, 1],
        ]
    )


def panda_tcp_position(q) -> np.ndarray:
    """Franka's published DH table (modified DH), flange 0.107 m, TCP 0.1034 m beyond."""
    table = [
        (0, 0.333, 0, q[0]),
        (0, 0, -math.pi / 2, q[1]),
        (0, 0.316, math.pi / 2, q[2]),
        (0.0825, 0, math.pi / 2, q[3]),
        (-0.0825, 0.384, -math.pi / 2, q[4]),
        (0, 0, math.pi / 2, q[5]),
        (0.088, 0, math.pi / 2, q[6]),
        (0, 0.107 + 0.1034, 0, 0.0),  # flange, then the hand's TCP along its z
    ]
    transform = np.eye(4)
    for row in table:
        transform = transform @ modified_dh(*row)
    return transform[:3, 3]


def test_panda_loads_without_editing_files_and_matches_franka_dh():
    plant = MultibodyPlant(0.0)
    robot = add_robot(plant, panda_spec())
    plant.Finalize()
    assert plant.num_positions() == 7 and plant.num_velocities() == 7
    assert plant.num_actuators() == 0  # the URDF has no <transmission>
    assert plant.num_constraints() == 0  # the fingers' <mimic> coupler is gone
    kinematics = ArmKinematics(plant, robot.end_effector, TaskSpace("xyz"))
    rng = np.random.default_rng(3)
    for q in [READY, *rng.uniform(-1.0, 1.0, size=(4, 7))]:
        np.testing.assert_allclose(
            kinematics.position(kinematics.set_positions(q)),
            panda_tcp_position(q),
            atol=1e-9,
        )
    # the fingers are welded open at 0.02 m along their axes (the URDF's y)
    context = plant.CreateDefaultContext()
    hand = plant.GetFrameByName("panda_hand")
    left = plant.GetFrameByName("panda_leftfinger")
    right = plant.GetFrameByName("panda_rightfinger")
    np.testing.assert_allclose(
        left.CalcPose(context, hand).translation(), [0, 0.02, 0.0584], atol=1e-12
    )
    np.testing.assert_allclose(
        right.CalcPose(context, hand).translation(), [0, -0.02, 0.0584], atol=1e-12
    )


def test_collision_geometry_is_dropped_and_visuals_kept():
    path = example_robot_data_folder() / "robots/panda_description/urdf/panda.urdf"
    text, mimics = prepared_model_text(path, drop_collision_geometry=True)
    assert "<collision" not in text and text.count("<visual") == path.read_text().count(
        "<visual"
    )
    assert mimics == {"panda_finger_joint2": "panda_finger_joint1"}
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, 0.0)
    add_robot(plant, panda_spec())  # with a SceneGraph: parsing the .stl would fail
    plant.Finalize()
    inspector = scene_graph.model_inspector()
    from pydrake.geometry import Role

    assert inspector.NumGeometriesWithRole(Role.kProximity) == 0
    assert (
        inspector.NumGeometriesWithRole(Role.kIllustration) >= 10
    )  # link0-7, hand, fingers
    builder2 = DiagramBuilder()
    plant2, _ = AddMultibodyPlantSceneGraph(builder2, 0.0)
    with pytest.raises(InputError, match="cannot load robot model.*stl"):
        add_robot(plant2, panda_spec(drop_collision_geometry=False))


class ConstantForce(LeafSystem):
    """A constant world force F (3-D) at the end-effector body's frame origin E."""

    def __init__(self, plant, end_effector, force):
        super().__init__()
        self._force = np.asarray(force, float)
        body = end_effector.body()
        self._applied = ExternallyAppliedSpatialForce()
        self._applied.body_index = body.index()
        self._applied.p_BoBq_B = end_effector.GetFixedPoseInBodyFrame().translation()
        self._applied.F_Bq_W = SpatialForce(np.zeros(3), self._force)
        self.DeclareAbstractOutputPort(
            "applied_spatial_force",
            lambda: AbstractValue.Make([ExternallyAppliedSpatialForce()]),
            lambda context, output: output.set_value([self._applied]),
        )
        self.DeclareVectorOutputPort(
            "force", 3, lambda c, o: o.SetFromVector(self._force)
        )
        self.DeclareVectorOutputPort(
            "force_rate", 3, lambda c, o: o.SetFromVector(np.zeros(3))
        )


def test_panda_controller_realises_eq7_in_3d_and_holds_its_posture():
    Kp, Kv = np.diag([600.0, 500.0, 700.0]), np.diag([120.0, 100.0, 90.0])
    force = np.array([6.0, -4.0, 5.0])
    builder = DiagramBuilder()
    plant, _ = AddMultibodyPlantSceneGraph(builder, 0.0)
    robot = add_robot(plant, panda_spec())
    plant.Finalize()
    kinematics = ArmKinematics(plant, robot.end_effector, TaskSpace("xyz"))
    controller = builder.AddSystem(
        ImpedanceController(plant, robot.end_effector, Kp, Kv, 100.0, kinematics)
    )
    X_r = kinematics.position(kinematics.set_positions(READY))
    source = builder.AddSystem(ConstantForce(plant, robot.end_effector, force))
    reference = builder.AddSystem(
        ConstantVectorSource(np.concatenate([X_r, [0.0] * 6]))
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
    simulator.get_mutable_integrator().set_target_accuracy(1e-8)
    context = simulator.get_mutable_context()
    controller.set_nominal_posture(
        controller.GetMyMutableContextFromRoot(context), READY
    )
    plant_context = plant.GetMyMutableContextFromRoot(context)
    # Start on the model: e(0) = 0, Kv e'(0) = F, the null-space velocity zero.
    J = kinematics.jacobian(kinematics.set_positions(READY))
    v0 = np.linalg.pinv(J) @ np.linalg.solve(Kv, force)
    plant.SetPositions(plant_context, READY)
    plant.SetVelocities(plant_context, v0)
    times = np.linspace(0.0, 1.5, 16)
    errors = []
    for t in times:
        simulator.AdvanceTo(t)
        q = plant.GetPositions(plant_context)
        errors.append(kinematics.position(kinematics.set_positions(q)) - X_r)
    # Kv e' + Kp e = F per axis: e = Kp^-1 F (1 - exp(-Kp t / Kv))
    rate = np.diag(Kp) / np.diag(Kv)
    expected = (force / np.diag(Kp)) * (1 - np.exp(-np.outer(times, rate)))
    np.testing.assert_allclose(np.array(errors), expected, atol=2e-5)
    assert np.abs(expected).max() > 5e-3
    # the null space settles: at rest after 1.5 s (posture term), near the start
    np.testing.assert_allclose(plant.GetVelocities(plant_context), 0.0, atol=1e-3)
    assert np.abs(plant.GetPositions(plant_context) - READY).max() < 0.2


@pytest.mark.parametrize(
    "scenario, iterations",
    [("panda_circle.yaml", 12), ("ur5_figure_eight.yaml", 12)],
)
def test_third_party_arm_learns_the_human_path(scenario, iterations):
    settings = load_scenario("sim2", SCENARIOS / scenario)
    settings.iterations = iterations
    summary, trajectories = run_sim2(settings)
    records = summary["iterations"]
    errors = [r["max_error"] for r in records]
    forces = [r["max_force"] for r in records]
    assert errors[0] > 0.02 and forces[0] > 5.0  # the human pulls hard at first
    assert errors[-1] < 0.05 * errors[0] and forces[-1] < 0.05 * forces[0]
    assert all(b < a for a, b in zip(errors[:6], errors[1:6], strict=False))
    n_joints = len(summary["joints"])
    assert trajectories["X_012"].shape[1] == 3
    assert trajectories["q_012"].shape[1] == n_joints >= 6
    # the human's path is the one the scenario names, in 3-D
    times = trajectories["time_001"]
    np.testing.assert_allclose(
        trajectories["X_h_001"], settings.human.path.position(times), atol=1e-12
    )


BAD_ROBOTS = [
    ("robot: {model: /no/such/arm.urdf}\n", "not found: /no/such/arm.urdf"),
    ("robot: {model: NOTXML.urdf}\n", "not valid xml"),
    ("robot: {model: NOTROBOT.urdf}\n", "neither urdf"),
    ("robot: {model: 'package://nope/arm.urdf'}\n", "package://nope/ is not known"),
    ("robot: {packages: {mine: /no/such/folder}}\n", "folder not found"),
    ("robot: {end_effector_frame: hand}\n", "'hand'"),
    ("robot: {task_joints: [shoulder, wrist]}\n", "no moving joint named 'wrist'"),
    (
        "task:\n  space: xyz\n  start_point_m: [0.6, 0, 0]\n"
        "  first_reference: {center_m: [0.5, 0, 0]}\n"
        "human:\n  stiffness: [1, 1, 1]\n  path: {center_m: [0.4, 0, 0]}\n"
        "controller: {stiffness: [1, 1, 1], damping: [1, 1, 1]}\n",
        "fewer than the task's 3 coordinates",
    ),  # fmt: skip
    ("human: {path: {center_m: [0.4, 0.0, 0.1]}}\n", "3-d path for a 2-d task"),
    ("human: {path: {center_m: [0.4, 0.0], first_axis: [1.0, 1.0]}}\n", "unit vector"),
    ("task: {space: xw}\n", "unknown task.space"),
]


@pytest.mark.parametrize("text, fragment", BAD_ROBOTS)
def test_bad_robot_input_is_one_line_and_exit_2(tmp_path, capsys, text, fragment):
    (tmp_path / "NOTXML.urdf").write_text("<robot name='x'><link name='a'>")
    (tmp_path / "NOTROBOT.urdf").write_text("<html></html>")
    text = text.replace("NOTXML.urdf", str(tmp_path / "NOTXML.urdf"))
    text = text.replace("NOTROBOT.urdf", str(tmp_path / "NOTROBOT.urdf"))
    path = scenario_file(tmp_path, "sim2", text)
    out = tmp_path / "out"
    expect_bad_input(["sim2", "--scenario", path, "--out", out], capsys, fragment)
    assert not any(out.glob("*")) if out.exists() else True  # nothing written


def test_a_missing_frame_lists_the_frames_that_exist(tmp_path, capsys):
    path = scenario_file(tmp_path, "sim2", "robot: {base_frame: pedestal}\n")
    status = main(["sim2", "--scenario", str(path), "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert status == 2 and "pedestal" in err
    assert "base" in err and "end_effector" in err and "link1" in err


def test_panda_from_the_command_line_records_and_resumes(tmp_path, capsys, monkeypatch):

    monkeypatch.setenv("DRAKE_ALLOW_NETWORK", "package_map:meshcat")  # --record
    from scilc_drake.experiments.run_folder import load_checkpoint
    from scilc_drake.experiments.scenario_files import parse_scenario

    scenario = SCENARIOS / "panda_circle.yaml"
    out = tmp_path / "run"
    html = tmp_path / "panda.html"
    args = ["sim2", "--scenario", scenario, "--iterations", "3", "--out", out]
    status = main([str(a) for a in [*args, "--record", html, "--quiet"]])
    assert status == 0, capsys.readouterr().err
    summary = json.loads((out / "summary.json").read_text())
    assert [r["iteration"] for r in summary["iterations"]] == [1, 2, 3]
    assert all(r["max_force"] > 0 for r in summary["iterations"])
    with np.load(out / "trajectories.npz") as data:
        for name, columns in (("X", 3), ("X_r", 3), ("X_h", 3), ("F_h", 3), ("q", 7)):
            assert data[f"{name}_003"].shape[1] == columns, name
    assert html.stat().st_size > 1_000_000  # the meshes are in the recording

    # Interrupted after iteration 2, resumed: the numbers of an unbroken run.
    settings = load_scenario("sim2", scenario)
    settings.iterations = 3
    broken = tmp_path / "broken"

    def interrupt(record):
        if record["iteration"] == 2:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_sim2(settings, progress=interrupt, out=broken)
    scenario_yaml, checkpoint = load_checkpoint(broken)
    assert len(checkpoint.summary["iterations"]) == 2
    resumed, _ = run_sim2(
        parse_scenario("sim2", scenario_yaml), out=broken, resume=checkpoint
    )
    assert resumed["iterations"] == summary["iterations"]
    assert json.loads((broken / "summary.json").read_text()) == summary


def test_joint_limit_violation_names_the_joint_and_the_sample():
    from scilc_drake.experiments.sim2 import joint_limit_violation

    plant = MultibodyPlant(0.0)
    add_robot(plant, panda_spec())
    plant.Finalize()
    inside = np.tile(READY, (5, 1))
    assert joint_limit_violation(plant, inside) is None
    outside = inside.copy()
    outside[3, 3] = -0.01  # panda_joint4 lives in [-3.0718, -0.0698]
    message = joint_limit_violation(plant, outside)
    assert "'panda_joint4'" in message and "sample 3" in message
    assert "[-3.072, -0.0698]" in message


def test_a_singularity_stops_the_run_naming_the_iteration(tmp_path, capsys):
    # A bound no posture meets: the logged trial is "near a singularity" at once.
    path = scenario_file(
        tmp_path,
        "sim2",
        "iterations: 2\nperiods: {listed_s: [1.0, 1.0]}\n"
        "controller: {singular_value_min: 100.0}\n",
    )
    status = main(["sim2", "--scenario", str(path), "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err.strip().splitlines()
    assert status == 1 and len(err) == 1, err
    assert "iteration 1 stopped" in err[0] and "singular" in err[0], err


BROKEN_LINK_URDF = """<robot name="broken">
  <link name="base"/>
  <joint name="j" type="revolute"><parent link="base"/><child link="nowhere"/>
    <axis xyz="0 0 1"/></joint>
</robot>"""
PACKAGE_MESH_URDF = """<robot name="meshy">
  <link name="base"><visual><geometry>
    <mesh filename="package://nope/meshes/base.obj"/></geometry></visual></link>
</robot>"""


@pytest.mark.parametrize(
    "text, fragment",
    [
        (BROKEN_LINK_URDF, "cannot load robot model"),
        (PACKAGE_MESH_URDF, "package://nope/ is not known"),
    ],
)
def test_a_urdf_drake_cannot_load_is_one_line(tmp_path, capsys, text, fragment):
    urdf = tmp_path / "arm.urdf"
    urdf.write_text(text)
    path = scenario_file(tmp_path, "sim2", f"robot: {{model: {urdf}}}\n")
    expect_bad_input(
        ["sim2", "--scenario", path, "--out", tmp_path / "o"], capsys, fragment
    )


def test_a_start_joint_guess_of_the_wrong_size_is_bad_input(tmp_path, capsys):
    path = scenario_file(tmp_path, "sim2", "robot: {start_joint_guess: [1.0]}\n")
    expect_bad_input(
        ["sim2", "--scenario", path, "--out", tmp_path / "o"],
        capsys,
        "robot.start_joint_guess needs 2 entries",
    )


def test_a_robot_model_that_is_a_folder_says_so(tmp_path, capsys):
    folder = tmp_path / "arm.urdf"
    folder.mkdir()
    path = scenario_file(
        tmp_path, "sim2", f"robot: {{model: {folder}, base_frame: a, "
        "end_effector_frame: b}\n"
    )  # fmt: skip
    expect_bad_input(
        ["sim2", "--scenario", path, "--out", tmp_path / "o"], capsys, "is a folder"
    )


def test_a_joint_welded_outside_its_limits_is_refused(tmp_path):
    from pydrake.multibody.plant import MultibodyPlant

    from scilc_drake.core.errors import InputError
    from scilc_drake.systems.robot import RobotSpec, add_robot

    text = (
        Path(__file__).resolve().parent.parent / "urdf" / "two_link_arm.urdf"
    ).read_text()
    text = text.replace(
        '<joint name="elbow" type="continuous">',
        '<joint name="elbow" type="revolute">\n'
        '    <limit lower="-1.0" upper="1.0" effort="100" velocity="10"/>',
    )
    urdf = tmp_path / "limited.urdf"
    urdf.write_text(text)
    for positions, fragment in (
        ({"elbow": 100.0}, "fixed_joint_positions['elbow'] 100 is outside its limits"),
        ({"elbow": -1.5}, "is outside its limits [-1, 1]"),
    ):
        spec = RobotSpec(model=str(urdf), task_joints=["shoulder"],
                         fixed_joint_positions=positions)  # fmt: skip
        with pytest.raises(InputError, match=fragment.replace("[", r"\[")):
            add_robot(MultibodyPlant(0.0), spec)
    spec = RobotSpec(model=str(urdf), task_joints=["shoulder"],
                     fixed_joint_positions={"elbow": 0.5})  # fmt: skip
    add_robot(MultibodyPlant(0.0), spec)  # inside: welded


@pytest.mark.parametrize(
    "old, new, fragment",
    [
        ('iyy="1.0"', 'iyy="-1.0"', "principal moments -1, 0.01, 1"),
        ('izz="1.0"', 'izz="5.0"', "at most the sum of the other two"),
        ('<cylinder radius="0.05" length="2.0"/>', '<box size="0 0 0"/>',
         "Drake refused it ('std::isfinite(width) && width > 0' failed"),
    ],
)  # fmt: skip
def test_a_model_drake_would_repair_or_abort_on_is_one_line(
    tmp_path, capsys, old, new, fragment
):
    text = (
        Path(__file__).resolve().parent.parent / "urdf" / "two_link_arm.urdf"
    ).read_text()
    assert old in text
    urdf = tmp_path / "arm.urdf"
    urdf.write_text(text.replace(old, new))
    path = scenario_file(tmp_path, "sim2", f"robot: {{model: {urdf}}}\n")
    expect_bad_input(
        ["sim2", "--scenario", path, "--iterations", "1", "--out", tmp_path / "o"],
        capsys,
        fragment,
    )
    assert not (tmp_path / "o").exists()


def test_a_base_position_past_any_workspace_is_refused(tmp_path, capsys):
    path = scenario_file(
        tmp_path, "sim2", "robot: {base_position_m: [1.0e+308, 0, 0]}\n"
    )
    expect_bad_input(
        ["sim2", "--scenario", path, "--out", tmp_path / "o"], capsys, "within +-1e+06"
    )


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
