"""``jpseg train``: the group of training subcommands (``image``, ``points``)."""

from __future__ import annotations

import click


@click.group("train")
def command() -> None:
    """Train the 2D image network or the joint point network."""
