"""Each setting declared once: a dataclass field whose metadata holds its command-line spelling, help
and bounds. The CLI builds its options from these fields (:mod:`jpseg.cli.options`), the API and
the CLI build the Options from the same values (:func:`from_values`), and every Options' ``check()``
enforces the declared bounds (:func:`check_settings`), so ``jpseg X`` and ``api.X`` take the same
settings with the same defaults and refuse the same values with the same message.

Light to import (no numpy, torch or open3d): ``jpseg --help`` builds every command from it.
"""

from __future__ import annotations

import math
import typing
from collections.abc import Callable, Iterator
from dataclasses import MISSING, Field, dataclass, field, fields, is_dataclass
from pathlib import Path
from typing import Any

from jpseg.device import DEVICE_HELP
from jpseg.errors import OptionError

#: numpy and torch take seeds that are non-negative integers below 2**63.
SEED_RANGE = {"min": 0, "max": 2**63 - 1}


@dataclass(frozen=True)
class Setting:
    """What a field declares about itself as a setting (see :func:`setting`)."""

    help: str = ""
    flags: tuple[str, ...] = ()  # command-line spellings; () means ``--field-name``
    choices: tuple[Any, ...] | None = None
    min: float | None = None  # inclusive bounds of a number (of each number, for a pair)
    max: float | None = None
    above: float | None = None  # an exclusive lower bound
    shown: str | None = None  # what --help says the default is, where it is None or computed
    parse: Callable[[str], Any] | None = None  # text -> value, ValueError when it does not read
    metavar: str | None = None
    argument: bool = False  # a positional argument (``PATHS...``) rather than an option
    multiple: bool = False  # a repeatable option (its value a tuple or list)
    nargs: int = 1
    required: bool = False  # (an argument the command cannot run without)
    #: fields one setting fills from the attributes of its value (``--view-size``: a ViewSize
    #: gives ``width`` and ``height``), declared on the first; ``name`` is then the setting's own
    fills: tuple[str, ...] = ()
    name: str | None = None

    def option(self, name: str) -> str:
        """The spelling an error names: the first flag (``--flip`` of ``--flip/--no-flip``)."""
        if self.argument:
            return name.upper()
        return self.flags[0].split("/")[0] if self.flags else "--" + (self.name or name).replace("_", "-")


def setting(
    default: Any = MISSING,
    help: str = "",
    *,
    flags: str | tuple[str, ...] = (),
    default_factory: Callable[[], Any] | Any = MISSING,
    **declared: Any,
) -> Any:
    """A dataclass field declaring a setting: its default, help, spelling and bounds (the keyword
    arguments of :class:`Setting`)."""
    meta = Setting(help=help, flags=(flags,) if isinstance(flags, str) else tuple(flags), **declared)
    return field(default=default, default_factory=default_factory, metadata={"setting": meta})


def settings_of(cls: type) -> Iterator[tuple[Field, Setting | None]]:
    """The fields of an Options dataclass with their settings (None: a field that is no setting,
    such as a nested Options or a recipe value no command exposes)."""
    for f in fields(cls):
        yield f, f.metadata.get("setting")


def field_default(f: Field) -> Any:
    return f.default if f.default is not MISSING else f.default_factory()


def nested(cls: type) -> dict[str, type]:
    """The fields of ``cls`` that hold Options of their own (``PredictOptions.windows``), by name."""
    return {
        f.name: type(field_default(f))
        for f, meta in settings_of(cls)
        if meta is None and is_dataclass(field_default(f))
    }


def from_values(cls: type, values: dict[str, Any], _top: bool = True) -> Any:
    """An instance of ``cls`` from a flat mapping of names, taking (popping) from ``values`` what it
    uses: its fields by name, and the settings of its nested Options by theirs (a nested Options
    may also be given whole, ``windows=WindowSettings(...)``). What is not given keeps its default.
    The CLI and the API build every Options through this one function."""
    kwargs = {}
    inner, hints = nested(cls), typing.get_type_hints(cls)
    for f, meta in settings_of(cls):
        if f.name in inner:
            given = values.pop(f.name, None)
            built = from_values(inner[f.name], values, _top=False)
            if given is not None and built != inner[f.name]():
                raise TypeError(f"give {f.name}= or the settings inside it, not both")
            kwargs[f.name] = built if given is None else given
        elif meta is not None and meta.fills and values.get(meta.name) is not None:
            value = values.pop(meta.name)
            kwargs.update({name: getattr(value, name) for name in meta.fills})
        elif f.name in values and (meta is not None or _top):
            kwargs[f.name] = _as_declared(values.pop(f.name), hints[f.name], f)
    for _, meta in settings_of(cls):
        if meta is not None and meta.fills:
            values.pop(meta.name, None)  # (None: the fields' own defaults)
    return cls(**kwargs)


def _as_declared(value: Any, hint: Any, f: Field) -> Any:
    """A path given as text as a Path, a sequence as the list or tuple its default is (the CLI
    gives tuples), so that equal settings build equal Options from either side."""
    if isinstance(value, str) and Path in (hint, *typing.get_args(hint)):
        return Path(value)
    if isinstance(value, tuple | list) and f.default is MISSING:
        return type(field_default(f))(value)
    return value


def check_settings(options: Any) -> None:
    """OptionError (naming the option) for a value outside what its field declares: a choice, a
    bound, a number that is not finite. Nested Options check themselves."""
    for f, meta in settings_of(type(options)):
        value = getattr(options, f.name)
        if meta is None or value is None or meta.fills:  # (a filled group is checked by its owner)
            continue
        option = meta.option(f.name)
        if hasattr(value, "check"):
            value.check(option)
            continue
        if meta.choices is not None:
            for v in value if meta.multiple else (value,):
                if v not in meta.choices:
                    raise OptionError(
                        option, f"must be one of {', '.join(map(str, meta.choices))}, not {v!r}"
                    )
        elif isinstance(value, int | float) and not isinstance(value, bool):
            check_number(option, value, meta)
        elif isinstance(value, tuple | list) and meta.nargs > 1:
            for v in value:
                check_number(option, v, meta)


def check_number(option: str, value: float, meta: Setting) -> None:
    """One number against a setting's bounds."""
    if isinstance(value, float) and not math.isfinite(value):
        raise OptionError(option, f"must be a finite number, not {value}")
    if meta.above is not None and not value > meta.above:
        raise OptionError(option, f"must be more than {meta.above:g}, not {value:g}")
    if meta.min is not None and value < meta.min:
        raise OptionError(option, f"must be at least {meta.min:g}, not {value:g}")
    if meta.max is not None and value > meta.max:
        raise OptionError(option, f"must be at most {meta.max:g}, not {value:g}")


# -- the settings that several commands share, declared once ------------------------------------


def out_setting() -> Any:
    """``--out``: the output root."""
    return setting(None, "Output root.", shown="$JPSEG_OUT, else ./jpseg-out")


def data_root_setting() -> Any:
    """``--data-root``: where ``--split`` finds its scenes."""
    return setting(None, "Folder of scene folders for --split.", shown="$JPSEG_DATA_ROOT")


def split_setting(help: str = "Every scene of this split of --data-root (train, val or test).") -> Any:
    """``--split``: a ScanNet split's scenes (checked by :func:`jpseg.io.scannet.check_split`)."""
    return setting(None, help)


def device_setting() -> Any:
    """``--device``: checked by :func:`jpseg.device.check_device`, resolved by
    :func:`jpseg.device.resolve_device`."""
    return setting("auto", DEVICE_HELP)
