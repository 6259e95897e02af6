"""Fault campaign: hypothesis throws hostile SSP archives and master arguments at the package.

Every probe runs in a worker subprocess (``Worker``), so a crash shows as a failure naming the
probe and a hang as a timeout. Each probe must end in one of two ways: the package refuses it
with its own exception type (SSPError, WiringError, SimulationError) and a message naming the
offending thing, or it runs and every recorded value is finite. A traceback of anything else
(BadZipFile, KeyError, ValueError, OverflowError, ...) fails the probe.

The bounded profile (derandomised, 60 probes, about 6 s) runs in the default test
command; ``FAULT_CAMPAIGN=full python -m pytest -m slow tests/test_fault_campaign_ssp_master.py``
runs the long one (random, 400 probes per property).
"""
from __future__ import annotations

import io
import json
import os
import selectors
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest
from hypothesis import HealthCheck, event, given, settings, strategies as st
from lxml import etree

from cosim.loops import two_mass_loop
from cosim.ssp import export_ssp

FULL = os.environ.get("FAULT_CAMPAIGN") == "full"
BOUNDED = settings(max_examples=20, derandomize=True, deadline=None, database=None,
                   suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
LONG = settings(max_examples=400, deadline=None, database=None,
                suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
PROBE_TIMEOUT_S = 30.0  # the first probe of a worker includes its start-up (about 2 s)

WORKER = r"""
import json, math, sys, traceback
import numpy as np
from cosim.master import SimulationError, simulate
from cosim.ssp import SSPError, load_ssp
from cosim.system import Component, LinearTransformation, System, WiringError

OURS = (SSPError, WiringError, SimulationError)


def run(job):
    if job["kind"] == "ssp":
        system = load_ssp(job["archive"], cache_dir=job["cache"])
        # ten steps of the archive's own start and step: its stop time is checked by load_ssp
        return system, simulate(system, stop_time=system.start_time + 10 * system.step)
    fmus = job["fmus"]
    system = System({"ref": Component(fmus + "/PeriodicReference.fmu"),
                     "ctrl": Component(fmus + "/LQController.fmu", {"Nbar": 2.0})},
                    [tuple(c) for c in job["connections"]], step=job["step"],
                    transformations={port: LinearTransformation(*t) for port, t in job["transformations"].items()})
    return system, simulate(system, job["stop"], job["start"], output_interval=job["interval"],
                            algorithm=job["algorithm"])


for line in sys.stdin:
    job = json.loads(line)
    try:
        system, result = run(job)
        outcome = {"outcome": "ran", "finite": bool(np.all(np.isfinite(result.values))),
                   "rows": len(result.time), "last": float(result.time[-1]), "steps": result.timing["steps"],
                   "step": system.step}
    except OURS as error:
        outcome = {"outcome": "refused", "type": type(error).__name__, "message": str(error)}
    except BaseException as error:
        outcome = {"outcome": "foreign", "type": f"{type(error).__module__}.{type(error).__name__}",
                   "message": traceback.format_exc()}
    print(json.dumps(outcome), flush=True)
"""


class Worker:
    """One subprocess running probes one after another; restarted after a crash or a hang."""

    def __init__(self, log: Path):
        self.log, self.process = log, None

    def _start(self):
        self.process = subprocess.Popen([sys.executable, "-c", WORKER], stdin=subprocess.PIPE,
                                        stdout=subprocess.PIPE, stderr=open(self.log, "ab"),
                                        text=True, env=dict(os.environ))

    def probe(self, job: dict) -> dict:
        if self.process is None or self.process.poll() is not None:
            self._start()
        self.process.stdin.write(json.dumps(job) + "\n")
        self.process.stdin.flush()
        selector = selectors.DefaultSelector()
        selector.register(self.process.stdout, selectors.EVENT_READ)
        ready = selector.select(PROBE_TIMEOUT_S)
        selector.close()
        if not ready:
            self.process.kill()
            self.process.wait()
            self.process = None
            raise AssertionError(f"probe hung (no answer in {PROBE_TIMEOUT_S} s): {job}")
        line = self.process.stdout.readline()
        if not line:
            code = self.process.wait()
            tail = self.log.read_text(errors="replace")[-2000:]
            self.process = None
            raise AssertionError(f"probe crashed the process (exit status {code}): {job}\n{tail}")
        return json.loads(line)

    def stop(self):
        """End the worker: by closing its input (it exits and removes what it unpacked), or by
        killing it when it hangs."""
        if self.process is not None:
            self.process.stdin.close()
            try:
                self.process.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait()
            self.process = None


@pytest.fixture(scope="module")
def worker(tmp_path_factory):
    running = Worker(tmp_path_factory.mktemp("worker") / "stderr.log")
    yield running
    running.stop()


def assert_refused_or_finite(outcome: dict, names_one_of: list[str]) -> None:
    """The probe was refused by the package, naming one of ``names_one_of``, or ran finitely."""
    event(f"{outcome['outcome']} {outcome.get('type', '')}")  # --hypothesis-show-statistics
    assert outcome["outcome"] != "foreign", f"{outcome['type']} escaped:\n{outcome['message']}"
    if outcome["outcome"] == "refused":
        assert any(name in outcome["message"] for name in names_one_of), (
            f"the message names none of {names_one_of}: {outcome['message']}")
    else:
        assert outcome["finite"], f"the run returned non-finite values: {outcome}"


# SSP archives: a valid one, mutated in its ssd, its member names and its members


@pytest.fixture(scope="module")
def valid_members(fmu_dir, tmp_path_factory) -> dict[str, bytes]:
    path = export_ssp(two_mass_loop("pd"), tmp_path_factory.mktemp("valid") / "pd.ssp", stop_time=1.0)
    with zipfile.ZipFile(path) as archive:
        return {name: archive.read(name) for name in archive.namelist()}


def write_archive(path: Path, members: list[tuple[str, bytes]]) -> Path:
    with zipfile.ZipFile(path, "w") as archive:
        for name, data in members:
            # deflate only what is small: keeps the probes fast and the bombs small
            method = zipfile.ZIP_DEFLATED if len(data) < 2**16 or not any(data[:4096]) else zipfile.ZIP_STORED
            info = zipfile.ZipInfo(name, date_time=(1980, 1, 1, 0, 0, 0))
            archive.writestr(info, data, compress_type=method)
    return path


def zeros_fmu(size: int) -> bytes:
    """An FMU-looking ZIP whose modelDescription.xml inflates to ``size`` bytes of zeros."""
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w", zipfile.ZIP_DEFLATED) as archive:
        archive.writestr("modelDescription.xml", bytes(size))
    return buffer.getvalue()


HOSTILE_TEXT = ["", "abc", "NaN", "INF", "-INF", "-1", "0", "-0", "1e308", "1e-320", "2.5",
                "99999999999999999999", "../../x.fmu", "/etc/passwd", "resources/../../x.fmu",
                "C:\\x.fmu", "file:///tmp/x.fmu", "ref", "ctrl", "plant", "a.b", "true", "2",
                "resources/PeriodicReference.fmu", "x1", "u", "ünï", "V", "mm", "m"]
xml_text = st.one_of(st.sampled_from(HOSTILE_TEXT),
                     st.text(st.characters(blacklist_categories=("Cs", "Cc")), max_size=12),
                     st.floats(allow_nan=True, allow_infinity=True).map(repr))


@st.composite
def mutated_ssd(draw, ssd: bytes) -> tuple[bytes, str]:
    """The ssd with one to three mutations: an attribute's value replaced or removed, an element
    removed or doubled. Returns the text and the value or tag that was changed."""
    root = etree.fromstring(ssd)
    changed = []
    for _ in range(draw(st.integers(1, 3))):
        elements = list(root.iter())
        element = elements[draw(st.integers(0, len(elements) - 1))]
        action = draw(st.sampled_from(["set", "set", "set", "drop-attribute", "remove", "double"]))
        attributes = sorted(element.attrib)
        if action in ("set", "drop-attribute") and attributes:
            attribute = draw(st.sampled_from(attributes))
            if action == "set":
                element.set(attribute, draw(xml_text))
                changed.append(element.get(attribute))
            else:
                del element.attrib[attribute]
            changed.append(attribute)
        elif action == "remove" and element.getparent() is not None:
            element.getparent().remove(element)
            changed.append(etree.QName(element).localname)
        elif action == "double" and element.getparent() is not None:
            element.addnext(etree.fromstring(etree.tostring(element)))
            changed.append(etree.QName(element).localname)
    return etree.tostring(root, xml_declaration=True, encoding="UTF-8"), changed


def check_mutated_ssd(worker, valid_members, tmp_path, data):
    ssd, changed = data.draw(mutated_ssd(valid_members["SystemStructure.ssd"]))
    members = [("SystemStructure.ssd", ssd), *((n, b) for n, b in valid_members.items() if n != "SystemStructure.ssd")]
    archive = write_archive(tmp_path / "mutated.ssp", members)
    outcome = worker.probe({"kind": "ssp", "archive": str(archive), "cache": str(tmp_path / "cache")})
    # an SSPError names the archive; a refusal at run time names the component or the argument
    assert_refused_or_finite(outcome, [str(archive), "ref", "ctrl", "plant", "stop_time", "step", *changed])


FMU_MEMBERS = ["valid", "valid", "truncated", "garbage", "empty", "bomb", "bomb-inside", "absent"]


@st.composite
def hostile_archive(draw, valid_members: dict[str, bytes]) -> tuple[list[tuple[str, bytes]], list[str]]:
    """Members of an archive: the ssd (or not), each referenced FMU valid, truncated, garbage,
    empty, a zip bomb, an FMU holding a bomb or absent, and extra members with hostile names."""
    members, names = [], []
    if draw(st.integers(0, 4)):  # one archive in five has no ssd
        members.append(("SystemStructure.ssd", valid_members["SystemStructure.ssd"]))
    for name, data in valid_members.items():
        if name == "SystemStructure.ssd":
            continue
        kind = draw(st.sampled_from(FMU_MEMBERS))
        names.append(name)
        if kind == "valid":
            members.append((name, data))
        elif kind == "truncated":
            members.append((name, data[: draw(st.integers(0, len(data) - 1))]))
        elif kind == "garbage":
            members.append((name, draw(st.binary(max_size=64))))
        elif kind == "empty":
            members.append((name, b""))
        elif kind == "bomb":
            members.append((name, bytes(20 * 2**20)))  # 20 MiB of zeros, 20 kB deflated
        elif kind == "bomb-inside":
            members.append((name, zeros_fmu(20 * 2**20)))
    for extra in draw(st.lists(st.sampled_from(["../evil.txt", "/abs.txt", "a\\b.txt", "ok/readme.txt",
                                                 "SystemStructure.ssd", "resources/"]), max_size=2)):
        members.append((extra, b"extra"))
        names.append(extra)
    return members, names


def check_hostile_archive(worker, valid_members, tmp_path, data):
    members, names = data.draw(hostile_archive(valid_members))
    archive = write_archive(tmp_path / "hostile.ssp", members)
    outcome = worker.probe({"kind": "ssp", "archive": str(archive), "cache": str(tmp_path / "cache")})
    assert_refused_or_finite(outcome, [str(archive), *names])
    if outcome["outcome"] == "refused" and outcome["type"] == "SSPError":
        assert outcome["message"].startswith(str(archive)), outcome["message"]


# Master arguments: step, stop and start time, output interval, connections, transformations

PORTS = ["ref.r", "ctrl.r", "ctrl.u", "ctrl.x1", "ctrl.e", "ref.L", "ref", "x.r", "ref.r.x", ""]
SPECIAL = [float("inf"), float("-inf"), float("nan"), 1e300, -1e300, 1e-300, 0.0, -1e-3]


@st.composite
def master_job(draw, fmus: str) -> tuple[dict, list[str]]:
    step = draw(st.one_of(st.just(1e-3), st.just(1e-3), st.sampled_from([2e-3, 3e-3, *SPECIAL]),
                          st.floats(1e-4, 1e-2)))
    start = draw(st.one_of(st.just(0.0), st.sampled_from([None, -0.5, 0.01, float("nan")])))
    whole = (start or 0.0) + draw(st.integers(1, 50)) * step
    stop = draw(st.one_of(st.just(whole), st.just(whole), st.floats(0.0, 0.05),
                          st.sampled_from([0.0105, 0.05, *SPECIAL])))
    valid = [["ref.r", "ctrl.r"]]
    connections = draw(st.one_of(st.just(valid), st.just(valid),
                                 st.lists(st.tuples(st.sampled_from(PORTS), st.sampled_from(PORTS)), max_size=3)))
    transformations = draw(st.one_of(st.just({}), st.dictionaries(
        st.sampled_from(["ctrl.r", "ctrl.x1"]),
        st.tuples(st.sampled_from([1.0, 1000.0, 1e308, float("nan"), float("inf")]), st.sampled_from([0.0, 1.0])),
        max_size=1)))
    job = {"kind": "master", "fmus": fmus, "step": step, "stop": stop, "start": start,
           "interval": draw(st.sampled_from([1, 1, 1, 2, 7, 0, -1])), "algorithm": draw(st.sampled_from(
               ["ordered", "ordered", "ordered", "jacobi", "gauss"])), "connections": connections,
           "transformations": transformations}
    named = ["step", "stop_time", "start_time", "output_interval", "algorithm", "transformation",
             "connection", "input", "ctrl", "ref"]
    return job, named


def check_master_arguments(worker, fmu_dir, data):
    job, named = data.draw(master_job(str(fmu_dir)))
    outcome = worker.probe(job)  # inf and nan travel as JSON's Infinity and NaN
    assert_refused_or_finite(outcome, named)
    if outcome["outcome"] == "ran":
        start = job["start"] or 0.0
        # never a step past the stop time, and exactly the whole number of steps asked for
        assert outcome["last"] <= job["stop"] + 1e-9 * outcome["step"]
        assert outcome["steps"] == round((job["stop"] - start) / job["step"])


# The bounded profile (default test command) and the long one (FAULT_CAMPAIGN=full)


@BOUNDED
@given(data=st.data())
def test_a_mutated_ssd_is_refused_by_name_or_runs_finitely(worker, valid_members, tmp_path, data):
    check_mutated_ssd(worker, valid_members, tmp_path, data)


@BOUNDED
@given(data=st.data())
def test_hostile_members_are_refused_by_name_or_run_finitely(worker, valid_members, tmp_path, data):
    check_hostile_archive(worker, valid_members, tmp_path, data)


@BOUNDED
@given(data=st.data())
def test_bad_master_arguments_are_refused_by_name_or_run_finitely(worker, fmu_dir, data):
    check_master_arguments(worker, fmu_dir, data)


@pytest.mark.slow
@pytest.mark.skipif(not FULL, reason="the long profile: FAULT_CAMPAIGN=full")
@LONG
@given(data=st.data())
def test_long_campaign_mutated_ssd(worker, valid_members, tmp_path, data):
    check_mutated_ssd(worker, valid_members, tmp_path, data)


@pytest.mark.slow
@pytest.mark.skipif(not FULL, reason="the long profile: FAULT_CAMPAIGN=full")
@LONG
@given(data=st.data())
def test_long_campaign_hostile_members(worker, valid_members, tmp_path, data):
    check_hostile_archive(worker, valid_members, tmp_path, data)


@pytest.mark.slow
@pytest.mark.skipif(not FULL, reason="the long profile: FAULT_CAMPAIGN=full")
@LONG
@given(data=st.data())
def test_long_campaign_master_arguments(worker, fmu_dir, data):
    check_master_arguments(worker, fmu_dir, data)
