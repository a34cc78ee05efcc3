"""The section-4 rows carry what bounds each number: a number an analysis cut-off sets is marked † wherever it is
shown, the marks survive the comparison file, and only the headline rows reach the report's summary."""

from batbot.core.experiments.analyses.run import Bound, ComparisonRow, read_comparison
from batbot.core.reporting import reproduction

CAPPED = ComparisonRow("trackable distance (2 m/s)", "about 40 cm", {"quintic": "≥ 46 cm"}, "",
                       {"quintic": Bound("speed × t_b", cutoff=True)}, headline=True)
MEASURED = ComparisonRow("zone height", "about 100 cm", {"quintic": "109 cm"}, "", {"quintic": Bound("q5 range")})


def test_a_cut_off_number_is_marked_and_a_measured_one_is_not():
    assert CAPPED.value("quintic") == "≥ 46 cm †" and MEASURED.value("quintic") == "109 cm"


def test_the_marks_survive_the_comparison_file(tmp_path):
    import json
    from dataclasses import asdict

    path = tmp_path / "comparison.json"
    path.write_text(json.dumps([asdict(r) for r in (CAPPED, MEASURED)]), encoding="utf-8")
    assert read_comparison(path) == [CAPPED, MEASURED]


def test_the_paper_table_says_what_bounds_each_row():
    capped, measured = (reproduction.analysis_quantity(r, 2) for r in (CAPPED, MEASURED))
    assert capped.values == ("≥ 46 cm †", "≥ 46 cm †") and capped.bound == "speed × t_b (analysis cut-off) †"
    assert measured.values == ("109 cm", "109 cm") and measured.bound == "q5 range"


def test_only_headline_rows_reach_the_summary():
    (line,) = reproduction.section4_answers([CAPPED, MEASURED])
    assert line.startswith("trackable distance (2 m/s): ≥ 46 cm †") and "speed × t_b" in line


def test_a_headline_without_a_paper_figure_gives_none():
    faster = ComparisonRow("trackable distance (6 m/s)", "— (the paper: 2 m/s only)", {"quintic": "50 cm"}, "",
                           {"quintic": Bound("q5 range")}, headline=True)
    assert reproduction.section4_answers([CAPPED, faster]) == [
        "trackable distance (2 m/s): ≥ 46 cm †, bounded by speed × t_b (paper: about 40 cm)",
        "trackable distance (6 m/s): 50 cm, bounded by q5 range"]
