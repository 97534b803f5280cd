"""Where the joint network loses real scans: the views as the 2D network sees them, the 2D network's
per-class pixel accuracy on them, and the joint network fed with the scenes' own image features
against zero features (what an unseen vertex has), on real scans beside generated rooms.

    python experiments/real_gap.py --real-work WORK/joint --real DATA \\
        --generated-work OUT --generated DATA_ROOT [--split test] [--rooms 10] \\
        [--weights P] [--image-weights I] [--adapt-bn] [--into DIR]

``--real-work`` is the output root where ``experiments/real_scans.py`` ran the joint network
(``WORK/joint``: its views and features), ``--generated-work`` the output root of the generated
rooms' views and features (the recipe's ``points/out``). ``--adapt-bn`` adds rows: the 2D network
with its BatchNorm statistics re-estimated on each scene's own views (``jpseg backproject
--adapt-bn``: test-time adaptation), its pixel accuracy and the joint network fed with the features
it gives; and the joint network with its own BatchNorm statistics re-estimated on the scene.
Writes ``gap.json``, ``gap.md`` and ``views.png`` (four views of the first real and the first
generated scene at the 2D network's input size) into DIR (default ``experiments/results/real``).
"""

from __future__ import annotations

import argparse
import copy
import json
import os
import shutil
import sys
from pathlib import Path

import cv2
import numpy as np
import torch

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from jpseg.classes import CLASS_NAMES, IGNORE_INDEX, NUM_CLASSES, index_to_nyu40, nyu40_to_index  # noqa: E402
from jpseg.evaluate import confusion_matrix, summarize  # noqa: E402
from jpseg.geometry import vertex_normals  # noqa: E402
from jpseg.image.data import read_color, read_label, resize_color  # noqa: E402
from jpseg.image.network import DeepLab, adapt_batchnorm, network_from_weights  # noqa: E402
from jpseg.io.layout import features_dir, views_dir  # noqa: E402
from jpseg.io.scannet import SceneRef, find_scene, read_split  # noqa: E402
from jpseg.points.data import SceneArrays, read_features  # noqa: E402
from jpseg.points.network import load_point_network  # noqa: E402
from jpseg.points.settings import WindowSettings  # noqa: E402
from jpseg.points.window import plan_chunks, sliding_window  # noqa: E402
from jpseg.render.views import ViewSet, read_view_set  # noqa: E402
from jpseg.stages.options import BackprojectOptions  # noqa: E402
from jpseg.weights import BUNDLED_POINTS, bundled_weights, read_metadata  # noqa: E402

SOURCE = "synthetic"


def views_of(root: Path, scene: SceneRef) -> ViewSet:
    return read_view_set(views_dir(root, scene.id, SOURCE))


def images(views: ViewSet, size: tuple[int, int]) -> list[np.ndarray]:
    return [resize_color(read_color(views.color_path(n)), size) for n in views.names]


def view_statistics(views: ViewSet, size: tuple[int, int]) -> dict[str, float]:
    """Colour statistics of the pixels that hit the mesh, at the network's input size, and the share
    of pixels that hit nothing (holes, unscanned wall tops)."""
    s, v, clipped, holes = [], [], [], []
    for name, img in zip(views.names, images(views, size), strict=True):
        depth = cv2.resize(
            cv2.imread(str(views.depth_path(name)), cv2.IMREAD_UNCHANGED),
            size,
            interpolation=cv2.INTER_NEAREST,
        )
        hit = depth > 0
        hsv = cv2.cvtColor(img, cv2.COLOR_RGB2HSV)
        s.append(hsv[..., 1][hit] / 255.0)
        v.append(hsv[..., 2][hit] / 255.0)
        clipped.append((img[hit].max(axis=1) == 255).mean() if hit.any() else 0.0)
        holes.append(1.0 - hit.mean())
    s_all, v_all = np.concatenate(s), np.concatenate(v)
    return {
        "S mean": float(s_all.mean()),
        "near-grey share": float((s_all < 0.1).mean()),
        "V mean": float(v_all.mean()),
        "V p10": float(np.percentile(v_all, 10)),
        "V p90": float(np.percentile(v_all, 90)),
        "clipped share": float(np.mean(clipped)),
        "hole share": float(np.mean(holes)),
    }


def contact_sheet(
    rows: dict[str, list[SceneRef]], roots: dict[str, Path], size: tuple[int, int], path: Path
) -> None:
    """``path``: one row of 4 views (evenly spread over each scene's views) per scene kind, at the 2D
    network's input size, as the network sees them; the first scene of each kind."""
    sheet = []
    for kind, scenes in rows.items():
        views = views_of(roots[kind], scenes[0])
        picks = [views.names[i] for i in np.linspace(0, len(views.names) - 1, 4).astype(int)]
        row = np.concatenate([resize_color(read_color(views.color_path(n)), size) for n in picks], axis=1)
        label = f"{kind}: {scenes[0].id}"
        cv2.putText(row, label, (4, 14), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (255, 255, 255), 1, cv2.LINE_AA)
        sheet.append(row)
    cv2.imwrite(str(path), cv2.cvtColor(np.concatenate(sheet, axis=0), cv2.COLOR_RGB2BGR))


def adapt_point_bn(net, xyz: np.ndarray, feats: np.ndarray):
    """A copy of the joint network with every BatchNorm's statistics re-estimated on the scene's
    own windows and scene samples (cumulative averages over one pass, no weights changed)."""
    net = copy.deepcopy(net)
    for m in net.modules():
        if isinstance(m, torch.nn.BatchNorm1d):
            m.reset_running_stats()
            m.momentum = None
    net.train()
    for m in net.modules():  # dropout stays off: only the statistics are re-estimated
        if isinstance(m, torch.nn.Dropout):
            m.eval()
    cfg = net.config
    rng = np.random.default_rng(0)
    chunks, _ = plan_chunks(xyz, cfg.num_points, WindowSettings(), rng)
    xyz_t, feat_t = torch.from_numpy(np.ascontiguousarray(xyz, np.float32)), torch.from_numpy(feats)
    with torch.no_grad():
        for b in range(0, len(chunks), 8):
            idx = torch.from_numpy(np.stack([c.points for c in chunks[b : b + 8]]))
            scene = None
            if cfg.use_scene:
                pick = torch.from_numpy(rng.integers(len(xyz), size=(len(idx), cfg.scene_points)))
                scene = net.encode_scene(xyz_t[pick], feat_t[pick])
            net.forward_window(xyz_t[idx], feat_t[idx], scene)
    return net.eval()


def pixel_confusion(model: DeepLab, views: ViewSet, size: tuple[int, int]) -> np.ndarray:
    """(20, 20) pixel counts [truth][prediction] of the network on the views' label images."""
    conf = np.zeros((NUM_CLASSES, NUM_CLASSES), np.int64)
    with torch.inference_mode():
        for name, img in zip(views.names, images(views, size), strict=True):
            label = cv2.resize(read_label(views.label_path(name)), size, interpolation=cv2.INTER_NEAREST)
            truth = nyu40_to_index(label)
            _, logits = model(torch.from_numpy(img).permute(2, 0, 1)[None].contiguous())
            logits = torch.nn.functional.interpolate(logits, size=(size[1], size[0]), mode="bilinear")
            pred = logits.argmax(1)[0].numpy()
            keep = truth != IGNORE_INDEX
            conf += np.bincount(truth[keep] * NUM_CLASSES + pred[keep], minlength=NUM_CLASSES**2).reshape(
                NUM_CLASSES, NUM_CLASSES
            )
    return conf


def pixel_scores(conf: np.ndarray) -> dict:
    truth = conf.sum(axis=1)
    out = {"pixel accuracy": float(np.trace(conf) / max(truth.sum(), 1)), "classes": {}}
    for c in np.flatnonzero(truth):
        row = conf[c].copy()
        hit = int(row[c])
        row[c] = -1
        out["classes"][CLASS_NAMES[c]] = {
            "pixels": int(truth[c]),
            "accuracy": hit / int(truth[c]),
            "most often taken for": CLASS_NAMES[int(row.argmax())],
        }
    return out


def adapted_features(scene: SceneRef, root: Path, image_weights: Path, into: Path) -> np.ndarray:
    """The scene's features from ``jpseg backproject --adapt-bn`` on its views (hard-linked from
    ``root`` into ``into``, so the stage runs on them as it would at predict)."""
    from jpseg.stages import backproject

    source, target = views_dir(root, scene.id, SOURCE), views_dir(into, scene.id, SOURCE)
    if not target.is_dir():
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copytree(source, target, copy_function=os.link)
    options = BackprojectOptions(weights=image_weights, adapt_bn=True)
    backproject.run(scene, into, options)
    count = scene.read_mesh().num_vertices
    return read_features(features_dir(into, scene.id, SOURCE) / "features.npy", count, 256)


def measure(scenes: list[SceneRef], root: Path, net, image_weights: Path, adapt: Path | None) -> dict:
    """Every statistic over a set of scenes (views and features under ``root``): pooled pixel scores,
    the mean of the view statistics, and the joint network's confusion with the scenes' own,
    zero and (with ``adapt``, an output root for them) BN-adapted features, pooled."""
    model, meta = network_from_weights(image_weights)
    size = tuple(meta["config"]["image_size"])
    stats, pixels, pixels_adapted = (
        [],
        np.zeros((NUM_CLASSES,) * 2, np.int64),
        np.zeros((NUM_CLASSES,) * 2, np.int64),
    )
    rows = {"own features": np.zeros((41, 41), np.uint64), "zero features": np.zeros((41, 41), np.uint64)}
    if adapt:
        rows["BN-adapted features"] = np.zeros((41, 41), np.uint64)
        rows["own features, point BN adapted"] = np.zeros((41, 41), np.uint64)
    for scene in scenes:
        views = views_of(root, scene)
        mesh = scene.read_mesh()
        gt = scene.ground_truth()
        stats.append(view_statistics(views, size))
        pixels += pixel_confusion(model, views, size)
        own = read_features(
            features_dir(root, scene.id, SOURCE) / "features.npy",
            mesh.num_vertices,
            net.config.image_feature_dim,
        )
        xyz = mesh.vertices
        normals = vertex_normals(xyz, mesh.faces)
        variants = {"own features": own, "zero features": np.zeros_like(own)}
        nets = {name: net for name in variants}
        if adapt:
            adapted, _ = network_from_weights(image_weights)
            at_size = np.stack(images(views, size))  # in the stage's batches of 8
            batches = [
                torch.from_numpy(at_size[b : b + 8]).permute(0, 3, 1, 2).contiguous()
                for b in range(0, len(at_size), 8)
            ]
            pixels_adapted += pixel_confusion(adapt_batchnorm(adapted, batches), views, size)
            variants["BN-adapted features"] = adapted_features(scene, root, image_weights, adapt)
            nets["BN-adapted features"] = net
            own_inputs = SceneArrays(scene.id, xyz, normals, np.zeros(0, np.uint8), own).point_features(
                np.arange(len(xyz)), net.config
            )
            variants["own features, point BN adapted"] = own
            nets["own features, point BN adapted"] = adapt_point_bn(net, xyz, own_inputs)
        for name, features in variants.items():
            arrays = SceneArrays(scene.id, xyz, normals, np.zeros(0, np.uint8), features)
            result = sliding_window(nets[name], xyz, arrays.point_features(np.arange(len(xyz)), net.config))
            rows[name] += confusion_matrix(gt, index_to_nyu40(result.labels(xyz)))
        print(f"  {scene.id}: done", flush=True)
    out = {
        "scenes": [s.id for s in scenes],
        "views": {k: float(np.mean([s[k] for s in stats])) for k in stats[0]},
        "2D pixels": pixel_scores(pixels),
        "joint": {},
    }
    if adapt:
        out["2D pixels, BN adapted"] = pixel_scores(pixels_adapted)
    for name, conf in rows.items():
        got = summarize(conf)
        out["joint"][name] = {
            "miou": got["miou"],
            "accuracy": got["accuracy"],
            "class_iou": {k: v for k, v in got["class_iou"].items() if v is not None},
        }
    return out


def markdown(result: dict) -> str:
    kinds = list(result)
    rooms = ", ".join(f"{k} ({len(result[k]['scenes'])} scenes)" for k in kinds)
    lines = [f"# The real-scan gap: {rooms}", ""]
    lines += [
        "## Views as the 2D network sees them",
        "",
        "| statistic | " + " | ".join(kinds) + " |",
        "|---|" + "---:|" * len(kinds),
    ]
    for key in result[kinds[0]]["views"]:
        lines.append(f"| {key} | " + " | ".join(f"{result[k]['views'][key]:.3f}" for k in kinds) + " |")
    for title in ("2D pixels", "2D pixels, BN adapted"):
        if title not in result[kinds[0]]:
            continue
        lines += [
            "",
            f"## {title}: accuracy per class (most often taken for)",
            "",
            "| class | " + " | ".join(kinds) + " |",
            "|---|" + "---:|" * len(kinds),
        ]
        names = sorted({c for k in kinds for c in result[k][title]["classes"]}, key=CLASS_NAMES.index)
        for c in names:
            cells = []
            for k in kinds:
                got = result[k][title]["classes"].get(c)
                cells.append(
                    "–" if got is None else f"{100 * got['accuracy']:.1f} ({got['most often taken for']})"
                )
            lines.append(f"| {c} | " + " | ".join(cells) + " |")
        lines.append(
            "| **pixel accuracy** | "
            + " | ".join(f"**{100 * result[k][title]['pixel accuracy']:.1f}**" for k in kinds)
            + " |"
        )
    lines += [
        "",
        "## The joint network fed with",
        "",
        "| features | " + " | ".join(f"{k} mIoU / acc." for k in kinds) + " |",
        "|---|" + "---:|" * len(kinds),
    ]
    for name in result[kinds[0]]["joint"]:
        cells = [
            f"{100 * result[k]['joint'][name]['miou']:.1f} / {100 * result[k]['joint'][name]['accuracy']:.1f}"
            for k in kinds
        ]
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        description=__doc__.split("\n\n")[0],
        epilog=__doc__.split("\n\n", 1)[1],
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument(
        "--real-work", type=Path, required=True, help="output root of the real scenes' joint run"
    )
    parser.add_argument("--real", type=Path, required=True, help="folder of real ScanNet scene folders")
    parser.add_argument(
        "--generated-work", type=Path, required=True, help="output root of the generated rooms"
    )
    parser.add_argument("--generated", type=Path, required=True, help="data root of the generated rooms")
    parser.add_argument("--split", default="test")
    parser.add_argument(
        "--rooms", type=int, default=10, help="generated rooms to measure (the first of the split)"
    )
    parser.add_argument("--weights", type=Path, default=None, help="joint point weights [bundled]")
    parser.add_argument("--image-weights", type=Path, default=None, help="image weights [the joint run's]")
    parser.add_argument("--adapt-bn", action="store_true", help="also the 2D network adapted to each scene")
    parser.add_argument("--into", type=Path, default=REPO / "experiments" / "results" / "real")
    args = parser.parse_args(argv)
    from real_scans import scenes_of  # the report's scene discovery

    real = scenes_of(args.real)
    generated = [
        find_scene(args.generated, sid) for sid in read_split(args.split, args.generated)[: args.rooms]
    ]
    weights = args.weights or bundled_weights(BUNDLED_POINTS)
    net, _ = load_point_network(weights)
    image = args.image_weights
    if image is None:
        image = Path(
            json.loads((args.real_work / "predictions" / f"{real[0].id}.json").read_text())["image_weights"]
        )
    adapt = args.into / "adapted" if args.adapt_bn else None
    result = {
        "real": measure(real, args.real_work, net, image, adapt),
        "generated": measure(generated, args.generated_work, net, image, adapt),
    }
    result["weights"] = {"points": str(weights), "image": str(image)}
    args.into.mkdir(parents=True, exist_ok=True)
    (args.into / "gap.json").write_text(json.dumps(result, indent=1) + "\n")
    size = tuple(read_metadata(image)["config"]["image_size"])
    contact_sheet(
        {"real": real, "generated": generated},
        {"real": args.real_work, "generated": args.generated_work},
        size,
        args.into / "views.png",
    )
    (args.into / "gap.md").write_text(markdown({k: v for k, v in result.items() if k != "weights"}))
    print((args.into / "gap.md").read_text())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
