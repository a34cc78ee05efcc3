"""The one exception tree of batbot. Messages say what was wrong, the value, and what is allowed."""

from __future__ import annotations

import tomllib
from pathlib import Path
from typing import TypeVar

from pydantic import BaseModel, ValidationError

Model = TypeVar("Model", bound=BaseModel)


class BatbotError(Exception):
    """Root of every error batbot raises on purpose."""


class InputError(BatbotError, ValueError):
    """Bad input from a user: a config, a data file, a CLI option. The CLI exits with code 2.

    `field` names what was wrong (a dotted path, with a row for tables); the message carries the
    value and what is allowed.
    """

    def __init__(self, field: str, message: str):
        self.field = field
        super().__init__(f"{field}: {message}")


class OutputError(InputError):
    """An output path that cannot be created or written (a file in the way, no permission, a full disk). Exit 2,
    like bad input: the user chose the path."""


class BatbotWarning(UserWarning):
    """A warning of batbot's own about the user's data (a truncated log): the CLI shows it as one line, and folds it
    into the error line when the command then fails; other libraries' warnings only show with --debug."""


class DomainError(BatbotError, ValueError):
    """A well-formed request with no valid answer: an unreachable point, a posture beyond a limit."""


class TrajectoryError(DomainError):
    """A trajectory that cannot be built from the given inputs (a ValueError)."""


def input_error_from_validation(source: str, exc: ValidationError) -> InputError:
    """The first pydantic error as one InputError line: source, field, message, value."""
    err = exc.errors()[0]
    loc = ".".join(str(p) for p in err["loc"])
    msg = err["msg"].removeprefix("Value error, ")
    value = err.get("input")
    if "got" not in msg and not isinstance(value, dict):
        msg = f"{msg} (got {value!r})"
    return InputError(f"{source}: {loc}" if loc else source, msg)


def load_toml_model(path: str | Path, model: type[Model], field: str) -> Model:
    """A TOML file validated into `model`: every problem (missing file, bad TOML, a bad field) is one
    InputError line; `field` names the input when the file itself is missing (e.g. "config")."""
    path = Path(path)
    try:
        raw = tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise InputError(field, f"file {str(path)!r} does not exist") from None
    except IsADirectoryError:
        raise InputError(field, f"{str(path)!r} is a folder; give a .toml file") from None
    except (OSError, tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise InputError(str(path), f"not valid TOML ({exc})") from None
    try:
        return model(**raw)
    except ValidationError as exc:
        raise input_error_from_validation(str(path), exc) from None
