"""``jpseg train points``: schedules, exact resume, weights and log files, the CLI."""

from __future__ import annotations

import csv
import json
import shutil
from dataclasses import replace

import numpy as np
import pytest
import torch
from click.testing import CliRunner
from helpers import tiny, write_room

from jpseg import api
from jpseg.cli.main import cli
from jpseg.errors import InputError
from jpseg.io.layout import features_dir
from jpseg.io.mesh import write_ply
from jpseg.io.scannet import scene_from_path
from jpseg.io.stamp import Stamp, file_record, mesh_counts, sha256, weights_record
from jpseg.points.config import SampleConfig
from jpseg.points.data import load_scene
from jpseg.points.network import JointNet, JointNetConfig, load_point_network, preset
from jpseg.provenance import Pipeline, resolve_pipeline
from jpseg.render.options import RenderOptions, ViewSize
from jpseg.train import points as tp
from jpseg.weights import BUNDLED_IMAGE, bundled_weights, load_weights, save_weights


class StopAfter:
    """A reporter whose training progress raises KeyboardInterrupt once ``n`` steps have run."""

    def __init__(self, n: int):
        self.n = n

    def task(self, description, total=None):
        import contextlib

        @contextlib.contextmanager
        def cm():
            count = [0]

            def advance(k=1, **fields):
                count[0] += k
                if description == "training" and fields and count[0] > self.n:
                    raise KeyboardInterrupt

            yield advance

        return cm()

    def info(self, message):
        pass

    def warn(self, message):
        pass


@pytest.fixture(scope="module")
def room(tmp_path_factory):
    return scene_from_path(write_room(tmp_path_factory.mktemp("data")))


def _cfg(**kw) -> tp.PointsTrainConfig:
    return tp.PointsTrainConfig(
        network=tiny("global"),
        batch_size=2,
        steps=4,
        checkpoint_every=2,
        val_every=2,
        log_every=1,
        seed=7,
        **kw,
    )


def test_schedules():
    cfg = _cfg()
    assert tp.lr_factor(cfg, 1999, 10_000) == 1.0 and tp.lr_factor(cfg, 4000, 10_000) == pytest.approx(0.81)
    poly = replace(cfg, lr_schedule="poly")
    assert tp.lr_factor(poly, 0, 100) == 1.0 and tp.lr_factor(poly, 50, 100) == pytest.approx(0.5**0.9)
    assert tp.lr_factor(poly, 100, 100) == 0.0
    assert [tp.bn_momentum(s) for s in (0, 2000, 4000, 14000)] == [0.5, 0.25, 0.125, 0.01]
    assert tp.total_steps(replace(cfg, steps=None, epochs=3), num_scenes=10) == 15  # 30 samples / batch 2
    assert tp.total_steps(replace(cfg, steps=None, epochs=3, batch_size=6), num_scenes=10) == 5


def test_weighted_loss_by_hand():
    logits = torch.tensor([[[0.0, 0.0], [2.0, 0.0], [0.0, 0.0]]])
    labels = torch.tensor([[0, 1, 255]])
    w = torch.tensor([[1.0, 2.0, 0.0]])
    ce1 = np.log(2.0)
    ce2 = -np.log(np.exp(0) / (np.exp(2) + np.exp(0)))
    assert float(tp.weighted_loss(logits, labels, w)) == pytest.approx((ce1 + 2 * ce2) / 2, rel=1e-6)


def test_resume_reproduces_the_uninterrupted_run(room, tmp_path):
    cfg = _cfg()
    full = tp.train_points(cfg, [room], [room], tmp_path / "a")
    with pytest.raises(KeyboardInterrupt):
        tp.train_points(cfg, [room], [room], tmp_path / "b", reporter=StopAfter(3))
    resumed = tp.train_points(cfg, [room], [room], tmp_path / "b", resume=True)
    assert len(full["losses_this_session"]) == 4 and len(resumed["losses_this_session"]) == 2
    assert resumed["losses_this_session"] == full["losses_this_session"][2:]

    def rows(d):
        with open(d / "log.csv") as fh:
            return [
                {k: v for k, v in r.items() if k not in ("seconds", "elapsed_s")} for r in csv.DictReader(fh)
            ]

    assert rows(tmp_path / "a") == rows(tmp_path / "b")
    a, meta = load_weights(tmp_path / "a" / "last.safetensors", "points")
    b, _ = load_weights(tmp_path / "b" / "last.safetensors", "points")
    assert all(torch.equal(a[k], b[k]) for k in a)
    assert (tmp_path / "a" / "best.safetensors").is_file()
    net = JointNet(JointNetConfig.from_dict(meta["config"]["network"]))
    net.load_state_dict(a)  # the weights file rebuilds the network from its own config
    summary = json.loads((tmp_path / "a" / "summary.json").read_text())
    assert summary["steps"] == 4 and summary["best_val_miou"] is not None
    # a finished folder is not silently overwritten
    with pytest.raises(InputError, match="--resume"):
        tp.train_points(cfg, [room], [], tmp_path / "a")


def test_validation_of_a_perfect_model_counts_every_annotated_vertex(room):
    cfg = tiny("global")
    scene = load_scene(room, cfg)

    class Oracle(JointNet):
        """Predicts each point's true label from its position (looked up in the scene)."""

        def forward_window(self, xyz, feats, scene_enc):
            from scipy.spatial import cKDTree

            _, j = cKDTree(scene.xyz).query(xyz.reshape(-1, 3).numpy())
            lab = torch.from_numpy(scene.labels[j].astype(np.int64)).clamp_max(19).view(xyz.shape[:2])
            return torch.nn.functional.one_hot(lab, 20).float() * 50

    oracle = Oracle(cfg)
    res = tp.validate(oracle, [scene], torch.device("cpu"))
    assert oracle.training  # validation runs a folded copy; the training model stays in training mode
    # every vertex is scored (not a sample); only the 3-NN interpolation of the windows' unsampled
    # vertices (512 of ~1500 per window) blurs the class borders
    assert res["counted"] == len(scene.xyz) and res["accuracy"] > 0.95 and res["miou"] > 0.9
    # unannotated vertices are left out, not scored
    half = replace(scene, labels=np.where(scene.xyz[:, 0] < 2, 255, scene.labels).astype(np.uint8))
    res_half = tp.validate(Oracle(cfg), [half], torch.device("cpu"))
    assert res_half["counted"] == int((scene.xyz[:, 0] >= 2).sum()) and res_half["accuracy"] > 0.95


def test_validation_scores_what_predict_and_eval_report(room, tmp_path):
    """best.safetensors is chosen on the number `jpseg eval` prints for `jpseg predict`'s labels."""
    cfg = replace(_cfg(), steps=8, lr=1e-2, val_every=8, checkpoint_every=8)
    summary = tp.train_points(cfg, [room], [room], tmp_path / "run")
    runner, out = CliRunner(), tmp_path / "out"
    res = runner.invoke(
        cli,
        [
            "predict",
            str(room.folder),
            "--weights",
            str(tmp_path / "run" / "last.safetensors"),
            "--out",
            str(out),
            "-q",
        ],
    )
    assert res.exit_code == 0, res.output
    (room.folder.parent / "scannetv2_val.txt").write_text(f"{room.id}\n")
    res = runner.invoke(
        cli, ["eval", "--split", "val", "--data-root", str(room.folder.parent), "--out", str(out), "--json"]
    )
    assert res.exit_code == 0, res.output
    report = json.loads(res.stdout)
    val = summary["last_val"]
    assert 0 < val["accuracy"] < 1  # a model that labels the scene neither trivially nor perfectly
    assert (val["miou"], val["accuracy"]) == (report["mean_iou"], report["accuracy"])
    assert val["class_iou"] == {c["name"]: c["iou"] for c in report["classes"]}


def test_cli_summary_and_errors(room, tmp_path):
    runner = CliRunner()
    res = runner.invoke(cli, ["train", "points", "--summary", "--json"])
    assert res.exit_code == 0, res.output
    rows = {r["preset"]: r for r in json.loads(res.stdout)}
    assert rows["original"]["total"] == 5_166_052
    res = runner.invoke(cli, ["train", "points", str(tmp_path / "nope"), "--steps", "1"])
    assert res.exit_code == 1 and "no such scene" in res.output
    res = runner.invoke(
        cli, ["train", "points", str(room.folder), "--steps", "1", "--out", str(tmp_path / "o")]
    )
    assert res.exit_code == 1 and "features.npy" in res.output and "Traceback" not in res.output


def test_cli_trains_lite(room, tmp_path):
    res = CliRunner().invoke(
        cli,
        [
            "train",
            "points",
            str(room.folder),
            "--preset",
            "lite",
            "--ablation",
            "global",
            "--steps",
            "1",
            "--batch-size",
            "1",
            "--run",
            str(tmp_path / "run"),
            "--json",
            "-q",
        ],
    )
    assert res.exit_code == 0, res.output
    out = json.loads(res.stdout)
    assert out["steps"] == 1 and np.isfinite(out["last_loss"]) and out["best_val_miou"] is None
    assert (tmp_path / "run" / "last.safetensors").is_file() and (tmp_path / "run" / "resume.pt").is_file()


def test_a_diverged_training_stops_and_keeps_its_checkpoint(room, tmp_path, monkeypatch):
    """A loss gone to NaN stops the run with one error at that step; the checkpoint saved before
    stays, and no weights of the diverged network are written."""
    cfg = replace(_cfg(), steps=4, checkpoint_every=2, val_every=100)
    plain, factors = tp.weighted_loss, iter([1.0, 1.0])  # the third step's loss is NaN
    monkeypatch.setattr(tp, "weighted_loss", lambda *a: plain(*a) * next(factors, float("nan")))
    with pytest.raises(InputError, match="run: the training diverged: loss nan at step 3"):
        tp.train_points(cfg, [room], [], tmp_path / "run")
    assert torch.load(tmp_path / "run" / "resume.pt", weights_only=True)["state"]["step"] == 2
    assert not (tmp_path / "run" / "last.safetensors").exists()
    for option, value in [
        ("--lr", "nan"),
        ("--lr", "inf"),
        ("--seed", "-1"),
        ("--device", "bogus"),
        ("--val-split", "nonsense"),
    ]:  # refused before any work: usage errors naming the option
        res = CliRunner().invoke(
            cli, ["train", "points", str(room.folder), option, value, "--run", str(tmp_path / "r")]
        )
        assert (
            res.exit_code == 2
            and f"Invalid value for '{option}'" in res.output
            and not (tmp_path / "r").exists()
        )


def test_init_starts_from_the_given_weights_and_refuses_another_network(room, tmp_path):
    """--init: the run's first network is the file's (a step at a vanishing learning rate leaves
    every parameter where the file had it; without --init the run starts elsewhere); weights of
    another network are refused with one line naming the file."""
    start = tp.train_points(replace(_cfg(), steps=3), [room], [], tmp_path / "start")
    given = tmp_path / "start" / "last.safetensors"
    before, _ = load_weights(given, "points")
    params = [n for n, _ in JointNet(tiny("global")).named_parameters()]

    def after(run, **kw):
        tp.train_points(replace(_cfg(), steps=1, lr=1e-12, **kw), [room], [], tmp_path / run)
        return load_weights(tmp_path / run / "last.safetensors", "points")

    tuned, meta = after("tuned", init=str(given))
    assert start["steps"] == 3 and meta["config"]["init"] == str(given)
    assert all(torch.allclose(tuned[n], before[n], rtol=0, atol=1e-9) for n in params)
    fresh, _ = after("fresh")
    assert not all(torch.allclose(fresh[n], before[n], rtol=0, atol=1e-6) for n in params)
    res = CliRunner().invoke(
        cli,
        ["train", "points", str(room.folder), "--preset", "lite", "--ablation", "xyz", "--init", str(given)]
        + ["--steps", "1", "--run", str(tmp_path / "other")],
    )
    assert res.exit_code == 1 and res.output.count("\n") == 1, res.output
    assert f"{given}: these weights are of another network" in res.output


def test_the_default_train_split_without_a_data_root_names_the_data_root(tmp_path, monkeypatch):
    monkeypatch.delenv("JPSEG_DATA_ROOT", raising=False)
    res = CliRunner().invoke(cli, ["train", "points", "--run", str(tmp_path / "r")])
    assert res.exit_code == 2 and res.stderr.count("\n") == 1
    assert "Invalid value for '--data-root': the train split needs a data root" in res.stderr


def test_bf16_autocast_training_step(room, tmp_path):
    res = tp.train_points(replace(_cfg(), steps=2, bf16=True), [room], [], tmp_path / "bf16")
    assert len(res["losses_this_session"]) == 2 and all(np.isfinite(res["losses_this_session"]))


OVERFIT_STEPS = 150  # measured: val mIoU 0.935 at step 150, 0.921 at 200 (seed 0)


@pytest.mark.slow
def test_lite_overfits_one_generated_scene(room, tmp_path):
    """The acceptance check: the lite preset (normals + scene encoder) reaches train mIoU ≥ 0.9 on
    one scene (measured as validation measures it: predict's sliding window over that scene, every
    vertex scored); marked slow."""
    cfg = tp.PointsTrainConfig(
        network=preset("lite", "global"),
        batch_size=6,
        steps=OVERFIT_STEPS,
        val_every=OVERFIT_STEPS,
        checkpoint_every=OVERFIT_STEPS,
    )
    res = tp.train_points(cfg, [room], [room], tmp_path / "overfit")
    assert res["last_val"]["miou"] >= 0.9, res["last_val"]


VIEWS = RenderOptions(width=320, height=240, max_views=40).stamp_settings()  # a render stamp's settings
IMAGE = weights_record(bundled_weights(BUNDLED_IMAGE))  # {"name", "path", "sha256"}


def _backprojected(out, ref, views=VIEWS, image=IMAGE):
    """Hand-written back-projection outputs: features.npy and the stamp the backproject stage
    writes next to it."""
    folder = features_dir(out, ref.id, "synthetic")
    folder.mkdir(parents=True, exist_ok=True)
    mesh = ref.read_mesh()
    np.save(
        folder / "features.npy", np.random.default_rng(0).random((mesh.num_vertices, 5)).astype(np.float16)
    )
    Stamp(
        "backproject",
        3,
        inputs={"mesh": file_record(ref.mesh_path)},
        mesh=mesh_counts(mesh),
        settings={"source": "synthetic", "views": views},
        weights={"image": image},
    ).write(folder)


@pytest.fixture(scope="module")
def rooms(tmp_path_factory):
    """Two more rooms in a generated data set's layout (``<root>/scans/<id>/``, ``<root>/synth.json``)."""
    root = tmp_path_factory.mktemp("synth")
    refs = [scene_from_path(write_room(root / "scans", f"scene100{i}_00", step=0.2, seed=i)) for i in (1, 2)]
    entry = {"settings": {"generator": 7, "seed": 0}, "sceneType": "Bedroom / Hotel"}
    (root / "synth.json").write_text(json.dumps({"scenes": {refs[0].id: entry, refs[1].id: entry}}))
    return refs


def test_weights_record_the_pipeline_of_their_features(rooms, tmp_path):
    out = tmp_path / "out"
    for ref in rooms:
        _backprojected(out, ref)
    cfg = replace(_cfg(), network=tiny("full"), steps=1)
    tp.train_points(cfg, rooms[:1], rooms[1:], tmp_path / "run", out)
    weights = tmp_path / "run" / "last.safetensors"
    _, meta = load_weights(weights, "points")
    assert meta["training"]["pipeline"] == {
        "source": "synthetic",
        "views": VIEWS,
        "image_weights": {"name": IMAGE["name"], "sha256": IMAGE["sha256"]},
        "features": {"version": 3},
        "generator_version": 7,
        "train_scenes": ["scene1001_00"],
        "val_scenes": ["scene1002_00"],
    }
    # predict reads it back as its defaults, and refuses other view settings
    net, meta = load_point_network(weights)
    pipeline = resolve_pipeline(meta, net.config.use_image_features, weights)
    assert pipeline == Pipeline(bundled_weights(BUNDLED_IMAGE), "synthetic", RenderOptions(**VIEWS))
    with pytest.raises(InputError, match="--view-size 640x480: they were trained on 320x240 views"):
        resolve_pipeline(meta, True, weights, view_size=ViewSize(640, 480))
    # without image features no stamp is needed; real scans (no synth.json) have no generator
    cfg = replace(_cfg(), steps=1)
    tp.train_points(cfg, [room_ref := scene_from_path(write_room(tmp_path / "real"))], [], tmp_path / "g")
    _, meta = load_weights(tmp_path / "g" / "last.safetensors", "points")
    assert meta["training"]["pipeline"] == {
        "source": None,
        "views": None,
        "image_weights": None,
        "features": None,
        "generator_version": None,
        "train_scenes": [room_ref.id],
        "val_scenes": [],
    }


def test_scenes_whose_features_differ_or_lack_a_stamp_are_refused(rooms, tmp_path):
    cfg = replace(_cfg(), network=tiny("full"), steps=1)
    out = tmp_path / "out"
    _backprojected(out, rooms[0])
    _backprojected(out, rooms[1], views={**VIEWS, "width": 640})
    with pytest.raises(InputError) as err:
        tp.train_points(cfg, rooms, [], tmp_path / "a", out)
    msg = str(err.value)
    assert "scene1002_00" in msg and "scene1001_00" in msg and "views.width 320 -> 640" in msg
    assert "\n" not in msg and not (tmp_path / "a" / "last.safetensors").exists()
    _backprojected(out, rooms[1], image={**IMAGE, "name": "other.safetensors", "sha256": "cd" * 32})
    with pytest.raises(InputError, match="scene1002_00.*image_weights.name image_demo.safetensors -> other"):
        tp.train_points(cfg, rooms, [], tmp_path / "b", out)
    (
        features_dir(out, rooms[1].id, "synthetic") / "stamp.json"
    ).unlink()  # features by hand or an older jpseg
    with pytest.raises(InputError, match="scene1002_00.*no back-projection stamp.*`jpseg backproject` again"):
        tp.train_points(cfg, rooms, [], tmp_path / "c", out)


def test_features_of_another_mesh_are_refused(rooms, tmp_path):
    """Features back-projected from a scene's mesh stand for no other mesh: not the same file
    rewritten, not another folder's scene of the same id."""
    cfg = replace(_cfg(), network=tiny("full"), steps=1)
    out = tmp_path / "out"
    for ref in rooms:
        _backprojected(out, ref)
    tp.train_points(cfg, rooms, [], tmp_path / "a", out)  # features as made: accepted
    other = scene_from_path(write_room(tmp_path / "elsewhere", rooms[1].id, step=0.2, seed=1))
    assert other.read_mesh().num_vertices == rooms[1].read_mesh().num_vertices  # the shape check passes
    with pytest.raises(
        InputError,
        match="scene1002_00/features/synthetic: the synthetic features were not made "
        f"from {other.mesh_path.resolve()} as it is now",
    ):
        tp.train_points(cfg, [rooms[0], other], [], tmp_path / "b", out)
    copy = tmp_path / "copy" / rooms[0].id  # the same file rewritten (one vertex moved): refused too
    shutil.copytree(rooms[0].folder, copy)
    ref = scene_from_path(copy)
    _backprojected(out, ref)
    mesh = ref.read_mesh()
    write_ply(
        ref.mesh_path,
        {
            "x": mesh.vertices[:, 0] + np.eye(len(mesh.vertices))[0],
            "y": mesh.vertices[:, 1],
            "z": mesh.vertices[:, 2],
        },
        mesh.faces,
    )
    with pytest.raises(InputError, match="features were not made from"):
        tp.train_points(cfg, [ref], [], tmp_path / "c", out)
    assert (
        not (tmp_path / "b" / "last.safetensors").exists()
        and not (tmp_path / "c" / "last.safetensors").exists()
    )


def test_log_clock_continues_over_a_resume(tmp_path, monkeypatch) -> None:
    from jpseg.train import common

    now = iter([100.0, 103.5, 110.0, 500.0, 502.0])  # perf_counter readings, one per call
    monkeypatch.setattr(common.time, "perf_counter", lambda: next(now))
    log = common.CsvLog(tmp_path / "log.csv", ["loss"])  # clock starts at 100
    log.log(1, loss=0.5)  # 3.5 s in
    log.log(2, loss=0.4)  # 10 s in
    resumed = common.CsvLog(tmp_path / "log.csv", ["loss"], resume_step=1)  # at 500: step 2 dropped
    resumed.log(2, loss=0.3)  # 2 s after the resume, on top of step 1's 3.5 s
    with open(tmp_path / "log.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert [(r["step"], r["loss"], r["elapsed_s"]) for r in rows] == [
        ("1", "0.5", "3.5"),
        ("2", "0.3", "5.5"),
    ]


def _random_weights(path, seed, network=None, pipeline=None, sample=None):
    """Point weights of a tiny network with random parameters and BatchNorm statistics."""
    torch.manual_seed(seed)
    cfg = replace(_cfg(), network=network or tiny("global"), sample=sample or SampleConfig())
    net = JointNet(cfg.network)
    for m in net.modules():
        if isinstance(m, torch.nn.BatchNorm1d):
            m.running_mean.normal_()
            m.running_var.uniform_(0.5, 2.0)
            m.num_batches_tracked.fill_(10 * seed)
    save_weights(path, net.state_dict(), "points", cfg.to_dict(), {"step": seed, "pipeline": pipeline or {}})
    return path


def test_average_is_the_mean_of_every_tensor(tmp_path):
    paths = [_random_weights(tmp_path / f"w{i}.safetensors", i) for i in (1, 2, 3)]
    before = [sha256(p) for p in paths]
    out = tmp_path / "mean.safetensors"
    summary = api.train_average(paths, output=out, bn_batches=0)
    assert summary == {"output": str(out), "averaged": 3, "bn_batches": 0}
    states = [load_weights(p, "points")[0] for p in paths]
    mean, meta = load_weights(out, "points")
    for name, tensor in mean.items():
        if tensor.is_floating_point():
            expected = (states[0][name].double() + states[1][name].double() + states[2][name].double()) / 3
            torch.testing.assert_close(tensor, expected.float(), rtol=1e-6, atol=1e-7)
        else:  # BatchNorm's batch counts: the last file's
            assert int(tensor) == 30, name
    assert [a["step"] for a in meta["training"]["averaged"]] == [1, 2, 3]
    assert meta["training"]["averaged"][0]["sha256"] == before[0] and "step" not in meta["training"]
    assert [sha256(p) for p in paths] == before  # inputs untouched
    load_point_network(out)  # a network predict can load


def test_average_refuses_other_networks_inputs_and_its_own_inputs(tmp_path):
    a = _random_weights(tmp_path / "a.safetensors", 1)
    wider = _random_weights(
        tmp_path / "wider.safetensors", 2, network=replace(tiny("global"), head_channels=32)
    )
    with pytest.raises(InputError, match="wider.safetensors: describes another network than .*a.safetensors"):
        api.train_average([a, wider], output=tmp_path / "m.safetensors")
    image = {"image_weights": {"name": "other.safetensors", "sha256": "cd" * 32}}
    other = _random_weights(tmp_path / "other.safetensors", 3, pipeline=image)
    with pytest.raises(InputError, match="takes image features made with other settings .*image_weights"):
        api.train_average([a, other], output=tmp_path / "m.safetensors")
    runner = CliRunner()
    res = runner.invoke(
        cli, ["train", "average", str(a), str(wider), "--output", str(tmp_path / "m.safetensors")]
    )
    assert res.exit_code == 1 and "describes another network" in res.output
    assert len(res.output.strip().splitlines()) == 1 and "Traceback" not in res.output
    res = runner.invoke(cli, ["train", "average", str(a), "--output", str(a)])
    assert res.exit_code == 2 and "one of the files to average" in res.output
    assert not (tmp_path / "m.safetensors").exists()


def test_batchnorm_is_estimated_again_as_the_average_over_training_batches(tmp_path):
    """Each BatchNorm's running mean and variance after ``--bn-batches 3`` equal the average over
    the three batches of its inputs' batch mean and unbiased variance, captured by hooks in a
    forward pass of the averaged network in training mode over the same windows."""
    root = tmp_path / "data"
    ids = [write_room(root, f"scene100{i}_00", step=0.2, seed=i).name for i in (1, 2)]
    (root / "scannetv2_train.txt").write_text("".join(f"{i}\n" for i in ids))
    sample = SampleConfig(block=1.0, max_dropout=0.5)  # (not the defaults: the windows must be cut so)
    paths = [_random_weights(tmp_path / f"w{i}.safetensors", i, sample=sample) for i in (1, 2)]
    out = tmp_path / "mean.safetensors"
    res = CliRunner().invoke(
        cli,
        ["train", "average", *map(str, paths), "--output", str(out), "--data-root", str(root)]
        + ["--bn-batches", "3", "--seed", "5", "--json"],
    )
    assert res.exit_code == 0, res.output
    assert json.loads(res.output) == {
        "output": str(out),
        "averaged": 2,
        "bn_batches": 3,
        "bn_scenes": 2,
    }
    estimated, meta = load_weights(out, "points")
    assert meta["training"]["bn_reestimated"] == {
        "split": "train",
        "scenes": ids,
        "batches": 3,
        "batch_size": 2,
        "seed": 5,
    }

    from jpseg.train.average import average_states
    from jpseg.train.common import seed_everything

    mean, _ = average_states(paths)
    cfg = replace(_cfg(), network=tiny("global"), sample=sample, seed=5)
    model = JointNet(cfg.network)
    model.load_state_dict(mean)
    bns = {n: m for n, m in model.named_modules() if isinstance(m, torch.nn.BatchNorm1d)}
    seen = {n: [] for n in bns}
    for n, m in bns.items():
        m.momentum = 0.0  # (running statistics kept as they are: only the inputs are wanted)
        m.register_forward_hook(lambda mod, inp, _, n=n: seen[n].append(inp[0].detach().double()))
    seed_everything(5)
    scenes = [load_scene(scene_from_path(root / i), cfg.network) for i in ids]
    stream = tp.SampleStream(scenes, cfg, tp.class_weights(tp.label_counts(scenes)))
    model.train()
    with torch.no_grad():
        for step in range(3):
            batch, plan = stream.prepared(model, step)
            model(batch["xyz"], batch["feats"], batch["scene_xyz"], batch["scene_feats"], plan)
    for n in bns:
        dims = [d for d in range(seen[n][0].dim()) if d != 1]
        means = torch.stack([x.mean(dims) for x in seen[n]]).mean(0)
        variances = torch.stack([x.var(dims, unbiased=True) for x in seen[n]]).mean(0)
        torch.testing.assert_close(estimated[f"{n}.running_mean"].double(), means, rtol=1e-4, atol=1e-5)
        torch.testing.assert_close(estimated[f"{n}.running_var"].double(), variances, rtol=1e-4, atol=1e-5)
        assert not torch.allclose(estimated[f"{n}.running_mean"], mean[f"{n}.running_mean"])


def test_average_reestimates_only_on_the_features_the_networks_were_trained_on(tmp_path):
    root, out = tmp_path / "data", tmp_path / "out"
    refs = [scene_from_path(write_room(root, f"scene100{i}_00", step=0.2, seed=i)) for i in (1, 2)]
    (root / "scannetv2_train.txt").write_text("".join(f"{r.id}\n" for r in refs))
    trained_on = {
        "source": "synthetic",
        "views": VIEWS,
        "image_weights": {"name": IMAGE["name"], "sha256": IMAGE["sha256"]},
        "features": {"version": 3},
    }
    paths = [
        _random_weights(tmp_path / f"w{i}.safetensors", i, network=tiny("full"), pipeline=trained_on)
        for i in (1, 2)
    ]
    for ref in refs:
        _backprojected(out, ref)
    api.train_average(paths, output=tmp_path / "a.safetensors", data_root=root, out=out, bn_batches=1)
    # every scene back-projected again from other views: they agree, but not with the weights
    for ref in refs:
        _backprojected(out, ref, views={**VIEWS, "width": 640})
    with pytest.raises(InputError) as err:
        api.train_average(paths, output=tmp_path / "b.safetensors", data_root=root, out=out, bn_batches=1)
    msg = str(err.value)
    assert "scene1001_00/features/synthetic" in msg and "views.width 320 -> 640" in msg
    assert "w2.safetensors was trained on" in msg and not (tmp_path / "b.safetensors").exists()


def test_average_says_when_batchnorm_is_estimated_on_other_than_the_training_scenes(tmp_path):
    root = tmp_path / "data"
    ids = [write_room(root, f"scene100{i}_00", step=0.2, seed=i).name for i in (1, 2)]
    (root / "scannetv2_train.txt").write_text("".join(f"{i}\n" for i in ids))
    (root / "scannetv2_val.txt").write_text(f"{ids[1]}\n")
    trained = {"train_scenes": [ids[0]]}
    paths = [_random_weights(tmp_path / f"w{i}.safetensors", i, pipeline=trained) for i in (1, 2)]

    class Warnings(StopAfter):
        def __init__(self):
            super().__init__(10**9)
            self.warnings = []

        def warn(self, message):
            self.warnings.append(message)

    for split, scenes, count in (("train", ids, "1 of the 2 scenes"), ("val", ids[1:], "1 of the 1 scenes")):
        reporter = Warnings()
        out = tmp_path / f"{split}.safetensors"
        api.train_average(paths, output=out, data_root=root, split=split, bn_batches=1, reporter=reporter)
        assert len(reporter.warnings) == 1, reporter.warnings
        assert (
            f"w2.safetensors: {count}" in reporter.warnings[0]
            and "(e.g. scene1002_00)" in reporter.warnings[0]
        )
        assert load_weights(out, "points")[1]["training"]["bn_reestimated"]["scenes"] == scenes
