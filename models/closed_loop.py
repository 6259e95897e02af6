"""ClosedLoop: a paper's closed loop as one FMU, its component models run in the master's order.

A loop FMU (RepetitiveLoop, ShapedPIDLoop, ContourLoop) is a subclass written by cosim.loop_fmus:
its component model classes, the parameter values of the System it packs, the connections in
the master's evaluation order and the outputs it exposes. Every fixed internal step h (1 ms) it
passes the connections in that order, each a read of a component output (a feedthrough output is
computed from the inputs set just before) and a write of a component input, and then steps every
component from t to t + h: the ordered master's sample-for-sample loop. A communication step of
the host is any whole number of internal steps, so a host whose master is Jacobi (most tools'
are) still runs the loop without delay.

Every parameter of every component is a parameter of the loop under ``<component>.<name>``,
with the component's unit, range and description. The loop's saved state is its own (the loop's
parameters, fmu_glue's format) followed by each component's, in ``components``' order, each a
u64 length and the component's payload; a restore makes the components again from the loop's
parameters, restores each one's state and refuses a component state whose parameters are not
the loop's.
"""
from __future__ import annotations

import struct

from fmu_glue import ServoSlave, StateError, Var

MAX_INTERNAL_STEPS = 100_000  # one fmi2DoStep runs at most this many internal steps (100 s at 1 ms)


def loop_variables(components, parameters, outputs):
    """The loop FMU's variables: ``outputs`` (name -> "component.variable") and every parameter of
    every component class (name -> class) as "component.parameter", started at ``parameters``
    (component -> {name: value}) where the System sets it, else at the component's start value."""
    declared = {name: {v.name: v for v in cls.variables} for name, cls in components.items()}
    variables = []
    for output, source in outputs.items():
        component, _, name = source.partition(".")
        var = declared[component][name]
        variables.append(Var(output, var.kind, var.start, var.unit, f"{source}: {var.description}"))
    for component, by_name in declared.items():
        for name, var in by_name.items():
            if var.kind not in ("parameter", "tunable"):
                continue
            start = parameters.get(component, {}).get(name, var.start)
            variables.append(Var(f"{component}.{name}", "parameter", type(var.start)(start), var.unit,
                                 f"{component}: {var.description}", var.minimum, var.maximum,
                                 var.exclusive_minimum, var.exclusive_maximum))
    return tuple(variables)


class ClosedLoop(ServoSlave):
    """Base of the loop FMUs; a subclass sets ``components`` (name -> model class),
    ``connections`` (("component.output", "component.input"), in evaluation order), ``outputs``,
    ``internal_step`` (s) and ``variables = loop_variables(...)``."""

    components: dict = {}
    connections: tuple = ()
    outputs: dict = {}
    internal_step = 1e-3

    def prepare(self):
        self._models = {}
        for name, cls in self.components.items():
            model = cls(instance_name=f"{self.instance_name}.{name}", resources=self.resources)
            for var in cls.variables:
                if var.kind in ("parameter", "tunable"):
                    value = getattr(self, f"{name}.{var.name}")
                    var.check(value)
                    setattr(model, var.name, value)
            model.setup_experiment(self._start_time, None, None)
            model.enter_initialization_mode()
            model.exit_initialization_mode()
            self._models[name] = model
        self._links = [(self._accessor(source).getter, self._accessor(target).setter)
                       for source, target in self.connections]
        self._exposed = [(output, self._accessor(source).getter) for output, source in self.outputs.items()]

    def _accessor(self, port):
        component, _, name = port.partition(".")
        return next(var for var in self._models[component].vars.values() if var.name == name)

    def _propagate(self):
        for get, set_value in self._links:
            set_value(get())
        for output, get in self._exposed:
            setattr(self, output, get())

    def publish(self, time):
        self._propagate()

    def step(self, current_time, step_size):
        steps = round(step_size / self.internal_step)
        if steps < 1 or abs(steps * self.internal_step - step_size) > 1e-9 * step_size:
            raise ValueError(f"communicationStepSize = {step_size:g} s is not a whole multiple of the loop's "
                             f"internal step {self.internal_step:g} s")
        if steps > MAX_INTERNAL_STEPS:
            raise ValueError(f"communicationStepSize = {step_size:g} s is more than one step runs "
                             f"({MAX_INTERNAL_STEPS * self.internal_step:g} s at most); step more often")
        h = self.internal_step
        models = list(self._models.values())
        # the internal times as the master computes its own, start + n h, whatever the host's step
        first = round((current_time - self._start_time) / h)
        for k in range(steps):
            if k:
                self._propagate()
            t = self._start_time + (first + k) * h
            for model in models:
                model.do_step(t, h)

    # --- saved state: the loop's, then each component's --------------------------------------------
    def _extra_payload(self):
        parts = []
        for model in self._models.values():
            payload = model.state_payload()
            parts += [struct.pack("<Q", len(payload)), payload]
        return b"".join(parts)

    def _read_extra(self, reader):
        payloads = []
        for name in self.components:
            size = reader.take("<Q", f"the length of component {name}'s state")
            payloads.append(reader.take_bytes(size, f"component {name}'s state"))
        return payloads

    def _restore_extra(self, payloads, time):
        for (name, model), payload in zip(self._models.items(), payloads):
            try:
                model.restore_payload(payload, time)
            except StateError as error:
                raise StateError(f"component {name}: {error}") from None
            for var in model.variables:
                if var.kind in ("parameter", "tunable") and getattr(model, var.name) != getattr(self, f"{name}.{var.name}"):
                    raise StateError(f"{type(self).__name__} state: component {name}'s {var.name} = "
                                     f"{getattr(model, var.name)!r} is not the loop's {name}.{var.name} = "
                                     f"{getattr(self, f'{name}.{var.name}')!r}: the state was altered")
