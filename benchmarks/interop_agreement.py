"""The same system in other FMI tools: what each gives against `telecosim run`.

For a system config (default ``configs/eye_surgery.toml``, 10 s at 1 ms) it runs

- ``telecosim run`` (the reference: the algebraic loop solved by Newton at every point);
- libcosim (libcosimpy) on the component FMUs directly, from the config's SSP export
  (``telecosim export-ssp``): libcosim's fixed-step master is Jacobi and does not iterate
  the loop. libcosim does not see FMI Enumeration variables, so it cannot set a choice: for
  this run (and its reference) every choice is the FMUs' default (:data:`SAME_IN_LIBCOSIM`:
  the Human's ``sine``, and for the eye loop's wave variables the generalized mode with the
  same ``M``, bit for bit);
- the system FMU (``telecosim export-fmu``) in libcosim and in fmpy's ``simulate_fmu``;

and prints ``|hsi.xdot_m|`` at a few times and the largest difference to the reference over
every recorded signal. The figures and this command are in ``docs/interop.md``.

Usage::

    python benchmarks/interop_agreement.py [CONFIG]
"""

from __future__ import annotations

import sys
import tempfile
import warnings
from pathlib import Path

import numpy as np

from orchestrator.simulation import simulate
from orchestrator.ssp import export_ssp
from orchestrator.system import ConfigWarning
from orchestrator.system_fmu import export_fmu

NS = 1_000_000_000  # libcosim counts time in nanoseconds
#: overrides that give configs/eye_surgery.toml's M = R(45 deg) diag(sqrt 10, 1/sqrt 10) in the
#: default (generalized) mode, and the Human's default profile, which libcosim keeps
SAME_IN_LIBCOSIM = ['components.human.profile="sine"'] + [
    f"components.{side}.{key}" for side in ("scattering_l", "scattering_r")
    for key in ('mode="generalized"', f"b11={10 ** 0.5!r}", "b12=0.0", "b21=0.0",
                f"b22={1 / 10 ** 0.5!r}", f"theta={float(np.arctan(1.0))!r}")]


def libcosim_run(execution, signals, step_ns, stop_ns):
    """Step a libcosim execution; the time series of ``signals`` ((slave, vr) by name)."""
    from libcosimpy.CosimEnums import CosimVariableType
    from libcosimpy.CosimObserver import CosimObserver

    count = stop_ns // step_ns + 1
    observer = CosimObserver.create_time_series(buffer_size=count + 10)  # the default holds fewer
    execution.add_observer(observer)
    for slave, vr in signals.values():
        observer.start_time_series(slave, vr, CosimVariableType.REAL)
    execution.simulate_until(target_time=stop_ns)
    series = {}
    for name, (slave, vr) in signals.items():
        _, steps, values = observer.time_series_real_samples(slave, vr, from_step=0, sample_count=count)
        assert list(steps) == list(range(len(steps)))  # from the first point on, none missing
        series[name] = np.array(values)
    return series


def main(config: str = "configs/eye_surgery.toml") -> None:
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimSlave import CosimLocalSlave
    from fmpy import read_model_description, simulate_fmu

    log_output_level(CosimLogLevel.ERROR)
    warnings.simplefilter("ignore", ConfigWarning)
    reference = simulate(config, progress=False)
    step, stop = reference.system.step, reference.system.stop
    step_ns, stop_ns = round(step * NS), round(stop * NS)
    times = [t for t in (1.0, 2.0, 5.0, 9.9) if t <= stop]  # (libcosim observes up to stop - step)
    rows = {"telecosim run": reference["hsi.xdot_m"]}
    same = simulate(config, SAME_IN_LIBCOSIM, progress=False)
    rows["telecosim run, default choices"] = same["hsi.xdot_m"]
    with tempfile.TemporaryDirectory() as tmp:
        ssp = export_ssp(config, Path(tmp) / "system.ssp", SAME_IN_LIBCOSIM)
        execution = CosimExecution.from_ssp_file(str(ssp), step_size=step_ns)
        hsi = execution.slave_index_from_instance_name("hsi")
        vr = {v.name.decode(): v.reference for v in execution.slave_variables(hsi)}["xdot_m"]
        rows["libcosim, component FMUs, default choices (Jacobi)"] = libcosim_run(
            execution, {"hsi.xdot_m": (hsi, vr)}, step_ns, stop_ns)["hsi.xdot_m"]
        fmu = export_fmu(config, Path(tmp) / "system.fmu")
        outputs = [v for v in read_model_description(str(fmu)).modelVariables if v.causality == "output"]
        execution = CosimExecution.from_step_size(step_size=step_ns)
        index = execution.add_local_slave(CosimLocalSlave(fmu_path=str(fmu), instance_name="system"))
        got = libcosim_run(execution, {v.name: (index, v.valueReference) for v in outputs}, step_ns, stop_ns)
        fmpy = simulate_fmu(str(fmu), stop_time=stop, output_interval=step)
        rows["libcosim, system FMU"] = got["hsi.xdot_m"]
        rows["fmpy simulate_fmu, system FMU"] = fmpy["hsi.xdot_m"]
        worst = {"libcosim, system FMU": max(np.max(np.abs(got[v.name] - reference[v.name][:len(got[v.name])]))
                                             for v in outputs),
                 "fmpy simulate_fmu, system FMU": max(np.max(np.abs(fmpy[v.name] - reference[v.name]))
                                                      for v in outputs)}
        points = {"libcosim, system FMU": len(got["hsi.xdot_m"]),
                  "fmpy simulate_fmu, system FMU": len(fmpy)}
    print(f"{config}: hsi.xdot_m [m/s] at t =", ", ".join(f"{t:g} s" for t in times))
    for name, series in rows.items():
        values = [series[min(round(t / step), len(series) - 1)] for t in times]
        print(f"  {name:52s}", "  ".join(f"{v: .4g}" for v in values))
    for name, value in worst.items():
        print(f"  {name}: largest |difference| to telecosim run over the {len(outputs)} recorded "
              f"signals and {points[name]} points: {value:.3g}")


if __name__ == "__main__":
    main(*sys.argv[1:])
