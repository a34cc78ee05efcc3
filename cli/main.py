"""The batbot command line: parse, validate, call batbot.core, print. Nothing of substance lives here."""

from __future__ import annotations

import sys
from typing import Annotated

import typer
from typer.core import TyperGroup

from batbot.core import __version__
from batbot.core.errors import BatbotError, InputError

from . import cmd_analyze, cmd_bench, cmd_plan, cmd_runs, cmd_throws
from .common import console, err_console


class BatbotGroup(TyperGroup):
    """Turns every bad-input error into one line on stderr and exit code 2, with no traceback.

    `--debug` anywhere on the command line shows the traceback instead.
    """

    def main(self, args=None, prog_name=None, **kwargs):  # noqa: D102
        args = list(sys.argv[1:] if args is None else args)
        debug = "--debug" in args
        args = [a for a in args if a != "--debug"]
        try:
            return super().main(args=args, prog_name=prog_name or "batbot", standalone_mode=False, **kwargs)
        except typer.Exit as exc:
            sys.exit(exc.exit_code)
        except typer.Abort:
            err_console.print("batbot: interrupted")
            sys.exit(130)
        except typer.TyperException as exc:  # usage errors: bad option, bad value (exit_code 2)
            if debug:
                raise
            ctx = getattr(exc, "ctx", None)
            where = f" ({ctx.command_path})" if ctx is not None else ""
            err_console.print(f"batbot: error{where}: {exc.format_message()}")
            sys.exit(exc.exit_code)
        except InputError as exc:
            if debug:
                raise
            err_console.print(f"batbot: error: {exc}")
            sys.exit(2)
        except BatbotError as exc:
            if debug:
                raise
            err_console.print(f"batbot: failed: {exc}")
            sys.exit(1)


app = typer.Typer(cls=BatbotGroup, add_completion=False, no_args_is_help=True,
                  pretty_exceptions_enable=False, rich_markup_mode="rich",
                  help="High-speed robotic batting in simulation: throws, vision, hybrid trajectories, "
                       "PyBullet trials, MCAP logs and statistical reports "
                       "(Senoo, Namiki, Ishikawa 2006).\n\n"
                       "Add --debug to any command to see a traceback instead of a one-line error.")


def _version(value: bool) -> None:
    if value:
        console.print(f"batbot {__version__}")
        raise typer.Exit()


@app.callback()
def main(
    version: Annotated[bool, typer.Option("--version", callback=_version, is_eager=True,
                                          help="Print the version and exit.")] = False,
) -> None:
    """batbot: reproduce and extend hybrid trajectory generation for high-speed batting."""


for command in (cmd_plan.robot, cmd_plan.plan, cmd_bench.bench, cmd_throws.throws, cmd_runs.estimate,
                cmd_runs.simulate, cmd_runs.sweep, cmd_runs.export, cmd_runs.report, cmd_analyze.analyze):
    app.command()(command)


if __name__ == "__main__":  # pragma: no cover
    app()
