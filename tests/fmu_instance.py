"""An fmpy FMU instance for the FMI tests (FMI 2.0 or 3.0, ME or CS), its log collected."""
import numpy as np
import pytest
from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (FMU2Model, FMU2Slave, calloc, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                       fmi2CallbackFunctions, fmi2CallbackLoggerTYPE, free)
from fmpy.fmi3 import FMU3Model, FMU3Slave


class Logged:
    """An fmpy FMU instance (FMI 2.0 or 3.0, ME or CS) whose log messages are collected in .log."""

    def __init__(self, path, version, kind, start=True, **instantiate):
        self.md = read_model_description(path)
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.v3, self.log = version == "3.0", []
        cls = {("2.0", "cs"): FMU2Slave, ("2.0", "me"): FMU2Model, ("3.0", "cs"): FMU3Slave,
               ("3.0", "me"): FMU3Model}[version, kind]
        ident = (self.md.coSimulation or self.md.modelExchange).modelIdentifier
        self.fmu = cls(guid=instantiate.pop("guid", self.md.guid), unzipDirectory=extract(path),
                       modelIdentifier=ident, instanceName="test")
        if self.v3:
            self.fmu.instantiate(logMessage=lambda env, status, cat, msg: self.log.append(msg.decode()), **instantiate)
        else:
            self.callbacks = fmi2CallbackFunctions(
                logger=fmi2CallbackLoggerTYPE(lambda env, name, status, cat, msg: self.log.append(msg.decode())),
                allocateMemory=fmi2CallbackAllocateMemoryTYPE(calloc), freeMemory=fmi2CallbackFreeMemoryTYPE(free))
            self.fmu.instantiate(callbacks=self.callbacks, **instantiate)
        self.c = self.fmu.component
        if start:
            self.start()

    def start(self, **values):
        if self.v3:
            self.fmu.enterInitializationMode(startTime=0.0)
        else:
            self.fmu.setupExperiment(startTime=0.0)
            self.fmu.enterInitializationMode()
        self.set(**values)
        self.fmu.exitInitializationMode()

    def get(self, *names):
        vrs = [self.vr[n] for n in names]
        return self.fmu.getFloat64(vrs) if self.v3 else self.fmu.getReal(vrs)

    def set(self, **values):
        vrs, vals = [self.vr[n] for n in values], list(values.values())
        return self.fmu.setFloat64(vrs, vals) if self.v3 else self.fmu.setReal(vrs, vals)

    def run(self, t0, n, h, names, inputs=None):
        """n CS steps of h from t0, reading ``names`` after each; ``inputs``: {name: f(t)} set
        before each step."""
        out = []
        for k in range(n):
            if inputs:
                self.set(**{name: f(t0 + k * h) for name, f in inputs.items()})
            self.fmu.doStep(t0 + k * h, h)
            out.append(self.get(*names))
        return np.array(out)

    def fails(self, call, *args, expect, **kwargs):
        """call returns fmiError (fmpy raises) and a new log message contains expect."""
        n = len(self.log)
        with pytest.raises(FMICallException) as info:
            call(*args, **kwargs)
        assert info.value.status == 3
        assert any(expect in m for m in self.log[n:]), (expect, self.log[n:])

    def free(self):
        self.fmu.terminate()
        self.fmu.freeInstance()
