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

Saved states are data: the slave's attributes flattened to numbers, strings, lists and numpy
arrays, written as JSON (see ``save_state``), never pickle.
"""
import base64
import importlib
import importlib.util
import inspect
import json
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
    """Text for the FMI logger: the message alone for host and state problems, else the traceback."""
    if isinstance(exc, (HostRequirementError, StateError)):
        return str(exc)
    return "".join(traceback.format_exception(exc)).rstrip()


def flush_standard_streams():
    """Flush sys.stdout and sys.stderr; a non-Python host never finalises Python, which would."""
    for stream in (sys.stdout, sys.stderr):
        if stream is not None:
            stream.flush()


# --- saved states ------------------------------------------------------------------------------
# A state is the slave's attributes, each at its path ("_law/delay_line"), (less the registered-variable objects and the log queue) as a
# tree: objects and dicts are inner nodes, everything else must be a leaf of plain data. Only
# leaves are written; loading fills them into the slave's own objects after re-deriving them from
# the saved parameters, so no object is ever created from the bytes.

# pythonfmu's registered-variable objects, log queue, build metadata and the instance's environment
_NOT_STATE = frozenset({"vars", "log_queue", "guid", "author", "license", "version", "copyright", "modelName",
                        "description", "default_experiment", "instance_name", "resources", "visible"})
_ARRAY_TYPES = {"float64": "<f8", "int64": "<i8", "int32": "<i4", "bool": "|b1"}
STATE_FORMAT = "servo-fmu python state 1"


def _state_names(obj):
    skip = _NOT_STATE | getattr(type(obj), "_NOT_STATE", frozenset())
    return [name for name in vars(obj) if name not in skip]


def _leaf(value, where):
    """``value`` as JSON-ready data, or StateError naming the attribute."""
    import numpy as np

    if value is None or isinstance(value, (bool, str)):
        return value
    if isinstance(value, (int, np.integer)) and not isinstance(value, bool):
        return {"int": int(value)}
    if isinstance(value, (float, np.floating)):
        return {"float": float(value).hex()}
    if isinstance(value, np.bool_):
        return bool(value)
    if isinstance(value, np.ndarray):
        dtype = _ARRAY_TYPES.get(value.dtype.name)
        if dtype is None:
            raise StateError(f"{where}: a {value.dtype} array cannot be saved")
        return {"array": dtype, "shape": list(value.shape),
                "data": base64.b64encode(np.ascontiguousarray(value, dtype=dtype).tobytes()).decode("ascii")}
    if isinstance(value, (list, tuple)):
        kind = "list" if isinstance(value, list) else "tuple"
        return {kind: [_leaf(item, f"{where}[{i}]") for i, item in enumerate(value)]}
    raise StateError(f"{where}: a {type(value).__name__} is not state data")


def _from_leaf(data, where):
    import numpy as np

    if data is None or isinstance(data, (bool, str)):
        return data
    if not isinstance(data, dict) or len(data) not in (1, 3):
        raise StateError(f"{where}: {type(data).__name__} is not a saved value")
    if "int" in data and isinstance(data["int"], int) and not isinstance(data["int"], bool):
        return data["int"]
    if "float" in data and isinstance(data["float"], str):
        try:
            return float.fromhex(data["float"])
        except ValueError:
            raise StateError(f"{where}: {data['float'][:40]!r} is not a number") from None
    if "list" in data or "tuple" in data:
        items = data.get("list", data.get("tuple"))
        if not isinstance(items, list):
            raise StateError(f"{where}: a list must hold a list")
        values = [_from_leaf(item, f"{where}[{i}]") for i, item in enumerate(items)]
        return values if "list" in data else tuple(values)
    if set(data) == {"array", "shape", "data"}:
        dtype, shape = data["array"], data["shape"]
        if dtype not in _ARRAY_TYPES.values() or not isinstance(shape, list) or not all(
                isinstance(n, int) and not isinstance(n, bool) and 0 <= n <= 1 << 40 for n in shape):
            raise StateError(f"{where}: array of type {str(dtype)[:20]!r} and shape {str(shape)[:40]} is not allowed")
        if not isinstance(data["data"], str):
            raise StateError(f"{where}: array data must be base64 text")
        try:
            raw = base64.b64decode(data["data"], validate=True)
        except ValueError:
            raise StateError(f"{where}: array data is not base64") from None
        array = np.frombuffer(raw, dtype=dtype)
        if array.size != int(np.prod(shape, dtype=np.int64)):
            raise StateError(f"{where}: {array.size} array elements for the shape {shape}")
        return array.reshape(shape).astype(np.dtype(dtype).newbyteorder("="))
    raise StateError(f"{where}: {sorted(data)[:4]} is not a saved value")


def _is_node(value):
    return isinstance(value, dict) or (hasattr(value, "__dict__") and not inspect.isroutine(value)
                                       and not inspect.isclass(value) and type(value).__module__ != "builtins"
                                       and not type(value).__module__.startswith("numpy"))


def _flatten(obj, prefix, out):
    names = sorted(obj) if isinstance(obj, dict) else _state_names(obj)
    for name in names:
        if not isinstance(name, str):
            raise StateError(f"{prefix}: a key {name!r} that is not text cannot be saved")
        value = obj[name] if isinstance(obj, dict) else getattr(obj, name)
        path = f"{prefix}/{name}" if prefix else name
        if _is_node(value):
            out[path] = {"node": "dict" if isinstance(value, dict) else type(value).__qualname__}
            _flatten(value, path, out)
        else:
            out[path] = _leaf(value, path)


def save_state(slave):
    """The slave's whole state as bytes (JSON: format, then every attribute path and its value)."""
    values = {}
    _flatten(slave, "", values)
    return json.dumps({"format": STATE_FORMAT, "model": type(slave).__qualname__, "values": values},
                      allow_nan=False, separators=(",", ":")).encode("utf-8")


def _parse_state(slave, data):
    try:
        document = json.loads(bytes(data).decode("utf-8"))
    except (UnicodeDecodeError, ValueError) as exc:
        raise StateError(f"the model state is not servo-fmu state data ({exc})") from None
    if not isinstance(document, dict) or document.get("format") != STATE_FORMAT:
        raise StateError(f"the model state is not in the format {STATE_FORMAT!r}")
    if document.get("model") != type(slave).__qualname__ or not isinstance(document.get("values"), dict):
        raise StateError(f"the model state is of model {str(document.get('model'))[:60]!r}, "
                         f"not {type(slave).__qualname__!r}")
    return document["values"]


def _target(slave, path):
    """The object holding ``path``'s last part, and that part."""
    *parents, name = path.split("/")
    obj = slave
    for part in parents:
        child = obj.get(part) if isinstance(obj, dict) else getattr(obj, part, None)
        if child is None or not _is_node(child):
            raise StateError(f"{path}: the model has no {part!r} to restore into")
        obj = child
    return obj, name


def load_state(slave, data):
    """Restore a state from ``save_state`` of this model; StateError (the slave untouched) if not.

    The saved top-level plain values (the parameters among them) are applied first and the model
    re-derives its objects from them (its ``prepare``, for ServoSlave models); the saved values of
    every path are then written into those objects, and attributes the saved model did not have
    are removed, so the restored object is the saved one.
    """
    import copy

    values = _parse_state(slave, data)
    restored = {}
    for path, item in values.items():
        if not isinstance(path, str) or not all(re.fullmatch(r"[A-Za-z_][\w.]*", p) for p in path.split("/")):
            raise StateError(f"{str(path)[:60]!r} is not an attribute path")
        is_node = isinstance(item, dict) and set(item) == {"node"}
        restored[path] = item if is_node else _from_leaf(item, path)
    backup = copy.deepcopy({name: getattr(slave, name) for name in _state_names(slave)})
    try:
        for path, value in restored.items():
            if "/" not in path and not (isinstance(value, dict) and set(value) == {"node"}):
                setattr(slave, path, value)
        if any("/" in path for path in restored) and callable(getattr(slave, "prepare", None)):
            slave.prepare()
        for path, value in sorted(restored.items(), key=lambda item: item[0].count("/")):
            obj, name = _target(slave, path)
            if isinstance(value, dict) and set(value) == {"node"}:
                current = obj.get(name) if isinstance(obj, dict) else getattr(obj, name, None)
                kind = "dict" if isinstance(current, dict) else type(current).__qualname__
                if current is None or not _is_node(current) or kind != value["node"]:
                    raise StateError(f"{path}: the saved {value['node']!r} has no {kind!r} counterpart here")
                continue
            current = obj.get(name, _MISSING) if isinstance(obj, dict) else getattr(obj, name, _MISSING)
            if _same(current, value):
                continue  # also leaves immutable derived objects (a frozen dataclass) untouched
            if isinstance(obj, dict):
                obj[name] = value
            else:
                setattr(obj, name, value)
        _remove_unsaved(slave, "", restored)
    except BaseException:
        for name in _state_names(slave):
            if name not in backup:
                delattr(slave, name)
        for name, value in backup.items():
            setattr(slave, name, value)
        raise


_MISSING = object()


def _same(current, saved):
    """True when the restored value would be identical to the current one."""
    import numpy as np

    if isinstance(saved, np.ndarray) or isinstance(current, np.ndarray):
        return (isinstance(saved, np.ndarray) and isinstance(current, np.ndarray) and saved.dtype == current.dtype
                and saved.shape == current.shape and bool(np.array_equal(saved, current, equal_nan=saved.dtype.kind == "f")))
    if isinstance(saved, (list, tuple)):
        return (type(current) is type(saved) and len(current) == len(saved)
                and all(_same(a, b) for a, b in zip(current, saved)))
    if isinstance(saved, float) and isinstance(current, float) and saved != saved:
        return current != current
    return type(current) is type(saved) and current == saved


def _remove_unsaved(obj, prefix, restored):
    names = list(obj) if isinstance(obj, dict) else _state_names(obj)
    for name in names:
        path = f"{prefix}/{name}" if prefix else name
        if path not in restored:
            if isinstance(obj, dict):
                del obj[name]
            else:
                delattr(obj, name)
        else:
            value = obj[name] if isinstance(obj, dict) else getattr(obj, name)
            if _is_node(value):
                _remove_unsaved(value, path, restored)
