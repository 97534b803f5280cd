"""The jpseg weights file: safetensors tensors plus JSON metadata (see weights_format.md).

Loading parses a flat tensor table and a JSON string; it never runs code from the file.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import torch

from jpseg import __version__
from jpseg.classes import CLASS_NAMES, VALID_CLASS_IDS
from jpseg.errors import InputError
from jpseg.io.atomic import atomic_path

#: Weights shipped inside the package (trained on generated scenes; see the README).
BUNDLED_IMAGE = "image_demo.safetensors"
BUNDLED_POINTS = "points_demo.safetensors"
#: the geometry-only point network (no image features): what predict labels point clouds with
BUNDLED_GEOMETRY = "points_geometry.safetensors"
FORMAT = "jpseg-weights"
FORMAT_VERSION = 1
KINDS = ("image", "points")


def bundled_weights(name: str) -> Path:
    """Path of a weights file shipped in ``jpseg/data/weights``; InputError if this install lacks it."""
    from importlib import resources

    path = Path(str(resources.files("jpseg.data").joinpath("weights", name)))
    if not path.is_file():
        raise InputError("bundled weights are missing from this installation; pass --weights", path)
    return path


def save_weights(
    path: str | Path,
    state: dict[str, torch.Tensor],
    kind: str,
    config: dict[str, Any],
    training: dict[str, Any] | None = None,
) -> None:
    """Write ``state`` (a model's state_dict) with its config and training summary, atomically."""
    from safetensors.torch import save_file

    if kind not in KINDS:
        raise ValueError(f"kind must be one of {KINDS}")
    meta = {
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        "kind": kind,
        "jpseg_version": __version__,
        "classes": {"nyu40_ids": list(VALID_CLASS_IDS), "names": list(CLASS_NAMES)},
        "config": config,
        "training": training or {},
    }
    tensors = {k: v.detach().cpu().contiguous() for k, v in state.items()}
    with atomic_path(path) as tmp:
        save_file(tensors, str(tmp), metadata={"jpseg": json.dumps(meta)})


def read_metadata(path: str | Path) -> dict[str, Any]:
    """The JSON metadata of a weights file, validated (format, version, class table)."""
    from safetensors import safe_open

    path = Path(path)
    if not path.is_file():
        raise InputError("no such weights file", path)
    try:
        with safe_open(str(path), framework="pt") as fh:
            raw = (fh.metadata() or {}).get("jpseg")
    except Exception as exc:  # safetensors raises its own error types on corrupt headers
        raise InputError(f"not a readable safetensors file ({exc})".replace("\n", " "), path) from None
    if raw is None:
        raise InputError("safetensors file without jpseg metadata (not a jpseg weights file)", path)
    try:
        meta = json.loads(raw)
    except json.JSONDecodeError:
        raise InputError("jpseg metadata is not valid JSON", path) from None
    if not isinstance(meta, dict):
        raise InputError("jpseg metadata is not a JSON object", path)
    if meta.get("format") != FORMAT:
        raise InputError(f"metadata format is {meta.get('format')!r}, expected {FORMAT!r}", path)
    if int(meta.get("format_version", 0)) > FORMAT_VERSION:
        raise InputError(
            f"weights format version {meta['format_version']} is newer than this jpseg "
            f"reads ({FORMAT_VERSION}); upgrade jpseg",
            path,
        )
    for key in ("classes", "config", "training"):
        if not isinstance(meta.get(key, {}), dict):
            raise InputError(f"metadata field {key!r} is not a JSON object", path)
    if meta.get("classes", {}).get("nyu40_ids") != list(VALID_CLASS_IDS):
        raise InputError("weights were trained for another class table than the 20 ScanNet classes", path)
    return meta


def load_weights(
    path: str | Path, kind: str, device: str | torch.device = "cpu"
) -> tuple[dict[str, torch.Tensor], dict]:
    """Read a weights file of the given kind: (state_dict, metadata)."""
    from safetensors.torch import load_file

    meta = read_metadata(path)
    if meta.get("kind") != kind:
        raise InputError(f"these are {meta.get('kind')!r} weights; {kind!r} weights are needed here", path)
    device = torch.device(device)
    try:  # safetensors names the CPU "cpu" only, never "cpu:0"
        state = load_file(str(path), device="cpu" if device.type == "cpu" else str(device))
    except Exception as exc:
        raise InputError(f"tensor data is corrupt ({exc})".replace("\n", " "), path) from None
    for name, tensor in state.items():
        if tensor.is_floating_point() and not bool(torch.isfinite(tensor).all()):
            raise InputError(f"tensor {name!r} holds NaN or infinite values (a diverged training?)", path)
    return state, meta
