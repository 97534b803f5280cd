"""Each option is declared once: every command's click options are its Options dataclasses' fields,
``jpseg X`` and ``api.X`` hand the stage the same Options (those dataclasses' defaults when no
option is given), and a bad value is the same error from both."""

from __future__ import annotations

from dataclasses import fields, replace
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from helpers import write_scannet_scene

from jpseg import api
from jpseg.cli.main import COMMANDS, cli
from jpseg.errors import OptionError
from jpseg.options import from_values, nested, settings_of
from jpseg.render.options import RenderOptions, ViewSize
from jpseg.stages.common import SceneResults
from jpseg.stages.options import PredictOptions, Scenes

#: options of the terminal alone: what to print, not what to do
CLI_ONLY = {"quiet", "debug", "as_json", "help", "summary"}
#: (command line, the api call with the same inputs, where the command hands its Options over)
COMMAND_LINES = {
    "render": (["render", "{scene}"], "render", "jpseg.stages.render.run_scenes"),
    "backproject": (["backproject", "{scene}"], "backproject", "jpseg.stages.backproject.run_scenes"),
    "predict": (["predict", "{scene}"], "predict", "jpseg.stages.predict.run_scenes"),
    "eval": (["eval", "--gt", "{scene}"], "evaluate", "jpseg.stages.evaluate.run"),
    "colorize": (["colorize", "--legend"], "colorize", "jpseg.stages.colorize.run"),
    "synth": (["synth", "{scene}"], "synth", "jpseg.synth.generate_dataset"),
    "view": (["view", "{scene}/scene0000_00_vh_clean_2.labels.ply"], "view", "jpseg.view.server.Viewer"),
    "train image": (["train", "image", "{scene}"], "train_image", "jpseg.train.image.train_image"),
    "train points": (["train", "points", "{scene}"], "train_points", "jpseg.train.points.train_points"),
    "train average": (
        ["train", "average", "{scene}/a.safetensors", "--output", "{scene}/m.safetensors"],
        "train_average",
        "jpseg.train.average.average_points",
    ),
}


def _click_command(name: str):
    group = cli
    for part in name.split():
        group = group.get_command(None, part)
    return group


def _setting_names(cls: type) -> set[str]:
    names = set()
    inner = nested(cls)
    for f, meta in settings_of(cls):
        if f.name in inner:
            names |= _setting_names(inner[f.name])
        elif meta is not None:
            names.add(meta.name if meta.fills else f.name)
    return names


def test_every_command_is_covered():
    trainings = {"train image", "train points", "train average"}
    assert {n for n in COMMANDS if n != "train"} | trainings == set(api.SETTINGS)
    assert set(COMMAND_LINES) == set(api.SETTINGS)


@pytest.mark.parametrize("name", list(api.SETTINGS))
def test_click_options_are_the_dataclass_fields_with_their_defaults(name):
    """The command's options are the settings of its dataclasses, no more, no fewer, and parsing
    no option gives each dataclass's own defaults."""
    command = _click_command(name)
    params = {p.name for p in command.params} - CLI_ONLY
    assert params == set().union(*(_setting_names(cls) for cls in api.SETTINGS[name]))
    args = ["OUT"] if name == "synth" else []
    values = command.make_context(name, args).params
    for cls in api.SETTINGS[name]:
        expected = replace(cls(), out_dir=Path("OUT")) if name == "synth" else cls()
        assert from_values(cls, values) == expected, cls.__name__
    assert set(values) <= CLI_ONLY


@pytest.mark.parametrize("name", list(api.SETTINGS))
def test_jpseg_and_the_api_hand_the_stage_the_same_options(name, tmp_path, monkeypatch, scene_labels):
    """``jpseg X`` and ``api.X`` with the same inputs reach the stage with equal arguments; with
    no option given, those are the dataclasses' defaults."""
    scene = write_scannet_scene(tmp_path, "scene0000_00", scene_labels)
    line, function, target = COMMAND_LINES[name]
    module, attribute = target.rsplit(".", 1)
    calls = []

    def stage(*args, **kwargs):
        calls.append((args, {k: v for k, v in kwargs.items() if k != "reporter"}))
        return _empty_result(name, tmp_path)

    monkeypatch.setattr(__import__(module, fromlist=[attribute]), attribute, stage)
    res = CliRunner().invoke(cli, [a.format(scene=scene) for a in line] + ["--quiet"])
    assert res.exit_code == 0, res.output
    given = [a.format(scene=scene) for a in line[len(name.split()) :]]
    if name == "eval":
        getattr(api, function)(gt=given[1])
    elif name == "colorize":
        getattr(api, function)(legend=True)
    elif name == "train average":
        getattr(api, function)(given[0], output=given[2])
    else:
        getattr(api, function)(given[0])
    (cli_args, cli_kwargs), (api_args, api_kwargs) = calls
    assert _without_reporters(cli_args) == _without_reporters(api_args) and cli_kwargs == api_kwargs
    for options in (a for a in api_args if type(a) in api.SETTINGS[name]):
        defaults = type(options)()
        given_fields = {
            f.name for f in fields(options) if getattr(options, f.name) != getattr(defaults, f.name)
        }
        given_names = {"paths", "gt", "legend", "out_dir", "network", "weights", "output"}
        assert given_fields <= given_names, (type(options), given_fields)


def _empty_result(name: str, root: Path):
    if name in ("render", "backproject", "predict"):
        return SceneResults(root, [], [])
    if name == "colorize":
        from jpseg.stages.colorize import ColorizeResult

        return ColorizeResult(None, None, None, [])
    if name == "eval":
        from jpseg.stages.evaluate import EvaluateResult

        return EvaluateResult(None, root / "r.txt", root / "r.json", [])
    if name == "synth":
        return {"scenes": {"s": {"vertices": 1}}, "generated": 0, "skipped": 1, "splits": {}}
    if name == "view":  # (a viewer that has already been stopped)
        from types import SimpleNamespace

        return SimpleNamespace(url="http://127.0.0.1:1/", labels=["s"], wait=lambda: None, stop=lambda: None)
    return {"steps": 0, "train_views": 0, "run_dir": str(root), "rank": 0}


def _without_reporters(args: tuple) -> tuple:
    from jpseg.progress import NullReporter

    return tuple(a for a in args if not isinstance(a, NullReporter) and type(a).__name__ != "QuietReporter")


def test_the_api_refuses_a_setting_no_command_has():
    with pytest.raises(TypeError, match="unknown settings strid"):
        api.predict("scene.ply", strid=1.0)


@pytest.mark.parametrize(
    "settings, option",
    [
        ({"view_size": ViewSize(4, 4)}, "--view-size"),
        ({"stride": 0.0}, "--stride"),
        ({"device": "gpu"}, "--device"),
    ],
)
def test_a_bad_value_is_the_same_error_from_the_api(settings, option):
    with pytest.raises(OptionError) as err:
        api.options("predict", {"paths": ("scene.ply",), **settings})
    assert err.value.option == option


def test_view_size_and_stride_have_one_default_each():
    """``--view-size``: ``RenderOptions``' width and height (predict: what the weights record);
    ``--stride``: ``WindowSettings.stride``; a budget's view size is the render stage's default."""
    import sys

    sys.path.insert(0, str(Path(__file__).parent.parent / "experiments"))
    import budgets
    import tables

    assert RenderOptions().view_size == ViewSize(640, 480) == budgets.Budget("b", 1, 0.1, 0.1).view_size
    assert (
        PredictOptions().view_size is None
        and PredictOptions().windows.stride == tables.Row("t", "r", "n", 1).stride
    )
    render = from_values(RenderOptions, {"view_size": ViewSize.parse("160x120")})
    assert (render.width, render.height) == (160, 120) and render.stamp_settings()["width"] == 160
    assert from_values(Scenes, {"shard": (0, 2)}) == Scenes(shard=(0, 2))
    assert np.isclose(from_values(PredictOptions, {"stride": 0.9}).windows.stride, 0.9)
