"""Every experiment's system exports to SSP and loads back into the master with identical results."""
from __future__ import annotations

import shutil
import zipfile
from dataclasses import asdict, replace

import numpy as np
import pytest
from fmpy.ssp.ssd import read_ssd
from lxml import etree

from cosim.design import pid
from cosim.design.ccc import GAIN_SETS
from cosim.loops import fmu, two_mass_loop
from cosim.loops_contour import ccc_loop, uncoupled_loop
from cosim.loops_pid import pid_gains, shaped_pid_loop
from cosim.master import simulate
from cosim.ssp import NS, SSPError, export_ssp, load_ssp
from cosim.system import Component, System, WiringError

RUN_S = 1.5

SYSTEMS = {
    "rc": lambda: two_mass_loop("rc"),
    "lq": lambda: two_mass_loop("lq", plant={"m1": 2.4}),
    "pd": lambda: two_mass_loop("pd"),
    "uncoupled": lambda: uncoupled_loop(asdict(GAIN_SETS["uncoupled"]), path="polygon"),
    "ccc": lambda: ccc_loop(asdict(GAIN_SETS["paper_optimal"]), path="corner"),
    "pid": lambda: shaped_pid_loop(pid_gains(pid.benchmark_design(), tau=1.0)),
}


def assert_same_run(system: System, loaded: System, stop_time: float = RUN_S) -> None:
    original, again = simulate(system, stop_time), simulate(loaded, stop_time)
    assert again.names == original.names
    assert np.array_equal(again.time, original.time)
    assert np.array_equal(again.values, original.values)  # bit for bit, not approximately


def ssd_root(path):
    with zipfile.ZipFile(path) as archive:
        return etree.fromstring(archive.read("SystemStructure.ssd"))


def rewritten(path, target, drop=(), ssd=lambda text: text):
    """A copy of the archive at ``path`` without the members ``drop`` and with the ssd edited."""
    with zipfile.ZipFile(path) as source, zipfile.ZipFile(target, "w") as copy:
        for member in source.namelist():
            if member == "SystemStructure.ssd":
                copy.writestr(member, ssd(source.read(member).decode()))
            elif member not in drop:
                copy.writestr(member, source.read(member))
    return target


@pytest.fixture(scope="module")
def rc_archive(fmu_dir, tmp_path_factory):
    return export_ssp(two_mass_loop("rc"), tmp_path_factory.mktemp("ssp") / "rc.ssp")


@pytest.mark.parametrize("name", SYSTEMS)
def test_every_experiment_system_round_trips_with_identical_results(name, fmu_dir, tmp_path):
    system = SYSTEMS[name]()
    path = export_ssp(system, tmp_path / f"{name}.ssp")
    loaded = load_ssp(path, cache_dir=tmp_path / "cache")

    assert list(loaded.components) == list(system.components)
    for component, original in system.components.items():
        assert loaded.components[component].parameters == original.parameters
        assert loaded.components[component].rate == original.rate
        assert loaded.components[component].fmu.read_bytes() == original.fmu.read_bytes()
    assert list(loaded.connections) == list(system.connections)
    assert loaded.step == system.step
    # each FMU file once: the contour loops' two ServoAxis instances share one resource
    with zipfile.ZipFile(path) as archive:
        assert sorted(archive.namelist()) == sorted(
            {"SystemStructure.ssd", *(f"resources/{c.fmu.name}" for c in system.components.values())})
    assert_same_run(system, loaded)


def test_the_ssd_is_valid_ssp_with_typed_parameters_units_and_the_step(fmu_dir, tmp_path):
    path = export_ssp(two_mass_loop("pd"), tmp_path / "pd.ssp", name="paper000_pd")
    again = export_ssp(two_mass_loop("pd"), tmp_path / "again.ssp", name="paper000_pd")
    assert again.read_bytes() == path.read_bytes()  # reproducible: no time stamps
    ssd = read_ssd(str(path), validate=True)  # fmpy's reader against the SSP 1.0 schema
    assert ssd.name == "paper000_pd"
    assert [(c.name, c.source) for c in ssd.system.elements] == [
        ("ref", "resources/PeriodicReference.fmu"), ("ctrl", "resources/RepetitiveController.fmu"),
        ("plant", "resources/TwoMassPlant.fmu")]
    (binding,) = ssd.system.elements[1].parameterBindings
    (parameter,) = binding.parameterValues[0].parameters
    assert (parameter.name, parameter.type, parameter.value) == ("repetitive", "Boolean", "false")

    root = ssd_root(path)
    volt = root.find("ssd:Units/ssc:Unit[@name='V']/ssc:BaseUnit", NS)
    assert dict(volt.attrib) == {"kg": "1", "m": "2", "s": "-3", "A": "-1"}
    step = root.find("ssd:DefaultExperiment/ssd:Annotations/ssc:Annotation/*", NS)
    assert step.get("stepSize") == "0.001"
    units = {c.get("name"): c.find("ssc:Real", NS).get("unit")
             for c in root.iterfind(".//ssd:Component[@name='plant']/ssd:Connectors/ssd:Connector", NS)}
    assert units == {"u": "V", "x1": "m", "v1": "m/s", "x2": "m", "v2": "m/s", "u_applied": "V"}


def test_integer_parameters_mm_units_and_unit_mismatches_are_written_as_such(fmu_dir, tmp_path):
    path = export_ssp(ccc_loop({}, path="polygon", reference={"sides": 512}), tmp_path / "ccc.ssp")
    root = ssd_root(path)
    ref = {p.get("name"): p[0] for p in root.iterfind(".//ssd:Component[@name='ref']//ssv:Parameter", NS)}
    assert {name: (etree.QName(e).localname, e.get("value")) for name, e in ref.items()} == {
        "path": ("Integer", "1"), "sides": ("Integer", "512")}
    mm = root.find("ssd:Units/ssc:Unit[@name='mm']/ssc:BaseUnit", NS)
    assert (mm.get("m"), mm.get("factor")) == ("1", "0.001")
    # mm into mm: a plain connection. Paper 001's loop feeds a force (N) into the PID's uff (V):
    # the file says the master passes it through unconverted.
    assert all(c.get("suppressUnitConversion") is None for c in root.iterfind(".//ssd:Connection", NS))
    pid_path = export_ssp(SYSTEMS["pid"](), tmp_path / "pid.ssp")
    flagged = {(c.get("startElement") + "." + c.get("startConnector"))
               for c in ssd_root(pid_path).iterfind(".//ssd:Connection[@suppressUnitConversion='true']", NS)}
    assert "ref.F_ref" in flagged and "ctrl.u" not in flagged


def test_a_step_and_a_component_rate_other_than_the_default_survive(fmu_dir, tmp_path):
    system = two_mass_loop("rc")
    system = replace(system.replace("ctrl", replace(system.components["ctrl"], rate=2)), step=5e-4)
    loaded = load_ssp(export_ssp(system, tmp_path / "multirate.ssp"), cache_dir=tmp_path / "cache")
    assert loaded.step == 5e-4 and loaded.components["ctrl"].rate == 2
    assert loaded.components["plant"].rate == 1
    assert_same_run(system, loaded, stop_time=0.5)


def test_two_different_fmus_of_the_same_file_name_are_both_stored(fmu_dir, tmp_path):
    other = tmp_path / "other" / "ServoAxis.fmu"
    other.parent.mkdir()
    shutil.copy(fmu("PeriodicReference"), other)
    system = System({"axis": Component(fmu("ServoAxis")), "ref": Component(other, {"L": 0.5})}, [])
    path = export_ssp(system, tmp_path / "clash.ssp")
    loaded = load_ssp(path, cache_dir=tmp_path / "cache")
    assert loaded.components["ref"].fmu.name == "ServoAxis_2.fmu"
    assert_same_run(system, loaded, stop_time=0.2)


def test_fmpys_own_ssp_simulator_runs_an_exported_archive(rc_archive):
    from fmpy.ssp.simulation import simulate_ssp

    result = simulate_ssp(str(rc_archive), stop_time=0.1, step_size=1e-3)
    assert np.all(np.isfinite(result["plant.x1"])) and np.any(result["ref.r"] != 0)


def test_a_missing_fmu_is_named(rc_archive, tmp_path):
    broken = rewritten(rc_archive, tmp_path / "broken.ssp", drop={"resources/TwoMassPlant.fmu"})
    with pytest.raises(SSPError, match=r"component 'plant' has source 'resources/TwoMassPlant.fmu', "
                                       r"which is not in the archive; its FMUs: .*RepetitiveController"):
        load_ssp(broken, cache_dir=tmp_path / "cache")


def test_a_connection_to_an_unknown_component_is_named(rc_archive, tmp_path):
    broken = rewritten(rc_archive, tmp_path / "broken.ssp",
                       ssd=lambda text: text.replace('endElement="plant"', 'endElement="motor"'))
    with pytest.raises(SSPError, match=r"broken.ssp: connection end 'motor.u': no component 'motor'"):
        load_ssp(broken, cache_dir=tmp_path / "cache")


def test_an_invalid_ssd_and_a_non_archive_are_refused(rc_archive, tmp_path):
    broken = rewritten(rc_archive, tmp_path / "broken.ssp",
                       ssd=lambda text: text.replace('kind="input"', 'kind="sideways"', 1))
    with pytest.raises(SSPError, match=r"(?s)Failed to validate SystemStructure.ssd.*sideways"):
        load_ssp(broken, cache_dir=tmp_path / "cache")
    not_zip = tmp_path / "plain.ssp"
    not_zip.write_text("<ssd/>")
    with pytest.raises(SSPError, match="is not an SSP archive"):
        load_ssp(not_zip)
    empty = tmp_path / "empty.ssp"
    with zipfile.ZipFile(empty, "w") as archive:
        archive.writestr("resources/readme.txt", "")
    with pytest.raises(SSPError, match="has no SystemStructure.ssd"):
        load_ssp(empty)


def test_a_system_the_master_would_refuse_is_not_exported(fmu_dir, tmp_path):
    system = two_mass_loop("rc")
    with pytest.raises(WiringError, match="no component 'motor'"):
        export_ssp(replace(system, connections=[*system.connections, ("ctrl.u", "motor.u")]),
                   tmp_path / "bad.ssp")
    with pytest.raises(WiringError, match="ctrl: no parameter 'gain'"):
        export_ssp(system.replace("ctrl", system.components["ctrl"].with_parameters(gain=2.0)),
                   tmp_path / "bad.ssp")
    with pytest.raises(WiringError, match=r"ctrl.N = 2000.5: the FMU declares it Integer"):
        export_ssp(system.replace("ctrl", system.components["ctrl"].with_parameters(N=2000.5)),
                   tmp_path / "bad.ssp")
    assert not (tmp_path / "bad.ssp").exists()


def test_an_archive_without_a_stated_step_needs_one(rc_archive, tmp_path):
    def without_step(text):
        start = text.index("<ssd:DefaultExperiment>")
        end = text.index("</ssd:DefaultExperiment>") + len("</ssd:DefaultExperiment>")
        return text[:start] + text[end:]

    bare = rewritten(rc_archive, tmp_path / "bare.ssp", ssd=without_step)
    with pytest.raises(SSPError, match="states no communication step.*pass step="):
        load_ssp(bare, cache_dir=tmp_path / "cache")
    assert load_ssp(bare, step=2e-3, cache_dir=tmp_path / "cache").step == 2e-3
