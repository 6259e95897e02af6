"""Python half of the Python back end of servo-fmu's FMI layer.

This file is not imported as a module: ``fmi_export`` compiles its text into the FMU's shared
library (python_model.c), which runs it once per library load in the host's interpreter, in a
private namespace (nothing is added to ``sys.modules``). The C half calls the functions below and
the slave's own methods; everything that can raise runs in Python so that errors become text for
the FMI logger instead of crashes.

The contract with the model is pythonfmu's: ``resources/slavemodule.txt`` names the model module,
whose ``Fmi2Slave`` subclass with the longest method resolution order is the model class,
instantiated with the keyword arguments ``instance_name``, ``resources``, ``visible`` and
``logger``. ``fmi_export.repair_fmu`` moves the FMU's modules (pythonfmu's included) into a package
named after the model and the hash of its code, so any number of FMUs and builds share a process
without sharing code; the package is imported from its file, never through ``sys.path``.

Saved states are data: the model's declared variables and internal state as little-endian
numbers (the model's ``state_payload``), never pickle.
"""
import importlib
import importlib.util
import inspect
import re
import sys
import traceback


class HostRequirementError(Exception):
    """The host process cannot run this FMU; the message says what it lacks."""


class StateError(Exception):
    """A saved state that this model cannot take; the message says why."""


def check_host(required_modules):
    """Raise HostRequirementError naming every required package the host's Python cannot import."""
    missing = []
    for name in required_modules:
        try:
            importlib.import_module(name)
        except Exception as exc:  # a broken install raises more than ImportError
            missing.append(f"{name} ({type(exc).__name__}: {exc})")
    if missing:
        raise HostRequirementError(
            f"the host's Python {sys.version.split()[0]} ({sys.executable or 'embedded'}) cannot import "
            + "; ".join(missing)
            + f". This FMU needs {', '.join(required_modules)} installed for that interpreter "
            "(see the README, 'What a host needs')")


def slave_class(module):
    """The Fmi2Slave subclass of ``module`` with the longest MRO; it must be unique."""
    candidates = {}
    for value in vars(module).values():
        if (inspect.isclass(value)
                and any(base.__name__ == "Fmi2Slave" for base in value.__mro__[1:])
                and not inspect.isabstract(value)):
            candidates[value] = len(value.__mro__)
    if not candidates:
        raise HostRequirementError(f"module {module.__name__!r} defines no Fmi2Slave subclass")
    longest = max(candidates.values())
    classes = [cls for cls, depth in candidates.items() if depth == longest]
    if len(classes) > 1:
        names = ", ".join(sorted(cls.__qualname__ for cls in classes))
        raise HostRequirementError(f"module {module.__name__!r} has several model classes: {names}")
    return classes[0]


def _import_model(resources):
    """The model module named in slavemodule.txt ("<package>.<module>"), its package loaded from
    resources/<package>/ once per process."""
    with open(f"{resources}/slavemodule.txt", encoding="utf-8") as f:
        dotted = f.readline().strip()
    if not re.fullmatch(r"[A-Za-z_]\w*\.[A-Za-z_]\w*", dotted):
        raise HostRequirementError(
            f"{resources}/slavemodule.txt names {dotted!r}, not <package>.<module>: the FMU was not built "
            "by servo-fmu's fmi_export")
    package = dotted.split(".")[0]
    if package not in sys.modules:
        folder = f"{resources}/{package}"
        spec = importlib.util.spec_from_file_location(package, f"{folder}/__init__.py",
                                                      submodule_search_locations=[folder])
        if spec is None:
            raise HostRequirementError(f"the FMU's code package {folder} cannot be loaded")
        module = importlib.util.module_from_spec(spec)
        sys.modules[package] = module
        try:
            spec.loader.exec_module(module)
        except BaseException:
            del sys.modules[package]
            raise
    return importlib.import_module(dotted)


def load_slave(resources, instance_name, required_modules):
    """Check the host, import the model module and return a new slave instance.

    ``required_modules`` is the comma-separated package list the library was built with.
    """
    check_host([name for name in required_modules.split(",") if name])
    cls = slave_class(_import_model(resources))
    return cls(instance_name=instance_name, resources=resources, visible=False, logger=None)


def real_accessors(slave):
    """The getters and setters of the slave's Real variables as two lists indexed by value
    reference (None where a reference is not a Real or cannot be set), or None.

    The C half calls these directly instead of the slave's get_real and set_real, which build a
    list per call. They do exactly what pythonfmu's own get_real and set_real do for each reference
    (``float(var.getter())``, ``var.setter(value)``), so the lists are offered only while the model
    class keeps those two methods as pythonfmu wrote them; a model that overrides either is called
    through its method.
    """
    base = next(cls for cls in type(slave).__mro__ if cls.__name__ == "Fmi2Slave")
    real = importlib.import_module(base.__module__.rsplit(".", 1)[0] + ".variables").Real
    model = type(slave)
    if model.get_real is not base.get_real or model.set_real is not base.set_real:
        return None
    reals = {vr: var for vr, var in slave.vars.items() if isinstance(var, real)}
    size = max(reals, default=-1) + 1
    getters, setters = [None] * size, [None] * size
    for vr, var in reals.items():
        getters[vr] = var.getter
        setters[vr] = var.setter
    return getters, setters


def take_log(slave):
    """Empty the slave's log queue and return its messages as (status, category, text) tuples."""
    queue = slave.log_queue
    messages = [(int(m.status), str(m.category or ""), str(m.msg)) for m in queue]
    del queue[:]
    return messages


def describe(exc):
    """Text for the FMI logger: the message alone for host and state problems (the model's own
    StateError among them), else the traceback."""
    if isinstance(exc, (HostRequirementError, StateError)) or type(exc).__name__ == "StateError":
        return str(exc)
    return "".join(traceback.format_exception(exc)).rstrip()


def flush_standard_streams():
    """Flush sys.stdout and sys.stderr; a non-Python host never finalises Python, which would."""
    for stream in (sys.stdout, sys.stderr):
        if stream is not None:
            stream.flush()


# --- saved states ------------------------------------------------------------------------------
# The model writes and reads its own payload from its declared variables and internal state
# (fmu_glue.ServoSlave.state_payload and restore_payload): numbers only, each checked on reading.

def save_state(slave):
    """The slave's saved-state payload (bytes)."""
    if not callable(getattr(slave, "state_payload", None)):
        raise StateError(f"model {type(slave).__qualname__} declares no saved state (it is not a servo-fmu "
                         "ServoSlave)")
    return slave.state_payload()


def load_state(slave, data, time):
    """Restore a payload of ``save_state`` of this model at ``time`` (s); the model refuses (and
    stays as it was) what it would not have written."""
    if not callable(getattr(slave, "restore_payload", None)):
        raise StateError(f"model {type(slave).__qualname__} declares no saved state (it is not a servo-fmu "
                         "ServoSlave)")
    slave.restore_payload(bytes(data), time)
