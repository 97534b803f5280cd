"""``jpseg train``: the group of training subcommands (``image``, ``points``, ``average``)."""

from __future__ import annotations

import click


@click.group("train")
def command() -> None:
    """Train the 2D image network or the joint point network, or average point networks."""


def _register() -> None:
    from jpseg.cli import train_average, train_image, train_points

    command.add_command(train_points.command)
    command.add_command(train_image.command)
    command.add_command(train_average.command)


_register()
