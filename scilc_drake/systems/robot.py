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
  see :func:`prepared_model_text`.
- **What Drake asserts on or would simulate into a divergence is refused**
  (:class:`~scilc_drake.core.errors.InputError`, one line): a joint's lower limit
  above its upper, a negative mass, a moving link without mass and inertia
  (a singular mass matrix, checked on a scratch plant).
- **Packages**: ``packages`` maps a name to a folder; the PyPI wheel
  ``example-robot-data`` is found by itself when installed (its URLs say
  ``package://example-robot-data/...``, its package.xml another name).
"""

import contextlib
import copy
import importlib.metadata
import importlib.resources
import logging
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

from scilc_drake.core.errors import InputError
from scilc_drake.core.files import describe_path, read_user_file
from scilc_drake.systems import mesh_colours

# The paper's arm, inside the package (scilc_drake/urdf links to the top-level
# urdf/ folder in a checkout; a wheel holds a copy): found through the package
# whether it is installed, editable or run from the source tree.
BUNDLED_ARM = Path(
    str(importlib.resources.files("scilc_drake") / "urdf" / "two_link_arm.urdf")
)
_LOG = logging.getLogger(__name__)
# the largest model file read (the largest URDF example-robot-data ships: 0.21 MB)
MAX_MODEL_BYTES = 50_000_000
MAX_COORDINATE = 1e6  # m (or deg): a base, an offset beyond this is a typo
_PACKAGE_URL = re.compile(r"package://([^/\s\"'<>]+)/")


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
    match = _PACKAGE_URL.match(spec.model)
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


def _local_tag(element: ElementTree.Element) -> str:
    return element.tag.rsplit("}", 1)[-1]


# URDF joint types with one degree of freedom (the ones <mimic> can couple)
_ONE_DOF_JOINTS = ("revolute", "continuous", "prismatic")


def prepared_model_text(path: Path, drop_collision_geometry: bool) -> tuple[str, dict]:
    """The model's XML as Drake can parse it, and its ``<mimic>`` couplings.

    Collisions are dropped (``drop_collision_geometry``), ROS's
    ``<safety_controller>`` too, and relative mesh paths made absolute
    (``file://`` URIs: Drake parses the text as a string). What Drake would
    refuse in files robot-description packages ship is repaired, each repair
    logged as one warning line (logger ``scilc_drake.systems.robot``):

    - a material name defined twice with different colours (Kinova's
      ``carbon_fiber``): the later colours get new names (``NAME_2``, ...);
      a material used by name but never defined is dropped (Drake's default
      colour);
    - a ``<transmission>`` naming a joint the file does not hold (TALOS's
      arm): removed (no actuator is needed);
    - a ``<limit>`` of zeros only (an exporter's placeholder: the double
      pendulum's), and a continuous joint's lower/upper: removed (Drake would
      hold the joint at 0);
    - ``<mimic>`` on a joint that does not move (TALOS's gripper: fixed
      joints) or that names a joint which does not exist or does not move:
      removed (continuous-time simulation drops the couplers anyway).

    Returns (text, mimics): mimics maps a joint name to the joint it mimics.

    Raises:
        InputError: the file is not readable XML, or a value in it is wrong:
            a joint's lower limit above its upper limit, a negative or
            non-finite mass.
    """
    data = read_user_file(path, "robot model", MAX_MODEL_BYTES, binary=True)
    try:
        root = ElementTree.fromstring(data)
    except ElementTree.ParseError as error:
        raise InputError(f"robot model {path} is not valid XML ({error})") from None
    if _local_tag(root) not in ("robot", "sdf"):
        raise InputError(
            f"robot model {path} is neither URDF (<robot>) nor SDF (<sdf>): "
            f"its root element is <{_local_tag(root)}>"
        )
    _check_values(root, path)
    changes: list[str] = []
    folder = path.resolve().parent
    mimics = {}
    if _local_tag(root) == "robot":
        _repair_materials(root, changes)
        mimics = _repair_mimics(root, changes)
        _repair_transmissions(root, changes)
        _repair_limits(root, changes)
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
    for change in changes:
        _LOG.warning(f"robot model {path.name}: {change}")
    return ElementTree.tostring(root, encoding="unicode"), mimics


def _number(text, what: str, path: Path) -> float:
    try:
        return float(text)
    except (TypeError, ValueError):
        raise InputError(
            f"robot model {path.name}: {what} is not a number: {text!r}"
        ) from None


def _check_values(root: ElementTree.Element, path: Path) -> None:
    """Joint limits in order and masses >= 0, before Drake sees them (it asserts)."""
    for joint in root.iter():
        if _local_tag(joint) != "joint":
            continue
        name = joint.get("name")
        for limit in joint.iter():
            if _local_tag(limit) != "limit":
                continue
            if "lower" in limit.attrib or "upper" in limit.attrib:  # URDF
                lower = limit.get("lower", "0")
                upper = limit.get("upper", "0")
            else:  # SDF: <axis><limit><lower>..</lower><upper>..</upper>
                values = {_local_tag(c): c.text for c in limit}
                if "lower" not in values or "upper" not in values:
                    continue
                lower, upper = values["lower"], values["upper"]
            lower = _number(lower, f"joint {name!r}'s lower limit", path)
            upper = _number(upper, f"joint {name!r}'s upper limit", path)
            if lower > upper:
                raise InputError(
                    f"robot model {path.name}: joint {name!r} has its lower limit "
                    f"{lower:g} above its upper limit {upper:g}"
                )
    for link in root.iter():
        if _local_tag(link) != "link":
            continue
        for mass in link.iter():
            if _local_tag(mass) != "mass":
                continue
            text = mass.get("value") if "value" in mass.attrib else mass.text
            value = _number(text, f"link {link.get('name')!r}'s mass", path)
            if not np.isfinite(value) or value < 0:
                raise InputError(
                    f"robot model {path.name}: link {link.get('name')!r} has mass "
                    f"{value:g} kg; a mass must be finite and >= 0"
                )
        for inertia in link.iter():
            if _local_tag(inertia) == "inertia":
                _check_inertia(inertia, f"link {link.get('name')!r}", path)


INERTIA_KEYS = ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")


def _check_inertia(element: ElementTree.Element, what: str, path: Path) -> None:
    """An <inertia> a physical body could have (URDF attributes, SDF children):
    principal moments >= 0, none above the sum of the other two. Drake warns
    and replaces one that is not (the run would use another body than the
    file's): here it is refused."""
    given = dict(element.attrib)
    given.update({_local_tag(child): child.text for child in element})
    i = {
        key: _number(given.get(key, 0.0), f"{what}'s {key}", path)
        for key in INERTIA_KEYS
    }
    matrix = np.array([[i["ixx"], i["ixy"], i["ixz"]],
                       [i["ixy"], i["iyy"], i["iyz"]],
                       [i["ixz"], i["iyz"], i["izz"]]])  # fmt: skip
    if not np.all(np.isfinite(matrix)):
        raise InputError(f"robot model {path.name}: {what}'s inertia is not finite")
    moments = np.linalg.eigvalsh(matrix)
    tolerance = 1e-9 * max(float(np.max(np.abs(moments))), 1e-300)
    if moments[0] < -tolerance or moments[2] > moments[0] + moments[1] + tolerance:
        raise InputError(
            f"robot model {path.name}: {what}'s inertia (principal moments "
            f"{', '.join(f'{m:.4g}' for m in moments)} kg m^2) is no physical "
            "body's: each must be >= 0 and at most the sum of the other two"
        )


def _material_key(material: ElementTree.Element) -> tuple | None:
    """What a <material> defines (colour, texture), or None for a reference."""
    color = material.find("color")
    texture = material.find("texture")
    if color is None and texture is None:
        return None
    rgba = None
    if color is not None:
        try:
            rgba = tuple(float(x) for x in color.get("rgba", "").split())
        except ValueError:
            rgba = color.get("rgba")
    return (rgba, None if texture is None else texture.get("filename"))


def _repair_materials(root: ElementTree.Element, changes: list[str]) -> None:
    """Unique names for clashing material definitions; drop undefined references.

    Drake reads the robot's top-level materials first, then the visuals' in
    document order; a later definition of a name with another colour is an
    error there, as is a reference to a name nothing defines.
    """
    top = [m for m in root if m.tag == "material"]
    visuals = [
        (visual, m)
        for visual in root.iter("visual")
        for m in visual
        if m.tag == "material"
    ]
    ordered = [(root, m) for m in top] + visuals
    defined: dict[str, tuple] = {}
    renamed: dict[tuple, str] = {}
    for _, material in ordered:
        name, key = material.get("name"), _material_key(material)
        if name and key is not None:
            defined.setdefault(name, key)
    taken = set(defined)
    seen: dict[str, tuple] = {}
    for parent, material in ordered:
        name, key = material.get("name"), _material_key(material)
        if not name:
            continue
        if key is None:
            if name not in defined:
                parent.remove(material)
                changes.append(
                    f"material {name!r} is used but never defined: dropped "
                    "(Drake's default colour)"
                )
            elif name not in seen:  # used before its definition: make it one
                first = next(
                    m
                    for _, m in ordered
                    if m.get("name") == name and _material_key(m) == defined[name]
                )
                for element in first:
                    material.append(copy.deepcopy(element))
                seen[name] = defined[name]
            continue
        if name not in seen:
            seen[name] = key
            continue
        if key == seen[name]:
            continue
        if (name, key) not in renamed:
            k = 2
            while f"{name}_{k}" in taken:
                k += 1
            renamed[(name, key)] = f"{name}_{k}"
            taken.add(f"{name}_{k}")
            changes.append(
                f"material {name!r} is defined twice with different colours: "
                f"the later one is renamed {renamed[(name, key)]!r}"
            )
        material.set("name", renamed[(name, key)])


def _repair_mimics(root: ElementTree.Element, changes: list[str]) -> dict:
    """Drop <mimic> that Drake refuses; the remaining couplings, joint -> leader."""
    kinds = {joint.get("name"): joint.get("type") for joint in root.findall("joint")}
    mimics = {}
    for joint in root.findall("joint"):
        for mimic in joint.findall("mimic"):
            name, leader = joint.get("name"), mimic.get("joint")
            if kinds.get(name) not in _ONE_DOF_JOINTS:
                reason = f"joint {name!r} is {kinds.get(name)}"
            elif leader not in kinds:
                reason = f"it names joint {leader!r}, which does not exist"
            elif kinds[leader] not in _ONE_DOF_JOINTS:
                reason = f"it names joint {leader!r}, which is {kinds[leader]}"
            else:
                mimics[name] = leader
                continue
            joint.remove(mimic)
            changes.append(f"<mimic> of joint {name!r} removed: {reason}")
    return mimics


def _repair_transmissions(root: ElementTree.Element, changes: list[str]) -> None:
    """Drop a <transmission> naming a joint the file does not hold (TALOS's arm).

    No actuator is needed here (the torques go through the plant's
    applied_generalized_force input); Drake refuses such a transmission.
    """
    joints = {joint.get("name") for joint in root.findall("joint")}
    for transmission in root.findall("transmission"):
        missing = [
            joint.get("name")
            for joint in transmission.findall("joint")
            if joint.get("name") not in joints
        ]
        if missing:
            root.remove(transmission)
            changes.append(
                f"<transmission> {transmission.get('name')!r} removed: it names "
                f"joint {missing[0]!r}, which the file does not hold"
            )


def _repair_limits(root: ElementTree.Element, changes: list[str]) -> None:
    """Limits Drake reads but the URDF does not mean (it would hold the joint at 0).

    A ``<limit>`` whose every attribute is 0 (lower, upper, effort, velocity:
    the placeholder CAD exporters write, the double pendulum's) is removed;
    a continuous joint's lower/upper are dropped (URDF: it has no position
    limits; Drake reads them).
    """
    for joint in root.findall("joint"):
        name = joint.get("name")
        for limit in joint.findall("limit"):
            values = [limit.get(key, "0") for key in limit.attrib]
            try:
                placeholder = all(float(value) == 0.0 for value in values)
            except ValueError:
                continue
            if placeholder and values:
                joint.remove(limit)
                changes.append(
                    f"joint {name!r}: its <limit> is all zeros (an exporter's "
                    "placeholder, it would hold the joint at 0): removed, unlimited"
                )
            elif joint.get("type") == "continuous" and (
                "lower" in limit.attrib or "upper" in limit.attrib
            ):
                limit.attrib.pop("lower", None)
                limit.attrib.pop("upper", None)
                changes.append(
                    f"continuous joint {name!r}: its lower/upper limits dropped "
                    "(a continuous joint has none)"
                )


_WARNED: set[str] = set()  # warning lines already logged (once per process)


def _warn_once(message: str) -> None:
    if message not in _WARNED:
        _WARNED.add(message)
        _LOG.warning(message)


def _uri_path(uri: str, folders: dict[str, Path]) -> Path | None:
    """The file a ``file://`` or ``package://`` mesh URI names (None: another)."""
    if uri.startswith("file://"):
        return Path(uri[len("file://") :])
    match = _PACKAGE_URL.match(uri)
    if match and match.group(1) in folders:
        return folders[match.group(1)] / uri[match.end() :]
    return None


def coloured_visual_meshes(text: str, path: Path, folders: dict[str, Path]) -> str:
    """``text`` (a prepared model) with its visual ``.dae`` meshes pointed at
    glTF conversions that keep their colours in Meshcat.

    See :mod:`scilc_drake.systems.mesh_colours`: turned off by
    ``SCILC_MESH_COLOURS=0``; without trimesh, or for a mesh that is not
    converted, the ``.dae`` stays (grey), with one warning line per model.
    Collision meshes are never touched.
    """
    if not mesh_colours.enabled():
        return text
    root = ElementTree.fromstring(text)
    meshes = []  # (element, its URI, whether the URI is the element's text)
    for visual in root.iter():
        if _local_tag(visual) != "visual":
            continue
        for mesh in visual.iter():
            if _local_tag(mesh) != "mesh":
                continue
            if "filename" in mesh.attrib:  # URDF
                meshes.append((mesh, mesh.get("filename"), False))
            for uri in mesh:  # SDF
                if _local_tag(uri) == "uri" and uri.text:
                    meshes.append((uri, uri.text.strip(), True))
    meshes = [m for m in meshes if m[1].lower().endswith(".dae")]
    if not meshes:
        return text
    missing = mesh_colours.missing_converter()
    if missing is not None:
        _warn_once(
            f"robot model {path.name}: {len(meshes)} visual .dae meshes drawn "
            f"without their colours (grey): {missing}"
        )
        return text
    converted: dict[Path, Path] = {}
    failures = []
    for element, uri, is_text in meshes:
        source = _uri_path(uri, folders)
        if source is None:
            failures.append((uri, f"{uri}: not a file:// or package:// URI"))
            continue
        if source not in converted:
            try:
                converted[source] = mesh_colours.coloured_mesh(source)
            except mesh_colours.ConversionError as error:
                failures.append((uri, str(error)))
                continue
        target = "file://" + str(converted[source])
        if is_text:
            element.text = target
        else:
            element.set("filename", target)
    if failures:
        _warn_once(
            f"robot model {path.name}: " + mesh_colours.describe_failures(failures)
        )
    if not converted:
        return text
    return ElementTree.tostring(root, encoding="unicode")


def _absolute_uri(uri: str, folder: Path) -> str:
    """A mesh URI Drake resolves when parsing a string: package://, or file://."""
    if "://" in uri:
        return uri
    return "file://" + str(folder / uri)  # folder / "/abs" is "/abs"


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
        _package_folders(spec, set(_PACKAGE_URL.findall(text)) - set(folders))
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
