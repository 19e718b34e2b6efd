"""The legend's text quads: a glTF Meshcat can read, its texture the label's
text after a swatch of the path's colour (no Meshcat server, no browser; the
scene paths are checked in test_meshcat.py)."""

import base64
import io
import json

import numpy as np
from PIL import Image

from scilc_drake.systems.meshcat_labels import label_gltf, label_mesh, label_png
from scilc_drake.systems.visualization import (
    DESIRED_COLOR,
    LEGEND,
    SceneView,
    _facing_the_viewer,
)


def decoded(gltf: dict) -> bytes:
    (buffer,) = gltf["buffers"]
    header, payload = buffer["uri"].split(",", 1)
    assert header == "data:application/octet-stream;base64"
    data = base64.b64decode(payload)
    assert len(data) == buffer["byteLength"]
    return data


def test_a_label_is_a_textured_quad_of_its_text_and_colour():
    png = label_png("X_d  desired path", DESIRED_COLOR)
    gltf = json.loads(label_gltf(png, height=0.1))
    data = decoded(gltf)
    view = gltf["bufferViews"][gltf["images"][0]["bufferView"]]
    assert data[view["byteOffset"] : view["byteOffset"] + view["byteLength"]] == png
    image = np.asarray(Image.open(io.BytesIO(png)).convert("RGBA"))
    high, wide = image.shape[:2]
    # the quad keeps the picture's aspect ratio
    positions = gltf["bufferViews"][0]
    quad = np.frombuffer(data, "<f4", 12, positions["byteOffset"]).reshape(4, 3)
    assert np.isclose(np.ptp(quad[:, 0]) / np.ptp(quad[:, 1]), wide / high)
    assert np.isclose(np.ptp(quad[:, 1]), 0.1) and np.all(quad[:, 2] == 0)
    # the swatch in the path's colour, the text dark, on a light panel
    swatch = image[high // 2, 20:60, :3]
    expected = [round(255 * c) for c in (0.85, 0.1, 0.1)]
    assert np.all(swatch == expected), swatch[0]
    text = image[:, 90:, :3].min(axis=-1)
    assert (text < 60).mean() > 0.05 and (text > 200).mean() > 0.3
    material = gltf["materials"][0]
    assert "KHR_materials_unlit" in material["extensions"]
    assert gltf["extensionsUsed"] == ["KHR_materials_unlit"]


def test_every_drawn_colour_has_a_label_and_a_mesh():
    names = [name for name, _, _ in LEGEND]
    assert names == ["desired", "reference", "actual", "force"]
    for _, text, colour in LEGEND:
        mesh, width = label_mesh(text, colour, 0.05)
        assert mesh.extension() == ".gltf" and width > 0.05 * len(text) / 3


def test_the_legend_faces_the_camera_upright():
    planar = _facing_the_viewer(SceneView(planar=True)).matrix()
    assert np.array_equal(planar, np.eye(3))  # the 2-D view looks from -y
    R = _facing_the_viewer(SceneView(planar=False, camera_target_m=(0, 0, 0))).matrix()
    from scilc_drake.systems.visualization import CAMERA_OFFSET_M

    towards_camera = np.asarray(CAMERA_OFFSET_M) / np.linalg.norm(CAMERA_OFFSET_M)
    assert np.allclose(R @ [0, -1, 0], towards_camera)  # the text's front
    assert np.isclose(np.linalg.det(R), 1.0)
    assert (R @ [0, 0, 1])[2] > 0.8  # its up is up
