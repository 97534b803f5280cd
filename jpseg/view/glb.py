"""A coloured triangle mesh as the glTF binary (GLB) that viser draws: positions, per-vertex colours
and triangles, with an unlit material (KHR_materials_unlit), so the colours are drawn as given
(the shading is baked into them, :func:`jpseg.view.display.shaded`).

viser's client (three.js through react-three-fiber) tone-maps every mesh material with ACES
filmic, exposure 1, and writes sRGB; the colours written here are passed through the inverse of
that curve, so the screen shows exactly the sRGB colours asked for (palette colours as the legend
has them). Those the curve cannot reach with colours in [0, 1] are written outside that range,
which three.js draws as such.
"""

from __future__ import annotations

import json
import struct

import numpy as np

#: three.js's ACESFilmicToneMapping: input and output matrices (row-major), exposure divisor
ACES_IN = np.array([[0.59719, 0.35458, 0.04823], [0.07600, 0.90834, 0.01566], [0.02840, 0.13383, 0.83777]])
ACES_OUT = np.array(
    [[1.60475, -0.53108, -0.07367], [-0.10208, 1.10813, -0.00605], [-0.00327, -0.07276, 1.07602]]
)
ACES_EXPOSURE = 0.6
_FLOAT, _UINT = 5126, 5125  # glTF component types
_ARRAY, _ELEMENTS = 34962, 34963  # bufferView targets


def srgb_to_linear(rgb: np.ndarray) -> np.ndarray:
    """sRGB colours (..., 3) uint8 to linear floats in [0, 1]."""
    c = np.asarray(rgb, np.float64) / 255.0
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)


def untone(rgb: np.ndarray) -> np.ndarray:
    """The linear colours (..., 3) float32 that ACES filmic tone mapping turns into sRGB ``rgb``."""
    u = srgb_to_linear(rgb) @ np.linalg.inv(ACES_OUT).T
    # invert the RRT + ODT fit u = (v² + 0.0245786 v - 0.000090537) / (0.983729 v² + 0.4329510 v + 0.238081)
    a, b, c = 1 - 0.983729 * u, 0.0245786 - 0.4329510 * u, -0.000090537 - 0.238081 * u
    v = (-b + np.sqrt(np.maximum(b * b - 4 * a * c, 0.0))) / (2 * a)
    return (ACES_EXPOSURE * v @ np.linalg.inv(ACES_IN).T).astype(np.float32)


def mesh_glb(vertices: np.ndarray, faces: np.ndarray, colors: np.ndarray) -> bytes:
    """A GLB of one unlit mesh: ``vertices`` (N, 3), ``faces`` (F, 3), sRGB ``colors`` (N, 3) uint8."""
    positions = np.ascontiguousarray(vertices, np.float32)
    arrays = (
        (positions, _FLOAT, "VEC3", _ARRAY),
        (untone(colors), _FLOAT, "VEC3", _ARRAY),
        (np.ascontiguousarray(faces, np.uint32).ravel(), _UINT, "SCALAR", _ELEMENTS),
    )
    blobs, views, accessors, offset = [], [], [], 0
    for k, (data, component, kind, target) in enumerate(arrays):
        raw = np.ascontiguousarray(data).tobytes()
        views.append({"buffer": 0, "byteOffset": offset, "byteLength": len(raw), "target": target})
        accessors.append({"bufferView": k, "componentType": component, "count": len(data), "type": kind})
        blobs.append(raw + b"\0" * (-len(raw) % 4))
        offset += len(blobs[-1])
    accessors[0].update(min=positions.min(axis=0).tolist(), max=positions.max(axis=0).tolist())
    document = {
        "asset": {"version": "2.0", "generator": "jpseg view"},
        "extensionsUsed": ["KHR_materials_unlit"],
        "scene": 0,
        "scenes": [{"nodes": [0]}],
        "nodes": [{"mesh": 0}],
        "meshes": [
            {"primitives": [{"attributes": {"POSITION": 0, "COLOR_0": 1}, "indices": 2, "material": 0}]}
        ],
        "materials": [
            {
                "pbrMetallicRoughness": {"metallicFactor": 0.0, "roughnessFactor": 1.0},
                "extensions": {"KHR_materials_unlit": {}},
            }
        ],
        "accessors": accessors,
        "bufferViews": views,
        "buffers": [{"byteLength": offset}],
    }
    text = json.dumps(document, separators=(",", ":")).encode()
    text += b" " * (-len(text) % 4)
    binary = b"".join(blobs)
    return b"".join(
        [
            struct.pack("<4sII", b"glTF", 2, 28 + len(text) + len(binary)),
            struct.pack("<I4s", len(text), b"JSON"),
            text,
            struct.pack("<I4s", len(binary), b"BIN\0"),
            binary,
        ]
    )
