"""The report format shared by every experiment.

A report is a list of rows, one row per number: the paper's value, ours, a prose verdict and a
machine-readable ``status``. It is written as ``metrics.json``, ``report.md`` and a terminal
table. Rows whose metric starts with ``run.`` are run information (wall times, evaluation
counts): they describe this machine's run, not the paper, and go to a section of their own.

metrics.json::

    {"experiment": str,
     "summary": {"reproduced": n, "differs": n, "paper_inconsistent": n, "new": n,
                 "not_comparable": n, "tolerance": str},
     "rows": [{"metric", "unit", "paper", "ours", "verdict", "status", "note"}, ...],
     "run": {"master": {"algorithm", "step_s"}, "rows": [same keys as rows]}}
"""
from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass
from pathlib import Path
import textwrap
from typing import Iterable, Optional, Union

Value = Union[float, int, str, None]

#: The fixed set of statuses, in the order the summary counts them.
#: reproduced: our number agrees with the paper's (within the stated tolerance) or the paper's
#: claim in words holds; differs: it does not; paper_inconsistent: the paper's number
#: contradicts its own parameters, equations or text; new: a number the paper does not print
#: (ours only); not_comparable: the two numbers measure different things (say which in the note).
STATUSES = ("reproduced", "differs", "paper_inconsistent", "new", "not_comparable")

#: What "matches" means, for the summary of every report.
TOLERANCE_TEXT = (
    "A verdict \"matches\" states its tolerance in brackets: \"within x %\" is relative to the "
    "paper's number, \"within d\" an absolute bound in the row's unit, \"to the printed "
    "digits\" means ours rounds to the printed number. Rows without a bracket state their rule "
    "in the note.")

#: Run-information rows (timings, counts of this run) start with this prefix.
RUN_PREFIX = "run."

#: verdict prefix -> status, for rows whose status is not given explicitly
_VERDICT_STATUS = (("matches", "reproduced"), ("as paper", "reproduced"),
                   ("holds (", "reproduced"), ("holds:", "reproduced"), ("differs", "differs"),
                   ("paper inconsistent", "paper_inconsistent"),
                   ("not comparable", "not_comparable"))


@dataclass
class Row:
    """One reported number.

    metric: dotted id, e.g. ``rc.rms_error.period10``; ``run.*`` for run information.
    unit: unit of ``paper`` and ``ours`` (``"m"``, ``"s"``, ``"%"``, ``""`` for none).
    paper: the paper's printed value (a number or its words), ``None`` where it prints none.
    ours: our value (a number, or a word such as ``"stable"``).
    verdict: short judgement in words, e.g. ``"matches (within 10 %)"``.
    note: why, in one sentence.
    status: one of STATUSES; left empty it follows from the verdict (``matches`` ->
        reproduced, ``differs`` -> differs, ``paper inconsistent`` -> paper_inconsistent, ...),
        or is ``new`` when the paper prints nothing. A row with a paper value and a verdict
        that says none of these must give its status.
    """

    metric: str
    unit: str
    paper: Value
    ours: Value
    verdict: str = ""
    note: str = ""
    status: str = ""

    def __post_init__(self):
        if not self.status:
            self.status = _status_from_verdict(self)
        if self.status not in STATUSES:
            raise ValueError(f"row {self.metric}: status {self.status!r} is not one of {STATUSES}")

    @property
    def difference(self) -> Optional[float]:
        """ours - paper where both are finite numbers, else None."""
        if isinstance(self.paper, (int, float)) and isinstance(self.ours, (int, float)):
            if math.isfinite(self.paper) and math.isfinite(self.ours):
                return float(self.ours) - float(self.paper)
        return None


def _status_from_verdict(row: Row) -> str:
    for prefix, status in _VERDICT_STATUS:
        if row.verdict.startswith(prefix):
            return status
    if row.paper is None or row.metric.startswith(RUN_PREFIX):
        return "new"
    raise ValueError(f"row {row.metric}: verdict {row.verdict!r} with a paper value gives no "
                     f"status; give one of {STATUSES}")


def verdict(paper: Value, ours: Value, rel: float = 0.1, abs_tol: float = 0.0) -> str:
    """``matches (within ...)`` when ours is within max(rel |paper|, abs_tol) of the paper's
    number, else ``differs (beyond ...)``; ``no paper value`` when the paper prints none. The
    bracket names the tolerance that applied (relative in %, or absolute in the row's unit)."""
    if paper is None:
        return "no paper value"
    bound = max(rel * abs(paper), abs_tol)
    tolerance = f"{100 * rel:g} %" if rel * abs(paper) >= abs_tol else f"{abs_tol:g}"
    if isinstance(ours, (int, float)) and abs(ours - paper) <= bound:
        return f"matches (within {tolerance})"
    return f"differs (beyond {tolerance})"


def printed_digits_verdict(paper: float, ours: float, decimals: int) -> str:
    """``matches (to the printed digits)`` when ours rounds to the paper's number at the
    ``decimals`` it is printed with, else ``differs`` saying what ours rounds to."""
    rounded = round(ours, decimals)
    if math.isclose(rounded, paper, abs_tol=0.1 ** (decimals + 3)):
        return "matches (to the printed digits)"
    return f"differs (rounds to {rounded:.{decimals}f}, printed {paper:.{decimals}f})"


def number_or_diverges(value: float) -> Value:
    """The value where finite, the word ``diverges`` for an unbounded (inf) metric."""
    return value if math.isfinite(value) else "diverges"


def summary(rows: Iterable[Row]) -> dict:
    """How many paper rows have each status (run information not counted), and the tolerance
    rule."""
    counts = {status: 0 for status in STATUSES}
    for row in rows:
        if not row.metric.startswith(RUN_PREFIX):
            counts[row.status] += 1
    return {**counts, "tolerance": TOLERANCE_TEXT}


def _json_value(value: Value) -> Value:
    if isinstance(value, float) and not math.isfinite(value):
        return str(value)
    return value


def _json_row(row: Row) -> dict:
    return {k: _json_value(v) for k, v in asdict(row).items()}


def _fmt(value: Value) -> str:
    if value is None:
        return "-"
    if isinstance(value, float):
        return f"{value:.6g}"
    return str(value)


def table_lines(rows: Iterable[Row]) -> list[str]:
    """Markdown table lines: metric, unit, paper, ours, difference, verdict, status, note."""
    lines = ["| metric | unit | paper | ours | ours - paper | verdict | status | note |",
             "|---|---|---|---|---|---|---|---|"]
    for row in rows:
        cells = [row.metric, row.unit, _fmt(row.paper), _fmt(row.ours), _fmt(row.difference),
                 row.verdict, row.status, row.note]
        lines.append("| " + " | ".join(cell.replace("|", "\\|") for cell in cells) + " |")
    return lines


def summary_text(rows: list[Row]) -> str:
    """One paragraph: how many rows reproduce, differ, find the paper inconsistent, are new,
    are not comparable; and what "matches" means."""
    counts = summary(rows)
    total = sum(counts[s] for s in STATUSES)
    parts = ", ".join(f"{counts[s]} {s.replace('_', ' ')}" for s in STATUSES)
    return f"**Summary:** {total} rows: {parts}. {TOLERANCE_TEXT}"


_ALGORITHM_TEXT = {"ordered": "feedthrough-ordered (outputs read in dependency order at each "
                              "instant, then every FMU steps)",
                   "jacobi": "Jacobi (all outputs read, then all inputs set: one-step delay)"}


def write_report(out_dir: Path, experiment: str, rows: list[Row], text: str = "",
                 figures: Iterable[str] = (), algorithm: str = "ordered", step: float = 1e-3) -> None:
    """Write ``metrics.json`` and ``report.md`` for one experiment into ``out_dir``.

    text: Markdown placed between the summary and the table (what was run, choices made).
        When it begins with a level-1 heading (``# ...``), that heading titles the report in
        place of ``# experiment``: a run the name alone does not describe (paper 000's loop
        with another controller) says what it is.
    figures: PNG file names inside ``out_dir`` to embed in the report.
    algorithm, step: the master algorithm and communication step (s) the co-simulations used.
    """
    out_dir.mkdir(parents=True, exist_ok=True)
    paper_rows = [row for row in rows if not row.metric.startswith(RUN_PREFIX)]
    run_rows = [row for row in rows if row.metric.startswith(RUN_PREFIX)]
    payload = {"experiment": experiment, "summary": summary(rows),
               "rows": [_json_row(row) for row in paper_rows],
               "run": {"master": {"algorithm": algorithm, "step_s": step},
                       "rows": [_json_row(row) for row in run_rows]}}
    (out_dir / "metrics.json").write_text(json.dumps(payload, indent=2) + "\n")
    title, body = _title_and_body(experiment, text)
    parts = [title, "", summary_text(rows), "", body, "",
             *table_lines(paper_rows), ""]
    parts += [f"![{name}]({name})" for name in figures]
    master = f"Co-simulation master: {_ALGORITHM_TEXT[algorithm]}, step {step * 1e3:g} ms."
    parts += ["", "## Run information", "", "Of this run on this machine, not of the paper.", "",
              master, ""]
    parts += [f"- `{row.metric}`: {_fmt(row.ours)} {row.unit}".rstrip()
              + (f" ({row.note})" if row.note else "") for row in run_rows]
    (out_dir / "report.md").write_text("\n".join(parts) + "\n")


def _title_and_body(experiment: str, text: str) -> tuple[str, str]:
    """The report's title (the text's own level-1 heading, else ``# experiment``) and the rest."""
    text = text.strip()
    first, _, rest = text.partition("\n")
    if first.startswith("# "):
        return first, rest.strip()
    return f"# {experiment}", text


#: the terminal table's width: the Markdown report keeps every cell whole
TERMINAL_WIDTH = 120
#: the widest each column of the table's first line may be before its cells wrap
_COLUMN_CAPS = {"metric": 43, "unit": 9, "paper": 14, "ours": 14, "ours - paper": 12,
                "status": 18}


def _wrap_metric(metric: str, width: int) -> list[str]:
    """A dotted id in lines of at most ``width``, broken after its dots (a part longer than
    the width alone on its line, cut)."""
    lines, line = [], ""
    for part in metric.replace(".", ".\0").split("\0"):
        if line and len(line) + len(part) > width:
            lines.append(line)
            line = ""
        line += part
    lines.append(line)
    return [piece for line in lines for piece in textwrap.wrap(line, width, break_on_hyphens=False)
            or [""]]


def _wrap_cell(column: str, cell: str, width: int) -> list[str]:
    if column == "metric":
        return _wrap_metric(cell, width)
    return textwrap.wrap(cell, width, break_long_words=True) or [""]


def terminal_table_lines(rows: list[Row], width: int = TERMINAL_WIDTH) -> list[str]:
    """The rows as text lines of at most ``width`` characters: metric, unit, paper, ours,
    ours - paper and status on the first line(s), cells wrapped within their column; the
    verdict below, indented. Statuses in words, as the reports write them."""
    columns = list(_COLUMN_CAPS)
    cells = [[r.metric, r.unit, _fmt(r.paper), _fmt(r.ours), _fmt(r.difference),
              r.status.replace("_", " ")] for r in rows]
    widths = [min(_COLUMN_CAPS[name], max([len(name), *(len(c[i]) for c in cells)]))
              for i, name in enumerate(columns)]
    lines = ["  ".join(name.ljust(w) for name, w in zip(columns, widths)).rstrip()]
    indent = " " * 4
    for row, line_cells in zip(rows, cells):
        wrapped = [_wrap_cell(name, cell, w) for name, cell, w in zip(columns, line_cells, widths)]
        for k in range(max(len(w) for w in wrapped)):
            lines.append("  ".join((w[k] if k < len(w) else "").ljust(width_)
                                   for w, width_ in zip(wrapped, widths)).rstrip())
        if row.verdict:
            lines += textwrap.wrap(row.verdict, width, initial_indent=indent,
                                   subsequent_indent=indent)
    return lines


def print_table(experiment: str, rows: list[Row]) -> None:
    """Print the summary and the rows as a terminal table at most TERMINAL_WIDTH wide."""
    counts = summary(rows)
    print(f"== {experiment} ==")
    print(", ".join(f"{counts[s]} {s.replace('_', ' ')}" for s in STATUSES))
    for line in terminal_table_lines(rows):
        print(line)
