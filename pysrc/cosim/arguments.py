"""Command-line input checked before any work starts: one line on stderr and exit status 2 for
anything wrong, naming the argument, the value and what is allowed (never a traceback).

Light on purpose: the ``cosim`` command imports this before it knows which command runs.
"""
from __future__ import annotations

import argparse
import os
import re
import sys
import tempfile
from pathlib import Path
from typing import NoReturn

USAGE_ERROR = 2


class BadInput(ValueError):
    """A refused input; its message is the one line the user sees."""


class OneLineParser(argparse.ArgumentParser):
    """argparse that reports an error in one line (not usage, then the error) and exit status 2."""

    def error(self, message: str) -> NoReturn:
        self.exit(USAGE_ERROR, f"{self.prog}: {message} (see `{self.prog} --help`)\n")


def refuse(prog: str, message: str) -> int:
    """Print the one-line refusal; returns the exit status for it."""
    print(f"{prog}: {_one_line(message)}", file=sys.stderr)
    return USAGE_ERROR


def _one_line(text: str) -> str:
    return " ".join(str(text).split())


def choose(what: str, value: str, allowed) -> None:
    """Refuse ``value`` unless it is one of ``allowed``, naming them."""
    if value not in allowed:
        raise BadInput(f"unknown {what} {value!r}; choose one of: {', '.join(allowed)}")


def require_fmus() -> None:
    """Refuse to go on when cosim finds no FMUs, saying where it looked and what to do."""
    from . import fmu_folder

    message = fmu_folder.missing_fmus_message()
    if message:
        raise BadInput(message)


_INTEGER = re.compile(r"[+-]?[0-9]+")


def integer_in(low: int, high: int):
    """An argparse type: a decimal integer in [low, high]. Checking the range here refuses
    ``--samples 99999999999999999999`` before a list of that many samples is made."""

    def parse(text: str) -> int:
        if not _INTEGER.fullmatch(text.strip()):
            raise argparse.ArgumentTypeError(f"{text!r} is not an integer; allowed: "
                                             f"an integer {low} ... {high}")
        value = int(text)
        if not low <= value <= high:
            raise argparse.ArgumentTypeError(f"{value} is out of range; allowed: "
                                             f"an integer {low} ... {high}")
        return value

    return parse


def output_folder(text: str, option: str = "--out") -> Path:
    """The folder ``text``, created if needed, after checking that files can be written in it.

    Refuses an empty name (it would mean the current folder without saying so), something that
    is not a folder (``/dev/null``) and a folder that cannot be created or written (``/proc/x``).
    """
    if not text.strip():
        raise BadInput(f"{option} {text!r} is empty; allowed: the path of a folder to write into "
                       f"(`.` for the current one)")
    folder = Path(text).expanduser()
    try:  # even asking whether it exists raises for a name too long
        if folder.exists() and not folder.is_dir():
            raise BadInput(f"{option} {text}: exists and is not a folder; allowed: a folder, or "
                           f"a path where one can be created")
        folder.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryFile(dir=folder):
            pass
    except OSError as error:
        raise BadInput(f"{option} {text}: cannot write there ({error.strerror or error}); "
                       f"allowed: a folder you can create and write") from None
    return folder


def output_file(text: str, suffix: str, what: str) -> Path:
    """The file ``text`` to be written, ending in ``suffix``, its folder created and writable."""
    if not text.strip():
        raise BadInput(f"the {what} {text!r} is empty; allowed: a file name ending in {suffix}")
    path = Path(text).expanduser()
    if path.suffix.lower() != suffix:
        raise BadInput(f"the {what} {text} must end in {suffix}")
    try:
        if path.is_dir():
            raise BadInput(f"the {what} {text} is a folder; allowed: a file name ending in {suffix}")
        if path.exists() and not os.access(path, os.W_OK):
            raise BadInput(f"the {what} {text} exists and is not writable")
    except OSError as error:
        raise BadInput(f"the {what} {text}: cannot write there ({error.strerror or error})") from None
    output_folder(str(path.parent), option=f"the folder of the {what}")
    return path


def input_file(text: str, what: str) -> Path:
    """An existing, readable regular file."""
    path = Path(text).expanduser()
    try:
        if not text.strip() or not path.is_file():
            raise BadInput(f"the {what} {text!r} is not a file")
        if not os.access(path, os.R_OK):
            raise BadInput(f"the {what} {text} is not readable")
    except OSError as error:
        raise BadInput(f"the {what} {text}: cannot read it ({error.strerror or error})") from None
    return path


#: the file in an output folder that a ``cosim run`` writing into it holds locked
LOCK_FILE = ".cosim-run.lock"
#: what the experiments write into their folder: reports, tables, trajectories, figures
OUTPUT_SUFFIXES = (".md", ".json", ".csv", ".png")


def claim_folder(folder: Path, option: str = "--out"):
    """Hold ``folder`` for this process: an exclusive lock on ``folder/.cosim-run.lock``, released
    when the returned file is closed or the process ends (by any way). Refuses a folder another
    process holds, naming it, instead of two runs writing one folder's files in turn."""
    import fcntl

    path = folder / LOCK_FILE
    try:
        handle = open(path, "a+")
    except OSError as error:
        raise BadInput(f"{option} {folder}: cannot write there ({error.strerror or error}); "
                       f"allowed: a folder you can create and write") from None
    try:
        fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        handle.seek(0)
        holder = handle.read().strip() or "another process"
        handle.close()
        raise BadInput(f"{option} {folder} is in use by another cosim run ({holder}); wait for it "
                       f"to finish or choose another folder") from None
    handle.seek(0)
    handle.truncate()
    handle.write(f"process {os.getpid()}\n")
    handle.flush()
    return handle


def writable_outputs(folder: Path, option: str = "--out") -> None:
    """Refuse, before any work, what is already in ``folder`` under the names of files a run
    writes there and would stop it at its end: a folder or an unwritable file named like a
    report, table, trajectory or figure (``metrics.json`` made a folder)."""
    try:
        entries = sorted(folder.iterdir())
    except OSError as error:
        raise BadInput(f"{option} {folder}: cannot read it ({error.strerror or error})") from None
    for entry in entries:
        if entry.suffix.lower() not in OUTPUT_SUFFIXES:
            continue
        if entry.is_dir():
            raise BadInput(f"{option} {folder}: {entry.name} is a folder where the run writes a "
                           f"file of that name; remove it or choose another folder")
        if not os.access(entry, os.W_OK):
            raise BadInput(f"{option} {folder}: {entry.name} exists and is not writable; the run "
                           f"writes a file of that name")
