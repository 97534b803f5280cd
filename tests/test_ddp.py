"""``jpseg train points`` under torchrun: two CPU processes (Gloo) end with the same network, and
both validate their share of the val scenes."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
from ddp_worker import state_digest
from helpers import write_room

from jpseg.classes import IGNORE_INDEX, nyu40_to_index
from jpseg.io.scannet import scene_from_path
from jpseg.weights import load_weights

ROOT = Path(__file__).resolve().parents[1]


def test_two_processes_end_with_identical_weights_and_both_validate(tmp_path):
    data = tmp_path / "data"
    train = [write_room(data, "scene1000_00", step=0.2), write_room(data, "scene1001_00", step=0.2, seed=1)]
    val = [
        write_room(data, "scene1002_00", step=0.25, seed=2),
        write_room(data, "scene1003_00", step=0.2, seed=3),
    ]
    env = {
        **os.environ,
        "OMP_NUM_THREADS": "1",
        "PYTHONPATH": os.pathsep.join(p for p in (str(ROOT), os.environ.get("PYTHONPATH")) if p),
    }
    cmd = [
        sys.executable,
        "-m",
        "torch.distributed.run",
        "--standalone",
        "--nproc-per-node",
        "2",
        str(ROOT / "tests" / "ddp_worker.py"),
        str(tmp_path),
        ",".join(map(str, train)),
        ",".join(map(str, val)),
    ]
    res = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=300)
    (tmp_path / "log.txt").write_text(res.stdout + res.stderr)
    assert res.returncode == 0, res.stdout[-3000:] + res.stderr[-3000:]
    ranks = [json.loads((tmp_path / f"rank{r}.json").read_text()) for r in (0, 1)]
    assert [r["rank"] for r in ranks] == [0, 1] and all(r["steps"] == 2 for r in ranks)
    # the same network on both processes, and it is the one rank 0 saved
    saved, _ = load_weights(tmp_path / "run" / "last.safetensors", "points")
    assert ranks[0]["state"] == ranks[1]["state"] == state_digest(saved)
    # both validated (steps 1 and 2), each its own share, and both got the scores of all val scenes
    shares = [[call["scenes"] for call in r["validations"]] for r in ranks]
    assert shares == [[["scene1002_00"]] * 2, [["scene1003_00"]] * 2]
    assert ranks[0]["validations"] == [{**c, "scenes": ["scene1002_00"]} for c in ranks[1]["validations"]]
    annotated = sum(
        int((nyu40_to_index(scene_from_path(v).ground_truth()) != IGNORE_INDEX).sum()) for v in val
    )
    assert all(c["result"]["counted"] == annotated for c in ranks[0]["validations"])
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert np.isclose(
        summary["last_val"]["miou"], ranks[1]["validations"][-1]["result"]["miou"], equal_nan=True
    )
