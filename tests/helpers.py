"""Plain functions and constants that several test modules call.

Fixtures (a running scheduler, a model file in a temporary folder) live in
``tests/conftest.py``; what a test calls with its own arguments, in the middle
of its body and often several times (the command line, a scenario file, a
hand-computed Jacobian), lives here and is imported as ``tests.helpers``. No
test module imports another test module.
"""

import csv
import math
import re
import sys
import xml.etree.ElementTree as ElementTree
from pathlib import Path

import numpy as np

from scilc_drake.core.ilc import LearningGrid

REPO = Path(__file__).resolve().parent.parent
SCENARIOS = REPO / "scenarios"


# ---- the command line ------------------------------------------------------------
def run_cli(args, capsys):
    """``scilc ARGS`` in this process: (exit status, stdout, stderr)."""
    from scilc_drake.app.cli import main

    status = main([str(a) for a in args])
    captured = capsys.readouterr()
    return status, captured.out, captured.err


def expect_bad_input(args, capsys, fragment):
    """``scilc ARGS`` exits 2 with one line on stderr, no traceback, ``fragment`` in it."""
    status, _, err = run_cli(args, capsys)
    assert status == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("scilc: error:"), err
    assert "Traceback" not in err
    assert fragment.lower() in lines[0].lower(), lines[0]


def scenario_file(tmp_path, simulation, text):
    """``text`` written as ``SIMULATION.yaml`` in ``tmp_path``."""
    path = tmp_path / f"{simulation}.yaml"
    path.write_text(text)
    return path


def spec_file(tmp_path, text: str, name: str = "spec.yaml") -> Path:
    """A sweep spec ``text`` written as ``name`` in ``tmp_path``."""
    path = tmp_path / name
    path.write_text(text)
    return path


def snapshot(folder: Path) -> dict:
    """Every file under ``folder`` (but hidden ones) and its bytes."""
    return {
        path.relative_to(folder): path.read_bytes()
        for path in sorted(folder.rglob("*"))
        if path.is_file() and not path.name.startswith(".")
    }


def tls_files(folder: Path) -> tuple[Path, Path, Path]:
    """A self-signed CA/certificate and its key, as files (Dask's own maker)."""
    from distributed.security import Security

    made = Security.temporary()
    ca, cert, key = folder / "ca.pem", folder / "client.pem", folder / "client.key"
    ca.write_text(made.tls_ca_file)
    cert.write_text(made.tls_client_cert)
    key.write_text(made.tls_client_key)
    return ca, cert, key


# ---- the paper's two-link arm, by hand ---------------------------------------------
Kh = np.diag([0.12, 0.14])  # the human's stiffness in Simulation II


def hand_position(q):
    q1, q12 = q[0], q[0] + q[1]
    return np.array(
        [2 * np.cos(q1) + 2 * np.cos(q12), 2 * np.sin(q1) + 2 * np.sin(q12)]
    )


def hand_jacobian(q):
    q1, q12 = q[0], q[0] + q[1]
    return np.array(
        [
            [-2 * np.sin(q1) - 2 * np.sin(q12), -2 * np.sin(q12)],
            [2 * np.cos(q1) + 2 * np.cos(q12), 2 * np.cos(q12)],
        ]
    )


def make_plant():
    """A builder holding the bundled two-link arm's finalized plant:
    (builder, plant, end-effector frame)."""
    from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
    from pydrake.systems.framework import DiagramBuilder

    from scilc_drake.systems.arm import add_arm

    builder = DiagramBuilder()
    plant, _ = AddMultibodyPlantSceneGraph(builder, 0.0)
    end_effector = add_arm(plant)
    plant.Finalize()
    return builder, plant, end_effector


# ---- a three-link planar arm and any RobotSpec -------------------------------------
THREE_LINK_URDF = """<?xml version="1.0"?>
<robot name="three_link">
  <link name="base"/>
  <link name="upper"><inertial><origin xyz="0.5 0 0"/><mass value="1.5"/>
    <inertia ixx="0.02" ixy="0" ixz="0" iyy="0.15" iyz="0" izz="0.15"/></inertial></link>
  <link name="fore"><inertial><origin xyz="0.4 0 0"/><mass value="1.0"/>
    <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.06" iyz="0" izz="0.06"/></inertial></link>
  <link name="hand"><inertial><origin xyz="0.25 0 0"/><mass value="0.7"/>
    <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.02"/></inertial></link>
  <link name="grip"/>
  <joint name="shoulder" type="continuous">
    <parent link="base"/><child link="upper"/><axis xyz="0 -1 0"/></joint>
  <joint name="elbow" type="continuous">
    <parent link="upper"/><child link="fore"/><origin xyz="1.0 0 0"/>
    <axis xyz="0 -1 0"/><dynamics damping="0.3"/></joint>
  <joint name="wrist" type="continuous">
    <parent link="fore"/><child link="hand"/><origin xyz="0.8 0 0"/>
    <axis xyz="0 -1 0"/></joint>
  <joint name="tip" type="fixed">
    <parent link="hand"/><child link="grip"/><origin xyz="0.5 0 0"/></joint>
</robot>
"""


def load(spec):
    """A continuous plant holding the robot of ``spec`` (a RobotSpec): (plant, robot)."""
    from pydrake.multibody.plant import MultibodyPlant

    from scilc_drake.systems.robot import add_robot

    plant = MultibodyPlant(0.0)
    robot = add_robot(plant, spec)
    plant.Finalize()
    return plant, robot


# ---- the Franka Panda (example-robot-data) ---------------------------------------
PANDA_URDF = "package://example-robot-data/robots/panda_description/urdf/panda.urdf"
PANDA_JOINTS = [f"panda_joint{k}" for k in range(1, 8)]
READY = np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785])


def panda_spec(**changes):
    """The Panda's RobotSpec (fingers held 2 cm open), with ``changes`` set on it."""
    from scilc_drake.systems.robot import RobotSpec

    spec = RobotSpec(
        model=PANDA_URDF,
        base_frame="panda_link0",
        end_effector_frame="panda_hand_tcp",
        task_joints=PANDA_JOINTS,
        fixed_joint_positions={
            "panda_finger_joint1": 0.02,
            "panda_finger_joint2": 0.02,
        },
    )
    for name, value in changes.items():
        setattr(spec, name, value)
    return spec


# ---- phase ---------------------------------------------------------------------------
def circle(s):
    """A 0.1 m circle, once per 10 s of phase ``s``."""
    angle = 2 * np.pi * np.asarray(s) / 10.0
    return np.column_stack([0.1 * np.cos(angle), 0.1 * np.sin(angle)])


def online_bound(size, harmonics, period_s, estimator, measurement_error):
    """OnlinePhaseEstimator's documented bound: alpha-beta lag + measurement +
    extrapolation."""
    acceleration = 10.0 / period_s**2 * np.pi * size * harmonics
    dt, alpha = estimator.update_period_s, estimator.alpha
    lag = acceleration * dt**2 * (1 - alpha) / estimator.beta
    return lag + measurement_error + acceleration * dt**2 / 2


# ---- the robot over LCM ------------------------------------------------------------
LCM_TD = 2.0  # a short Panda task for the LCM tests: Td (s) and the trials' periods
LCM_PERIODS = [2.0, 1.9, 2.1]


def short_scenario(iterations: int = 3):
    """The Panda's circle in 2 s trials of the listed periods (the LCM tests')."""
    import math

    from scilc_drake.experiments.scenario_files import load_scenario

    scenario = load_scenario("sim2", "panda_circle")
    scenario.periods.desired_period_s = LCM_TD
    scenario.periods.listed_s = list(LCM_PERIODS)
    scenario.iterations = iterations
    scenario.human.path.angular_rate = 2 * math.pi / LCM_TD
    scenario.task.first_reference.angular_rate = 2 * math.pi / LCM_TD
    scenario.validate()
    return scenario


def with_online_warp(scenario):
    """``scenario`` under a 0.2 warp with the phase estimated online, each
    trial played at the last one's length (the LCM tests' online case)."""
    scenario.periods.variation = "warp"
    scenario.periods.warp_size = 0.2
    scenario.period_knowledge = "online"
    scenario.period_knowledge.predictor = "last"
    scenario.validate()
    return scenario


TINY_TD = 0.4  # a tiny LCM task: 0.4 s trials at 100 Hz, 40 ticks each
TINY_PERIODS = [0.4, 0.38, 0.42]


def tiny_lcm_scenario(iterations: int = 2):
    """short_scenario's task in 0.4 s trials at a 100 Hz driver rate (10 ms
    ticks, a 50 ms watchdog and expiry, a 10 Hz force filter, a fallback
    damping stable at that tick, 20 ms of rest, 5 s of waiting): the trial
    loop of both programs in tens of rounds, for tests of the loop itself
    (not of how well it tracks: the arm cannot keep up at that pace)."""
    import math

    scenario = short_scenario(iterations)
    scenario.periods.desired_period_s = TINY_TD
    scenario.periods.listed_s = list(TINY_PERIODS)
    scenario.human.path.angular_rate = 2 * math.pi / TINY_TD
    scenario.task.first_reference.angular_rate = 2 * math.pi / TINY_TD
    lcm = scenario.lcm
    lcm.rate_hz = 100.0
    lcm.expire_s = lcm.watchdog_s = 0.05
    lcm.force_filter_cutoff_hz = 10.0
    lcm.fallback_damping = 0.5
    lcm.rest_s = 0.02
    lcm.wait_s = 5.0
    scenario.validate()
    return scenario


# ---- the core: a 10 s grid of 1000 intervals, error messages, warps by hand ------
GRID = LearningGrid(10.0, 1000)


def exactly(message):
    """pytest.raises' match for exactly ``message`` (the whole line)."""
    return "^" + re.escape(message) + "$"


B3 = (0.3, -0.1, 0.05)


def g_by_hand_b3(x, b=B3):
    """g(x) = x + sum_k b_k sin(k pi x) / (k pi), by default of the warp B3."""
    return x + sum(
        bk * math.sin(k * math.pi * x) / (k * math.pi) for k, bk in enumerate(b, 1)
    )


# ---- a planar arm's kinematics by hand, the impedance law's eq. (7) ------------------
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


OFFSET = [0.3, 0.2, -0.15]  # m, in the end-effector frame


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
    from pydrake.multibody.math import SpatialForce
    from pydrake.multibody.plant import ExternallyAppliedSpatialForce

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
    from scilc_drake.systems.arm import ArmKinematics
    from scilc_drake.systems.impedance import ImpedanceController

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


def check_controller_eq7(
    chain, plant, robot, controller, q, v, rows, on_model=False, posture=None,
    **placement,
):  # fmt: skip
    """The controller at (q, v) under law_inputs' inputs and force realises (7):
    the plant's joint accelerations under its torques, mapped to the task's
    ``rows`` by the hand-computed chain (``placement``: hand_kinematics' point,
    R, base), pass check_eq7 at T. Returns (J, J-dot v, vdot) for more checks."""
    position, jacobian = hand_kinematics(chain, q, **placement)
    X, J = position[rows], jacobian[rows]
    inputs = law_inputs(X, J @ v, on_model)
    world_force = np.zeros(3)
    world_force[rows] = inputs["interaction_force"]
    vdot = plant_accelerations(
        plant, robot, controller, np.r_[q, v], inputs, world_force, T, posture
    )
    bias = hand_bias(chain, q, v, **placement)[rows]
    check_eq7(X, J @ v, J @ vdot + bias, inputs, T)
    return J, bias, vdot


# ---- the commands' files: a short Simulation I scenario, CSV rows -----------------
# A Simulation I scenario whose trials are short (a 2 s task on a 0.02 s grid:
# a cell runs its iterations in well under a second).
FAST_SIM1 = (
    "periods: {desired_period_s: 2.0, mean_s: 2.0, std_s: 0.1}\n"
    "ilc: {grid_step_s: 0.02}\n"
)


def read_csv(path: Path) -> list[dict]:
    with open(path, newline="") as stream:
        return list(csv.DictReader(stream))


# ---- scilc as a process, and a finished run to resume or plot --------------------
SCILC = [sys.executable, "-m", "scilc_drake.app.cli"]


def finished_run(tmp_path, capsys, iterations=2) -> Path:
    out = tmp_path / "run"
    args = ["sim1", "--iterations", str(iterations), "--out", out, "--quiet"]
    assert run_cli(args, capsys)[0] == 0
    return out


# ---- YAML: an alias bomb ------------------------------------------------------------
def alias_bomb(levels: int = 9, width: int = 9) -> str:
    """``a0: &a0 [x, ...]``, ``a1: &a1 [*a0, ...]``...: width**levels nodes."""
    lines = ["a0: &a0 [" + ", ".join(["x"] * width) + "]"]
    for level in range(1, levels):
        previous = f"*a{level - 1}"
        lines.append(f"a{level}: &a{level} [" + ", ".join([previous] * width) + "]")
    return "\n".join(lines) + "\n"


# ---- the sweep: a one-cell spec, a one-line refusal ---------------------------------
ONE_CELL = "simulation: sim1\nset: {iterations: 2}\naxes:\n  method: [stretch]\n"


def one_line_exit_2(code, err, fragment):
    assert code == 2, err
    assert err.count("\n") == 1 and "Traceback" not in err, err
    assert fragment in err, err


# ---- a first-order plant's lifted model and the memory law's roots, by hand --------
def first_order_markov(a, b, c, dt, samples):
    """h_k = c g q^k, k = 0 .. samples-1, of dx/dt = a x + b u, y = c x with u
    held over dt: q = e^(a dt), g = (b / a) (q - 1) (b dt when a is 0)."""
    q = np.exp(a * dt)
    g = b * dt if a == 0 else (b / a) * (q - 1.0)
    return c * g * q ** np.arange(samples)


def first_order_lifted(a, b, c, dt, samples):
    """H[i, j] = h_(i-j) below and on the diagonal, 0 above (row i is y_(i+1))."""
    h = first_order_markov(a, b, c, dt, samples)
    lags = np.subtract.outer(np.arange(samples), np.arange(samples))
    return np.where(lags >= 0, h[np.clip(lags, 0, None)], 0.0)


def first_order_response(a, b, c, dt, samples, w):
    """P(e^jw) = sum_k h_k e^(-jw(k+1)) of :func:`first_order_markov`, the
    finite geometric sum: c g e^-jw (1 - (q e^-jw)^N) / (1 - q e^-jw)."""
    q = np.exp(a * dt)
    g = b * dt if a == 0 else (b / a) * (q - 1.0)
    z = np.exp(-1j * np.asarray(w, dtype=float))
    ratio = q * z
    with np.errstate(invalid="ignore", divide="ignore"):
        total = np.where(
            np.isclose(ratio, 1.0), samples, (1.0 - ratio**samples) / (1.0 - ratio)
        )
    return c * g * z * total


def memory_root(loop_gain, rates):
    """The largest |z| of z^(m+1) = sum_j (1/(m+1) - beta_j c) z^(m-j): what
    the law with memory leaves per trial where L P is c (eq. 22-23)."""
    rates = np.asarray(rates, dtype=float)
    coefficients = 1.0 / rates.size - rates * loop_gain
    return float(np.max(np.abs(np.roots([1.0, *-coefficients]))))


def check_lifted_operations(model, lifted, z, weight, atol, inverse_atol):
    """A lifted trial model's operations against its matrix M (``lifted``,
    built by hand): M z, M^T z, the norm-optimal step argmin ||z - M v||^2 +
    w ||v||^2 and the inverse M v = z at points 1..T (the last input moves
    nothing: it holds), and ||M||_2."""
    import numpy as np
    import pytest

    size = lifted.shape[0]
    np.testing.assert_allclose(model.apply(z), lifted @ z, rtol=1e-10, atol=atol)
    np.testing.assert_allclose(model.adjoint(z), lifted.T @ z, rtol=1e-10, atol=atol)
    direct = np.linalg.solve(lifted.T @ lifted + weight * np.eye(size), lifted.T @ z)
    found = model.norm_optimal(z, weight)
    np.testing.assert_allclose(found[:-1], direct[:-1], rtol=1e-9, atol=1e-12)
    assert found[-1] == found[-2]
    inverse = model.invert(z)
    np.testing.assert_allclose(
        inverse[:-1],
        np.linalg.solve(lifted[1:, :-1], z[1:]),
        rtol=1e-8,
        atol=inverse_atol,
    )
    assert inverse[-1] == inverse[-2]
    assert model.norm() == pytest.approx(np.linalg.norm(lifted, ord=2), rel=1e-9)
