"""Python half of servo-fmu's FMI 2.0 export layer.

This file is not imported as a module: ``fmi_export`` compiles its text into
the FMU's shared library, which runs it once per library load in the host's
interpreter, in a private namespace (nothing is added to ``sys.modules``). The
C half (``fmi2_python.c``) calls the functions below and the slave's own
methods; everything that can raise runs in Python so that errors become text
for the FMI logger instead of crashes.

The contract with the model is pythonfmu's: ``resources/slavemodule.txt``
names the model module, whose ``Fmi2Slave`` subclass with the longest method
resolution order is the model class (the same rule pythonfmu's builder uses to
write the modelDescription), instantiated with the keyword arguments
``instance_name``, ``resources``, ``visible`` and ``logger``.
"""
import importlib
import inspect
import sys
import traceback
import urllib.parse
import urllib.request


class HostRequirementError(Exception):
    """The host process cannot run this FMU; the message says what it lacks."""


def resources_directory(resource_location):
    """Local path of the FMU's resources folder from fmuResourceLocation (a file URI)."""
    if not resource_location:
        raise HostRequirementError("fmuResourceLocation is empty; the FMU needs its resources folder")
    parsed = urllib.parse.urlparse(resource_location)
    if parsed.scheme == "" and resource_location.startswith("/"):
        return resource_location.rstrip("/") or "/"  # a plain path, as some older hosts pass
    if parsed.scheme != "file":
        raise HostRequirementError(
            f"fmuResourceLocation {resource_location!r} is not a file URI; "
            "this FMU loads its model from the unpacked resources folder")
    if parsed.netloc not in ("", "localhost"):
        raise HostRequirementError(
            f"fmuResourceLocation {resource_location!r} names host {parsed.netloc!r}; "
            "only local resources can be loaded")
    return urllib.request.url2pathname(parsed.path).rstrip("/") or "/"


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


def load_slave(resource_location, instance_name, visible, logger_address, required_modules):
    """Check the host, import the model module and return a new slave instance.

    ``required_modules`` is the comma-separated package list the library was built with.
    """
    check_host([name for name in required_modules.split(",") if name])
    resources = resources_directory(resource_location)
    if resources not in sys.path:
        sys.path.insert(0, resources)
    with open(f"{resources}/slavemodule.txt", encoding="utf-8") as f:
        module_name = f.readline().strip()
    cls = slave_class(importlib.import_module(module_name))
    return cls(instance_name=instance_name, resources=resources, visible=bool(visible),
               logger=logger_address)


def real_accessors(slave):
    """The getters and setters of the slave's Real variables as two lists indexed by value
    reference (None where a reference is not a Real or cannot be set), or None.

    fmi2GetReal and fmi2SetReal call these directly instead of the slave's get_real and set_real,
    which build a list per call. They do exactly what pythonfmu's own get_real and set_real do
    for each reference (``float(var.getter())``, ``var.setter(value)``), so the lists are offered
    only while the model class keeps those two methods as pythonfmu wrote them; a model that
    overrides either is called through its method.
    """
    from pythonfmu import Fmi2Slave
    from pythonfmu.variables import Real

    model = type(slave)
    if model.get_real is not Fmi2Slave.get_real or model.set_real is not Fmi2Slave.set_real:
        return None
    reals = {vr: var for vr, var in slave.vars.items() if isinstance(var, Real)}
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
    """Text for the FMI logger: the message alone for host problems, else the traceback."""
    if isinstance(exc, HostRequirementError):
        return str(exc)
    return "".join(traceback.format_exception(exc)).rstrip()


def flush_standard_streams():
    """Flush sys.stdout and sys.stderr; a non-Python host never finalises Python, which would."""
    for stream in (sys.stdout, sys.stderr):
        if stream is not None:
            stream.flush()
