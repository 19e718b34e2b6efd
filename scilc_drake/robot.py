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
  first). Visual geometry stays, for Meshcat.
- **Joints outside ``task_joints`` are welded** at ``fixed_joint_positions``
  (0 by default): the joint is removed from the plant and its two frames are
  welded at the pose that position gives. ``<mimic>`` couplers (the Panda's
  fingers) are removed with them: continuous-time simulation rejects
  constraints.
- **No actuators needed**: the controller's joint torques go through the
  plant's ``applied_generalized_force`` input, so a URDF without
  ``<transmission>`` elements works unchanged (and one with them too).
- **Packages**: ``packages`` maps a name to a folder; the PyPI wheel
  ``example-robot-data`` is found by itself when installed (its URLs say
  ``package://example-robot-data/...``, its package.xml another name).
"""

import importlib.metadata
import importlib.resources
import re
import xml.etree.ElementTree as ElementTree
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from pydrake.common.eigen_geometry import AngleAxis
from pydrake.math import RigidTransform, RollPitchYaw, RotationMatrix
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import Frame, ModelInstanceIndex

# The paper's arm, inside the package (scilc_drake/urdf links to the top-level
# urdf/ folder in a checkout; a wheel holds a copy): found through the package
# whether it is installed, editable or run from the source tree.
BUNDLED_ARM = Path(
    str(importlib.resources.files("scilc_drake") / "urdf" / "two_link_arm.urdf")
)
_PACKAGE_URL = re.compile(r"package://([^/\s\"'<>]+)/")


def _example_robot_data_folder() -> Path | None:
    """The share folder of the installed ``example-robot-data`` wheel, or None."""
    try:
        distribution = importlib.metadata.distribution("example-robot-data")
    except importlib.metadata.PackageNotFoundError:
        return None
    folder = Path(distribution.locate_file("cmeel.prefix/share/example-robot-data"))
    return folder if folder.is_dir() else None


# Packages found without a ``packages`` entry: name -> a function giving the folder.
KNOWN_PACKAGES = {"example-robot-data": _example_robot_data_folder}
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
    # drop <collision> elements before parsing (no contact here; Drake cannot
    # make proximity geometry from .stl/.dae meshes)
    drop_collision_geometry: bool = True

    def validate(self) -> None:
        for name in ("base_position_m", "base_rpy_deg", "end_effector_offset_m"):
            values = getattr(self, name)
            if len(values) != 3 or not np.all(np.isfinite(values)):
                raise ValueError(
                    f"robot.{name} needs three finite entries, got {values}"
                )
        for name, value in self.fixed_joint_positions.items():
            if not np.isfinite(value):
                raise ValueError(
                    f"robot.fixed_joint_positions[{name!r}] must be finite"
                )
        if len(set(self.task_joints)) != len(self.task_joints):
            raise ValueError(
                f"robot.task_joints lists a joint twice: {self.task_joints}"
            )
        if self.model and not self.model.startswith("package://"):
            path = Path(self.model)
            if not path.is_file():
                raise ValueError(f"robot model not found: {path}")
        if self.model and Path(self.model).suffix.lower() not in (".urdf", ".sdf"):
            raise ValueError(
                f"robot model must be a .urdf or .sdf file, got {self.model}"
            )
        for name, folder in self.packages.items():
            if not Path(folder).is_dir():
                raise ValueError(
                    f"robot.packages[{name!r}]: folder not found: {folder}"
                )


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
            raise ValueError(
                f"package://{name}/ is not known: "
                + (f"{hint}, or " if hint else "")
                + f"add it to robot.packages ({name}: FOLDER)"
            )
        folders[name] = folder
    return folders


def _resolve_model(spec: RobotSpec, folders: dict[str, Path]) -> Path:
    if not spec.model:
        return BUNDLED_ARM
    match = _PACKAGE_URL.match(spec.model)
    if match:
        name = match.group(1)
        if name not in folders:
            folders.update(_package_folders(spec, {name}))
        path = folders[name] / spec.model[match.end() :]
    else:
        path = Path(spec.model)
    if not path.is_file():
        raise ValueError(f"robot model not found: {path}")
    return path


def _local_tag(element: ElementTree.Element) -> str:
    return element.tag.rsplit("}", 1)[-1]


def prepared_model_text(path: Path, drop_collision_geometry: bool) -> tuple[str, dict]:
    """The model's XML with collisions dropped and relative mesh paths made absolute.

    Returns (text, mimics): mimics maps a joint name to the joint it mimics.

    Raises:
        ValueError: the file is not readable XML.
    """
    try:
        root = ElementTree.fromstring(path.read_bytes())
    except ElementTree.ParseError as error:
        raise ValueError(f"robot model {path} is not valid XML ({error})") from None
    except OSError as error:
        raise ValueError(f"cannot read robot model {path}: {error.strerror}") from None
    if _local_tag(root) not in ("robot", "sdf"):
        raise ValueError(
            f"robot model {path} is neither URDF (<robot>) nor SDF (<sdf>): "
            f"its root element is <{_local_tag(root)}>"
        )
    folder = path.resolve().parent
    mimics = {}
    for parent in root.iter():
        for child in list(parent):
            tag = _local_tag(child)
            if drop_collision_geometry and tag == "collision":
                parent.remove(child)
            elif tag == "safety_controller":  # ROS's; Drake ignores it with a warning
                parent.remove(child)
            elif tag == "mesh" and "filename" in child.attrib:  # URDF
                child.set("filename", _absolute_uri(child.get("filename"), folder))
            elif tag == "uri" and child.text and _local_tag(parent) == "mesh":  # SDF
                child.text = _absolute_uri(child.text.strip(), folder)
            elif tag == "mimic" and _local_tag(parent) == "joint":
                mimics[parent.get("name")] = child.get("joint")
    return ElementTree.tostring(root, encoding="unicode"), mimics


def _absolute_uri(uri: str, folder: Path) -> str:
    if "://" in uri or uri.startswith("/"):
        return uri
    return str(folder / uri)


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
        raise ValueError(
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
    raise ValueError(f"joint {joint.name()!r} ({kind}) can only be welded at 0")


def add_robot(plant: MultibodyPlant, spec: RobotSpec) -> Robot:
    """Load ``spec``'s arm into ``plant`` (before Finalize); see the module docstring.

    Raises:
        ValueError: with one line naming what is wrong (file, package, frame,
            joint; the names that exist where a name is missing).
    """
    spec.validate()
    folders = {name: Path(folder) for name, folder in spec.packages.items()}
    path = _resolve_model(spec, folders)
    text, mimics = prepared_model_text(path, spec.drop_collision_geometry)
    folders.update(
        _package_folders(spec, set(_PACKAGE_URL.findall(text)) - set(folders))
    )
    parser = Parser(plant)
    for name, folder in folders.items():
        if not Path(folder).is_dir():
            raise ValueError(f"package {name!r}: folder not found: {folder}")
        if not parser.package_map().Contains(name):
            parser.package_map().Add(name, str(folder))
    file_type = "sdf" if path.suffix.lower() == ".sdf" else "urdf"
    try:
        models = parser.AddModelsFromString(text, file_type)
    except Exception as error:  # Drake's parser: RuntimeError with its diagnostics
        message = " ".join(str(error).split())
        raise ValueError(f"cannot load robot model {path}: {message[:300]}") from None
    if len(models) != 1:
        raise ValueError(f"{path} holds {len(models)} models; one arm is needed")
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
            raise ValueError(
                f"{path.name} has no moving joint named {name!r}; its joints: "
                + ", ".join(moving_names)
            )
    for name in task:
        if name in mimics or name in mimics.values():
            partner = mimics.get(name) or next(
                k for k, v in mimics.items() if v == name
            )
            if partner in task:
                raise ValueError(
                    f"joints {name!r} and {partner!r} are coupled by <mimic>, which "
                    "continuous-time simulation cannot keep: leave one out of "
                    "robot.task_joints"
                )
    for name in spec.fixed_joint_positions:
        if name in task:
            raise ValueError(
                f"joint {name!r} is in task_joints and fixed_joint_positions"
            )
    for joint in moving:
        if joint.name() in task and joint.num_velocities() != 1:
            raise ValueError(
                f"task joint {joint.name()!r} is a {joint.type_name()} joint; "
                "only 1-DOF (revolute, prismatic) joints can be task joints"
            )
    for constraint in list(plant.GetConstraintIds()):  # <mimic> couplers
        plant.RemoveConstraint(constraint)
    for joint in moving:
        if joint.name() in task:
            continue
        position = float(spec.fixed_joint_positions.get(joint.name(), 0.0))
        X_FM = _joint_pose(joint, position)
        parent, child = joint.frame_on_parent(), joint.frame_on_child()
        for actuator_index in plant.GetJointActuatorIndices(model):
            if (
                plant.get_joint_actuator(actuator_index).joint().index()
                == joint.index()
            ):
                plant.RemoveJointActuator(plant.get_joint_actuator(actuator_index))
        plant.RemoveJoint(joint)
        # X_PC = X_PF X_FM (X_CM = I: Drake's joint frames)
        plant.WeldFrames(parent, child, X_FM)
    welded = {body.index() for body in plant.GetBodiesWeldedTo(plant.world_body())}
    if base.body().index() in welded:  # the model welds itself (a 'world' link)
        if any(spec.base_position_m) or any(spec.base_rpy_deg):
            raise ValueError(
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
            raise ValueError(
                f"cannot weld robot.base_frame {spec.base_frame!r} to the world: "
                f"{message[:200]}"
            ) from None
    order = [name for name in moving_names if name in task]
    return Robot(
        model, end_effector, np.asarray(spec.end_effector_offset_m, float), order, path
    )
