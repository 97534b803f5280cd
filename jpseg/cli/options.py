"""Click options built from the Options dataclasses' fields (:mod:`jpseg.options`), and the options
that concern the terminal alone (``--quiet``, ``--debug``, ``--json``)."""

from __future__ import annotations

import functools
import types
import typing
from collections.abc import Callable
from dataclasses import Field
from pathlib import Path
from typing import Any

import click

from jpseg.options import Setting, field_default, nested, settings_of


class _Parsed(click.ParamType):
    """A value read by its setting's ``parse`` (``WIDTHxHEIGHT``, ``I/N``)."""

    def __init__(self, parse: Callable[[str], Any], metavar: str | None) -> None:
        self.parse, self.name = parse, metavar or "TEXT"

    def convert(self, value: Any, param: click.Parameter | None, ctx: click.Context | None) -> Any:
        if not isinstance(value, str):
            return value  # a default, already read
        try:
            return self.parse(value)
        except ValueError as exc:
            self.fail(str(exc), param, ctx)


def dataclass_options(*classes: type) -> Callable[[Callable], Callable]:
    """Click arguments and options for every setting of ``classes`` (those of nested Options
    included), named as the fields, with their defaults, help and choices; bounds are left to the
    Options' ``check()``."""
    params = [param for cls in classes for param in _params(cls)]
    names = [p.name for p in params]
    assert len(names) == len(set(names)), f"settings of the same name: {names}"

    def decorate(func: Callable) -> Callable:
        func.__click_params__ = [*getattr(func, "__click_params__", []), *reversed(params)]
        return func

    return decorate


def _params(cls: type) -> list[click.Parameter]:
    hints = typing.get_type_hints(cls)
    inner = nested(cls)
    out: list[click.Parameter] = []
    defaults = {f.name: field_default(f) for f, _ in settings_of(cls) if f.name not in inner}
    for f, meta in settings_of(cls):
        if f.name in inner:
            out += _params(inner[f.name])
        elif meta is not None and meta.fills:
            shown = "x".join(str(defaults[name]) for name in meta.fills)
            out.append(_option(meta, meta.name, _Parsed(meta.parse, meta.metavar), None, shown))
            # (None: the filled fields keep their defaults)
        elif meta is not None:
            out.append(_param(f, meta, hints[f.name]))
    return out


def _base_type(hint: Any) -> type:
    """``int | None`` -> int; ``tuple[str, ...]`` and ``list[float]`` -> their items' type."""
    args = typing.get_args(hint)
    if typing.get_origin(hint) in (typing.Union, types.UnionType):
        return _base_type(next(a for a in args if a is not type(None)))
    if typing.get_origin(hint) in (tuple, list):
        return args[0]
    return hint


def _param(f: Field, meta: Setting, hint: Any) -> click.Parameter:
    default = field_default(f)
    base = _base_type(hint)
    if meta.parse is not None:
        kind: Any = _Parsed(meta.parse, meta.metavar)
    elif meta.choices is not None:
        kind = click.Choice([str(c) for c in meta.choices])
    elif base is Path:
        kind = click.Path(path_type=Path)
    else:
        kind = base
    if meta.argument:
        if isinstance(default, tuple):
            return click.Argument([f.name], nargs=-1)
        return click.Argument([f.name], type=kind, required=meta.required)
    if base is bool:
        flags = meta.flags or ("--" + f.name.replace("_", "-"),)
        on = default is not False and meta.shown is None
        return click.Option(
            [*flags, f.name], is_flag=True, default=default, show_default=on, help=_help(meta, meta.shown)
        )
    if meta.multiple or meta.nargs > 1:
        default = tuple(default)
    shown: bool | str = default not in (None, (), []) and meta.shown is None
    if shown and meta.parse is not None:
        shown = _shown(default)
    return _option(meta, f.name, kind, default, shown)


def _option(meta: Setting, name: str, kind: Any, default: Any, shown: bool | str) -> click.Option:
    """An option; ``shown`` True lets click show the default, a text is shown as written."""
    return click.Option(
        [*(meta.flags or ("--" + name.replace("_", "-"),)), name],
        type=kind,
        default=default,
        show_default=shown is True,
        help=_help(meta, shown if isinstance(shown, str) else meta.shown),
        multiple=meta.multiple,
        nargs=meta.nargs,
        metavar=meta.metavar,
    )


def _help(meta: Setting, shown: str | None = None) -> str:
    return meta.help + (f"  [default: {shown}]" if shown is not None else "")


def _shown(default: Any) -> str:
    """A parsed setting's default as it is written: ``640x480``, ``[160, 120]`` as ``160x120``."""
    return "x".join(map(str, default)) if isinstance(default, list | tuple) else str(default)


def json_option(func: Callable) -> Callable:
    """``--json``: the command's summary as JSON on stdout."""
    return click.option("--json", "as_json", is_flag=True, help="Print the summary as JSON on stdout.")(func)


def common_options(func: Callable) -> Callable:
    """Add ``--quiet`` and ``--debug`` to a subcommand; they set ``ctx.obj`` for the error handler,
    with the command's path (which a usage error's line names)."""

    @click.option(
        "-q", "--quiet", is_flag=True, help="No progress bars or summaries (warnings and errors stay)."
    )
    @click.option("--debug", is_flag=True, help="Show the full traceback on errors.")
    @click.pass_context
    @functools.wraps(func)
    def wrapper(ctx: click.Context, *args: Any, quiet: bool, debug: bool, **kwargs: Any) -> Any:
        obj = ctx.ensure_object(dict)
        obj["debug"] = obj.get("debug", False) or debug
        obj["quiet"] = obj.get("quiet", False) or quiet
        obj["command_path"] = ctx.command_path
        return ctx.invoke(func, *args, quiet=obj["quiet"], **kwargs)

    return wrapper
