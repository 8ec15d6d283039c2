"""An FMU instance driven step by step through FMPy's FMU2Slave, with its log messages kept."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE


class Slave:
    """``Slave(fmu)``: instantiated and in initialization mode until :meth:`start`."""

    def __init__(self, fmu: Path, tmp: Path, start: bool = True) -> None:
        self.md = read_model_description(str(fmu))
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.log: list[tuple[int, str]] = []
        self.callbacks = fmi2CallbackFunctions()
        self.callbacks.logger = fmi2CallbackLoggerTYPE(self._log)
        self.fmu = FMU2Slave(guid=self.md.guid, unzipDirectory=extract(str(fmu), str(tmp / "unzipped")),
                             modelIdentifier=self.md.coSimulation.modelIdentifier, instanceName="car")
        self.fmu.instantiate(callbacks=self.callbacks)
        self.fmu.setupExperiment(startTime=0.0)
        self.fmu.enterInitializationMode()
        self.time = 0.0
        if start:
            self.start()

    def _log(self, _env: Any, _name: bytes, status: int, _category: bytes, message: bytes) -> None:
        self.log.append((status, message.decode()))

    def start(self) -> None:
        self.fmu.exitInitializationMode()

    def get(self, *names: str) -> list[float]:
        return list(self.fmu.getReal([self.vr[n] for n in names]))

    def set(self, **values: float) -> None:
        self.fmu.setReal([self.vr[n] for n in values], list(values.values()))

    def step(self, h: float) -> None:
        self.fmu.doStep(currentCommunicationPoint=self.time, communicationStepSize=h)
        self.time += h

    def close(self) -> None:
        self.fmu.terminate()
        self.fmu.freeInstance()
