"""The FMUs' fault campaign: a hostile host drives an FMU with arbitrary FMI call sequences.

    python tests/fault_campaign.py PROBE.json      run one probe (what the tests start in a subprocess)
    python tests/fault_campaign.py --full          the long campaign of every fault-campaign module
                                                   (FMUs, SSP and master, CLI and sweep files)

A probe is a JSON document {"fmu": path, "unpacked": folder, "calls": [[name, *args], ...]}. The
driver makes each call on a fresh fmpy FMU2Slave and prints one JSON line per call: the status,
the messages the FMU logged during the call, and for a successful get of Reals, whether every value
was finite. It never stops at an error status: the point is what the FMU does next. A crash or a
hang of the FMU shows as the subprocess's exit status or time-out.
"""
from __future__ import annotations

import base64
import json
import math
import os
import subprocess
import sys

CALLS = ("setup", "enter", "exit", "terminate", "reset", "step", "get_real", "set_real", "get_integer",
         "set_integer", "get_boolean", "set_boolean", "get_string", "save", "restore", "deserialize",
         "serialize_restore")


def run_probe(probe: dict) -> list[dict]:
    from ctypes import byref

    from fmpy import read_model_description
    from fmpy.fmi1 import FMICallException
    from fmpy.fmi2 import FMU2Slave, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE
    from fmpy.logging import addLoggerProxy

    messages: list[str] = []

    def logger(environment, name, status, category, message):
        messages.append(message.decode("utf-8", "replace"))

    callbacks = fmi2CallbackFunctions()
    callbacks.logger = fmi2CallbackLoggerTYPE(logger)
    addLoggerProxy(byref(callbacks))
    description = read_model_description(probe["unpacked"])  # the unpacked FMU is the one run
    fmu = FMU2Slave(guid=description.guid, unzipDirectory=probe["unpacked"],
                    modelIdentifier=description.coSimulation.modelIdentifier, instanceName="probe")
    fmu.instantiate(callbacks=callbacks)
    saved: list = []
    serialised: list[bytes] = []
    time = 0.0
    results = []
    for name, *args in probe["calls"]:
        del messages[:]
        finite = None
        try:
            if name == "setup":
                fmu.setupExperiment(startTime=args[0])
                time = args[0]
            elif name == "enter":
                fmu.enterInitializationMode()
            elif name == "exit":
                fmu.exitInitializationMode()
            elif name == "terminate":
                fmu.terminate()
            elif name == "reset":
                fmu.reset()
                time = 0.0
            elif name == "step":
                t = time + args[0] if args[2] else args[0]
                fmu.doStep(currentCommunicationPoint=t, communicationStepSize=args[1])
                time = t + args[1]
            elif name.startswith("get_"):
                values = getattr(fmu, "get" + name[4:].capitalize())(args[0])
                if name == "get_real":
                    finite = all(math.isfinite(v) for v in values)
            elif name.startswith("set_"):
                getattr(fmu, "set" + name[4:].capitalize())(args[0], args[1])
            elif name == "save":
                saved.append(fmu.getFMUstate())
                serialised.append(bytes(fmu.serializeFMUstate(saved[-1])))
            elif name == "restore":
                if saved:
                    fmu.setFMUstate(saved[args[0] % len(saved)])
            elif name == "serialize_restore":
                if serialised:
                    data = bytearray(serialised[args[0] % len(serialised)])
                    for position, byte in args[1]:  # mutations of the saved bytes
                        if data:
                            data[position % len(data)] = byte
                    if args[2]:
                        del data[args[2] % max(len(data), 1):]
                    fmu.setFMUstate(fmu.deSerializeFMUstate(bytes(data)))
            elif name == "deserialize":
                fmu.setFMUstate(fmu.deSerializeFMUstate(base64.b64decode(args[0])))
            status = 0
        except FMICallException as exc:
            status = exc.status
        results.append({"call": name, "status": status, "messages": list(messages), "finite": finite})
    fmu.freeInstance()
    return results


def run_in_subprocess(probe: dict, timeout: float = 60.0) -> list[dict]:
    """``probe`` run by a fresh interpreter; AssertionError on a crash or a hang, naming the calls."""
    env = dict(os.environ, PYTHONFAULTHANDLER="1")
    try:
        done = subprocess.run([sys.executable, __file__, "-"], input=json.dumps(probe), capture_output=True,
                              text=True, timeout=timeout, env=env)
    except subprocess.TimeoutExpired:
        raise AssertionError(f"the FMU hung (> {timeout} s) on the calls {probe['calls']}") from None
    assert done.returncode == 0, (f"the host process died (exit status {done.returncode}) on the calls "
                                  f"{probe['calls']}:\n{done.stderr[-3000:]}")
    return json.loads(done.stdout.strip().splitlines()[-1])


if __name__ == "__main__":
    if sys.argv[1:] == ["--full"]:
        import glob

        modules = sorted(glob.glob(os.path.join(os.path.dirname(os.path.abspath(__file__)), "test_fault_campaign*.py")))
        sys.exit(subprocess.call([sys.executable, "-m", "pytest", "-q", *modules],
                                 env=dict(os.environ, FAULT_CAMPAIGN="full")))
    probe = json.loads(sys.stdin.read() if sys.argv[1] == "-" else open(sys.argv[1]).read())
    print(json.dumps(run_probe(probe)))
