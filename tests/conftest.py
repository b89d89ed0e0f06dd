"""Shared fixtures: FMUs are built on demand, once per test session (incrementally)."""

import pytest

from orchestrator.build import build_all, build_component


@pytest.fixture(scope="session")
def fmu():
    """Return a function ``fmu(name) -> path`` that builds one component when needed."""
    built = {}

    def get(name):
        if name not in built:
            built[name] = str(build_component(name).fmu)
        return built[name]

    return get


@pytest.fixture(scope="session")
def fmus():
    """Build every component; return {name: path of its FMU}."""
    return {result.name: str(result.fmu) for result in build_all()}


class Slave:
    """One FMU instance driven step by step through fmpy's ``FMU2Slave``.

    Log messages of the instance are collected in ``messages`` (``"[STATUS] text"``, one each).

    Parameters
    ----------
    path : str
        Path of the ``.fmu``.
    unzip_dir : str
        Folder the FMU was extracted to.
    instance : str
        Instance name.
    """

    def __init__(self, path, unzip_dir, instance="instance"):
        from fmpy import read_model_description
        from fmpy.fmi2 import FMU2Slave

        from orchestrator.plan import _callbacks

        description = read_model_description(path)
        self.variables = {v.name: v for v in description.modelVariables}
        self.messages = []
        # fmpy's native logger proxy has one target per process: go through the router that
        # every other instance uses, or messages land in the list of the last one created
        self._callbacks = _callbacks(self.messages)
        self.fmu = FMU2Slave(guid=description.guid, unzipDirectory=unzip_dir,
                             modelIdentifier=description.coSimulation.modelIdentifier,
                             instanceName=instance)
        self.fmu.instantiate(callbacks=self._callbacks)
        self.time = 0.0

    def vr(self, name):
        """Value reference of a variable."""
        return self.variables[name].valueReference

    def set(self, **values):
        """Set variables by name (the type is taken from the model description)."""
        for name, value in values.items():
            kind = self.variables[name].type
            setter = {"Real": self.fmu.setReal, "Integer": self.fmu.setInteger,
                      "Boolean": self.fmu.setBoolean, "String": self.fmu.setString}[kind]
            setter([self.vr(name)], [value])
        return self

    def initialize(self, start=0.0, **parameters):
        """Set up the experiment at ``start``, set parameters and initialise (raises on error)."""
        self.time = start
        self.fmu.setupExperiment(startTime=start)
        self.fmu.enterInitializationMode()
        self.set(**parameters)
        self.fmu.exitInitializationMode()
        return self

    def get(self, *names):
        """Real values of the named variables (a float for one name, else a list)."""
        values = self.fmu.getReal([self.vr(n) for n in names])
        return values[0] if len(names) == 1 else values

    def derivatives(self, **values):
        """Set first derivatives of Real inputs for the coming step."""
        self.fmu.setRealInputDerivatives([self.vr(n) for n in values], [1] * len(values),
                                         list(values.values()))

    def step(self, h):
        """Advance one communication step of size ``h``."""
        self.fmu.doStep(currentCommunicationPoint=self.time, communicationStepSize=h)
        self.time += h


@pytest.fixture(scope="session")
def slave(fmu, tmp_path_factory):
    """Return ``slave(name, instance=...) -> Slave``: an instantiated (not initialised) FMU."""
    from fmpy import extract

    folders = {}
    instances = []

    def make(name, instance="instance"):
        path = fmu(name)
        if name not in folders:
            folders[name] = extract(path, unzipdir=str(tmp_path_factory.mktemp(name)))
        instances.append(Slave(path, folders[name], instance))
        return instances[-1]

    yield make
    for instance in instances:
        instance.fmu.freeInstance()


def replay_from_state(first, second, point, mid, n):
    """Check of FMU-state save/restore: the outputs of points ``mid..n-1`` three ways.

    ``point(instance, k)`` sets the inputs of point ``k``, returns the outputs and steps. The
    points ``0..mid-1`` run on ``first``, whose state is then taken and serialised; the rest
    runs on (reference), then again after ``fmi2SetFMUstate`` on ``first`` (restored) and
    on ``second`` (an initialised instance) after de-serialising (deserialised).

    Returns
    -------
    tuple of numpy.ndarray
        (reference, restored, deserialised) outputs.
    """
    import numpy as np

    for k in range(mid):
        point(first, k)
    t_mid = first.time
    state = first.fmu.getFMUstate()
    serialized = first.fmu.serializeFMUstate(state)
    reference = np.array([point(first, k) for k in range(mid, n)])
    first.fmu.setFMUstate(state)
    first.fmu.freeFMUstate(state)
    first.time = t_mid
    restored = np.array([point(first, k) for k in range(mid, n)])
    copy = second.fmu.deSerializeFMUstate(serialized)
    second.fmu.setFMUstate(copy)
    second.fmu.freeFMUstate(copy)
    second.time = t_mid
    deserialised = np.array([point(second, k) for k in range(mid, n)])
    return reference, restored, deserialised
