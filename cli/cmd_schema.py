"""`batbot schema`: every column of results.parquet with its dtype, unit and meaning (the row schema of
core/experiments/rows.py), or the columns of a given results file with the unit and description each carries as
Arrow field metadata; as a table, Markdown or JSON.

A plain function: the main app registers it with `app.command()(schema)`.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

import typer

from batbot.core.errors import InputError

from .common import console

FORMATS = ("table", "markdown", "json")
DECLARED_HEADER = ("group", "column", "dtype", "unit", "meaning")
FILE_HEADER = ("column", "type", "unit", "description")
# DuckDB shows no Arrow field metadata: the same pairs are in the schema-level key batbot.columns (write_results)
DUCKDB_QUERY = ("SELECT decode(value) FROM parquet_kv_metadata('{path}') WHERE decode(key) = 'batbot.columns'  -- "
                "one column: json_extract_string(decode(value), '$.exit_speed.unit')")


def schema(
    path: Annotated[Path | None, typer.Argument(
        help="A results.parquet (or a run folder holding one): list its columns with the Arrow type, unit and "
             "description each carries.")] = None,
    format: Annotated[str, typer.Option("--format", help="table, markdown or json")] = "table",
) -> None:
    """List every column of results.parquet with its dtype, unit and meaning; with PATH, that file's columns and the
    unit and description each carries (its Arrow field metadata: pq.read_schema(path).field(name).metadata)."""
    if format not in FORMATS:
        raise InputError("--format", f"{format!r} is not allowed; use {', '.join(FORMATS)}")
    if path is None:
        _show("results.parquet: every column (core/experiments/rows.py)", DECLARED_HEADER, _declared_rows(), format)
        return
    file = _results_file(path)
    rows = _file_rows(file)
    _show(str(file), FILE_HEADER, rows, format)
    if format == "table":
        bare = [row[0] for row in rows if row[2] is None]
        if bare:  # a file of an older batbot, or not batbot's: what the row schema says is one command away
            console.print(f"{len(bare)} of {len(rows)} columns carry no unit or description ({', '.join(bare[:5])}"
                          f"{', ...' if len(bare) > 5 else ''}); `batbot schema` without PATH lists the declared ones")
        else:
            quoted = str(file).replace("'", "''")  # (an SQL string literal)
            console.print("DuckDB: " + DUCKDB_QUERY.format(path=quoted), markup=False, highlight=False)


def _declared_rows() -> list[tuple[str, ...]]:
    """(group, column, dtype, unit, meaning) of every declared column, then the `cond.*` columns' template."""
    from batbot.core.experiments.rows import CONDITION_DTYPE, CONDITION_PREFIX, CONDITION_UNITS, GROUPS

    rows = [(group, column, *spec) for group, columns in GROUPS.items() for column, spec in columns.items()]
    known = ", ".join(f"{field} {unit}" for field, unit in CONDITION_UNITS.items() if unit != "-")
    rows.append(("sweep", f"{CONDITION_PREFIX}<section.field>", CONDITION_DTYPE, "- or the field's",
                 f"one per config field on the sweep's grid: its grid value in the row's condition (units: {known}; "
                 "the other declared fields have none)"))
    return rows


def _results_file(path: Path) -> Path:
    """The Parquet file PATH names: itself, or a run folder's results.parquet; InputError when there is none."""
    if path.is_dir():
        if not (path / "results.parquet").is_file():
            raise InputError("PATH", f"{str(path)!r} is a folder without results.parquet (run batbot simulate or "
                                     "sweep, or give a .parquet file)")
        return path / "results.parquet"
    if not path.is_file():
        raise InputError("PATH", f"{str(path)!r} does not exist; give a results.parquet or a run folder")
    return path


def _file_rows(path: Path) -> list[tuple[str, str, str | None, str | None]]:
    """(column, Arrow type, unit, description) of each column of the Parquet file at `path`, unit and description
    None where the column carries no field metadata; InputError when the file is not Parquet."""
    import pyarrow.parquet as pq

    from batbot.core.experiments.rows import DESCRIPTION_KEY, UNIT_KEY

    try:
        arrow = pq.read_schema(path)
    except Exception as exc:  # noqa: BLE001 - whatever pyarrow raised, the file is not one it can read
        text = " ".join(str(exc).split())[:200]  # one line: pyarrow's messages may span several
        raise InputError("PATH", f"{str(path)!r} is not a Parquet file ({type(exc).__name__}: {text})") from None
    rows = []
    for field in arrow:
        meta = field.metadata or {}
        unit, description = (meta[k].decode("utf-8", "replace") if k in meta else None
                             for k in (UNIT_KEY, DESCRIPTION_KEY))
        rows.append((field.name, str(field.type), unit, description))
    return rows


def _show(title: str, header: tuple[str, ...], rows: list[tuple], format: str) -> None:
    """`rows` under `header`: a rich table (the meanings folded to the terminal's width), Markdown (GitHub flavour, as
    the reports render tables) or JSON (one object per row, null for missing metadata)."""
    if format == "json":
        typer.echo(json.dumps([dict(zip(header, row, strict=True)) for row in rows], indent=2, ensure_ascii=False))
        return
    cells = [["" if cell is None else str(cell) for cell in row] for row in rows]
    if format == "markdown":
        from batbot.core.reporting.render import Report, render_markdown

        report = Report()
        report.table(header, cells)
        typer.echo(render_markdown(report, Path.cwd()), nl=False)
        return
    from rich.table import Table
    from rich.text import Text

    table = Table(title=title)
    for name in header:  # the names and types kept on one line (searchable); units and meanings wrap
        table.add_column(name, no_wrap=name not in ("unit", header[-1]), overflow="fold")
    for row in cells:  # as Text: a meaning's "[grid]" is no markup
        table.add_row(*map(Text, row))
    console.print(table)
