"""The shared report format: statuses, summary, tolerances in verdicts, run information."""
import json

import pytest

from cosim.report import (STATUSES, TERMINAL_WIDTH, Row, print_table, printed_digits_verdict,
                          summary, verdict, write_report)


def test_status_follows_the_verdict_or_is_given():
    assert Row("a", "", 1.0, 1.05, verdict(1.0, 1.05)).status == "reproduced"
    assert Row("a", "", 1.0, 1.5, verdict(1.0, 1.5)).status == "differs"
    assert Row("a", "", 1.0, 2.0, "paper inconsistent with Table 1").status == "paper_inconsistent"
    assert Row("a", "", None, 2.0).status == "new"
    assert Row("a", "", "< 1", 0.7, "holds (< 1)").status == "reproduced"
    # a sweep's share is our number, whatever its words
    assert Row("a", "%", None, 0.0, "holds in no sample").status == "new"
    assert Row("a", "", 1.0, 2.0, "simulation vs experiment", status="not_comparable").status \
        == "not_comparable"
    with pytest.raises(ValueError, match="status"):
        Row("a", "", 1.0, 2.0, "24x below")  # a paper value and no status-bearing verdict
    with pytest.raises(ValueError, match="status"):
        Row("a", "", None, 2.0, status="fine")


def test_verdict_names_its_tolerance():
    assert verdict(4.70, 4.53, 0.005) == "differs (beyond 0.5 %)"
    assert verdict(0.0, 0.0006, abs_tol=0.05) == "matches (within 0.05)"
    assert verdict(20.0, 20.03) == "matches (within 10 %)"
    assert verdict(None, 3.0) == "no paper value"


def test_printed_digits():
    # 0.763 % against a printed 0.7 %: it rounds to 0.8
    assert printed_digits_verdict(0.7, 0.76314, 1) == "differs (rounds to 0.8, printed 0.7)"
    assert printed_digits_verdict(0.7, 0.700128, 1) == "matches (to the printed digits)"
    assert printed_digits_verdict(0.7, 0.64, 1).startswith("differs")


def test_report_files_carry_summary_status_and_run_information(tmp_path):
    rows = [Row("x.a", "m", 1.0, 1.01, verdict(1.0, 1.01)),
            Row("x.b", "m", 1.0, 3.0, verdict(1.0, 3.0)),
            Row("x.c", "m", None, 3.0),
            Row("run.x.wall_time", "s", None, 1.5, "", "this machine")]
    write_report(tmp_path, "x", rows, "text")
    data = json.loads((tmp_path / "metrics.json").read_text())
    assert set(data) == {"experiment", "summary", "rows", "run"}
    assert [r["metric"] for r in data["rows"]] == ["x.a", "x.b", "x.c"]
    assert set(data["rows"][0]) == {"metric", "unit", "paper", "ours", "verdict", "status", "note"}
    assert {k: data["summary"][k] for k in STATUSES} == {
        "reproduced": 1, "differs": 1, "paper_inconsistent": 0, "new": 1, "not_comparable": 0}
    assert data["run"]["rows"][0]["metric"] == "run.x.wall_time"
    assert data["run"]["master"] == {"algorithm": "ordered", "step_s": 1e-3}
    text = (tmp_path / "report.md").read_text()
    table, run_section = text.split("## Run information")
    assert "run.x.wall_time" not in table and "run.x.wall_time" in run_section
    assert text.index("**Summary:** 3 rows: 1 reproduced, 1 differs") < text.index("| metric |")
    assert summary(rows)["new"] == 1


def test_a_heading_in_the_text_titles_the_report(tmp_path):
    rows = [Row("x.a", "m", 1.0, 1.01, verdict(1.0, 1.01))]
    write_report(tmp_path, "rc", rows, "# rc with the lq controller\n\nWhat was run.")
    lines = (tmp_path / "report.md").read_text().splitlines()
    assert lines[0] == "# rc with the lq controller"
    assert "# rc" not in lines[1:] and "What was run." in lines
    write_report(tmp_path, "rc", rows, "What was run.")
    assert (tmp_path / "report.md").read_text().splitlines()[0] == "# rc"


def test_the_terminal_table_is_at_most_120_wide_and_keeps_every_cell(capsys):
    long_metric = "ccc.circle.max_contour_error.paper_optimal.case_B_as_text.model"
    long_words = "an error appears, still below the uncoupled identified loop " * 2
    rows = [Row(long_metric, "rad^2/s^2", long_words, -1.77134e-05, "as paper " + long_words,
                status="reproduced"),
            Row("rc.plant.eq21_B", "", "[0, M, M/m1, 0, 0]", "[0, M/m1, 0, 0]",
                "paper inconsistent: eq. 21's B has five rows for four states"),
            Row("x.b", "m", None, 2.0)]
    print_table("x", rows)
    out = capsys.readouterr().out
    lines = out.splitlines()
    assert max(len(line) for line in lines) <= TERMINAL_WIDTH
    assert lines[1] == "1 reproduced, 0 differs, 1 paper inconsistent, 1 new, 0 not comparable"
    assert "paper_inconsistent" not in out and "not_comparable" not in out
    # nothing is cut: every word of every cell is there, the dotted id rejoins
    words = " ".join(line.strip() for line in lines).split()
    for text in (long_words, "as paper", "[0, M, M/m1, 0, 0]", "eq. 21's B has five rows"):
        for word in text.split():
            assert word in words
    assert long_metric in "".join(line.split("  ")[0] for line in lines[3:6])
