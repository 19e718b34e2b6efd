"""Any serial arm from a URDF or SDF in a MultibodyPlant, by configuration.

A :class:`RobotSpec` (a scenario entry) names the model file (a path or a
``package://NAME/...`` URL), the package folders, the base frame and its pose
in the world, the end-effector frame and a point fixed in it, and the joints
the task uses; :func:`add_robot` loads it into a plant, without the user
editing files:

- **Collision geometry is dropped** (``drop_collision_geometry``, the default):
  this simulation has no contact, and Drake's parser cannot make proximity
  geometry from the ``.stl``/``.dae`` collision meshes robot-description
  packages ship. The ``<collision>`` elements are removed from the XML before
  parsing (``AddModelsFromString``; relative mesh paths are made absolute
  first). Visual geometry stays, for Meshcat; for drawing (``coloured_meshes``,
  what :class:`~scilc_drake.systems.visualization.ArmScene` asks for) its
  ``.dae`` meshes are pointed at cached glTF conversions that keep their
  colours (:mod:`scilc_drake.systems.mesh_colours`).
- **Joints outside ``task_joints`` are welded** at ``fixed_joint_positions``
  (0 by default): the joint is removed from the plant and its two frames are
  welded at the pose that position gives. ``<mimic>`` couplers (the Panda's
  fingers) are removed with them: continuous-time simulation rejects
  constraints.
- **No actuators needed**: the controller's joint torques go through the
  plant's ``applied_generalized_force`` input, so a URDF without
  ``<transmission>`` elements works unchanged (and one with them too).
- **What Drake refuses in shipped files is repaired**, one warning line each
  (logger ``scilc_drake.systems.robot``): clashing material colours renamed (Kinova),
  ``<mimic>`` on fixed joints and transmissions of missing joints dropped
  (TALOS's arm), all-zero placeholder limits dropped (the double pendulum);
  see :func:`~scilc_drake.systems.robot_model.prepared_model_text`.
- **What Drake asserts on or would simulate into a divergence is refused**
  (:class:`~scilc_drake.core.errors.InputError`, one line): a joint's lower limit
  above its upper, a negative mass, a moving link without mass and inertia
  (a singular mass matrix, checked on a scratch plant).
- **Packages**: ``packages`` maps a name to a folder; the PyPI wheel
  ``example-robot-data`` is found by itself when installed (its URLs say
  ``package://example-robot-data/...``, its package.xml another name).

This module holds the spec, where its files are found and the loading into the
plant; :mod:`scilc_drake.systems.robot_model` prepares the model file's text
(the checks and repairs above, the coloured meshes).
"""

import contextlib
import importlib.metadata
import importlib.resources
import logging
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from pydrake.common.eigen_geometry import AngleAxis
from pydrake.math import RigidTransform, RollPitchYaw, RotationMatrix
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import Frame, ModelInstanceIndex

from scilc_drake.core.errors import InputError
from scilc_drake.core.files import describe_path
from scilc_drake.systems.robot_model import (
    PACKAGE_URL,
    coloured_visual_meshes,
    prepared_model_text,
)

# The paper's arm, inside the package (scilc_drake/urdf links to the top-level
# urdf/ folder in a checkout; a wheel holds a copy): found through the package
# whether it is installed, editable or run from the source tree.
BUNDLED_ARM = Path(
    str(importlib.resources.files("scilc_drake") / "urdf" / "two_link_arm.urdf")
)
MAX_COORDINATE = 1e6  # m (or deg): a base, an offset beyond this is a typo


def example_robot_data_folder() -> Path | None:
    """The share folder of the installed ``example-robot-data`` wheel, or None."""
    try:
        distribution = importlib.metadata.distribution("example-robot-data")
    except importlib.metadata.PackageNotFoundError:
        return None
    folder = Path(distribution.locate_file("cmeel.prefix/share/example-robot-data"))
    return folder if folder.is_dir() else None


# Packages found without a ``packages`` entry: name -> a function giving the folder.
KNOWN_PACKAGES = {"example-robot-data": example_robot_data_folder}
KNOWN_PACKAGE_HINTS = {"example-robot-data": "pip install example-robot-data"}


@dataclass
class RobotSpec:
    """Which arm, and how it is put in the world (a scenario's ``robot`` entry)."""

    # the arm's URDF or SDF: a file path or a package://NAME/... URL; empty is the
    # bundled paper arm (urdf/two_link_arm.urdf)
    model: str = ""
    # package name -> folder, for package:// URLs (example-robot-data is found
    # by itself when the wheel is installed)
    packages: dict[str, str] = field(default_factory=dict)
    # the frame welded to the world, at this position (m) and roll-pitch-yaw (deg)
    base_frame: str = "base"
    base_position_m: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    base_rpy_deg: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    # where the human holds the arm: a frame, and a point fixed in it (m)
    end_effector_frame: str = "end_effector"
    end_effector_offset_m: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    # the joints the task uses, in order; empty means every joint that moves.
    # Other joints are welded at fixed_joint_positions (rad or m; 0 if absent)
    task_joints: list[str] = field(default_factory=list)
    fixed_joint_positions: dict[str, float] = field(default_factory=dict)
    # joint angles (rad) that start the start point's inverse kinematics (they
    # pick the branch), one per task joint in the plant's order; empty: the
    # model's default positions
    start_joint_guess: list[float] = field(default_factory=list)
    # drop <collision> elements before parsing (no contact here; Drake cannot
    # make proximity geometry from .stl/.dae meshes)
    drop_collision_geometry: bool = True

    def validate(self) -> None:
        for name in ("base_position_m", "base_rpy_deg", "end_effector_offset_m"):
            values = getattr(self, name)
            if len(values) != 3 or not np.all(np.isfinite(values)):
                raise InputError(
                    f"robot.{name} needs three finite entries, got {values}"
                )
            if np.max(np.abs(values)) > MAX_COORDINATE:  # sums of them overflow
                raise InputError(
                    f"robot.{name} entries must be within +-{MAX_COORDINATE:g}, "
                    f"got {values}"
                )
        if not np.all(np.isfinite(self.start_joint_guess)):
            raise InputError("robot.start_joint_guess must be finite")
        for name, value in self.fixed_joint_positions.items():
            if not np.isfinite(value):
                raise InputError(
                    f"robot.fixed_joint_positions[{name!r}] must be finite"
                )
        if len(set(self.task_joints)) != len(self.task_joints):
            raise InputError(
                f"robot.task_joints lists a joint twice: {self.task_joints}"
            )
        if self.model and not self.model.startswith("package://"):
            _check_model_path(Path(self.model))
        if self.model and Path(self.model).suffix.lower() not in (".urdf", ".sdf"):
            raise InputError(
                f"robot model must be a .urdf or .sdf file, got {self.model}"
            )
        for name, folder in self.packages.items():
            if not Path(folder).is_dir():
                what = (
                    "folder not found" if not Path(folder).exists() else "not a folder"
                )
                raise InputError(f"robot.packages[{name!r}]: {what}: {folder}")


@dataclass
class Robot:
    """What :func:`add_robot` put into the plant.

    Attributes:
        model_instance: the arm's model instance.
        end_effector: the end-effector frame.
        end_effector_offset_m: the point P the human holds, in that frame (3,).
        joint_names: the task joints, in the plant's velocity order.
        model_path: the model file that was loaded.
    """

    model_instance: ModelInstanceIndex
    end_effector: Frame
    end_effector_offset_m: np.ndarray
    joint_names: list[str]
    model_path: Path


def _package_folders(spec: RobotSpec, names: set[str]) -> dict[str, Path]:
    folders = {name: Path(folder) for name, folder in spec.packages.items()}
    for name in sorted(names - set(folders)):
        finder = KNOWN_PACKAGES.get(name)
        folder = finder() if finder is not None else None
        if folder is None:
            hint = KNOWN_PACKAGE_HINTS.get(name)
            raise InputError(
                f"package://{name}/ is not known: "
                + (f"{hint}, or " if hint else "")
                + f"add it to robot.packages ({name}: FOLDER)"
            )
        folders[name] = folder
    return folders


def _resolve_model(spec: RobotSpec, folders: dict[str, Path]) -> Path:
    if not spec.model:
        return BUNDLED_ARM
    match = PACKAGE_URL.match(spec.model)
    if match:
        name = match.group(1)
        if name not in folders:
            folders.update(_package_folders(spec, {name}))
        path = folders[name] / spec.model[match.end() :]
    else:
        path = Path(spec.model)
    _check_model_path(path)
    return path


def _check_model_path(path: Path) -> None:
    """A model file that is there and regular; else one line saying what is."""
    what = describe_path(path)
    if what is not None:
        raise InputError(f"robot model {path} is {what}, not a file")
    if not path.is_file():
        raise InputError(f"robot model not found: {path}")


def _pose(position, rpy_deg) -> RigidTransform:
    return RigidTransform(
        RollPitchYaw(np.radians(rpy_deg)), np.asarray(position, float)
    )


def _frame(plant: MultibodyPlant, name: str, model, label: str, path: Path) -> Frame:
    if not plant.HasFrameNamed(name, model):
        names = sorted(
            plant.get_frame(index).name()
            for index in plant.GetFrameIndices(model)
            if plant.get_frame(index).name()
        )
        raise InputError(
            f"{path.name} has no frame named {name!r} ({label}); its frames: "
            + ", ".join(names)
        )
    return plant.GetFrameByName(name, model)


def _joint_pose(joint, position: float) -> RigidTransform:
    """X_FM of a 1-DOF joint at ``position`` (revolute: rad, prismatic: m)."""
    kind = joint.type_name()
    if kind in ("revolute", "continuous"):
        return RigidTransform(
            RotationMatrix(AngleAxis(position, joint.revolute_axis()))
        )
    if kind == "prismatic":
        return RigidTransform(position * joint.translation_axis())
    if position == 0.0:
        return RigidTransform()
    raise InputError(f"joint {joint.name()!r} ({kind}) can only be welded at 0")


def add_robot(
    plant: MultibodyPlant, spec: RobotSpec, coloured_meshes: bool = False
) -> Robot:
    """Load ``spec``'s arm into ``plant`` (before Finalize); see the module docstring.

    The arm is also loaded into a scratch plant, finalized there, and its mass
    matrix checked: a moving link without mass and inertia (the mass matrix
    singular) is refused here rather than found as a diverged simulation.

    Args:
        coloured_meshes: point the visual ``.dae`` meshes at cached glTF
            conversions that keep their colours in Meshcat
            (:mod:`scilc_drake.systems.mesh_colours`; for drawing only: the
            simulated plant keeps the model as it is).

    Raises:
        InputError: with one line naming what is wrong (file, package, frame,
            joint, link; the names that exist where a name is missing).
    """
    spec.validate()
    folders = {name: Path(folder) for name, folder in spec.packages.items()}
    path = _resolve_model(spec, folders)
    text, mimics = prepared_model_text(path, spec.drop_collision_geometry)
    folders.update(
        _package_folders(spec, set(PACKAGE_URL.findall(text)) - set(folders))
    )
    if coloured_meshes:
        text = coloured_visual_meshes(text, path, folders)
    with _drake_refusals(path):
        robot = _load(plant, spec, path, text, mimics, folders)
        scratch = MultibodyPlant(0.0)
        drake_log = logging.getLogger("drake")
        level = drake_log.level
        drake_log.setLevel(logging.ERROR)  # its parser's warnings were shown once
        try:
            _load(scratch, spec, path, text, mimics, folders)
        finally:
            drake_log.setLevel(level)
        try:
            scratch.Finalize()
        except Exception as error:  # Drake's checks of the assembled model
            message = " ".join(str(error).split())
            raise InputError(f"robot model {path.name}: {message[:300]}") from None
        _check_mass_matrix(scratch, path)
    return robot


@contextlib.contextmanager
def _drake_refusals(path: Path):
    """Drake's failed assertions on a model (pydrake raises them as SystemExit,
    "Failure at ...": a box of size 0, a non-finite pose) as one line."""
    try:
        yield
    except SystemExit as error:
        message = " ".join(str(error).split())
        if not message.startswith("Failure at"):
            raise
        condition = message.split(": condition ", 1)[-1]
        raise InputError(
            f"robot model {path.name}: Drake refused it ({condition[:200]})"
        ) from None


def _check_mass_matrix(plant: MultibodyPlant, path: Path) -> None:
    """Refuse a singular mass matrix (at the default posture), naming the joint."""
    if plant.num_velocities() == 0:
        return
    M = plant.CalcMassMatrix(plant.CreateDefaultContext())
    eigenvalues = np.linalg.eigvalsh(M)
    if eigenvalues[-1] > 0 and eigenvalues[0] > 1e-10 * eigenvalues[-1]:
        return
    joints = {}
    for index in plant.GetJointIndices():
        joint = plant.get_joint(index)
        for k in range(joint.num_velocities()):
            joints[joint.velocity_start() + k] = joint
    column = int(np.argmin(np.diag(M) / max(eigenvalues[-1], 1e-300)))
    joint = joints[column]
    moved = map(plant.get_body, plant.GetBodiesKinematicallyAffectedBy([joint.index()]))
    massless = sorted(body.name() for body in moved if body.default_mass() == 0.0)
    raise InputError(
        f"robot model {path.name}: the mass matrix is singular: what joint "
        f"{joint.name()!r} moves has no mass or inertia"
        + (f" (massless links: {', '.join(massless)})" if massless else "")
        + "; give the moving links a positive mass and inertia"
    )


def _load(
    plant: MultibodyPlant,
    spec: RobotSpec,
    path: Path,
    text: str,
    mimics: dict,
    folders: dict[str, Path],
) -> Robot:
    parser = Parser(plant)
    for name, folder in folders.items():
        if not Path(folder).is_dir():
            raise InputError(f"package {name!r}: folder not found: {folder}")
        if not parser.package_map().Contains(name):
            parser.package_map().Add(name, str(folder))
    file_type = "sdf" if path.suffix.lower() == ".sdf" else "urdf"
    try:
        models = parser.AddModelsFromString(text, file_type)
    except Exception as error:  # Drake's parser: RuntimeError with its diagnostics
        message = " ".join(str(error).split())
        raise InputError(f"cannot load robot model {path}: {message[:300]}") from None
    if len(models) != 1:
        raise InputError(f"{path} holds {len(models)} models; one arm is needed")
    (model,) = models
    base = _frame(plant, spec.base_frame, model, "robot.base_frame", path)
    end_effector = _frame(
        plant, spec.end_effector_frame, model, "robot.end_effector_frame", path
    )
    moving = [
        plant.get_joint(index)
        for index in plant.GetJointIndices(model)
        if plant.get_joint(index).num_positions() > 0
    ]
    moving_names = [joint.name() for joint in moving]
    task = list(spec.task_joints) or moving_names
    for name in [*task, *spec.fixed_joint_positions]:
        if name not in moving_names:
            raise InputError(
                f"{path.name} has no moving joint named {name!r}; its joints: "
                + ", ".join(moving_names)
            )
    for name in task:
        if name in mimics or name in mimics.values():
            partner = mimics.get(name) or next(
                k for k, v in mimics.items() if v == name
            )
            if partner in task:
                raise InputError(
                    f"joints {name!r} and {partner!r} are coupled by <mimic>, which "
                    "continuous-time simulation cannot keep: leave one out of "
                    "robot.task_joints"
                )
    for name in spec.fixed_joint_positions:
        if name in task:
            raise InputError(
                f"joint {name!r} is in task_joints and fixed_joint_positions"
            )
    for joint in moving:
        if joint.name() in task and joint.num_velocities() != 1:
            raise InputError(
                f"task joint {joint.name()!r} is a {joint.type_name()} joint; "
                "only 1-DOF (revolute, prismatic) joints can be task joints"
            )
    for constraint in list(plant.GetConstraintIds()):  # <mimic> couplers
        plant.RemoveConstraint(constraint)
    for joint in moving:
        if joint.name() in task:
            continue
        position = float(spec.fixed_joint_positions.get(joint.name(), 0.0))
        lower, upper = joint.position_lower_limits(), joint.position_upper_limits()
        if lower.size == 1 and not lower[0] <= position <= upper[0]:
            where = (
                f"robot.fixed_joint_positions[{joint.name()!r}] {position:g}"
                if joint.name() in spec.fixed_joint_positions
                else f"joint {joint.name()!r}, welded at 0 (not in task_joints),"
            )
            raise InputError(
                f"{where} is outside its limits [{lower[0]:g}, {upper[0]:g}]"
            )
        X_FM = _joint_pose(joint, position)
        parent, child = joint.frame_on_parent(), joint.frame_on_child()
        # its <transmission>'s actuator first: RemoveJoint refuses a joint that
        # has one (GetJointActuatorIndices(model) is empty before Finalize)
        for actuator_index in plant.GetJointActuatorIndices():
            actuator = plant.get_joint_actuator(actuator_index)
            if actuator.joint().index() == joint.index():
                plant.RemoveJointActuator(actuator)
        plant.RemoveJoint(joint)
        # X_PC = X_PF X_FM (X_CM = I: Drake's joint frames)
        plant.WeldFrames(parent, child, X_FM)
    welded = {body.index() for body in plant.GetBodiesWeldedTo(plant.world_body())}
    if base.body().index() in welded:  # the model welds itself (a 'world' link)
        if any(spec.base_position_m) or any(spec.base_rpy_deg):
            raise InputError(
                f"{path.name} welds {spec.base_frame!r} to the world itself; "
                "robot.base_position_m and base_rpy_deg must stay 0"
            )
    else:
        try:
            plant.WeldFrames(
                plant.world_frame(),
                base,
                _pose(spec.base_position_m, spec.base_rpy_deg),
            )
        except Exception as error:
            message = " ".join(str(error).split())
            raise InputError(
                f"cannot weld robot.base_frame {spec.base_frame!r} to the world: "
                f"{message[:200]}"
            ) from None
    order = [name for name in moving_names if name in task]
    return Robot(
        model, end_effector, np.asarray(spec.end_effector_offset_m, float), order, path
    )
