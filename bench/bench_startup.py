"""Start-up time of the cosim command (issue 13): each quick command run as a fresh process (best
wall time of a few runs), and the imports `python -X importtime` finds it spending the most in.

    python bench/bench_startup.py                  # this tree's pysrc/
    python bench/bench_startup.py --pysrc DIR      # another tree's, e.g. an older commit's:
        git archive 8ee34bb pysrc | tar -x -C /tmp/before && python bench/bench_startup.py --pysrc /tmp/before/pysrc

Target: every one under 1 s on an idle machine. The load average is printed with the times,
since on a loaded machine they grow with it.
"""
from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
TARGET_S = 1.0
COMMANDS = (["--help"], ["--version"], ["list"], ["run", "nosuch"], ["run", "rc", "--out", "/dev/null"],
            ["sweep", "rc", "--samples", "0"], ["export-ssp", "nope", "x.ssp"])
_IMPORT_LINE = re.compile(r"import time:\s+(\d+) \|\s+(\d+) \|( *)(\S+)")


def _environment(pysrc: Path) -> dict:
    return {**os.environ, "PYTHONPATH": str(pysrc), "COSIM_FMU_DIR": str(ROOT / "fmus")}


def wall_time(pysrc: Path, args: list[str], repeat: int, cwd: str) -> float:
    """The least wall time (s) of ``repeat`` fresh ``cosim ARGS`` processes."""
    times = []
    for _ in range(repeat):
        started = time.perf_counter()
        subprocess.run([sys.executable, "-m", "cosim.cli", *args], env=_environment(pysrc), cwd=cwd,
                       capture_output=True, timeout=600)
        times.append(time.perf_counter() - started)
    return min(times)


def heaviest_imports(pysrc: Path, args: list[str], cwd: str, count: int = 3) -> list[tuple[float, str]]:
    """The ``count`` top-level packages other than cosim that ``cosim ARGS`` spends the most
    cumulative import time (s) in, wherever they are first imported (a package's time includes
    what it imports: control's includes scipy.signal's)."""
    run = subprocess.run([sys.executable, "-X", "importtime", "-m", "cosim.cli", *args],
                         env=_environment(pysrc), cwd=cwd, capture_output=True, text=True, timeout=600)
    packages: dict[str, float] = {}
    for _, cumulative, _, name in _IMPORT_LINE.findall(run.stderr):
        if "." not in name and name != "cosim":
            packages[name] = max(packages.get(name, 0.0), int(cumulative) / 1e6)
    return sorted(((t, name) for name, t in packages.items()), reverse=True)[:count]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--pysrc", type=Path, default=ROOT / "pysrc", help="the cosim package's parent folder")
    parser.add_argument("--repeat", type=int, default=3, help="runs per command (the best counts)")
    args = parser.parse_args()
    print(f"cosim start-up, {args.pysrc}; load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores; "
          f"best of {args.repeat}")
    print(f"{'command':40s} {'wall s':>7s}  verdict  heaviest imports (cumulative s)")
    with tempfile.TemporaryDirectory() as cwd:
        for command in COMMANDS:
            seconds = wall_time(args.pysrc, command, args.repeat, cwd)
            heavy = ", ".join(f"{name} {t:.2f}" for t, name in heaviest_imports(args.pysrc, command, cwd))
            verdict = "met" if seconds < TARGET_S else "MISSED"
            print(f"{'cosim ' + ' '.join(command):40s} {seconds:7.2f}  {verdict:7s}  {heavy}")


if __name__ == "__main__":
    main()
