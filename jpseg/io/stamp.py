"""What a stage's output was made from (DESIGN.md section 3): one ``stamp.json`` per output folder.

A stamp names the stage and its format version, every input file (resolved path, size and
content hash; size and modification time for files too large to hash on every run, such as
``.sens`` recordings, and for folders), the mesh's vertex and face counts, the settings that
change the result, and the weights (hash). A stage reuses an output only when the stamp it would
write now equals the stamp on disk; :meth:`Stamp.mismatch` says in words what differs.

The stamp is written last, after every output file, so a folder without one is unfinished.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from jpseg.io.atomic import write_json

STAMP_FILE = "stamp.json"
#: Files larger than this are recorded by size and mtime instead of a content hash (a ScanNet
#: ``.sens`` is 1-3 GB: hashing it on every rerun would cost more than the stage it guards).
HASH_LIMIT = 256 * 2**20

_hash_cache: dict[tuple[str, int, int], str] = {}


def sha256(path: str | Path) -> str:
    """Hex SHA-256 of a file's bytes (cached per path, size and mtime within one process)."""
    path = Path(path)
    st = path.stat()
    key = (str(path.resolve()), st.st_size, st.st_mtime_ns)
    if key not in _hash_cache:
        h = hashlib.sha256()
        with open(path, "rb") as fh:
            for block in iter(lambda: fh.read(1 << 20), b""):
                h.update(block)
        _hash_cache[key] = h.hexdigest()
    return _hash_cache[key]


def file_record(path: str | Path) -> dict[str, Any]:
    """How a stamp records one input: ``{"path", "size", "sha256"}`` for a file (``mtime_ns``
    instead of the hash past :data:`HASH_LIMIT`), ``{"path", "files", "digest"}`` for a folder (its
    files' names, sizes and mtimes), ``{"path", "missing": True}`` for a path that does not exist."""
    path = Path(path)
    resolved = str(path.resolve())
    if path.is_dir():  # every file's name, size and mtime: a file rewritten in place changes the digest
        entries = sorted(
            (p.name, p.stat().st_size, p.stat().st_mtime_ns) for p in path.iterdir() if p.is_file()
        )
        digest = hashlib.sha256(json.dumps(entries).encode()).hexdigest()
        return {"path": resolved, "files": len(entries), "digest": digest}
    if not path.is_file():
        return {"path": resolved, "missing": True}
    st = path.stat()
    if st.st_size > HASH_LIMIT:
        return {"path": resolved, "size": st.st_size, "mtime_ns": st.st_mtime_ns}
    return {"path": resolved, "size": st.st_size, "sha256": sha256(path)}


def mesh_counts(mesh: Any) -> dict[str, int]:
    """The vertex and face counts a stamp records of a mesh (:class:`jpseg.io.mesh.Mesh`)."""
    return {"vertices": int(mesh.num_vertices), "faces": int(len(mesh.faces))}


def sidecar_records(mesh: Any) -> dict[str, dict[str, Any]]:
    """The records of the files a mesh was read from beside its own (``sidecar0``, ...: an OBJ's MTL
    and images, a glTF's buffers and images, a textured PLY's image; :class:`jpseg.io.mesh.Mesh`)."""
    return {f"sidecar{i}": file_record(f) for i, f in enumerate(mesh.sidecars)}


def made_from_mesh(stamp: Stamp, mesh_path: str | Path, mesh: Any) -> bool:
    """Whether ``stamp``'s output was made from the mesh file at ``mesh_path`` as it is now (its
    record and its vertex and face counts)."""
    return stamp.inputs.get("mesh") == file_record(mesh_path) and stamp.mesh == mesh_counts(mesh)


def weights_record(path: str | Path) -> dict[str, Any]:
    """How a stamp records a weights file: its name and content hash (the same bytes elsewhere are
    the same weights)."""
    path = Path(path)
    return {"name": path.name, "sha256": sha256(path)}


@dataclass
class Stamp:
    """What one stage output was made from; equal stamps mean the output can be reused."""

    stage: str
    version: int
    inputs: dict[str, dict[str, Any]] = field(default_factory=dict)
    mesh: dict[str, int] = field(default_factory=dict)
    settings: dict[str, Any] = field(default_factory=dict)
    weights: dict[str, dict[str, Any]] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON types, as written (tuples become lists, so a stamp equals its read-back)."""
        return json.loads(json.dumps(asdict(self)))

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> Stamp:
        return cls(**{k: data[k] for k in ("stage", "version", "inputs", "mesh", "settings", "weights")})

    def write(self, folder: Path, name: str = STAMP_FILE) -> None:
        """Write ``stamp.json`` (or ``name``) into ``folder`` atomically (after every other output)."""
        write_json(Path(folder) / name, self.to_dict())

    def mismatch(self, done: Stamp | None) -> str | None:
        """None when ``done`` (the stamp on disk) equals this one; else what differs, in words:
        ``"made from c/mesh.ply, this is d/mesh.ply"``."""
        if done is None:
            return "there is no finished output"
        now, old = self.to_dict(), done.to_dict()
        if now == old:
            return None
        if old["stage"] != now["stage"] or old["version"] != now["version"]:
            return (
                f"made by {old['stage']} format {old['version']}, this jpseg writes format {now['version']}"
            )
        for role, rec in now["inputs"].items():
            before = old["inputs"].get(role)
            if before is None:
                return f"made without {role} {rec['path']}"
            if before.get("path") != rec.get("path"):
                return f"made from {before.get('path')}, this {role} is {rec.get('path')}"
            if before != rec:
                return f"made from {rec['path']} before it changed"
        for role in old["inputs"]:
            if role not in now["inputs"]:
                return f"made with {role} {old['inputs'][role].get('path')}, which this run does not use"
        if now["mesh"] != old["mesh"]:
            return f"made from a mesh of {_counts(old['mesh'])}, this one has {_counts(now['mesh'])}"
        changed = _changed(old["settings"], now["settings"])
        if changed:
            return "made with other settings (" + ", ".join(changed) + ")"
        for role, rec in now["weights"].items():
            before = old["weights"].get(role)
            if before is None or before.get("sha256") != rec.get("sha256"):
                was = before.get("name") if before else "none"
                if was == rec.get("name"):
                    return f"made with other {role} weights of the same name, {was}"
                return f"made with {role} weights {was}, this run uses {rec.get('name')}"
        return "made with other weights"


def read_stamp(folder: Path, name: str = STAMP_FILE) -> Stamp | None:
    """The stamp ``name`` in ``folder``, or None when there is none or it cannot be read."""
    try:
        return Stamp.from_dict(json.loads((Path(folder) / name).read_text("utf-8")))
    except (OSError, ValueError, KeyError, TypeError):
        return None


def _counts(mesh: dict[str, int]) -> str:
    return ", ".join(f"{v} {k}" for k, v in mesh.items()) or "unknown size"


def _changed(old: dict[str, Any], new: dict[str, Any], prefix: str = "") -> list[str]:
    """``key old -> new`` for every setting that differs (nested dicts by dotted key)."""
    out = []
    for key in sorted(set(old) | set(new)):
        a, b = old.get(key), new.get(key)
        if isinstance(a, dict) and isinstance(b, dict):
            out += _changed(a, b, f"{prefix}{key}.")
        elif a != b:
            out.append(f"{prefix}{key} {_show(a)} -> {_show(b)}")
    return out


def _show(v: Any) -> str:
    if isinstance(v, list) and len(v) == 2 and all(isinstance(x, int) for x in v):
        return f"{v[0]}x{v[1]}"
    return "none" if v is None else str(v)
