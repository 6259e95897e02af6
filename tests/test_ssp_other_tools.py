"""Every loop of ``cosim list``, exported as SSP, read by another SSP library (pyssp-standard).

What another tool needs to run the experiment an archive came from, checked as pyssp-standard
reads it: the DefaultExperiment's startTime and stopTime (the experiment's own duration); one
ParameterSet bound on the System with hierarchical names holding every parameter the system
sets, and the same set on each component it sets; every connection's units equal, or the
conversion stated explicitly (suppressUnitConversion with a LinearTransformation: for units of
one dimension, their conversion factor by the archive's Unit definitions).
"""
from __future__ import annotations

import zipfile

import pytest
from lxml import etree

from cosim.cli import loop_systems
from cosim.loops import TWO_MASS_CONTROLLERS
from cosim.master import on_grid
from cosim.ssp import NS, export_ssp, si_base_unit

pyssp = pytest.importorskip("pyssp_standard.ssp", reason="pip install pyssp-standard")


def experiment_stop_time(loop: str) -> float:
    """How long the experiments run ``loop`` (s), on the 1 ms grid: what ``cosim export-ssp``
    writes once cli.py passes it (see the ssp branch's report)."""
    from cosim.experiments import ccc, pid, rc
    from cosim.loops.contour import path_duration
    from cosim.loops.shaped_pid import move_time

    if loop in TWO_MASS_CONTROLLERS:
        return rc.PERIODS * rc.PERIOD_S
    if loop == "pid":
        return on_grid(move_time() + pid.WINDOW_S)
    path = loop.partition("-")[2]
    return on_grid(path_duration(path) + (ccc.CORNER_SETTLE_S if path == "corner" else 0.0))


@pytest.fixture(scope="module")
def archives(fmu_dir, tmp_path_factory) -> dict[str, tuple]:
    """Loop name -> (archive path, its System, the stop time written, the SSD as pyssp reads it)."""
    folder = tmp_path_factory.mktemp("loops")
    made = {}
    for name, build in loop_systems().items():
        system, stop = build(), experiment_stop_time(name)
        path = export_ssp(system, folder / f"{name}.ssp", name=name.replace("-", "_"), stop_time=stop)
        made[name] = (path, system, stop, read_with_pyssp(path))
    return made


def read_with_pyssp(path):
    with pyssp.SSP(path, mode="r") as archive:
        ssd = archive.system_structure
        ssd.__check_compliance__()  # pyssp-standard's own schema check (xmlschema, SSP 1.0)
        return ssd


def base_dimensions(unit: str, units) -> dict[str, int]:
    """The SI exponents of ``unit`` as the archive's Units define it (pyssp's reading)."""
    definition = units.units[unit].base_unit.to_dict()
    return {k: int(v) for k, v in definition.items() if k not in ("factor", "offset") and int(v)}


def base_factor(unit: str, units) -> float:
    """The factor to SI of ``unit`` as the archive's Units define it (pyssp's reading)."""
    return float(units.units[unit].base_unit.to_dict().get("factor", 1.0))


def test_every_loop_states_its_experiment_for_another_tool(archives):
    assert set(archives) == set(loop_systems())
    for name, (path, system, stop, ssd) in archives.items():
        experiment = ssd.default_experiment
        assert (experiment.start_time, experiment.stop_time) == (0.0, stop), name
    assert archives["rc"][2] == 20.0 and archives["ccc-circle"][2] == 6.283  # not a tool's 1 s


def test_every_loop_has_one_parameter_set_on_the_system_with_every_parameter(archives):
    """... and the same set, named as the system's, on each component it sets, with the FMU's
    own names: libcosim and Ecos apply only a component's sets."""
    for name, (path, system, _, ssd) in archives.items():
        expected = {f"{component}.{parameter}": value for component, c in system.components.items()
                    for parameter, value in c.parameters.items()}
        if not expected:  # the loop runs on the FMUs' start values: nothing to bind
            assert ssd.system.parameter_bindings == [], name
            assert all(element.parameter_bindings is None for element in ssd.system.elements), name
            continue
        (binding,) = ssd.system.parameter_bindings
        written = {p["name"]: p["type_value"].parameter for p in binding.ssv.parameters}
        on_components = {}
        for element in ssd.system.elements:
            for own in element.parameter_bindings or []:
                assert own.ssv.name == binding.ssv.name, (name, element.name)
                on_components.update({f"{element.name}.{p['name']}": p["type_value"].parameter
                                      for p in own.ssv.parameters})
        assert on_components == written, name
        assert set(expected) <= set(written), f"{name}: missing {set(expected) - set(written)}"
        for parameter, value in expected.items():
            text = written[parameter]["value"]
            if isinstance(value, bool):
                assert text == str(value).lower(), (name, parameter)
            elif name == "pid" and parameter in ("ctrl.Kp", "ctrl.Ki", "ctrl.Kd"):
                # paper 001 uses the PID in m and N/m: written in the V/mm it declares
                assert float(text) == pytest.approx(value / 1000, rel=1e-15), parameter
            else:
                assert float(text) == value, (name, parameter)


def test_every_connection_carries_its_units_right(archives):
    for name, (path, system, _, ssd) in archives.items():
        assert ssd.check_connections() == [], name  # pyssp's own semantic check of the wiring
        unit_of = {(element.name, connector.name): getattr(connector.type_, "unit", None)
                   for element in ssd.system.elements for connector in element.connectors}
        with zipfile.ZipFile(path) as archive:
            raw = etree.fromstring(archive.read("SystemStructure.ssd"))
        explicit = {(c.get("startElement"), c.get("startConnector"), c.get("endElement"), c.get("endConnector")):
                    (c.get("suppressUnitConversion") == "true", c.find("ssc:LinearTransformation", NS))
                    for c in raw.iterfind(".//ssd:Connection", NS)}
        for connection in ssd.system.connections:
            start = (connection.start_element, connection.start_connector)
            end = (connection.end_element, connection.end_connector)
            suppressed, linear = explicit[(*start, *end)]
            what = f"{name}: {'.'.join(start)} [{unit_of[start]}] -> {'.'.join(end)} [{unit_of[end]}]"
            if suppressed:
                assert linear is not None, f"{what}: conversion suppressed without a transformation"
                if unit_of[start] != unit_of[end] and (base_dimensions(unit_of[start], ssd.units) ==
                                                       base_dimensions(unit_of[end], ssd.units)):
                    # spelt out for tools that convert no units (libcosim, Ecos)
                    factor = base_factor(unit_of[start], ssd.units) / base_factor(unit_of[end], ssd.units)
                    assert float(linear.get("factor")) == pytest.approx(factor, rel=1e-15), what
            else:
                assert unit_of[start] == unit_of[end], f"{what}: a conversion left to the tool"


def test_paper_001s_loop_is_right_in_the_units_it_declares(archives):
    """The archive of the pid loop, as a unit-aware tool runs it: metres into mm are converted
    (x1000) and the gains are per mm, so the PID's output in V is the one the master computed."""
    path, system, _, ssd = archives["pid"]
    (binding,) = ssd.system.parameter_bindings
    written = {p["name"]: p["type_value"].parameter for p in binding.ssv.parameters}
    kp = float(written["ctrl.Kp"]["value"])
    assert written["ctrl.Kp"]["unit"] == "V/mm"
    metres, volts_per_metre = 0.002, system.components["ctrl"].parameters["Kp"]
    millimetres = metres * si_base_unit("m")[0] / si_base_unit("mm")[0]
    assert kp * millimetres == pytest.approx(volts_per_metre * metres, rel=1e-12)
