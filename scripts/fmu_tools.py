"""Load the project's FMUs through fmpy the way an FMI master does, with their log captured.

``Slave`` wraps ``fmpy.fmi2.FMU2Slave``: variables by name, typed get/set, and every log line the FMU
sends kept in ``Slave.log`` as ``(status, category, message)``. Scripts and tests share it.
"""

import itertools
import shutil
import tempfile
from contextlib import contextmanager
from ctypes import byref
from pathlib import Path

from fmpy import extract, read_model_description
from fmpy.fmi2 import (
    FMU2Slave,
    defaultCallbacks,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
)

ROOT = Path(__file__).resolve().parent.parent
FMU_DIR = ROOT / "target" / "fmu"
#: the controller's `status` output, by code (see its description in modelDescription/arm_nmpc.xml)
STATUS_NAMES = ("solved", "inexact", "infeasible", "fallback", "rejected", "target_unreachable")
STATUS = ["OK", "WARNING", "DISCARD", "ERROR", "FATAL", "PENDING"]


#: log of each live instance, by instance name (see :func:`_route_log`)
_LOG_ROUTES = {}
_NAMES = itertools.count()


@fmi2CallbackLoggerTYPE
def _route_log(_env, name, status, category, message):
    """The one Python logger behind fmpy's native log proxy.

    fmpy's proxy (``fmpy.logging.addLoggerProxy``) formats the variadic message in C and forwards it
    to a single process-wide target, the logger of the last ``callbacks`` it was given. So each
    instance cannot have its own Python logger: all would log into the newest one, and a freed one
    would leave the proxy calling a dangling pointer. This module-level function never dies and
    appends each message to the log registered for its instance name.
    """
    log = _LOG_ROUTES.get(name.decode(errors="replace") if name else "")
    if log is not None:
        log.append(
            (
                STATUS[status],
                (category or b"").decode(errors="replace"),
                (message or b"").decode(errors="replace"),
            )
        )


def _callbacks():
    """Callbacks whose logger is fmpy's proxy, pointed (again) at :func:`_route_log`."""
    callbacks = fmi2CallbackFunctions()
    callbacks.logger = _route_log
    callbacks.allocateMemory = defaultCallbacks.allocateMemory
    callbacks.freeMemory = defaultCallbacks.freeMemory
    from fmpy.logging import addLoggerProxy

    addLoggerProxy(byref(callbacks))
    return callbacks


@contextmanager
def routed_logs(names):
    """Collect the log lines of instances that fmpy itself creates (``simulate_ssp``,
    ``simulate_fmu``) by instance name: yields ``{name: [(status, category, message), ...]}``."""
    logs = {name: [] for name in names}
    _LOG_ROUTES.update(logs)
    _callbacks()  # point fmpy's proxy at _route_log
    try:
        yield logs
    finally:
        for name in names:
            _LOG_ROUTES.pop(name, None)


def fmu_path(model_id):
    """Path of target/fmu/<model_id>.fmu; raise when it has not been built."""
    path = FMU_DIR / f"{model_id}.fmu"
    if not path.exists():
        raise FileNotFoundError(f"{path} is missing: run scripts/build_fmus.py first")
    return path


class Slave:
    """One instance of a co-simulation FMU, addressed by variable name."""

    def __init__(self, model_id, instance_name=None, logging_on=False, path=None):
        self.path = Path(path) if path else fmu_path(model_id)
        self.md = read_model_description(str(self.path))
        self.vars = {v.name: v for v in self.md.modelVariables}
        self.unzip_dir = extract(str(self.path), unzipdir=tempfile.mkdtemp(prefix=f"{model_id}_"))
        self.log = []
        # unique: the log is routed by instance name
        self.instance_name = f"{instance_name or model_id}#{next(_NAMES)}"
        _LOG_ROUTES[self.instance_name] = self.log
        self._callbacks = _callbacks()
        self.fmu = FMU2Slave(
            guid=self.md.guid,
            unzipDirectory=self.unzip_dir,
            modelIdentifier=self.md.coSimulation.modelIdentifier,
            instanceName=self.instance_name,
        )
        self.fmu.instantiate(callbacks=self._callbacks, loggingOn=logging_on)

    def messages(self):
        """All log messages as one string (for assertions)."""
        return "\n".join(f"[{s}] {c}: {m}" for s, c, m in self.log)

    def _var(self, name):
        try:
            return self.vars[name]
        except KeyError:
            raise KeyError(f"{self.md.modelName} has no variable {name!r}") from None

    def set(self, **values):
        """Set variables by name; the type comes from the model description."""
        for name, value in values.items():
            v = self._var(name)
            if v.type == "Real":
                self.fmu.setReal([v.valueReference], [float(value)])
            elif v.type in ("Integer", "Enumeration"):
                self.fmu.setInteger([v.valueReference], [int(value)])
            elif v.type == "Boolean":
                self.fmu.setBoolean([v.valueReference], [bool(value)])
            else:
                self.fmu.setString([v.valueReference], [str(value)])

    def get(self, *names):
        """Values of the named variables (a scalar for one name, a list otherwise)."""
        out = []
        for name in names:
            v = self._var(name)
            getter = {
                "Real": self.fmu.getReal,
                "Integer": self.fmu.getInteger,
                "Enumeration": self.fmu.getInteger,
                "Boolean": self.fmu.getBoolean,
                "String": self.fmu.getString,
            }[v.type]
            out.append(getter([v.valueReference])[0])
        return out[0] if len(out) == 1 else out

    def initialize(self, start_time=0.0, stop_time=None, **params):
        """setupExperiment, set parameters, enter and exit initialisation mode."""
        self.fmu.setupExperiment(startTime=start_time, stopTime=stop_time)
        self.set(**params)
        self.fmu.enterInitializationMode()
        self.fmu.exitInitializationMode()

    def close(self):
        """Terminate (when possible) and free the instance, then remove the unzipped files."""
        try:
            self.fmu.terminate()
        except Exception:  # noqa: BLE001 - terminate is illegal after an error; free anyway
            pass
        self.fmu.freeInstance()
        _LOG_ROUTES.pop(self.instance_name, None)
        shutil.rmtree(self.unzip_dir, ignore_errors=True)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


STATE = ("theta1", "omega1", "theta2", "omega2")


def gauss_seidel(controller, plant, steps, dt=0.1, measure=None):
    """Couple two initialised Slaves Gauss-Seidel for ``steps`` steps of ``dt``: the controller
    steps from the plant's state (through ``measure``, if given), then the plant with its command.
    Yields the command ``(u1, u2)`` after each step, so the caller reads what it records."""
    t = 0.0
    for _ in range(steps):
        x = plant.get(*STATE)
        if measure is not None:
            x = measure(x)
        controller.set(**dict(zip(STATE, x)))
        controller.fmu.doStep(t, dt)
        u = controller.get("u1", "u2")
        plant.set(u1=u[0], u2=u[1])
        plant.fmu.doStep(t, dt)
        t += dt
        yield u
