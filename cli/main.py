"""The batbot command line: parse, validate, call batbot.core, print. Nothing of substance lives here."""

from __future__ import annotations

import logging
import os
import sys
import warnings
from contextlib import contextmanager
from typing import Annotated

import typer
from typer.core import TyperGroup

from batbot.core import __version__
from batbot.core.errors import BatbotError, BatbotWarning, InputError

from . import cmd_analyze, cmd_bench, cmd_plan, cmd_runs, cmd_schema, cmd_throws
from .common import console, err_console

# Dask's loggers and their levels without --debug: distributed sets them from dask's config when a sweep first imports
# it, so they go in by the environment (a user's own DASK_LOGGING wins; worker processes inherit it)
DASK_LOGGERS = ("distributed", "distributed.client", "distributed.gc", "bokeh", "tornado", "tornado.application")


@contextmanager
def _quiet_dask():
    """Dask's own log lines (a task cancelled, a worker lost) off for the command; a lost trial is an error row
    anyway. The environment and, if distributed was imported before (batbot called in-process), its loggers' levels
    are restored after it."""
    loggers = [logging.getLogger(name) for name in DASK_LOGGERS] if "distributed" in sys.modules else []
    levels = [logger.level for logger in loggers]
    mine = "DASK_LOGGING" not in os.environ
    if mine:
        os.environ["DASK_LOGGING"] = repr(dict.fromkeys(DASK_LOGGERS, "critical"))
    for logger in loggers:
        logger.setLevel(logging.CRITICAL)
    try:
        yield
    finally:
        if mine:
            os.environ.pop("DASK_LOGGING", None)
        for logger, level in zip(loggers, levels, strict=True):
            logger.setLevel(level)


def _one_line(text: str) -> str:
    return " ".join(str(text).split())


def _given(args: list[str], opts: list[str]) -> str | None:
    """The text given on the command line for an option (its last use), or None."""
    value = None
    for i, arg in enumerate(args):
        for opt in opts:
            if arg == opt and i + 1 < len(args):
                value = args[i + 1]
            elif arg.startswith(opt + "="):
                value = arg[len(opt) + 1:]
    return value


def _allowed(param, rule: str) -> str:
    """What a numeric option takes ('use a whole number from 1 to 100'), from its type and bounds; else `rule`."""
    kind = {int: "a whole number", float: "a number"}.get(getattr(getattr(param, "type_descriptor", None),
                                                                "annotation", None))
    if kind is None:
        return rule[0].lower() + rule[1:] if rule else "see --help"
    low, high = getattr(param, "min", None), getattr(param, "max", None)
    bounds = (f" from {low} to {high}" if low is not None and high is not None else f" of {low} or more"
              if low is not None else f" up to {high}" if high is not None else "")
    return f"use {kind}{bounds}"


def _usage_message(exc: typer.TyperException, args: list[str]) -> str:
    """A usage error as one line that names the option and the value given: typer's pydantic check carries the
    value (the error's cause); otherwise it is read from the command line."""
    # (typer exports neither MissingParameter nor BadOptionUsage: they are told apart by their public attributes,
    # param_type and option_name)
    missing = getattr(exc, "param_type", None) is not None
    if isinstance(exc, typer.BadParameter) and not missing and exc.param is not None:
        param = exc.param
        name = param.opts[0] if getattr(param, "opts", None) else param.human_readable_name
        errors = getattr(exc.__cause__, "errors", None)
        first = errors()[0] if callable(errors) and errors() else {}
        value = first.get("input", _given(args, list(getattr(param, "opts", []))))
        shown = "no value" if value is None else repr(value)
        return _one_line(f"{name}: {shown} is not allowed; {_allowed(param, first.get('msg', exc.message))}")
    option_name = getattr(exc, "option_name", None)
    if option_name:
        given = next((a for a in args if a.startswith(option_name + "=")), None)
        if given is not None:
            return _one_line(f"{exc.format_message()} (given {given!r})")
    return _one_line(exc.format_message()) or "no command given; the commands are listed above"  # (help printed)


INTERRUPTED = 130  # the exit code of a command stopped by Ctrl-C (SIGINT), as a shell gives it


class BatbotGroup(TyperGroup):
    """Turns every bad-input error into one line on stderr and exit code 2, with no traceback.

    `--debug` anywhere on the command line shows the traceback instead, and every warning with its detail and Dask's
    log lines. Without it, batbot's own warnings (BatbotWarning) are one line each, folded into the error line when
    the command fails; other libraries' warnings and Dask's log lines are silent.
    """

    def main(self, args=None, prog_name=None, **kwargs):  # noqa: D102
        args = list(sys.argv[1:] if args is None else args)
        debug = "--debug" in args
        args = [a for a in args if a != "--debug"]
        if debug:
            return self._run(args, prog_name, True, [], **kwargs)
        with _quiet_dask(), warnings.catch_warnings(record=True) as caught:
            return self._run(args, prog_name, False, caught, **kwargs)

    def _run(self, args, prog_name, debug: bool, caught: list, **kwargs):
        def own() -> list[str]:  # batbot's warnings so far, each once, in order
            return list(dict.fromkeys(_one_line(w.message) for w in caught if issubclass(w.category, BatbotWarning)))

        def fail(line: str, code: int):
            notes = own()
            err_console.print(line + (f" (warning: {'; '.join(notes)})" if notes else ""), markup=False)
            sys.exit(code)

        try:
            result = super().main(args=args, prog_name=prog_name or "batbot", standalone_mode=False, **kwargs)
        except typer.Exit as exc:
            if exc.exit_code == 0:
                self._warn(own())
            sys.exit(exc.exit_code)
        except typer.Abort:
            self._interrupted()
        except typer.TyperException as exc:  # usage errors: bad option, bad value (exit_code 2)
            if debug:
                raise
            ctx = getattr(exc, "ctx", None)
            where = f" ({ctx.command_path})" if ctx is not None else ""
            fail(f"batbot: error{where}: {_usage_message(exc, args)}", exc.exit_code)
        except InputError as exc:
            if debug:
                raise
            fail(f"batbot: error: {_one_line(exc)}", 2)
        except BatbotError as exc:
            if debug:
                raise
            fail(f"batbot: failed: {_one_line(exc)}", 1)
        if result == INTERRUPTED:  # (typer returns Ctrl-C's exit code in non-standalone mode; commands return None)
            self._interrupted()
        self._warn(own())
        return result

    @staticmethod
    def _interrupted() -> None:
        err_console.print("batbot: interrupted; the outputs finished so far are kept (a sweep run again resumes where "
                          "it stopped)", markup=False)
        sys.exit(INTERRUPTED)

    @staticmethod
    def _warn(notes: list[str]) -> None:
        for note in notes:
            err_console.print(f"batbot: warning: {note}", markup=False)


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
                cmd_runs.simulate, cmd_runs.sweep, cmd_runs.export, cmd_runs.report, cmd_analyze.analyze,
                cmd_schema.schema):
    app.command()(command)


if __name__ == "__main__":  # pragma: no cover
    app()
