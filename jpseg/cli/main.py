"""The ``jpseg`` click group and its error handling.

Exit codes: 0 success; 1 user error (bad input, missing file, failed check); 2 usage error;
3 internal error (a bug: please report it with ``--debug`` output); 130 interrupted.
"""

from __future__ import annotations

import sys

import click

from jpseg import __version__
from jpseg.cli.common import console
from jpseg.errors import JpsegError

EXIT_USER_ERROR = 1
EXIT_INTERNAL_ERROR = 3
EXIT_INTERRUPTED = 130


class JpsegGroup(click.Group):
    """Turns library errors into one line on stderr and a documented exit code."""

    def invoke(self, ctx: click.Context):
        try:
            return super().invoke(ctx)
        except (click.exceptions.Exit, click.exceptions.Abort, click.ClickException):
            raise
        except KeyboardInterrupt:
            console.print("interrupted; finished outputs are kept, rerun to resume")
            ctx.exit(EXIT_INTERRUPTED)
        except JpsegError as exc:
            if (ctx.obj or {}).get("debug"):
                raise
            console.print(f"[red]error:[/red] {exc}", markup=True, highlight=False, soft_wrap=True)
            ctx.exit(EXIT_USER_ERROR)
        except Exception as exc:
            if (ctx.obj or {}).get("debug"):
                raise
            msg = f"{type(exc).__name__}: {exc}".replace("\n", " ")
            console.print(
                f"[red]internal error:[/red] {msg} (rerun with --debug for the traceback)", soft_wrap=True
            )
            ctx.exit(EXIT_INTERNAL_ERROR)


@click.group(
    cls=JpsegGroup, context_settings={"help_option_names": ["-h", "--help"], "max_content_width": 100}
)
@click.version_option(__version__, prog_name="jpseg")
@click.pass_context
def cli(ctx: click.Context) -> None:
    """Semantic labelling of indoor 3D meshes (ScanNet's 20 classes).

    \b
    Exit codes: 0 ok, 1 bad input or failed check, 2 usage error, 3 internal error, 130 interrupted.
    Outputs go under --out, else $JPSEG_OUT, else ./jpseg-out; --split scenes come from
    --data-root, else $JPSEG_DATA_ROOT.
    """
    ctx.ensure_object(dict)


def _register() -> None:
    from jpseg.cli import backproject, colorize, evaluate, predict, render, synth, train

    for module in (synth, render, backproject, train, predict, evaluate, colorize):
        cli.add_command(module.command)


_register()


def main() -> None:
    """Console-script entry point."""
    sys.exit(cli.main(prog_name="jpseg", standalone_mode=True))
