"""Weight averaging of point networks: the tensor-by-tensor mean of several weights files of one
network (as stochastic weight averaging takes it over the ends of a training's learning-rate
cycles), then every BatchNorm's statistics estimated again for the averaged network on windows of
the training scenes (an average of networks' statistics is not the statistics of their average)."""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

import torch

from jpseg.device import resolve_device
from jpseg.errors import InputError
from jpseg.io.layout import features_dir, output_root
from jpseg.io.scannet import data_root_from, split_scenes
from jpseg.io.stamp import Stamp, sha256
from jpseg.points.config import JointNetConfig, SampleConfig
from jpseg.points.data import class_weights, label_counts
from jpseg.points.network import JointNet
from jpseg.progress import NULL, Reporter
from jpseg.provenance import training_pipeline
from jpseg.train.common import seed_everything
from jpseg.train.config import AverageSettings, PointsTrainConfig
from jpseg.train.points import SampleStream, load_scenes
from jpseg.weights import load_weights, save_weights

#: what makes a network's image-feature inputs: averaged networks must agree on it
INPUTS = ("source", "views", "image_weights", "features")
#: training records that describe one network and not their mean
NOT_OF_THE_MEAN = ("step", "val", "test", "inference")


def average_states(paths: Sequence[Path]) -> tuple[dict[str, torch.Tensor], list[dict[str, Any]]]:
    """The mean of every floating-point tensor of point weights files that describe one network
    and take the same inputs (summed in float64, stored in each tensor's dtype; integer buffers,
    BatchNorm's batch counts, are the last file's), with every file's metadata."""
    loaded = [load_weights(p, "points") for p in paths]
    first_state, first_meta = loaded[0]
    for path, (state, meta) in zip(paths[1:], loaded[1:], strict=True):
        if meta["config"].get("network") != first_meta["config"].get("network"):
            raise InputError(f"describes another network than {paths[0]}", path)
        differs = _inputs_differ(
            meta["training"].get("pipeline", {}), first_meta["training"].get("pipeline", {})
        )
        if differs:
            raise InputError(f"takes image features {differs} than {paths[0]}", path)
        if {k: v.shape for k, v in state.items()} != {k: v.shape for k, v in first_state.items()}:
            raise InputError(f"holds other tensors than {paths[0]}", path)
    last_state = loaded[-1][0]
    mean = {
        name: torch.stack([s[name].double() for s, _ in loaded]).mean(0).to(tensor.dtype)
        if tensor.is_floating_point()
        else tensor
        for name, tensor in last_state.items()
    }
    return mean, [meta for _, meta in loaded]


def reestimate_batchnorm(model: torch.nn.Module, batches: Iterator[tuple[dict, Any]]) -> None:
    """Set every BatchNorm's running mean and variance to their plain average over ``batches``
    (``(inputs, plan)`` as the training step takes them; training mode, no gradient); the model
    is left in eval mode."""
    layers = [m for m in model.modules() if isinstance(m, torch.nn.modules.batchnorm._BatchNorm)]
    for layer in layers:
        layer.reset_running_stats()
        layer.momentum = None  # (None: a cumulative average)
    model.train()
    with torch.no_grad():
        for batch, plan in batches:
            model(batch["xyz"], batch["feats"], batch["scene_xyz"], batch["scene_feats"], plan)
    model.eval()


def average_points(settings: AverageSettings, reporter: Reporter = NULL) -> dict[str, Any]:
    """``jpseg train average``: write the mean of ``settings.weights`` (BatchNorm re-estimated on
    ``bn_batches`` batches of the split's training windows, cut as the last file's training cut
    them) to ``settings.output``; returns the summary."""
    settings.check()
    paths = [Path(p) for p in settings.weights]
    state, metas = average_states(paths)
    meta, config = metas[-1], metas[-1]["config"]
    training = {k: v for k, v in meta["training"].items() if k not in NOT_OF_THE_MEAN}
    training["averaged"] = [
        {"name": f"{p.parent.name}/{p.name}", "sha256": sha256(p), "step": m["training"].get("step")}
        for p, m in zip(paths, metas, strict=True)
    ]
    summary: dict[str, Any] = {"output": str(settings.output), "averaged": len(paths), "bn_batches": 0}
    if settings.bn_batches:
        device = resolve_device(settings.device)
        cfg = PointsTrainConfig(
            network=JointNetConfig.from_dict(config["network"]),
            sample=SampleConfig(**config.get("sample", {})),
            batch_size=int(config.get("batch_size", PointsTrainConfig.batch_size)),
            seed=settings.seed,
            source=config.get("source", PointsTrainConfig.source),
        )
        out = output_root(settings.out)
        refs = split_scenes(settings.split, data_root_from(settings.data_root))
        if not refs:
            raise InputError(f"split {settings.split!r} holds no scenes", data_root_from(settings.data_root))
        _check_features(refs, out, cfg, meta, paths[-1])
        trained_on = set(meta["training"].get("pipeline", {}).get("train_scenes") or ())
        others = [r.id for r in refs if r.id not in trained_on]
        if trained_on and others:
            reporter.warn(
                f"{paths[-1]}: {len(others)} of the {len(refs)} scenes BatchNorm is estimated on are not "
                f"among its training scenes (e.g. {others[0]})"
            )
        seed_everything(settings.seed)
        scenes = load_scenes(refs, cfg.network, out, cfg.source, reporter, "training")
        stream = SampleStream(scenes, cfg, class_weights(label_counts(scenes)))
        model = JointNet(cfg.network)
        model.load_state_dict(state)
        model.to(device)

        def batches(advance) -> Iterator[tuple[dict, Any]]:
            for step in range(settings.bn_batches):
                batch, plan = stream.prepared(model, step)
                yield {k: v.to(device) for k, v in batch.items()}, plan.to(device)
                advance()

        with reporter.task("re-estimating BatchNorm", total=settings.bn_batches) as advance:
            reestimate_batchnorm(model, batches(advance))
        state = {k: v.cpu() for k, v in model.state_dict().items()}
        training["bn_reestimated"] = {
            "split": settings.split,
            "scenes": [r.id for r in refs],
            "batches": settings.bn_batches,
            "batch_size": cfg.batch_size,
            "seed": settings.seed,
        }
        summary.update(bn_batches=settings.bn_batches, bn_scenes=len(refs))
    save_weights(settings.output, state, "points", config, training)
    return summary


def _check_features(refs: list, out: Path, cfg: PointsTrainConfig, meta: dict, path: Path) -> None:
    """The scenes' image features must be what the averaged networks were trained on."""
    if not cfg.network.use_image_features:
        return
    made = training_pipeline(refs, [], out, cfg.source, True)
    differs = _inputs_differ(made, meta["training"].get("pipeline", {}))
    if differs:
        raise InputError(
            f"image features {differs} than the features {path.name} was trained on",
            features_dir(out, refs[0].id, cfg.source),
        )


def _inputs_differ(pipeline: dict, reference: dict) -> str | None:
    """How the image inputs a pipeline records differ from the reference's, in words (None: alike)."""
    now, before = ({k: p.get(k) for k in INPUTS} for p in (pipeline, reference))
    return Stamp("inputs", 0, settings=now).mismatch(Stamp("inputs", 0, settings=before))
