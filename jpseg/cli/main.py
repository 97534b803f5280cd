"""The ``jpseg`` click group and its error handling.

Exit codes: 0 success; 1 user error (bad input, missing file, failed check); 2 usage error;
3 internal error (a bug: please report it with ``--debug`` output); 130 interrupted (Ctrl-C);
143 terminated (SIGTERM). Both stops remove the unfinished output and keep the finished ones.
"""

from __future__ import annotations

import importlib
import os
import signal
import sys

import click
from rich.markup import escape

from jpseg import __version__
from jpseg.cli.output import console
from jpseg.errors import JpsegError, UsageError

EXIT_USER_ERROR = 1
EXIT_INTERNAL_ERROR = 3
EXIT_INTERRUPTED = 130
EXIT_TERMINATED = 143


class Terminated(KeyboardInterrupt):
    """SIGTERM (a job scheduler's stop, ``kill``), unwound as an interrupt is: temporary files go."""


def _terminate(_signum: int, _frame: object) -> None:
    raise Terminated


#: Subcommand -> (module of jpseg.cli defining ``command``, one-line help). Modules are imported on
#: first use, so ``jpseg eval`` or ``jpseg --help`` do not pay for importing torch and open3d.
COMMANDS: dict[str, tuple[str, str]] = {
    "synth": ("synth", "Generate ScanNet-like scenes in the ScanNet layout."),
    "render": ("render", "Render views of meshes from SfM or synthetic poses."),
    "train": ("train", "Train the 2D image network or the joint point network."),
    "backproject": ("backproject", "Carry the 2D network's features onto mesh vertices."),
    "predict": ("predict", "Label every vertex of scenes (runs missing stages)."),
    "eval": ("evaluate", "Score predictions exactly as the ScanNet benchmark."),
    "colorize": ("colorize", "Colour meshes by label; legend; previews."),
    "view": ("view", "Look at labelled scenes in the browser (the extra jpseg[view])."),
}


class JpsegGroup(click.Group):
    """Loads subcommands lazily; turns library errors into one line on stderr and a documented
    exit code."""

    def list_commands(self, ctx: click.Context) -> list[str]:
        return list(COMMANDS)

    def get_command(self, ctx: click.Context, name: str) -> click.Command | None:
        if name not in COMMANDS:
            return None
        return importlib.import_module(f"jpseg.cli.{COMMANDS[name][0]}").command

    def format_commands(self, ctx: click.Context, formatter: click.HelpFormatter) -> None:
        with formatter.section("Commands"):
            formatter.write_dl([(name, help_) for name, (_, help_) in COMMANDS.items()])

    def invoke(self, ctx: click.Context):
        try:
            return super().invoke(ctx)
        except click.UsageError as exc:  # one line, as an OptionError's (click's own takes three)
            hint = f" (see '{exc.ctx.command_path} --help')" if exc.ctx is not None else ""
            console.print(
                f"Error: {exc.format_message()}{hint}", soft_wrap=True, markup=False, highlight=False
            )
            ctx.exit(exc.exit_code)
        except (click.exceptions.Exit, click.exceptions.Abort, click.ClickException):
            raise
        except KeyboardInterrupt as exc:
            _stopped(ctx, exc)
        except UsageError as exc:  # settings that cannot work: a usage error, naming the option
            if (ctx.obj or {}).get("debug"):
                raise
            path = (ctx.obj or {}).get("command_path")
            hint = f" (see '{path} --help')" if path else ""
            console.print(f"Error: {exc.usage()}{hint}", soft_wrap=True, markup=False, highlight=False)
            ctx.exit(click.UsageError.exit_code)
        except JpsegError as exc:
            if (ctx.obj or {}).get("debug"):
                raise
            console.print(
                f"[red]error:[/red] {escape(str(exc))}", markup=True, highlight=False, soft_wrap=True
            )
            ctx.exit(EXIT_USER_ERROR)
        except MemoryError as exc:  # a setting too large for this machine (a view size, a batch)
            if (ctx.obj or {}).get("debug"):
                raise
            detail = f" ({exc})".replace("\n", " ") if str(exc) else ""
            console.print(
                f"[red]error:[/red] out of memory{detail}: try smaller sizes or batches", soft_wrap=True
            )
            ctx.exit(EXIT_USER_ERROR)
        except OSError as exc:  # permissions, full disk, a folder where a file was expected, ...
            if (ctx.obj or {}).get("debug"):
                raise
            where = f"{exc.filename}: " if exc.filename else ""
            console.print(f"[red]error:[/red] {escape(f'{where}{exc.strerror or exc}')}", soft_wrap=True)
            ctx.exit(EXIT_USER_ERROR)
        except Exception as exc:
            if isinstance(exc.__context__, KeyboardInterrupt):  # e.g. Ctrl-C inside an import: ImportError
                _stopped(ctx, exc.__context__)
            if (ctx.obj or {}).get("debug"):
                raise
            msg = escape(f"{type(exc).__name__}: {exc}".replace("\n", " "))
            console.print(
                f"[red]internal error:[/red] {msg} (rerun with --debug for the traceback)", soft_wrap=True
            )
            ctx.exit(EXIT_INTERNAL_ERROR)


def _stopped(ctx: click.Context, exc: KeyboardInterrupt) -> None:
    what = "terminated" if isinstance(exc, Terminated) else "interrupted"
    console.print(f"{what}; finished outputs are kept, rerun to resume")
    ctx.exit(EXIT_TERMINATED if isinstance(exc, Terminated) else EXIT_INTERRUPTED)


@click.group(
    cls=JpsegGroup, context_settings={"help_option_names": ["-h", "--help"], "max_content_width": 100}
)
@click.version_option(__version__, prog_name="jpseg")
@click.pass_context
def cli(ctx: click.Context) -> None:
    """Semantic labelling of indoor 3D meshes (ScanNet's 20 classes).

    \b
    Exit codes: 0 ok, 1 bad input or failed check, 2 usage error, 3 internal error, 130 interrupted,
    143 terminated.
    Outputs go under --out, else $JPSEG_OUT, else ./jpseg-out; --split scenes come from
    --data-root, else $JPSEG_DATA_ROOT.
    """
    ctx.ensure_object(dict)


def main() -> None:
    """Console-script entry point."""
    signal.signal(signal.SIGTERM, _terminate)
    try:
        cli.main(prog_name="jpseg", standalone_mode=True)
    except SystemExit as stop:
        if stop.code in (EXIT_INTERRUPTED, EXIT_TERMINATED):  # a library stopped half-way through its
            sys.stdout.flush()  # import (open3d) can replace the code with its own at exit: skip that
            sys.stderr.flush()
            os._exit(stop.code)
        raise
