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
