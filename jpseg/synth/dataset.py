"""A whole generated data set: N scenes, their room types, the split lists, and resuming.

Scene ``i`` depends only on (seed, i), so a run with more scenes extends a smaller one and a rerun
reproduces the same bytes. Room types cycle through a shuffled order in blocks of six, so every
six consecutive scenes hold one room of each type. Scenes go under ``scans/<id>/`` and the split
lists at the root, as ScanNet's download lays them out. ``synth.json`` at the root records what was
generated with which settings; a rerun skips scenes already written with the same settings and
refuses (without ``--force``) to write over scenes made with other ones.
"""

from __future__ import annotations

import contextlib
import functools
import gc
import json
import multiprocessing
import os
import signal
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from jpseg.errors import InputError, OptionError
from jpseg.io.atomic import write_json, write_text
from jpseg.progress import NULL, Reporter
from jpseg.synth.rooms import ROOM_KINDS
from jpseg.synth.scene import generate_scene
from jpseg.synth.sensor import write_scene_sens
from jpseg.synth.writer import scene_files, write_scene

#: Bump when the generator's output changes, so old data sets are regenerated rather than mixed.
GENERATOR_VERSION = 7
FIRST_SCENE = 1000
MANIFEST = "synth.json"
SCANS = "scans"


@dataclass(frozen=True)
class SynthSettings:
    scenes: int
    seed: int = 0
    fractions: tuple[float, float, float] = (0.7, 0.2, 0.1)
    sens: bool = False
    spacing: float | None = None
    frames: int | None = None

    def key(self) -> dict:
        """What a finished scene's bytes depend on."""
        return {
            "generator": GENERATOR_VERSION,
            "seed": self.seed,
            "sens": self.sens,
            "spacing": self.spacing,
            "frames": self.frames,
        }


def scene_id(index: int) -> str:
    return f"scene{FIRST_SCENE + index:04d}_00"


def room_kind(seed: int, index: int) -> str:
    """Room type of scene ``index``: a shuffled cycle through all types in blocks of six."""
    order = np.random.default_rng([seed, 0x5EED, index // len(ROOM_KINDS)]).permutation(len(ROOM_KINDS))
    return ROOM_KINDS[int(order[index % len(ROOM_KINDS)])]


def split_assignment(n: int, seed: int, fractions: tuple[float, float, float]) -> dict[str, list[str]]:
    """Scene ids per split (train, val, test), sizes rounded from the fractions, sorted by id."""
    if any(f < 0 for f in fractions) or abs(sum(fractions) - 1.0) > 1e-6:
        raise OptionError(
            "--train/--val/--test",
            f"the split fractions must be non-negative and sum to 1, got {', '.join(map(str, fractions))}",
        )
    n_val = int(round(fractions[1] * n))
    n_test = min(n - n_val, int(round(fractions[2] * n)))
    order = np.random.default_rng([seed, 0x5B1]).permutation(n)
    ids = [scene_id(int(i)) for i in order]
    val, test, train = ids[:n_val], ids[n_val : n_val + n_test], ids[n_val + n_test :]
    return {"train": sorted(train), "val": sorted(val), "test": sorted(test)}


def _finished(out: Path, sid: str, manifest: dict, settings: SynthSettings) -> bool:
    entry = manifest.get("scenes", {}).get(sid)
    if entry is None or entry.get("settings") != settings.key():
        return False
    names = scene_files(sid) + ([f"{sid}.sens"] if settings.sens else [])
    return all((out / SCANS / sid / name).is_file() for name in names)


def _describe(key: dict) -> str:
    return ", ".join(f"{k} {v}" for k, v in key.items() if v is not None)


def check_settings(out: Path, manifest: dict, settings: SynthSettings) -> None:
    """Raise when the folder holds scenes generated with other settings (seed, spacing, ...)."""
    others = {json.dumps(e.get("settings"), sort_keys=True) for e in manifest.get("scenes", {}).values()}
    others.discard(json.dumps(settings.key(), sort_keys=True))
    if others:
        old = _describe(json.loads(sorted(others)[0]) or {})
        raise InputError(
            f"holds scenes made with other settings ({old}; now {_describe(settings.key())}); "
            "choose another folder, or pass --force to replace them",
            out,
        )


def read_manifest(out: Path) -> dict:
    path = out / MANIFEST
    if not path.is_file():
        return {}
    try:
        return json.loads(path.read_text("utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError):
        raise InputError("corrupt generator manifest (delete it or use --force)", path) from None


def _make_scene(out: Path, index: int, settings: SynthSettings, reporter: Reporter = NULL) -> dict:
    """Generate and write scene ``index``; its manifest entry."""
    sid = scene_id(index)
    rng = np.random.default_rng([settings.seed, index])
    scene = generate_scene(sid, room_kind(settings.seed, index), rng, settings.spacing, settings.frames)
    write_scene(out / SCANS / sid, scene)
    if settings.sens:
        write_scene_sens(out / SCANS / sid / f"{sid}.sens", scene, reporter)
    return {
        "settings": settings.key(),
        "sceneType": scene.scene_type,
        "vertices": int(len(scene.vertices)),
        "faces": int(len(scene.faces)),
        "frames": int(len(scene.poses)),
        "fused": scene.fused,
    }


def _ignore_interrupts() -> None:
    """A worker leaves Ctrl-C (sent to the terminal's whole process group) to its parent."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


#: What limits the CPU threads of numpy's BLAS, open3d's OpenMP and the like, read as they load.
_THREAD_VARIABLES = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


@contextlib.contextmanager
def _one_thread_each() -> Iterator[None]:
    """The environment of processes spawned meanwhile: one CPU thread each."""
    saved = {name: os.environ.get(name) for name in _THREAD_VARIABLES}
    os.environ.update(dict.fromkeys(_THREAD_VARIABLES, "1"))
    try:
        yield
    finally:
        for name, value in saved.items():
            if value is None:
                os.environ.pop(name, None)
            else:
                os.environ[name] = value


def _in_processes(
    out: Path, todo: list[int], settings: SynthSettings, workers: int, record: Callable[[int, dict], None]
) -> None:
    """Generate scenes ``todo`` in ``workers`` spawned processes of one CPU thread each (two threaded
    ones on two cores stall each other), recording each in order. Scene i depends on (seed, i)
    alone: the bytes are those one process makes."""
    with _one_thread_each():
        pool = multiprocessing.get_context("spawn").Pool(min(workers, len(todo)), _ignore_interrupts)
    interrupted: type[BaseException] | None = None
    try:
        make = functools.partial(_make_scene, out, settings=settings)
        for i, entry in zip(todo, pool.imap(make, todo), strict=True):
            record(i, entry)
    except KeyboardInterrupt as stop:  # (the CLI's SIGTERM too)
        interrupted = type(stop)
    finally:
        pool.terminate()  # (the scenes in progress stop; a rerun makes them again)
        pool.join()
    if interrupted is not None:
        # raised afresh, without the traceback that holds the pool, so that the pool and its
        # semaphores go now: an interrupted CLI exits without running finalizers
        del pool
        gc.collect()
        raise interrupted


def generate_dataset(
    out: Path, settings: SynthSettings, force: bool = False, reporter: Reporter = NULL, workers: int = 1
) -> dict:
    """Generate (or complete) a data set under ``out``, ``workers`` scenes at once (each in its own
    process); returns a summary of every scene."""
    if settings.scenes < 1:
        raise InputError("--scenes must be at least 1")
    if out.exists() and not out.is_dir():
        raise InputError("output path exists and is not a folder", out)
    if settings.seed < 0:
        raise InputError(f"the seed must be 0 or more, got {settings.seed}")
    splits = split_assignment(settings.scenes, settings.seed, settings.fractions)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError(f"cannot create the output folder ({exc.strerror})", out) from None
    foreign = [p.name for p in sorted(out.glob("scannetv2_*.txt"))] if not (out / MANIFEST).is_file() else []
    if foreign and not force:
        raise InputError(
            f"holds split lists that jpseg synth did not write ({', '.join(foreign)}); "
            "choose an empty folder, or pass --force to replace them",
            out,
        )
    manifest = {} if force else read_manifest(out)
    check_settings(out, manifest, settings)
    scenes = dict(manifest.get("scenes", {}))
    todo = [i for i in range(settings.scenes) if force or not _finished(out, scene_id(i), manifest, settings)]
    with reporter.task("generating scenes", total=settings.scenes) as advance:
        advance(settings.scenes - len(todo))

        def record(i: int, entry: dict) -> None:
            scenes[scene_id(i)] = entry
            write_json(out / MANIFEST, {"scenes": dict(sorted(scenes.items()))})
            advance(1, scene=scene_id(i), vertices=entry["vertices"])

        if workers <= 1 or len(todo) <= 1:
            for i in todo:
                record(i, _make_scene(out, i, settings, reporter))
        else:
            _in_processes(out, todo, settings, workers, record)
    for name, ids in splits.items():
        write_text(out / f"scannetv2_{name}.txt", "".join(f"{s}\n" for s in ids))
    return {
        "out": str(out),
        "generated": len(todo),
        "skipped": settings.scenes - len(todo),
        "splits": {k: len(v) for k, v in splits.items()},
        "scenes": {scene_id(i): scenes[scene_id(i)] for i in range(settings.scenes)},
    }
