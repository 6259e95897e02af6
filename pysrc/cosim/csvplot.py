"""``cosim plot``: a results CSV (``fmpy simulate --output-file``, ``Result.to_csv``) as a PNG.

fmpy's ``--show-plot`` needs a display and its ``plot_result(filename=...)`` needs plotly's
image export (kaleido), which is not installed; matplotlib, a dependency already, writes the PNG
on any machine.
"""
from __future__ import annotations

import csv
import math
from pathlib import Path

from .arguments import BadInput

#: half an hour at 1 ms; more would be a figure of blurred lines and gigabytes of memory
MAX_ROWS = 2_000_000
MAX_PLOTTED = 12


def read_columns(path: Path) -> dict[str, list[float]]:
    """The CSV's columns by name, the first one ``time``; every cell a finite number."""
    try:
        with path.open(newline="") as handle:
            rows = csv.reader(handle)
            header = next(rows, None)
            if not header or header[0].strip() != "time" or len(header) < 2:
                raise BadInput(f"{path}, line 1: the header must be time followed by the "
                               f"variables' names (as fmpy simulate --output-file writes)")
            columns: dict[str, list[float]] = {name.strip(): [] for name in header}
            if len(columns) != len(header):
                raise BadInput(f"{path}, line 1: a column name is given twice")
            for number, row in enumerate(rows, start=2):
                if len(row) != len(header):
                    raise BadInput(f"{path}, line {number}: {len(row)} values for {len(header)} columns")
                if number > MAX_ROWS:
                    raise BadInput(f"{path}: more than {MAX_ROWS} rows; allowed: at most {MAX_ROWS} "
                                   f"(fmpy simulate --output-interval thins them out)")
                for name, cell in zip(columns, row):
                    try:
                        value = float(cell)
                    except ValueError:
                        raise BadInput(f"{path}, line {number}, column {name}: {cell[:40]!r} is "
                                       f"not a number") from None
                    if not math.isfinite(value):
                        raise BadInput(f"{path}, line {number}, column {name}: {cell!r}; "
                                       f"allowed: a finite number")
                    columns[name].append(value)
    except UnicodeDecodeError:
        raise BadInput(f"{path} is not a text file") from None
    except csv.Error as error:
        raise BadInput(f"{path} is not a CSV file ({error})") from None
    if not columns["time"]:
        raise BadInput(f"{path} has a header and no rows")
    return columns


def plot_csv(source: Path, target: Path, variables: list[str] | None = None) -> Path:
    """Plot each variable of the CSV ``source`` over time, one axis each, into the PNG ``target``."""
    columns = read_columns(source)
    names = [name for name in columns if name != "time"]
    if variables:
        unknown = [name for name in variables if name not in names]
        if unknown:
            raise BadInput(f"--variables: {source} has no column {unknown[0]!r}; choose from: "
                           f"{', '.join(names)}")
        names = variables
    if len(names) > MAX_PLOTTED:
        raise BadInput(f"{source} has {len(names)} variables; choose at most {MAX_PLOTTED} with "
                       f"--variables")
    import matplotlib

    matplotlib.use("Agg")  # a file, never a window: works without a display
    import matplotlib.pyplot as plt

    figure, axes = plt.subplots(len(names), 1, sharex=True, squeeze=False,
                                figsize=(7.0, 1.2 + 1.6 * len(names)))
    for axis, name in zip(axes[:, 0], names):
        axis.plot(columns["time"], columns[name], lw=1.0)
        axis.set_ylabel(name)
        axis.grid(True, alpha=0.3)
    axes[-1, 0].set_xlabel("time [s]")
    figure.suptitle(source.name, fontsize=10)
    figure.tight_layout()
    figure.savefig(target, dpi=110)
    plt.close(figure)
    return target
