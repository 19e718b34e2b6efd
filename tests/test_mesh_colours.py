"""The Panda's .dae visuals as cached glTF in their own colours (no browser, no
Meshcat server): the colours and the placement read independently from the
.dae's XML, the cache reused, a corrupt entry rebuilt, the size bound, two
processes at once, the switch, the old behaviour without trimesh, and the
dynamics unchanged. The browser's view of it is in test_meshcat.py."""

import base64
import json
import logging
import os
import subprocess
import sys
import tracemalloc
import xml.etree.ElementTree as ElementTree
from pathlib import Path

import numpy as np
import pytest

from scilc_drake.systems import mesh_colours
from scilc_drake.systems.robot import (
    RobotSpec,
    _package_folders,
    example_robot_data_folder,
)
from scilc_drake.systems.robot_model import coloured_visual_meshes, prepared_model_text

REPO = Path(__file__).resolve().parent.parent
ROBOTS = example_robot_data_folder()
if ROBOTS is None or mesh_colours.missing_converter() is not None:
    if os.environ.get("SCILC_REQUIRE_ROBOTS"):
        raise RuntimeError("SCILC_REQUIRE_ROBOTS is set but the robots extra is not")
    pytest.skip("the 'robots' extra is not installed", allow_module_level=True)
PANDA = ROBOTS / "robots" / "panda_description"
VISUAL = PANDA / "meshes" / "visual"
COLLADA = "{http://www.collada.org/2005/11/COLLADASchema}"


@pytest.fixture(autouse=True)
def own_cache(tmp_path, monkeypatch):
    """Every test converts into its own cache folder, with the switch unset."""
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    monkeypatch.delenv(mesh_colours.ENVIRONMENT_SWITCH, raising=False)
    return tmp_path / "cache" / "scilc-drake" / "meshes"


def dae_diffuse_colours(path: Path) -> set[tuple]:
    """The diffuse colours of the .dae's effects, read from its XML (8 bits:
    trimesh keeps colours as bytes, 0.25 becomes 64/255)."""
    root = ElementTree.parse(path).getroot()
    colours = set()
    for effect in root.iter(f"{COLLADA}effect"):
        for diffuse in effect.iter(f"{COLLADA}diffuse"):
            for colour in diffuse.iter(f"{COLLADA}color"):
                colours.add(tuple(round(255 * float(v)) for v in colour.text.split()))
    return colours


def gltf_colours(gltf: dict) -> set[tuple]:
    """The base colours of the materials the glTF's primitives use (8 bits)."""
    used = {
        primitive["material"]
        for mesh in gltf["meshes"]
        for primitive in mesh["primitives"]
    }
    return {
        tuple(
            round(255 * v)
            for v in gltf["materials"][m]["pbrMetallicRoughness"]["baseColorFactor"]
        )
        for m in used
    }


def dae_bounds(path: Path) -> np.ndarray:
    """(2, 3) bounds of the .dae's vertices as Meshcat draws them: each node's
    matrices applied, the root's <up_axis> and <unit> not (meshcat.js)."""
    root = ElementTree.parse(path).getroot()
    positions = {}
    for geometry in root.iter(f"{COLLADA}geometry"):
        mesh = geometry.find(f"{COLLADA}mesh")
        vertices = mesh.find(f"{COLLADA}vertices")
        source_id = vertices.find(f"{COLLADA}input[@semantic='POSITION']").get("source")
        for source in mesh.findall(f"{COLLADA}source"):
            if source.get("id") == source_id[1:]:
                values = source.find(f"{COLLADA}float_array").text.split()
                positions[geometry.get("id")] = np.array(values, float).reshape(-1, 3)
    points = []

    def visit(node, matrix):
        for m in node.findall(f"{COLLADA}matrix"):
            matrix = matrix @ np.array(m.text.split(), float).reshape(4, 4)
        for instance in node.findall(f"{COLLADA}instance_geometry"):
            p = positions[instance.get("url")[1:]]
            points.append(p @ matrix[:3, :3].T + matrix[:3, 3])
        for child in node.findall(f"{COLLADA}node"):
            visit(child, matrix)

    for scene in root.iter(f"{COLLADA}visual_scene"):
        for node in scene.findall(f"{COLLADA}node"):
            visit(node, np.eye(4))
    points = np.vstack(points)
    return np.array([points.min(axis=0), points.max(axis=0)])


def gltf_bounds_in_meshcat(gltf: dict) -> np.ndarray:
    """(2, 3) bounds of the glTF's POSITION accessors through its node matrices
    and Meshcat's +90 degree turn about x (glTF's y-up to z-up)."""
    meshcat_turn = np.array([[1, 0, 0], [0, 0, -1], [0, 1, 0.0]])
    corners = []

    def visit(index, matrix):
        node = gltf["nodes"][index]
        matrix = (
            matrix @ np.array(node.get("matrix", np.eye(4).ravel())).reshape(4, 4).T
        )
        if "mesh" in node:
            for primitive in gltf["meshes"][node["mesh"]]["primitives"]:
                accessor = gltf["accessors"][primitive["attributes"]["POSITION"]]
                low, high = accessor["min"], accessor["max"]
                for k in range(8):
                    corner = [(high if k >> i & 1 else low)[i] for i in range(3)]
                    corners.append(matrix[:3, :3] @ corner + matrix[:3, 3])
        for child in node.get("children", []):
            visit(child, matrix)

    for index in gltf["scenes"][gltf.get("scene", 0)]["nodes"]:
        visit(index, np.eye(4))
    corners = np.array(corners) @ meshcat_turn.T
    return np.array([corners.min(axis=0), corners.max(axis=0)])


@pytest.mark.parametrize("name", ["link6", "link0", "finger"])
def test_the_gltf_keeps_the_dae_colours_and_lands_where_meshcat_drew_the_dae(name):
    source = VISUAL / f"{name}.dae"
    entry = mesh_colours.coloured_mesh(source)
    gltf = json.loads(entry.read_text())
    assert gltf_colours(gltf) == dae_diffuse_colours(source)
    assert len(dae_diffuse_colours(source)) > 1  # more than one colour to keep
    np.testing.assert_allclose(
        gltf_bounds_in_meshcat(gltf), dae_bounds(source), atol=1e-6
    )


def test_the_cache_is_reused_and_a_corrupt_entry_rebuilt(monkeypatch, own_cache):
    source = VISUAL / "finger.dae"
    conversions = []
    convert = mesh_colours.convert
    monkeypatch.setattr(
        mesh_colours, "convert", lambda *a: conversions.append(1) or convert(*a)
    )
    entry = mesh_colours.coloured_mesh(source)
    assert entry.parent == own_cache and entry.suffix == ".gltf"
    assert entry.name == mesh_colours.cache_key(source.read_bytes()) + ".gltf"
    written = entry.read_bytes()
    assert mesh_colours.coloured_mesh(source) == entry
    assert conversions == [1]  # the second call read the cache
    entry.write_bytes(written[: len(written) // 2])  # truncated
    assert mesh_colours.coloured_mesh(source) == entry
    assert conversions == [1, 1] and entry.read_bytes() == written
    # still JSON, one buffer byte changed: found by the recorded SHA-256
    gltf = json.loads(written)
    data = bytearray(base64.b64decode(gltf["buffers"][0]["uri"].split(",", 1)[1]))
    data[len(data) // 2] ^= 0xFF
    gltf["buffers"][0]["uri"] = (
        "data:application/octet-stream;base64," + base64.b64encode(data).decode()
    )
    entry.write_text(json.dumps(gltf))
    assert not mesh_colours.valid_entry(
        entry, mesh_colours.cache_key(source.read_bytes())
    )
    assert mesh_colours.coloured_mesh(source) == entry
    assert conversions == [1, 1, 1] and entry.read_bytes() == written
    # no temporaries: the entry, and the cache's lock and identity
    assert sorted(p.name for p in own_cache.iterdir()) == [
        ".lock",
        ".scilc.json",
        entry.name,
    ]


def test_a_source_above_the_bound_is_not_read(tmp_path, caplog):
    big = tmp_path / "big.dae"
    with open(big, "wb") as stream:  # sparse: no disk, and no byte is read
        stream.truncate(mesh_colours.MAX_SOURCE_BYTES + 1)
    tracemalloc.start()
    with pytest.raises(mesh_colours.ConversionError, match="bytes; at most"):
        mesh_colours.coloured_mesh(big)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    assert peak < 1_000_000, peak
    # in a model: it keeps its .dae, with one warning line
    text = f'<robot name="r"><link name="a"><visual><geometry><mesh filename="file://{big}"/></geometry></visual></link></robot>'
    with caplog.at_level(logging.WARNING, "scilc_drake.systems.robot"):
        assert coloured_visual_meshes(text, tmp_path / "big.urdf", {}) == text
    assert len(caplog.records) == 1, caplog.text
    assert "drawn without their colours" in caplog.text and "bytes" in caplog.text


def panda_text():
    path = PANDA / "urdf" / "panda.urdf"
    text, _ = prepared_model_text(path, drop_collision_geometry=True)
    return path, text, _package_folders(RobotSpec(), {"example-robot-data"})


def test_the_panda_model_points_its_visuals_at_the_cache(own_cache):
    path, text, folders = panda_text()
    coloured = coloured_visual_meshes(text, path, folders)
    assert ".dae" in text and ".dae" not in coloured
    assert coloured.count(f"file://{own_cache}/") == text.count(".dae") == 11
    assert len(list(own_cache.glob("*.gltf"))) == 10  # both fingers share one


def test_switched_off_or_without_trimesh_the_model_is_as_before(monkeypatch, caplog):
    path, text, folders = panda_text()
    monkeypatch.setenv(mesh_colours.ENVIRONMENT_SWITCH, "0")
    with caplog.at_level(logging.WARNING, "scilc_drake.systems.robot"):
        assert coloured_visual_meshes(text, path, folders) == text
    assert caplog.records == []  # asked for: no warning
    monkeypatch.delenv(mesh_colours.ENVIRONMENT_SWITCH)
    import importlib.util

    find_spec = importlib.util.find_spec
    monkeypatch.setattr(
        importlib.util,
        "find_spec",
        lambda name, *a: None if name == "trimesh" else find_spec(name, *a),
    )
    monkeypatch.setattr("scilc_drake.systems.robot_model._WARNED", set())
    with caplog.at_level(logging.WARNING, "scilc_drake.systems.robot"):
        assert coloured_visual_meshes(text, path, folders) == text
        assert coloured_visual_meshes(text, path, folders) == text
    assert len(caplog.records) == 1, caplog.text  # once per process
    assert "trimesh not installed" in caplog.text


def test_a_mesh_that_fails_keeps_its_dae_with_one_warning(tmp_path, caplog):
    broken = tmp_path / "broken.dae"
    broken.write_text("<COLLADA>not a mesh</COLLADA")
    good = VISUAL / "finger.dae"
    text = (
        '<robot name="r"><link name="a"><visual><geometry>'
        f'<mesh filename="file://{broken}"/></geometry></visual>'
        f'<visual><geometry><mesh filename="file://{broken}"/></geometry></visual>'
        f'<visual><geometry><mesh filename="file://{good}"/></geometry></visual>'
        f'<collision><geometry><mesh filename="file://{good}"/></geometry></collision>'
        "</link></robot>"
    )
    with caplog.at_level(logging.WARNING, "scilc_drake.systems.robot"):
        coloured = coloured_visual_meshes(text, tmp_path / "r.urdf", {})
    assert coloured.count(str(broken)) == 2  # kept
    assert coloured.count(str(good)) == 1  # the collision mesh, untouched
    assert len(caplog.records) == 1, caplog.text
    assert "2 visual meshes drawn without their colours" in caplog.text


def test_two_processes_converting_one_mesh_at_once(own_cache):
    script = (
        "import sys; from pathlib import Path; "
        "from scilc_drake.systems.mesh_colours import coloured_mesh; "
        "print(coloured_mesh(Path(sys.argv[1])))"
    )
    environment = {**os.environ, "PYTHONPATH": str(REPO)}
    children = [
        subprocess.Popen(
            [sys.executable, "-c", script, str(VISUAL / "hand.dae")],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            env=environment,
        )
        for _ in range(2)
    ]
    outputs = [child.communicate(timeout=120) for child in children]
    assert [child.returncode for child in children] == [0, 0], outputs
    entries = {Path(out.strip()) for out, _ in outputs}
    assert len(entries) == 1
    (entry,) = entries
    key = mesh_colours.cache_key((VISUAL / "hand.dae").read_bytes())
    assert mesh_colours.valid_entry(entry, key)
    assert sorted(p.name for p in own_cache.iterdir()) == [
        ".lock",
        ".scilc.json",
        entry.name,
    ]


def test_the_dynamics_do_not_change():
    from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
    from pydrake.systems.framework import DiagramBuilder

    from scilc_drake.experiments.scenario_files import load_scenario

    spec = load_scenario("sim2", REPO / "scenarios" / "panda_circle.yaml").robot
    results = []
    for coloured in (False, True):
        builder = DiagramBuilder()
        plant, _ = AddMultibodyPlantSceneGraph(builder, 0.0)
        from scilc_drake.systems.robot import add_robot

        add_robot(plant, spec, coloured_meshes=coloured)
        plant.Finalize()
        context = plant.CreateDefaultContext()
        q = np.random.default_rng(0).uniform(-1, 1, plant.num_positions())
        plant.SetPositions(context, q)
        plant.SetVelocities(context, q[::-1])
        results.append((plant.CalcMassMatrix(context), plant.CalcBiasTerm(context)))
    for a, b in zip(*results, strict=True):
        assert np.array_equal(a, b)


def test_the_cache_is_locked_while_written_identified_and_waits_its_turn(
    own_cache, monkeypatch
):
    import time

    from scilc_drake.core.results import RunFolderLock, folder_kind

    source = VISUAL / "link1.dae"
    held = RunFolderLock(own_cache, kind=mesh_colours.CACHE_KIND)  # another's turn
    events = []
    sleep, convert = time.sleep, mesh_colours.convert

    def sleep_then_release(seconds):  # the waiter's first pause ends the other turn
        if "waited" not in events:
            events.append("waited")
            held.release()
        sleep(seconds)

    def recorded_convert(*args):
        events.append("converted")
        return convert(*args)

    monkeypatch.setattr(time, "sleep", sleep_then_release)
    monkeypatch.setattr(mesh_colours, "convert", recorded_convert)
    entry = mesh_colours.coloured_mesh(source)
    assert events == ["waited", "converted"]  # it found the lock taken, then wrote
    assert mesh_colours.valid_entry(entry, mesh_colours.cache_key(source.read_bytes()))
    assert folder_kind(own_cache) == mesh_colours.CACHE_KIND
    assert (own_cache / ".lock").is_file()


def test_a_folder_of_another_kind_is_not_written_as_a_cache(tmp_path):
    folder = tmp_path / "a_run"
    folder.mkdir()
    (folder / ".scilc.json").write_text('{"tool": "scilc", "kind": "run"}')
    (folder / "summary.json").write_text("{}")
    with pytest.raises(mesh_colours.ConversionError, match="not a mesh-cache folder"):
        mesh_colours.coloured_mesh(VISUAL / "link1.dae", folder)
    # nothing written, nothing removed but the lock it made
    assert sorted(p.name for p in folder.iterdir()) == [".scilc.json", "summary.json"]


def test_only_a_killed_writers_old_temporaries_are_removed(own_cache):
    own_cache.mkdir(parents=True)
    stale = own_cache / f".{'a' * 64}.gltf.k3j_x9q2"
    mine = own_cache / ".notes.gltf.bak"  # not a name the writer gives
    fresh = own_cache / f".{'b' * 64}.gltf.zz1234ab"
    for path in (stale, mine, fresh):
        path.write_text("x")
    day_old = time_now() - 2 * 86400
    os.utime(stale, (day_old, day_old))
    os.utime(mine, (day_old, day_old))
    mesh_colours.coloured_mesh(VISUAL / "link1.dae")
    assert not stale.exists()
    assert mine.exists() and fresh.exists()


def time_now():
    import time

    return time.time()
