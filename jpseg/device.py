"""The compute device of a command: ``auto`` (CUDA when there is one, else the CPU), ``cpu``,
``cuda`` or ``cuda:N``. Checked without torch (``check()`` of the Options), resolved once, here, for
the CLI and the API alike."""

from __future__ import annotations

import re
from typing import TYPE_CHECKING

from jpseg.errors import InputError, OptionError

if TYPE_CHECKING:
    import torch

DEVICE_HELP = "auto (CUDA when there is one, else the CPU), cpu, cuda or cuda:N."
_DEVICE = re.compile(r"auto|cpu|cuda(:\d+)?")


def check_device(value: str, option: str = "--device") -> None:
    """OptionError unless ``value`` spells a device."""
    if not _DEVICE.fullmatch(str(value)):
        raise OptionError(option, f"{value!r}: use auto, cpu, cuda or cuda:N")


def resolve_device(value: str | torch.device = "auto") -> torch.device:
    """The torch device ``value`` names (``auto``: CUDA when available, else the CPU); an
    InputError when it names a CUDA device this machine lacks."""
    import torch

    if isinstance(value, torch.device):
        return value
    check_device(value)
    if value == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    device = torch.device(value)
    if device.type == "cuda":
        if not torch.cuda.is_available():
            raise InputError(f"--device {value}: no CUDA device is available")
        if device.index is not None and device.index >= torch.cuda.device_count():
            raise InputError(f"--device {value}: this machine has {torch.cuda.device_count()} CUDA devices")
    return device
