"""The report format shared by every experiment.

A report is a list of rows, one row per number: the paper's value, ours, and a verdict. It is
written as ``metrics.json`` (``{"experiment": ..., "rows": [...]}``), ``report.md`` and a
terminal table.
"""
from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Iterable, Optional, Union

Value = Union[float, int, str, None]


@dataclass
class Row:
    """One reported number.

    metric: dotted id, e.g. ``rc.rms_error.period10``.
    unit: unit of ``paper`` and ``ours`` (``"m"``, ``"s"``, ``"%"``, ``""`` for none).
    paper: the paper's printed value, ``None`` where the paper prints none.
    ours: our value (a number, or a word such as ``"stable"``).
    verdict: short judgement, e.g. ``"matches"``, ``"differs"``, ``"paper inconsistent"``.
    note: why, in one sentence.
    """

    metric: str
    unit: str
    paper: Value
    ours: Value
    verdict: str = ""
    note: str = ""

    @property
    def difference(self) -> Optional[float]:
        """ours - paper where both are finite numbers, else None."""
        if isinstance(self.paper, (int, float)) and isinstance(self.ours, (int, float)):
            if math.isfinite(self.paper) and math.isfinite(self.ours):
                return float(self.ours) - float(self.paper)
        return None


def verdict(paper: Value, ours: Value, rel: float = 0.1, abs_tol: float = 0.0) -> str:
    """``matches`` when ours is within max(rel |paper|, abs_tol) of the paper's number, else
    ``differs``; ``no paper value`` when the paper prints none."""
    if paper is None:
        return "no paper value"
    if not isinstance(ours, (int, float)):
        return "differs"
    return "matches" if abs(ours - paper) <= max(rel * abs(paper), abs_tol) else "differs"


def number_or_diverges(value: float) -> Value:
    """The value where finite, the word ``diverges`` for an unbounded (inf) metric."""
    return value if math.isfinite(value) else "diverges"


def _json_value(value: Value) -> Value:
    if isinstance(value, float) and not math.isfinite(value):
        return str(value)
    return value


def _fmt(value: Value) -> str:
    if value is None:
        return "-"
    if isinstance(value, float):
        return f"{value:.6g}"
    return str(value)


def table_lines(rows: Iterable[Row]) -> list[str]:
    """Markdown table lines: metric, unit, paper, ours, difference, verdict, note."""
    lines = ["| metric | unit | paper | ours | ours - paper | verdict | note |",
             "|---|---|---|---|---|---|---|"]
    for row in rows:
        cells = [row.metric, row.unit, _fmt(row.paper), _fmt(row.ours), _fmt(row.difference),
                 row.verdict, row.note]
        lines.append("| " + " | ".join(cell.replace("|", "\\|") for cell in cells) + " |")
    return lines


_ALGORITHM_TEXT = {"ordered": "feedthrough-ordered (outputs read in dependency order at each "
                              "instant, then every FMU steps)",
                   "jacobi": "Jacobi (all outputs read, then all inputs set: one-step delay)"}


def write_report(out_dir: Path, experiment: str, rows: list[Row], text: str = "",
                 figures: Iterable[str] = (), algorithm: str = "ordered", step: float = 1e-3) -> None:
    """Write ``metrics.json`` and ``report.md`` for one experiment into ``out_dir``.

    text: Markdown placed between the title and the table (what was run, choices made).
    figures: PNG file names inside ``out_dir`` to embed in the report.
    algorithm, step: the master algorithm and communication step (s) the co-simulations used.
    """
    out_dir.mkdir(parents=True, exist_ok=True)
    payload = {"experiment": experiment, "master": {"algorithm": algorithm, "step_s": step},
               "rows": [{k: _json_value(v) for k, v in asdict(row).items()} for row in rows]}
    (out_dir / "metrics.json").write_text(json.dumps(payload, indent=2) + "\n")
    master = f"Co-simulation master: {_ALGORITHM_TEXT[algorithm]}, step {step * 1e3:g} ms."
    parts = [f"# {experiment}", "", text.strip(), "", master, "", *table_lines(rows), ""]
    parts += [f"![{name}]({name})" for name in figures]
    (out_dir / "report.md").write_text("\n".join(parts) + "\n")


def print_table(experiment: str, rows: list[Row]) -> None:
    """Print the rows as an aligned terminal table."""
    header = ["metric", "unit", "paper", "ours", "ours-paper", "verdict"]
    cells = [[r.metric, r.unit, _fmt(r.paper), _fmt(r.ours), _fmt(r.difference), r.verdict]
             for r in rows]
    widths = [max(len(h), *(len(c[i]) for c in cells)) if cells else len(h)
              for i, h in enumerate(header)]
    print(f"== {experiment} ==")
    for line in [header, *cells]:
        print("  ".join(cell.ljust(w) for cell, w in zip(line, widths)))
