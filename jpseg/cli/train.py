"""``jpseg train``: the group of training subcommands (``image``, ``points``)."""

from __future__ import annotations

import click


@click.group("train")
def command() -> None:
    """Train the 2D image network or the joint point network."""


def _register() -> None:
    from jpseg.cli import train_image, train_points

    command.add_command(train_points.command)
    command.add_command(train_image.command)


_register()
