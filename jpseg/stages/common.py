"""What every stage shares: its result, the reuse rule over :class:`~jpseg.io.stamp.Stamp`, the
claim that keeps two inputs with the same scene id from writing over each other, and the one loop
over scenes.

Each stage module has the same shape: an Options dataclass (the single source of its defaults,
with ``check()``), ``run(scene, root, options, force=False, reporter=NULL) -> StageResult`` for one
scene, and ``run_scenes(scenes, options, reporter)``, which runs it over a
:class:`~jpseg.stages.options.Scenes` selection through :func:`for_each_scene`: every scene is
claimed there, and every stage decides reuse through :func:`reusable`.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from jpseg.errors import InputError
from jpseg.io.atomic import write_json
from jpseg.io.layout import scene_claim_file
from jpseg.io.scannet import SceneRef
from jpseg.io.stamp import Stamp
from jpseg.progress import NULL, Reporter
from jpseg.stages.options import Scenes


@dataclass
class StageResult:
    """What one stage did to one scene, for summaries and ``--json``."""

    scene_id: str
    dir: Path
    skipped: bool
    stats: dict[str, Any] = field(default_factory=dict)
    redone: str | None = None  # why finished work was redone (None: fresh, or reused)

    def summary(self) -> dict[str, Any]:
        out = {"scene_id": self.scene_id, "dir": str(self.dir), "skipped": self.skipped, **self.stats}
        if self.redone:
            out["redone"] = self.redone
        return out


def reusable(
    stamp: Stamp,
    done: Stamp | None,
    force: bool,
    what: str,
    action: str,
    reporter: Reporter,
    complete: bool = True,
    singular: bool = False,
) -> tuple[bool, str | None]:
    """Whether an output stamped ``done`` can stand for one that would be stamped ``stamp`` now.

    When it cannot but an output was there, one line says why (``what`` names the output, e.g.
    ``"scene0000_00: synthetic views"`` (``singular``: ``"...: the finished prediction"``),
    ``action`` what happens next, e.g. ``"rendering again"``). Returns (reuse, reason it is redone)."""
    if done is None:
        return False, None
    if force:
        reason = "--force"
    else:
        reason = stamp.mismatch(done)
        if reason is None and complete:
            return True, None
        reason = reason or "some of its files are missing"
        verb = ("was", "is") if singular else ("were", "are")
        reason = f"{verb[0]} {reason}" if reason.startswith("made") else f"{verb[1]} unusable: {reason}"
    reporter.info(f"{what} {reason}: {action}")
    return False, reason


def claim_scene(root: Path, scene: SceneRef, force: bool = False, reporter: Reporter = NULL) -> None:
    """Record which input owns ``<root>/<scene id>/``; refuse a second input with the same id.

    Exported scans are often all called ``mesh.ply``: without this, ``c/mesh.ply`` and
    ``d/mesh.ply`` would share (and overwrite) one scene's views, features and predictions.
    ``force`` hands the id over to this input."""
    path = scene_claim_file(root, scene.id)
    source = str(scene.mesh_path.resolve())
    try:
        owner = json.loads(path.read_text("utf-8")).get("source")
    except (OSError, ValueError, AttributeError):
        owner = None
    if owner == source:
        return
    if owner is not None and not force:
        rename = (
            "name this scene with --id NAME, " if scene.folder is None else ""
        )  # a folder's id is its name
        raise InputError(
            f"scene id {scene.id!r} under {root} belongs to {owner}: {rename}use another --out, or pass "
            "--force to replace that scene's outputs",
            scene.folder or scene.mesh_path,
        )
    if owner is not None:
        reporter.warn(f"scene id {scene.id!r} under {root} passes from {owner} to {source} (--force)")
    write_json(path, {"scene_id": scene.id, "source": source})


@dataclass
class SceneResults:
    """What a stage did over a selection of scenes: each done scene's summary, the ids of those
    that failed on their input (their warnings said why) and the output root."""

    root: Path
    summaries: list[dict[str, Any]]
    failed: list[str]

    def raise_failed(self) -> None:
        """InputError naming the failed scenes, if any."""
        if self.failed:
            total = len(self.summaries) + len(self.failed)
            raise InputError(
                f"{len(self.failed)} of {total} scenes failed ({', '.join(self.failed)}): their warnings "
                "above say why"
            )


def for_each_scene(
    scenes: Scenes,
    work: Callable[[SceneRef, Path, bool], StageResult],
    reporter: Reporter = NULL,
    describe: Callable[[dict[str, Any]], str] | None = None,
) -> SceneResults:
    """Claim each scene of the selection and run ``work(scene, root, force)`` on it, under one
    progress bar. With several scenes a scene's input error is a warning and the loop goes on; with
    one it is raised. ``describe`` words a summary for one info line per scene done."""
    refs, root = scenes.refs(), scenes.root()
    summaries, failed = [], []
    with reporter.task("scenes", total=len(refs)) as advance:
        for ref in refs:
            try:
                claim_scene(root, ref, scenes.force, reporter)
                summary = work(ref, root, scenes.force).summary()
            except InputError as exc:
                if len(refs) == 1:
                    raise
                reporter.warn(f"skipped {ref.id}: {exc}")
                failed.append(ref.id)
            else:
                summaries.append(summary)
                if describe is not None and not summary.get("skipped"):
                    reporter.info(describe(summary))
            advance()
    return SceneResults(root, summaries, failed)
