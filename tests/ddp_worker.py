"""Run by ``test_ddp.py`` under ``torchrun --nproc-per-node 2``: a tiny point-network run on CPU
(Gloo) that writes what each process ended with to ``<out>/rank<r>.json``: a digest of its final
state_dict and the val scenes it validated, with the scores each validation returned.

Usage: ``ddp_worker.py OUT TRAIN_FOLDER[,...] VAL_FOLDER[,...]``
"""

from __future__ import annotations

import hashlib
import json
import sys
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).parent))
from helpers import tiny  # noqa: E402

from jpseg.io.scannet import scene_from_path  # noqa: E402
from jpseg.train import points as tp  # noqa: E402


def state_digest(state: dict[str, torch.Tensor]) -> str:
    """SHA-256 over every tensor of a state_dict (names, in sorted order, and bytes)."""
    h = hashlib.sha256()
    for name in sorted(state):
        h.update(name.encode())
        h.update(state[name].detach().cpu().contiguous().numpy().tobytes())
    return h.hexdigest()


def main(out: Path, train: list[str], val: list[str]) -> None:
    models: list[torch.nn.Module] = []
    calls: list[dict] = []

    class Recorded(tp.JointNet):
        def __init__(self, *args, **kwargs):
            super().__init__(*args, **kwargs)
            models.append(self)

    validate = tp.validate

    def recording(model, scenes, device, reporter=tp.NULL):
        result = validate(model, scenes, device, reporter)
        calls.append({"scenes": [s.scene_id for s in scenes], "result": result})
        return result

    tp.JointNet, tp.validate = Recorded, recording
    cfg = tp.PointsTrainConfig(
        network=tiny("global"), batch_size=1, steps=2, val_every=1, checkpoint_every=2, log_every=1, seed=3
    )
    summary = tp.train_points(
        cfg, [scene_from_path(p) for p in train], [scene_from_path(p) for p in val], out / "run"
    )
    record = {
        "rank": summary["rank"],
        "steps": summary["steps"],
        "state": state_digest(models[0].state_dict()),
        "validations": calls,
    }
    (out / f"rank{summary['rank']}.json").write_text(json.dumps(record))


if __name__ == "__main__":
    main(Path(sys.argv[1]), sys.argv[2].split(","), sys.argv[3].split(","))
