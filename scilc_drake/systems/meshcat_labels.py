"""Text in Meshcat: a label is a flat quad textured with its text (a glTF).

Drake's Meshcat API has no text primitive (meshcat.js can draw a ``_text``
texture, but Drake sends none), while a ``.gltf`` is sent with its materials
and textures, in a live view and in a ``StaticHtml`` recording alike. So a
label is drawn with Pillow into a PNG (a coloured swatch, the text in dark
grey on a light panel) and becomes a one-quad glTF with that PNG as its
texture (``KHR_materials_unlit``: drawn in its own colours whatever the
lighting), held in memory (Drake's ``InMemoryMesh``), no file written.

The quad lies in the glTF's x-y plane (width along x, height along y, the
text read from +z); Meshcat turns every glTF by +90 degrees about x (y-up to
z-up), so in Drake's frame of the Meshcat path it lies in the x-z plane,
read from -y, its lower-left corner at the origin.
"""

from __future__ import annotations

import base64
import io
import json
import struct

from pydrake.common import MemoryFile
from pydrake.geometry import InMemoryMesh, Mesh, Rgba

_PIXELS_HIGH = 64  # the texture's height; its width follows the text
_FONT_PIXELS = 40


def label_png(text: str, rgba: Rgba) -> bytes:
    """A PNG of ``text`` on a light panel, after a swatch of colour ``rgba``."""
    from PIL import Image, ImageDraw, ImageFont

    try:
        font = ImageFont.load_default(size=_FONT_PIXELS)
    except TypeError:  # Pillow < 10.1: a small bitmap font
        font = ImageFont.load_default()
    left, top, right, bottom = font.getbbox(text)
    swatch = 56
    width = swatch + 28 + (right - left) + 20
    image = Image.new("RGBA", (width, _PIXELS_HIGH), (0, 0, 0, 0))
    draw = ImageDraw.Draw(image)
    draw.rounded_rectangle(
        (0, 0, width - 1, _PIXELS_HIGH - 1), radius=12, fill=(255, 255, 255, 215)
    )
    colour = tuple(round(255 * c) for c in (rgba.r(), rgba.g(), rgba.b()))
    middle = _PIXELS_HIGH // 2
    draw.rounded_rectangle(
        (12, middle - 6, 12 + swatch, middle + 6), radius=6, fill=(*colour, 255)
    )
    draw.text(
        (swatch + 28 - left, middle - (top + bottom) / 2),
        text,
        font=font,
        fill=(20, 20, 20, 255),
        # thicker strokes: the label is drawn at about a third of its
        # texture's size, where thin strokes would blend into the panel
        stroke_width=2,
        stroke_fill=(20, 20, 20, 255),
    )
    stream = io.BytesIO()
    image.save(stream, format="PNG")
    return stream.getvalue()


def png_size(png: bytes) -> tuple[int, int]:
    """(width, height) in pixels, from the PNG's header."""
    return struct.unpack(">II", png[16:24])


def label_gltf(png: bytes, height: float) -> str:
    """A self-contained glTF of one quad, ``height`` high, textured with ``png``
    (its width keeps the picture's aspect ratio)."""
    pixels_wide, pixels_high = png_size(png)
    width = height * pixels_wide / pixels_high
    positions = [0, 0, 0, width, 0, 0, width, height, 0, 0, height, 0]
    uvs = [0, 1, 1, 1, 1, 0, 0, 0]  # glTF's texture origin: the top-left corner
    indices = [0, 1, 2, 0, 2, 3]
    geometry = (
        struct.pack("<12f", *positions)
        + struct.pack("<8f", *uvs)
        + struct.pack("<6H", *indices)
        + b"\0\0"  # 4-byte alignment
    )
    blob = geometry + png
    gltf = {
        "asset": {"version": "2.0", "generator": "scilc_drake meshcat_labels"},
        "extensionsUsed": ["KHR_materials_unlit"],
        "scene": 0,
        "scenes": [{"nodes": [0]}],
        "nodes": [{"mesh": 0}],
        "meshes": [
            {
                "primitives": [
                    {
                        "attributes": {"POSITION": 0, "TEXCOORD_0": 1},
                        "indices": 2,
                        "material": 0,
                    }
                ]
            }
        ],
        "materials": [
            {
                "pbrMetallicRoughness": {
                    "baseColorTexture": {"index": 0},
                    "metallicFactor": 0.0,
                    "roughnessFactor": 1.0,
                },
                "alphaMode": "BLEND",
                "doubleSided": True,
                "extensions": {"KHR_materials_unlit": {}},
            }
        ],
        "textures": [{"source": 0, "sampler": 0}],
        # linear, and mipmaps when the label is drawn smaller than its texture
        "samplers": [{"magFilter": 9729, "minFilter": 9987}],
        "images": [{"bufferView": 3, "mimeType": "image/png"}],
        "buffers": [
            {
                "byteLength": len(blob),
                "uri": "data:application/octet-stream;base64,"
                + base64.b64encode(blob).decode(),
            }
        ],
        "bufferViews": [
            {"buffer": 0, "byteOffset": 0, "byteLength": 48, "target": 34962},
            {"buffer": 0, "byteOffset": 48, "byteLength": 32, "target": 34962},
            {"buffer": 0, "byteOffset": 80, "byteLength": 12, "target": 34963},
            {"buffer": 0, "byteOffset": len(geometry), "byteLength": len(png)},
        ],
        "accessors": [
            {
                "bufferView": 0,
                "componentType": 5126,
                "count": 4,
                "type": "VEC3",
                "min": [0.0, 0.0, 0.0],
                "max": [width, height, 0.0],
            },
            {"bufferView": 1, "componentType": 5126, "count": 4, "type": "VEC2"},
            {"bufferView": 2, "componentType": 5123, "count": 6, "type": "SCALAR"},
        ],
    }
    return json.dumps(gltf, separators=(",", ":"))


def label_mesh(text: str, rgba: Rgba, height: float) -> tuple[Mesh, float]:
    """(a Mesh to SetObject, its width): the label ``text`` ``height`` high."""
    png = label_png(text, rgba)
    pixels_wide, pixels_high = png_size(png)
    contents = label_gltf(png, height)
    mesh = Mesh(
        InMemoryMesh(mesh_file=MemoryFile(contents, ".gltf", f"label '{text}'"))
    )
    return mesh, height * pixels_wide / pixels_high
