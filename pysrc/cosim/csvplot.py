"""``cosim plot``: a results CSV (``fmpy simulate --output-file``, ``Result.to_csv``) as a PNG,
titled with the model that wrote it and each axis with its variable's unit and description.

fmpy's ``--show-plot`` needs a display and its ``plot_result(filename=...)`` needs plotly's
image export (kaleido), which is not installed; matplotlib, a dependency already, writes the PNG
on any machine.
"""
from __future__ import annotations

import csv
import math
import textwrap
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


def _describing_fmu(names: list[str], fmu: Path | None) -> tuple[object | None, str]:
    """(the modelDescription the columns come from, a note on where it was found). Given no FMU,
    the package's FMU whose outputs are exactly the CSV's columns (what ``fmpy simulate`` writes
    by default), if one is."""
    from . import fmu_folder
    from .system import WiringError, model_description

    if fmu is not None:
        try:
            description = model_description(fmu)
        except WiringError as error:
            raise BadInput(f"--fmu {fmu}: {error}") from None
        unknown = [name for name in names if name not in {v.name for v in description.modelVariables}]
        if unknown:
            raise BadInput(f"--fmu {fmu}: {description.modelName} has no variable {unknown[0]!r}; "
                           f"the CSV's columns are not its results")
        return description, ""
    try:
        candidates = [fmu_folder.fmu(name) for name in fmu_folder.available_fmus()]
    except fmu_folder.FmuFolderError:
        candidates = []
    matches = []
    for candidate in candidates:
        description = model_description(candidate)
        if [v.name for v in description.modelVariables if v.causality == "output"] == names:
            matches.append(description)
    if len(matches) == 1:
        return matches[0], f"units from {matches[0].modelName}.fmu, whose outputs these are"
    return None, "no units: the columns are not the outputs of one of the package's FMUs; give --fmu"


def plot_csv(source: Path, target: Path, variables: list[str] | None = None,
             fmu: Path | None = None) -> tuple[Path, str]:
    """``csv_figure`` saved as the PNG ``target``; returns it and the note on the units."""
    import matplotlib.pyplot as plt

    figure, note = csv_figure(source, variables, fmu)
    figure.savefig(target, dpi=110)
    plt.close(figure)
    return target, note


def csv_figure(source: Path, variables: list[str] | None = None, fmu: Path | None = None):
    """Each variable of the CSV ``source`` over time, one axis each, titled with the model and
    each axis labelled with its variable's unit (from ``fmu``, or found, see ``_describing_fmu``).
    Returns the matplotlib figure and a note on where the units came from ("" for ``fmu``)."""
    columns = read_columns(source)
    names = [name for name in columns if name != "time"]
    if variables:
        unknown = [name for name in variables if name not in names]
        if unknown:
            raise BadInput(f"--variables: {source} has no column {unknown[0]!r}; choose from: "
                           f"{', '.join(names)}")
    plotted = variables or names
    if len(plotted) > MAX_PLOTTED:
        raise BadInput(f"{source} has {len(plotted)} variables; choose at most {MAX_PLOTTED} with "
                       f"--variables")
    description, note = _describing_fmu(names, fmu)
    declared = {v.name: v for v in description.modelVariables} if description is not None else {}
    import matplotlib

    matplotlib.use("Agg")  # a file, never a window: works without a display
    import matplotlib.pyplot as plt

    figure, axes = plt.subplots(len(plotted), 1, sharex=True, squeeze=False,
                                figsize=(7.0, 1.4 + 1.6 * len(plotted)))
    for axis, name in zip(axes[:, 0], plotted):
        axis.plot(columns["time"], columns[name], lw=1.0)
        variable = declared.get(name)
        unit = getattr(variable, "unit", None) or ("1" if variable is not None else None)
        axis.set_ylabel(f"{name} [{unit}]" if unit else name)
        if variable is not None and variable.description:
            axis.set_title(variable.description, fontsize=8, loc="left")
        axis.grid(True, alpha=0.3)
    axes[-1, 0].set_xlabel("time [s]")
    if description is not None:
        title = f"{description.modelName}: {description.description}" if description.description \
            else description.modelName
    else:
        title = f"{', '.join(plotted)} over time"
    figure.suptitle(textwrap.fill(title, 90), fontsize=10)
    figure.tight_layout()
    return figure, note
