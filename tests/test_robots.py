"""Third-party arms (example-robot-data's Panda and UR5) in 3-D tasks.

Kinematics against Franka's published Denavit-Hartenberg table, the N-DOF
impedance controller against the closed-form solution of eq. (7), the whole
learning loop on the Panda and the UR5, and bad robot input through the CLI.
"""

import json
import math
import os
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
from scilc_drake.experiments.scenarios import load_scenario
from scilc_drake.experiments.sim2 import run_sim2
from scilc_drake.systems.arm import ArmKinematics
from scilc_drake.systems.impedance import ImpedanceController
from scilc_drake.systems.robot import (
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
    from scilc_drake.experiments.experiment import load_checkpoint
    from scilc_drake.experiments.scenarios import parse_scenario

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
