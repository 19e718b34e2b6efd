"""A robot's model file as Drake can parse it: read (bounded), checked and
repaired as XML before Drake sees it, and its visual meshes pointed at coloured
conversions for drawing. No Drake here: :func:`prepared_model_text` and
:func:`coloured_visual_meshes` are what :func:`scilc_drake.systems.robot.add_robot`
loads; each repair is one warning line of the logger ``scilc_drake.systems.robot``
(the robot's, wherever the line is written).
"""

import copy
import logging
import re
import xml.etree.ElementTree as ElementTree
from pathlib import Path

import numpy as np

from scilc_drake.core.errors import InputError
from scilc_drake.core.files import read_user_file
from scilc_drake.systems import mesh_colours

_LOG = logging.getLogger("scilc_drake.systems.robot")
# the largest model file read (the largest URDF example-robot-data ships: 0.21 MB)
MAX_MODEL_BYTES = 50_000_000
# a package URL's name: package://NAME/...
PACKAGE_URL = re.compile(r"package://([^/\s\"'<>]+)/")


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
    match = PACKAGE_URL.match(uri)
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
