"""Training speed of ``train points`` (lite and paper) and ``train image``, this tree against a base
commit side by side in one run.

Each measurement runs in its own subprocess (so each has its own peak memory) with ``PYTHONPATH``
pointing at this tree (``new``) or at a git worktree of the base commit (``base``); new and base
alternate, round after round, and the table gives the median of the rounds. Rows:

- ``points``: the real training loop (``train_points`` on 3 generated rooms with the bundled 2D
  network's features from 10 views at 160×120, full ablation, batch 6, no validation), steps/s
  over the steps after the first, with windows/s (= 6 × steps/s), GFLOP/s (3 × the forward FLOPs
  per step / step time) and the process's peak memory; then one manual step split into parts:
  sampling and data (cut + collate), point ops (FPS, ball query, 3-NN; new: the plan that the data
  thread prepares), forward (less point ops), backward, optimiser, and one windowed validation of a
  scene.
- ``image``: ``train_image``'s step (small encoder, batch 8) at 160×120 and 320×240 on random views,
  images/s.

    python benchmarks/train_speed.py [--base b785ceb] [--rounds 2] [--steps 4] [--paper-steps 2]
                                     [--threads 2] [--only points,image] [--curve 0]

Last, each preset trains 3 steps in both trees with dropout off and the float32 losses are compared
(the new tree draws dropout masks as ``uniform >= p``, the base by ``bernoulli_``: with dropout on,
the runs drop other points). ``--curve N`` also trains ``lite`` N steps in float32 and in bf16 (new
tree) and prints both loss curves' difference. The base worktree is made in a temporary folder
when ``--base-tree`` is not given.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
ROOMS = 3


# --------------------------------------------------------------------------- child side


def _scenes(data: Path):
    """The generated rooms (``jpseg synth``) and the output root of their features."""
    from jpseg.io.scannet import scene_from_path

    folders = sorted(p for p in data.glob("scans/scene*") if p.is_dir())  # as `jpseg synth` writes them
    return [scene_from_path(p) for p in folders], data.parent / "out"


def _clock():
    """A reporter that records the time at the end of every training step."""
    import contextlib

    from jpseg.progress import NullReporter

    class Clock(NullReporter):
        def __init__(self):
            self.times: list[float] = []

        @contextlib.contextmanager
        def task(self, description, total=None):
            def advance(k=1, **fields):
                if description == "training" and fields:
                    self.times.append(time.perf_counter())

            yield advance

    return Clock()


def child_points(args) -> dict:
    import numpy as np
    import torch
    from model_speed import OpTimer  # (the benchmarks' folder is on sys.path)

    from jpseg.points.data import class_weights, collate, label_counts
    from jpseg.points.network import JointNet, flop_count, preset
    from jpseg.train import points as tp

    torch.set_num_threads(args.threads)
    refs, out_root = _scenes(Path(args.data))
    net = preset(args.preset, "full", **({} if args.dropout is None else {"dropout": args.dropout}))
    cfg = tp.PointsTrainConfig(
        network=net,
        batch_size=6,
        steps=args.steps,
        val_every=10**9,
        checkpoint_every=10**9,
        log_every=10**9,
        seed=0,
        bf16=args.bf16,
    )
    clock = _clock()
    with tempfile.TemporaryDirectory() as run:
        res = tp.train_points(cfg, refs, [], Path(run) / "run", out_root, device=args.device, reporter=clock)
    dt = np.diff(clock.times)  # step k's time = between the ends of steps k-1 and k (first dropped)
    step_s = float(np.median(dt)) if len(dt) else float("nan")
    out = {
        "step_s": step_s,
        "losses": res["losses_this_session"],
        "gflops": 3 * 6 * flop_count(net) / step_s / 1e9,
    }
    if args.device != "cpu" or args.no_parts:
        return out
    # one manual step in parts (the loop's own functions; the base has no plan: its point ops are
    # timed inside the forward pass)
    scenes = tp.load_scenes(refs, net, out_root, "synthetic", tp.NULL, "")
    stream = tp.SampleStream(scenes, cfg, class_weights(label_counts(scenes)))
    torch.manual_seed(0)
    model = JointNet(net).train()
    opt = torch.optim.Adam(model.parameters(), lr=1e-3)
    parts = {k: [] for k in ("data", "point ops", "forward", "backward", "optimiser")}
    for step in range(2):
        t0 = time.perf_counter()
        batch = collate(stream.batch(step))
        t1 = time.perf_counter()
        plan, ops_s = None, 0.0
        if hasattr(model, "plan"):
            plan = model.plan(batch["xyz"], batch["scene_xyz"])
            args_ = (plan,)
        else:
            args_ = ()
        t2 = time.perf_counter()
        with OpTimer() as timer, torch.autocast("cpu", torch.bfloat16, enabled=args.bf16):
            logits = model(batch["xyz"], batch["feats"], batch["scene_xyz"], batch["scene_feats"], *args_)
        loss = tp.weighted_loss(logits, batch["labels"], batch["weights"])
        t3 = time.perf_counter()
        ops_s = (t2 - t1) + timer.seconds
        opt.zero_grad(set_to_none=True)
        loss.backward()
        t4 = time.perf_counter()
        opt.step()
        t5 = time.perf_counter()
        for k, v in zip(parts, (t1 - t0, ops_s, t3 - t2 - timer.seconds, t4 - t3, t5 - t4), strict=True):
            parts[k].append(v)
    out["parts"] = {k: v[-1] for k, v in parts.items()}
    t = time.perf_counter()
    if hasattr(tp, "validate"):
        tp.validate(model, scenes[:1], torch.device("cpu"))
    else:  # the base commit's name and arguments
        tp.evaluate_windows(model, scenes[:1], torch.device("cpu"), 0, 6, args.bf16)
    out["parts"]["validation (1 scene)"] = time.perf_counter() - t
    return out


def child_image(args) -> dict:
    """``train_image`` itself (the real loop) on random views held in memory (its view loading
    is replaced: no files), one epoch; the median step time leaves out the first and the last
    (which writes weights)."""
    from types import SimpleNamespace

    import numpy as np
    import torch

    from jpseg.image.data import ImageSet
    from jpseg.train import image as ti

    torch.set_num_threads(args.threads)
    w, h = args.size
    rng = np.random.default_rng(0)
    n = 8 * (args.steps + 2)
    views = ImageSet(
        rng.integers(0, 256, (n, h, w, 3), dtype=np.uint8), rng.integers(0, 20, (n, h, w), dtype=np.uint8)
    )
    ti.labelled_views = lambda *a, **k: [None] * n
    ti.ImageSet = SimpleNamespace(load=lambda *a, **k: views)
    cfg = ti.ImageTrainConfig(image_size=[w, h], batch_size=8, epochs=1, bf16=args.bf16)
    clock = _clock()
    with tempfile.TemporaryDirectory() as run:
        ti.train_image(cfg, [SimpleNamespace(id="random")], [], Path(run) / "run", Path(run), reporter=clock)
    step_s = float(np.median(np.diff(clock.times)[:-1]))
    return {"step_s": step_s, "images_s": 8 / step_s}


# --------------------------------------------------------------------------- parent side


def run_child(tree: Path, mode: str, extra: list[str], timeout: int) -> dict:
    env = {**os.environ, "PYTHONPATH": str(tree)}
    cmd = [sys.executable, __file__, "--child", mode, *extra]
    t = time.perf_counter()
    res = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=timeout)
    if res.returncode != 0:
        raise RuntimeError(f"{tree} {mode} {extra} failed:\n{res.stderr[-3000:]}")
    out = json.loads(res.stdout.strip().splitlines()[-1])
    out["wall_s"] = time.perf_counter() - t
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--base", default="b785ceb")
    ap.add_argument("--base-tree", type=Path)
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--steps", type=int, default=5, help="lite steps per run (the first is not timed)")
    ap.add_argument("--paper-steps", type=int, default=3)
    ap.add_argument("--image-steps", type=int, default=6)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--only", default="points,image")
    ap.add_argument("--curve", type=int, default=0)
    ap.add_argument("--child")
    ap.add_argument("--preset")
    ap.add_argument("--size", type=int, nargs=2)
    ap.add_argument("--data")
    ap.add_argument("--bf16", action="store_true")
    ap.add_argument("--device", default="cpu", help="child: the training device (points)")
    ap.add_argument("--no-parts", action="store_true", help="child: the loop's steps/s only")
    ap.add_argument("--dropout", type=float, help="child: the network's dropout (default: the preset's)")
    args = ap.parse_args()
    if args.child:
        out = child_points(args) if args.child == "points" else child_image(args)
        out["peak_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
        print(json.dumps(out))
        return
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        base = args.base_tree
        if base is None:
            base = tmp / "base"
            subprocess.run(
                ["git", "-C", str(ROOT), "worktree", "add", "--detach", str(base), args.base],
                check=True,
                capture_output=True,
            )
        try:
            _compare(args, tmp, base)
        finally:
            if args.base_tree is None:
                subprocess.run(
                    ["git", "-C", str(ROOT), "worktree", "remove", "--force", str(base)], check=False
                )


def _compare(args, tmp: Path, base: Path) -> None:
    import torch

    print(
        f"torch {torch.__version__}, {args.threads} threads, {os.cpu_count()} cores; base {args.base}; "
        f"median of {args.rounds} rounds, new and base alternating"
    )
    data = tmp / "data"
    env, out = {**os.environ, "PYTHONPATH": str(ROOT)}, str(tmp / "out")
    for cmd in (
        ["synth", data, "--scenes", ROOMS, "--seed", 0, "--val", 0, "--test", 0],
        [
            "render",
            "--data-root",
            data,
            "--split",
            "train",
            "--out",
            out,
            "--view-size",
            "160x120",
            "--max-views",
            10,
        ],
        ["backproject", "--data-root", data, "--split", "train", "--out", out],
    ):  # bundled 2D weights
        subprocess.run([sys.executable, "-m", "jpseg", *map(str, cmd), "--quiet"], check=True, env=env)
    common = ["--threads", str(args.threads), "--data", str(data)]
    jobs = []  # (label, tree, mode, extra)
    if "points" in args.only:
        for name, steps in (("lite", args.steps), ("paper", args.paper_steps)):
            extra = [*common, "--preset", name, "--steps", str(steps)]
            jobs += [
                (f"points {name}", "base", "points", extra),
                (f"points {name}", "new", "points", extra),
                (f"points {name} bf16", "new", "points", [*extra, "--bf16"]),
            ]
    if "image" in args.only:
        for w, h in ((160, 120), (320, 240)):
            extra = [*common, "--size", str(w), str(h), "--steps", str(args.image_steps)]
            jobs += [
                (f"image {w}x{h}", "base", "image", extra),
                (f"image {w}x{h}", "new", "image", extra),
                (f"image {w}x{h} bf16", "new", "image", [*extra, "--bf16"]),
            ]
    results: dict[tuple[str, str], list[dict]] = {}
    for r in range(args.rounds):
        for label, which, mode, extra in jobs:
            tree = base if which == "base" else ROOT
            out = run_child(tree, mode, extra, timeout=1800)
            results.setdefault((label, which), []).append(out)
            print(f"  round {r + 1}: {label:18s} {which:4s} {out['step_s']:.3f} s/step", flush=True)
    _report(results)
    if "points" in args.only:
        _same_losses(common, base)
    if args.curve:
        _curve(args, common)


def _med(rows: list[dict], key: str) -> float:
    return statistics.median(r[key] for r in rows)


def _report(results: dict) -> None:
    print("\n| run | tree | s/step | steps/s | windows or images/s | GFLOP/s | peak MB | ×base |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- |")
    for (label, which), rows in results.items():
        step = _med(rows, "step_s")
        base_rows = results.get((label.replace(" bf16", ""), "base"))
        ratio = f"{_med(base_rows, 'step_s') / step:.2f}x" if base_rows else "-"
        per = 8 / step if label.startswith("image") else 6 / step
        gf = f"{_med(rows, 'gflops'):.1f}" if "gflops" in rows[0] else "-"
        print(
            f"| {label} | {which} | {step:.3f} | {1 / step:.2f} | {per:.1f} | {gf} | "
            f"{_med(rows, 'peak_mb'):.0f} | {ratio} |"
        )
    print("\nparts of one step (s; last round):")
    for (label, which), rows in results.items():
        if "parts" in rows[-1]:
            parts = ", ".join(f"{k} {v:.3f}" for k, v in rows[-1]["parts"].items())
            print(f"  {label} {which}: {parts}")


def _same_losses(common: list[str], base: Path) -> None:
    """The float32 loss of each step, base against new, for the same seed. Dropout is off here:
    the new tree draws its masks another way (uniform >= p), so with dropout on the two runs drop
    other points and their losses differ by more than rounding."""
    for name in ("lite", "paper"):
        extra = [*common, "--preset", name, "--steps", "3", "--dropout", "0", "--no-parts"]
        la, lb = (run_child(tree, "points", extra, timeout=1800)["losses"] for tree in (base, ROOT))
        diff = max(abs(x - y) / max(abs(x), 1e-9) for x, y in zip(la, lb, strict=True))
        print(
            f"  points {name}: loss per step, base vs new (float32, same seed, no dropout, 3 steps): "
            f"max relative difference {diff:.2e}"
        )


def _curve(args, common: list[str]) -> None:
    """bf16's effect on the loss curve: ``lite`` for ``--curve`` steps, float32 and bf16."""
    import numpy as np

    extra = [*common, "--preset", "lite", "--steps", str(args.curve)]
    f32 = run_child(ROOT, "points", extra, timeout=3600)["losses"]
    bf = run_child(ROOT, "points", [*extra, "--bf16"], timeout=3600)["losses"]
    f32, bf = np.array(f32), np.array(bf)
    k = max(1, len(f32) // 10)
    print(f"\nlite loss curve over {len(f32)} steps, mean of each tenth (float32 / bf16):")
    for s in range(0, len(f32), k):
        print(
            f"  steps {s + 1:4d}-{min(s + k, len(f32)):4d}: {f32[s : s + k].mean():.4f} / "
            f"{bf[s : s + k].mean():.4f}"
        )
    print(f"  last tenth: float32 {f32[-k:].mean():.4f}, bf16 {bf[-k:].mean():.4f}")


if __name__ == "__main__":
    main()
