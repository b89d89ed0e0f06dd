"""orchestrator.build: what makes a component's FMU out of date."""

import shutil

from orchestrator import build


def test_an_fmu_is_rebuilt_when_the_fmi_headers_change(tmp_path, monkeypatch):
    """The FMI headers (from fmpy) are compiled into every FMU: a change of them is a change of
    the FMU's inputs, like one of its sources."""
    before = build.source_hash("SpringDamper")
    headers = tmp_path / "c-code"
    shutil.copytree(build.FMI_HEADERS, headers)
    monkeypatch.setattr(build, "FMI_HEADERS", headers)
    assert build.source_hash("SpringDamper") == before
    (headers / "fmi2TypesPlatform.h").write_text((headers / "fmi2TypesPlatform.h").read_text() + "\n")
    assert build.source_hash("SpringDamper") != before


def test_another_tool_rebuilds_the_fmu_from_its_sources(fmu, tmp_path):
    """The FMU lists its C files as <SourceFiles>: fmpy's own builder (CMake) recompiles the
    binary from sources/ alone, and the rebuilt FMU simulates like ours (same code; its
    optimisation flags may differ, so agreement to 1e-12 relative, rounding only)."""
    import zipfile

    import numpy as np
    import pytest
    from fmpy import simulate_fmu

    fmpy_build = pytest.importorskip("fmpy.build")
    if shutil.which("cmake") is None:
        pytest.skip("cmake is not installed")
    unzipped = tmp_path / "HSI"
    with zipfile.ZipFile(fmu("HSI")) as archive:
        archive.extractall(unzipped)
    shutil.rmtree(unzipped / "binaries")
    fmpy_build.build_platform_binary(unzipped.resolve())
    assert (unzipped / "binaries" / "linux64" / "HSI.so").is_file()
    signals = np.array([(0.0, 1.0), (0.5, -2.0)], dtype=[("time", float), ("f_h", float)])
    runs = [simulate_fmu(str(path), stop_time=0.5, step_size=1e-3, output_interval=1e-3, input=signals,
                         output=["x_m", "xdot_m"])
            for path in (fmu("HSI"), unzipped)]
    assert np.abs(runs[0]["xdot_m"]).max() > 0
    assert np.allclose(runs[1]["xdot_m"], runs[0]["xdot_m"], rtol=1e-12, atol=0)
