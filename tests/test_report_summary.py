"""The report opens with its summary: the first section after the title is "Summary", its first block the table of
the studies' answers, and the run summary comes after it. Checked on the HTML with Python's html.parser always,
and in a real headless browser (Debian's chromium, --dump-dom) when one is installed."""

from __future__ import annotations

import shutil
import subprocess
from html.parser import HTMLParser
from pathlib import Path

import pandas as pd
import pytest
from test_report import paired_sweep, synthetic_results
from test_report_breaking import breaking_rows, complete

from batbot.core.reporting.report import PaperQuantity, PaperRow, PaperTable, write_report

CHROMIUM = next((shutil.which(n) for n in ("chromium", "chromium-browser", "google-chrome") if shutil.which(n)), None)


class Outline(HTMLParser):
    """The page's headings and tables in document order: ("h1", text), ("h2", text), ("table", first header)."""

    def __init__(self) -> None:
        super().__init__()
        self.items: list[tuple[str, str]] = []
        self._open: str | None = None
        self._text: list[str] = []
        self._in_table = False

    def handle_starttag(self, tag, attrs):
        if tag in ("h1", "h2", "h3"):
            self._open, self._text = tag, []
        elif tag == "table":
            self._in_table = True
            self.items.append(("table", ""))
        elif tag == "th" and self._in_table and self.items[-1] == ("table", ""):
            self._open, self._text = "th", []

    def handle_endtag(self, tag):
        if tag == self._open:
            text = "".join(self._text).strip()
            if tag == "th":
                self.items[-1] = ("table", text)
            else:
                self.items.append((tag, text))
            self._open = None
        elif tag == "table":
            self._in_table = False

    def handle_data(self, data):
        if self._open:
            self._text.append(data)


def outline(page: str) -> list[tuple[str, str]]:
    parser = Outline()
    parser.feed(page)
    return parser.items


def check_summary_first(items: list[tuple[str, str]]) -> None:
    assert items[0][0] == "h1", items[:3]
    assert items[1] == ("h2", "Summary"), items[:3]
    assert items[2] == ("table", "Study"), items[:3]
    h2 = [text for tag, text in items if tag == "h2"]
    assert h2.index("Summary") < h2.index("Run summary") < h2.index("Paper vs batbot")
    assert h2[-1].startswith("Appendix")


def small_report(out: Path) -> Path:
    paper = complete(paired_sweep(synthetic_results(80)))
    paper["run"] = "paper"
    breaking = complete(breaking_rows(60))
    breaking["run"] = "breaking"
    rows = pd.concat([paper, breaking], ignore_index=True)
    table = PaperTable(("Kalman filter",), (PaperQuantity("success rate", "over 90 %", ("95.0 %",)),))
    _, page = write_report(rows, out, "Small", paired=paper, paper_table=table,
                           paper_rows=[PaperRow("success rate (all)", "over 90 %", "95.0 %")])
    return page


def test_the_summary_is_the_first_section_by_html_parser(tmp_path):
    page = small_report(tmp_path)
    items = outline(page.read_text())
    check_summary_first(items)
    assert ("h2", "Breaking balls: success against the true shift") in items
    md = (tmp_path / "report.md").read_text()
    assert md.index("## Summary") < md.index("## Run summary") < md.index("<details>")


@pytest.mark.skipif(CHROMIUM is None, reason="no chromium here (apt-get install chromium); html.parser checked it")
def test_the_summary_is_the_first_section_in_a_headless_browser(tmp_path):
    page = small_report(tmp_path)
    proc = subprocess.run([CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--dump-dom",
                           page.resolve().as_uri()], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr[-2000:]
    dom = proc.stdout
    assert "<body>" in dom
    check_summary_first(outline(dom))
    assert outline(dom)[:8] == outline(page.read_text())[:8]  # the browser built the page the parser read
