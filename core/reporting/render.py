"""A report as a list of blocks (headings, paragraphs, tables, images, lists), rendered to Markdown and to one
self-contained HTML page, and the number formats of its cells.

The report is built once and rendered twice, so the Markdown and the HTML always say the same thing. The HTML
embeds every PNG as base64 and carries its own small stylesheet: one file to mail or archive. Nothing in it
depends on the clock, so the same results give the same bytes.
"""

from __future__ import annotations

import base64
import html
import math
import os
import re
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

from ..experiments.rows import TAU_RATIO_COLUMNS

# ---------------------------------------------------------------------------------------------- number formats


@dataclass(frozen=True)
class Unit:
    """How a metric is shown: label, unit shown, factor from SI, decimals."""

    label: str
    unit: str
    scale: float = 1.0
    digits: int = 2


UNITS = {
    "hit": Unit("success (batted)", "%", 100.0, 1),
    "swung": Unit("swing rate", "%", 100.0, 1),
    "peak_tau_ratio": Unit("peak |τ|/τ_max (max over joints)", "", 1.0, 3),
    "peak_tau_rate": Unit("peak torque rate before contact", "N m/s", 1.0, 0),
    "rms_jerk_qd": Unit("RMS joint jerk", "rad/s³", 1.0, 0),
    "rms_tracking_error": Unit("RMS tracking error", "mrad", 1e3, 2),
    "timing_error": Unit("timing error (contact − planned)", "ms", 1e3, 1),
    "swing_start_delay": Unit("swing start after first detection", "ms", 1e3, 1),
    "bat_speed_at_contact": Unit("bat speed at contact", "m/s", 1.0, 2),
    "peak_bat_speed": Unit("peak bat speed", "m/s", 1.0, 2),
    "bat_normal_speed": Unit("bat speed along the contact normal", "m/s", 1.0, 2),
    "exit_speed": Unit("exit speed", "m/s", 1.0, 2),
    "normal_impulse": Unit("normal impulse", "N s", 1.0, 3),
    "contact_cor": Unit("restitution measured at contact", "", 1.0, 3),
    "torque_rate_jump_start": Unit("torque-rate jump at swing start", "N m/s", 1.0, 0),
    "torque_rate_jump_impact": Unit("torque-rate jump at impact", "N m/s", 1.0, 0),
    "bound_scale": Unit("Ruckig bound scale", "", 1.0, 3),
    "hit_point_moved": Unit("hitting point moved", "mm", 1e3, 1),
    "min_bat_ball_gap": Unit("min bat–ball gap", "mm", 1e3, 1),
    "max_lateness": Unit("max lateness", "ms", 1e3, 2),
    **{c: Unit(f"peak |τ|/τ_max J{c[-1]}", "", 1.0, 3) for c in TAU_RATIO_COLUMNS},
}

STRATUM_TITLES = {"estimator": "by estimator", "speed_bin": "by throw speed", "spin_class": "by spin (spin > 0)"}


def unit_of(metric: str) -> Unit:
    """The display unit of a metric; unknown metrics keep their SI values with 4 significant digits."""
    return UNITS.get(metric, Unit(metric, "", 1.0, -1))


def finite(value) -> bool:
    try:
        return value is not None and math.isfinite(float(value))
    except (TypeError, ValueError):
        return False


def fmt_value(value, unit: Unit) -> str:
    """A metric value in its display unit (no unit suffix); "—" when missing."""
    if not finite(value):
        return "—"
    v = float(value) * unit.scale
    if unit.digits < 0:
        return f"{v:.4g}"
    return f"{v:,.{unit.digits}f}" if abs(v) >= 10_000 else f"{v:.{unit.digits}f}"


def fmt_pct(fraction, digits: int = 1) -> str:
    """0.955 -> "95.5 %"."""
    return "—" if not finite(fraction) else f"{100 * float(fraction):.{digits}f} %"


def fmt_ci_pct(lo, hi) -> str:
    """Wilson interval as percent: "[91.7, 97.6]"."""
    if not (finite(lo) and finite(hi)):
        return "—"
    return f"[{100 * lo:.1f}, {100 * hi:.1f}]"


def fmt_p(p) -> str:
    """p-value: three decimals, "<0.001" below."""
    if not finite(p):
        return "—"
    return "<0.001" if p < 0.001 else f"{p:.3f}"


def fmt_effect(value, name: str) -> str:
    """Odds ratio or rank-biserial r."""
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "—"
    if math.isinf(value):
        return f"{name} ∞"
    return f"{name} {value:.2f}"


# ---------------------------------------------------------------------------------------------- blocks


@dataclass(frozen=True)
class Heading:
    level: int  # 1..3
    text: str


@dataclass(frozen=True)
class Paragraph:
    text: str


@dataclass(frozen=True)
class Caveat:
    """A caveat the reader must not miss (shown highlighted)."""

    text: str


@dataclass(frozen=True)
class Bullets:
    items: tuple[str, ...]


@dataclass(frozen=True)
class Table:
    header: list[str]
    rows: list[list[str]]
    prose: bool = False  # cells of text (left-aligned in HTML), not figures


@dataclass(frozen=True)
class Image:
    path: Path
    caption: str


@dataclass(frozen=True)
class Link:
    """A table cell that links to a heading of the same report (by its text: the anchor is its slug)."""

    text: str
    heading: str

    def __str__(self) -> str:
        return self.text


@dataclass(frozen=True)
class Details:
    """Blocks shown collapsed (HTML <details>; GitHub renders the same element in Markdown)."""

    summary: str
    blocks: tuple


Block = Heading | Paragraph | Caveat | Bullets | Table | Image | Details


def slug(text: str) -> str:
    """A heading's anchor as GitHub makes it for Markdown: lower case, punctuation dropped, spaces to hyphens."""
    return re.sub(r"[^\w\- ]", "", text.strip().lower()).replace(" ", "-")


@dataclass
class Report:
    """An ordered list of typed blocks, appended by the methods below."""

    blocks: list[Block] = field(default_factory=list)

    def h(self, level: int, text: str) -> None:
        self.blocks.append(Heading(level, text))

    def p(self, text: str) -> None:
        self.blocks.append(Paragraph(text))

    def warn(self, text: str) -> None:
        self.blocks.append(Caveat(text))

    def table(self, header: Sequence[str], rows: Sequence[Sequence], prose: bool = False) -> None:
        self.blocks.append(Table(list(header), [[c if isinstance(c, Link) else str(c) for c in r] for r in rows],
                                 prose))

    def image(self, path: Path, caption: str) -> None:
        self.blocks.append(Image(Path(path), caption))

    def bullets(self, items: Sequence[str]) -> None:
        self.blocks.append(Bullets(tuple(str(i) for i in items)))

    def collapsed(self, summary: str, inner: Report) -> None:
        """`inner`'s blocks, collapsed under `summary`."""
        self.blocks.append(Details(summary, tuple(inner.blocks)))

    def headings(self) -> list[Heading]:
        """Every heading, those inside collapsed blocks included, in order."""
        def walk(blocks):
            for b in blocks:
                if isinstance(b, Heading):
                    yield b
                elif isinstance(b, Details):
                    yield from walk(b.blocks)
        return list(walk(self.blocks))


def _md_cell(text) -> str:
    if isinstance(text, Link):
        return f"[{_md_cell(text.text)}](#{slug(text.heading)})"
    return str(text).replace("|", "\\|").replace("\n", " ")


def _markdown_block(block: Block, out_dir: Path) -> str:
    match block:
        case Heading(level, text):
            return "#" * level + " " + text
        case Paragraph(text):
            return text
        case Caveat(text):
            return f"> **Warning:** {text}"
        case Bullets(items):
            return "\n".join(f"- {item}" for item in items)
        case Table(header, rows, _):
            lines = ["| " + " | ".join(_md_cell(h) for h in header) + " |", "|" + "|".join("---" for _ in header) + "|"]
            return "\n".join(lines + ["| " + " | ".join(_md_cell(c) for c in row) + " |" for row in rows])
        case Image(path, caption):
            if not path.is_file():
                return f"*{caption}: figure file missing ({path})*"
            return f"![{caption}]({_relative(path, out_dir)})\n\n*{caption}*"
        case Details(summary, blocks):
            inner = "\n\n".join(_markdown_block(b, out_dir) for b in blocks)
            return f"<details><summary>{html.escape(summary)}</summary>\n\n{inner}\n\n</details>"
    raise TypeError(f"not a report block: {block!r}")


def render_markdown(report: Report, out_dir: Path) -> str:
    """Markdown (GitHub flavour); images by path relative to the report."""
    return "\n\n".join(_markdown_block(b, out_dir) for b in report.blocks) + "\n"


def _relative(path: Path, out_dir: Path) -> str:
    try:
        return Path(os.path.relpath(path.resolve(), out_dir.resolve())).as_posix()
    except ValueError:  # another drive on Windows
        return path.resolve().as_posix()


CSS = """
body{font-family:system-ui,-apple-system,"Segoe UI",sans-serif;max-width:72em;margin:2em auto;padding:0 1em;
color:#222;line-height:1.45}
h1{border-bottom:2px solid #ccc;padding-bottom:.2em}h2{margin-top:1.8em;border-bottom:1px solid #ddd}
table{border-collapse:collapse;margin:.8em 0;font-size:.92em}
th,td{border:1px solid #ccc;padding:.25em .6em;text-align:right}th{background:#f2f2f2}
td:first-child,th:first-child{text-align:left}tr:nth-child(even) td{background:#fafafa}
figure{margin:1em 0}figure img{max-width:100%;border:1px solid #eee}figcaption{font-style:italic;color:#555}
.warn{background:#fff4e5;border-left:4px solid #f0a020;padding:.5em .8em}
table.prose td,table.prose th{text-align:left;vertical-align:top}
details{margin:1em 0}details>summary{cursor:pointer;font-weight:600}
"""


def _html_block(block: Block) -> str:
    esc = html.escape
    match block:
        case Heading(level, text):
            return f'<h{level} id="{esc(slug(text))}">{esc(text)}</h{level}>'
        case Paragraph(text):
            return f"<p>{esc(text)}</p>"
        case Caveat(text):
            return f'<p class="warn"><strong>Warning:</strong> {esc(text)}</p>'
        case Bullets(items):
            return "<ul>" + "".join(f"<li>{esc(i)}</li>" for i in items) + "</ul>"
        case Table(header, rows, prose):
            head = "".join(f"<th>{esc(h)}</th>" for h in header)
            body = "".join("<tr>" + "".join(f"<td>{_html_cell(c)}</td>" for c in r) + "</tr>" for r in rows)
            cls = ' class="prose"' if prose else ""
            return f"<table{cls}><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>"
        case Image(path, caption):
            if not path.is_file():
                return f"<p><em>{esc(caption)}: figure file missing ({esc(str(path))})</em></p>"
            data = base64.b64encode(path.read_bytes()).decode("ascii")
            return (f'<figure><img src="data:image/png;base64,{data}" alt="{esc(caption)}">'
                    f"<figcaption>{esc(caption)}</figcaption></figure>")
        case Details(summary, blocks):
            return (f"<details><summary>{esc(summary)}</summary>\n" + "\n".join(_html_block(b) for b in blocks)
                    + "\n</details>")
    raise TypeError(f"not a report block: {block!r}")


def _html_cell(cell) -> str:
    if isinstance(cell, Link):
        return f'<a href="#{html.escape(slug(cell.heading))}">{html.escape(cell.text)}</a>'
    return html.escape(str(cell))


def render_html(report: Report, title: str) -> str:
    """One self-contained page: inline CSS, PNGs as base64 data URIs."""
    esc = html.escape
    return ("<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
            f"<title>{esc(title)}</title><style>{CSS}</style></head><body>\n"
            + "\n".join(_html_block(b) for b in report.blocks) + "\n</body></html>\n")
