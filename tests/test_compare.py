"""telecosim compare (orchestrator.compare) against independent expectations: the optimisers' own
J, the closed-form static stiffness of a line in series with a spring, a trapezoid integral of
direct force reflection's error, the sampled loop of the shipped configs that are these designs,
the passivity observer's sign, and located config errors.

Short: the shipped comparison runs once, through the command, with the sweep cut to 0 and 50 ms
(about 10 s: the 200 ms point's eigenvalue problems are the command's cost, docs/performance.md)."""

import json
import re
import warnings

import numpy as np
import pytest
from click.testing import CliRunner

from orchestrator.analysis.cost import cost_from, prepare
from orchestrator.analysis.sampled import sampled_loop
from orchestrator.analysis.scattering import rotation, wave_variables
from orchestrator.case import load_case
from orchestrator.cli import main
from orchestrator.compare import DESIGNS, load_comparison
from orchestrator.config import ConfigError, load_document
from orchestrator.paths import CONFIGS_DIR
from orchestrator.system import load_system

pytestmark = pytest.mark.slow  # seconds per test: outside `pytest -m "not slow"` (docs/ci.md)

CONFIG = CONFIGS_DIR / "compare.toml"
#: The loops of the shipped comparison and the shipped configs they are.
LOOPS = {"section5": CONFIGS_DIR / "variants" / "section5_wave.toml", "eye": CONFIGS_DIR / "eye_surgery.toml",
         "msd": CONFIG}
SWEEP = [0.0, 0.05]


@pytest.fixture(scope="module")
def shipped(tmp_path_factory, fmus):
    """configs/compare.toml through the command: compare.json, compare.md, the plots, the output."""
    out = tmp_path_factory.mktemp("compare")
    result = CliRunner().invoke(main, ["compare", str(CONFIG), "--out", str(out),
                                       "--set", f"compare.delays={SWEEP}"])
    assert result.exit_code == 0, result.output
    return out, json.loads((out / "compare.json").read_text()), result.output


def loop_of(document, name):
    return next(loop for loop in document["loops"] if loop["name"] == name)


def design_of(loop, name):
    return next(d for d in loop["designs"] if d["name"] == name)


def case_of(name):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return load_case(load_document(LOOPS[name]))


def test_the_command_writes_markdown_json_and_a_bode_plot_per_environment(shipped):
    out, document, output = shipped
    assert [loop["name"] for loop in document["loops"]] == list(LOOPS)
    markdown = (out / "compare.md").read_text()
    for name in LOOPS:
        assert (out / f"bode_{name}.png").stat().st_size > 10_000
        assert f"## {name}: " in markdown and f"## {name}: " in output
        assert [d["name"] for d in loop_of(document, name)["designs"]] == list(DESIGNS)
    rows = [line for line in markdown.splitlines() if line.startswith("| `")]
    assert len(rows) == 3 * len(DESIGNS)
    assert all(line.count("|") == 11 for line in rows)   # 10 columns, none broken by a stray "|"
    assert "compare.json" in output and "bode_eye.png" in output


def test_J_of_each_linear_design_is_the_optimisers(shipped):
    """Each J equals what orchestrator.optimization returns for the same case (relative 1e-12);
    direct force reflection's is the trapezoid integral of |Z_e e^{-jwT} - Z_e|^2 on [grid]."""
    from orchestrator.optimization import certified_optimum, family_optimum, wave_optimum

    _, document, _ = shipped
    for name in LOOPS:
        loop, case = loop_of(document, name), case_of(name)
        prep = prepare(case.env, case.grid, case.T)
        b_max = case.optimize["b_max"]
        expected = {
            "diagonal": certified_optimum(case.env, case.T, "diagonal", "nonneg", b_max, case.grid).J,
            "symmetric": certified_optimum(case.env, case.T, "symmetric", "signed", b_max, case.grid).J,
            "family": family_optimum(case.env, case.T, "signed", b_max, case.grid).J,
            "wave_optimal": wave_optimum(case.env, case.T, case.grid).J,
            "wave": float(cost_from(wave_matrix(case_b(name)), prep)),
        }
        expected["tdpa"] = expected["wave"]  # its idle part
        for design, J in expected.items():
            assert design_of(loop, design)["J"] == pytest.approx(J, rel=1e-12), (name, design)
        w = case.grid.frequencies()
        Ze = case.env.response(1j * w)
        error = np.abs(Ze * np.exp(-1j * w * case.T) - Ze) ** 2
        direct = float(np.sum(np.trapezoid(error, w, axis=-1)) * (2.0 if case.grid.kind == "log" else 1.0))
        assert design_of(loop, "none")["J"] == pytest.approx(direct, rel=1e-9), name
        assert design_of(loop, "tdpa")["J_of"].startswith("its idle linear part")


def wave_matrix(b):
    B, theta = wave_variables(b)
    return rotation(theta) @ B


def case_b(name):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return load_system(LOOPS[name]).components["scattering_l"].value("b")


def test_static_stiffness_is_the_line_in_series_with_the_spring(shipped):
    """K_h(0): eq. (7) at w -> 0 with Z_e ~ K/s gives K det M / (det M + K T mu12 mu22), which for
    wave variables of impedance b is K / (1 + K T / (2 b)) (the spring in series with the line's
    2b/T) and for the family member c with eps_e = 0 the same with beta = b + c; direct force
    reflection (Z_e e^{-sT}) renders K itself. K of the eye: its two springs in series."""
    _, document, _ = shipped
    springs = {"section5": 500.0, "eye": 1312.0 * 951.0 / (1312.0 + 951.0), "msd": 2000.0}
    for name, K in springs.items():
        loop, T = loop_of(document, name), case_of(name).T
        assert loop["static_stiffness"] == pytest.approx(K, rel=1e-12)
        for d in loop["designs"]:
            if d["M"] is None:
                assert d["static_stiffness"] == pytest.approx(K, rel=1e-12), (name, d["name"])
                continue
            M = np.array(d["M"])
            det, m1222 = np.linalg.det(M), M[0, 1] * M[1, 1]
            assert d["static_stiffness"] == pytest.approx(K * det / (det + K * T * m1222), rel=1e-9), (name, d["name"])
        for design, b in (("wave", case_b(name)), ("tdpa", case_b(name)),
                          ("wave_optimal", b_of(design_of(loop, "wave_optimal")))):
            assert design_of(loop, design)["static_stiffness"] == pytest.approx(K / (1 + K * T / (2 * b)), rel=1e-9)
        family = design_of(loop, "family")
        beta = family_beta(family)
        assert family["static_stiffness"] == pytest.approx(K / (1 + K * T / (2 * beta)), rel=1e-9)


def b_of(entry):
    """The wave impedance of a wave-variable design: B = diag(sqrt b, 1/sqrt b)."""
    B = np.array(entry["B"])
    return B[0, 0] / B[1, 1]


def family_beta(entry):
    """beta of a family member (eps_e = 0): the rows of M are parallel to (b, 1) and (-(b + 2c), 1),
    beta = b + c, i.e. the mean of the two rows' ratios b and b + 2c."""
    M = np.array(entry["M"])
    return (M[0, 0] / M[0, 1] - M[1, 0] / M[1, 1]) / 2


def test_spectral_radius_entries_are_the_sampled_loop_of_the_same_config(shipped):
    """Each design's loop is a shipped config: its rho at the step (and in the sweep) is that
    config's sampled loop's (relative 1e-12: the states may come in another order)."""
    _, document, _ = shipped
    same = {("section5", "wave"): "variants/section5_wave.toml", ("section5", "none"): "variants/section5_direct.toml",
            ("eye", "wave"): "eye_surgery.toml", ("eye", "tdpa"): "variants/eye_tdpa_wave.toml",
            ("eye", "none"): "variants/eye_direct.toml", ("msd", "wave"): "compare.toml"}
    for (name, design), config in same.items():
        entry = design_of(loop_of(document, name), design)
        for T in (None, *SWEEP):
            extra = [] if T is None else [f"components.channel.T1={T}", f"components.channel.T2={T}"]
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                rho = sampled_loop(load_system(CONFIGS_DIR / config, extra)).spectral_radius()
            got = (entry["stability"]["spectral_radius"] if T is None
                   else next(p["rho"] for p in entry["sweep"] if p["T1"] == T))
            assert got == pytest.approx(rho, rel=1e-12), (name, design, T)
    # the documented values (docs/analysis.md section 7, the configs' checks)
    # (the eye loop is configs/eye_surgery.toml's, on the physical device: its [checks.stable] comment)
    assert design_of(loop_of(document, "eye"), "tdpa")["stability"]["spectral_radius"] == pytest.approx(0.993247, abs=1e-6)
    assert design_of(loop_of(document, "section5"), "none")["stability"]["spectral_radius"] == pytest.approx(0.98476, abs=1e-5)


def test_direct_force_reflection_generates_energy_and_tdpa_never_does(shipped):
    """The passivity observer: E:channel of direct force reflection goes negative at the constant
    delay and in every jittered run; TDPA's never does (<= 1e-9 J of rounding), with or without
    jitter, in every environment."""
    _, document, _ = shipped
    for loop in document["loops"]:
        none, tdpa = design_of(loop, "none")["energy"], design_of(loop, "tdpa")["energy"]
        assert none["constant"]["min"] < 0 and none["constant"]["negative_points"] > 0
        assert none["jitter"]["seeds_negative"] == none["jitter"]["seeds"] == 4
        assert all(run["min"] < 0 for run in none["jitter"]["runs"])
        assert tdpa["constant"]["negative_points"] == 0 and tdpa["constant"]["min"] >= -1e-9
        for run in tdpa["jitter"]["runs"]:
            assert run["negative_points"] == 0 and run["min"] >= -1e-9 and run["error"] is None
    # and the guarantee TDPA restores is one the wave loop loses (docs/reproduction.md)
    wave = design_of(loop_of(document, "eye"), "wave")["energy"]
    assert wave["constant"]["min"] == 0.0 and wave["jitter"]["min"] < 0


def test_certificates_and_peaks(shipped):
    """The IF-OFP certificate is the design's own supply ((delta_e, 0) for eq. 4, (0, 0) for wave
    variables and the family at c = 0, none for direct force reflection), with Section 2.1's
    margins (eps_l + delta', 0): marginal. On a spring-damper the eq. (4) designs terminate the
    line losslessly: their first peak is a pole on the axis, the wave designs' is finite."""
    _, document, _ = shipped
    for loop in document["loops"]:
        delta, eps_l = loop["delta_e"], loop["eps_l"]
        for d in loop["designs"]:
            cert = d["certificate"]
            if d["name"] == "none":
                assert cert is None and d["disturbance"] is None
                continue
            expected = delta if d["name"] in ("diagonal", "symmetric") else 0.0
            assert cert["supply"] == pytest.approx([expected, 0.0], abs=1e-9 * max(1, delta))
            assert cert["margins"] == pytest.approx([eps_l + expected, 0.0], abs=1e-9 * max(1, delta))
            assert cert["verdict"] == "marginal" and d["disturbance"]["peak"] > 0
    for name in ("section5", "msd"):
        loop = loop_of(document, name)
        assert design_of(loop, "symmetric")["peak"]["pole"] and not design_of(loop, "family")["peak"]["pole"]
    assert not design_of(loop_of(document, "eye"), "symmetric")["peak"]["pole"]  # Re Z_e > d


def test_disturbance_grows_as_the_spring_integrates_d(shipped):
    """With Z_e ~ K/s and Y_m ~ s/K_h (the arm's spring) eqs. (9)-(12) give, as w -> 0,
    |f_m/d| ~ |mu22| K / (w |det M (1 + K/K_h) + T K mu12 mu22|) for the normalised M: the peak
    over the band is at its low edge and its coefficient is that limit (relative 1e-9)."""
    from orchestrator.analysis.disturbance import normalise
    from orchestrator.analysis.scattering import supply_matrix

    _, document, _ = shipped
    springs = {"section5": 500.0, "eye": 1312.0 * 951.0 / (1312.0 + 951.0), "msd": 2000.0}
    for name, K in springs.items():
        loop, case = loop_of(document, name), case_of(name)
        K_h = case.left[1][-1]
        for d in loop["designs"]:
            if d["certificate"] is None:
                continue
            M = normalise(np.array(d["M"]), supply_matrix(*d["certificate"]["supply"]))
            A = abs(M[1, 1]) * K / abs(np.linalg.det(M) * (1 + K / K_h) + case.T * K * M[0, 1] * M[1, 1])
            dist = d["disturbance"]
            assert dist["w"] == case.grid.band()[0] and dist["low_frequency"] == pytest.approx(A, rel=1e-9)


def test_first_peak_finds_a_known_resonance():
    """A mass-spring-damper admittance's first peak is at its resonance: |1/(m s + b + k/s)| has
    its maximum 1/b at w = sqrt(k/m)."""
    from orchestrator.compare.measures import first_peak

    m, b, k = 0.5, 2.0, 800.0
    w, value, _ = first_peak(lambda s: 1.0 / (m * s + b + k / s), 1.0, 1000.0)
    # (the place of a smooth maximum is known to about sqrt(machine epsilon), its value to rounding)
    assert w == pytest.approx(np.sqrt(k / m), rel=1e-7) and value == pytest.approx(1 / b, rel=1e-12)
    assert first_peak(lambda s: 500.0 / s + 20.0, 0.1, 1000.0) is None


@pytest.mark.parametrize("old, new, key", [
    ("jitter = 0.003", "jiter = 0.003", "compare.jiter"),
    ('config = "eye_surgery.toml"', 'confg = "eye_surgery.toml"', "compare.environments.eye.confg"),
    ('designs = ["diagonal", ', 'designs = ["diagonl", ', "compare.designs"),
    ('config = "eye_surgery.toml"', 'config = "eye_surgry.toml"', "compare.environments.eye.config"),
    ("delays = [0.0, 0.05, 0.1, 0.2]", "delays = [0.0, 5.0]", "compare.delays"),
    ("seeds = [1, 2, 3, 4]", "seeds = [1, 2.5]", "compare.seeds"),
], ids=["key", "environment key", "design", "missing config", "delay too long", "seed"])
def test_mistakes_in_compare_are_located_config_errors(tmp_path, old, new, key):
    """A misspelt [compare] key (checked with Document.table as every table of a system config),
    a misspelt environment key, an unknown design, a missing file, an intractable delay, a
    non-integer seed: a ConfigError naming file, line and key; the command prints it as one line
    and exits 2, before anything is computed."""
    text = CONFIG.read_text()
    assert old in text
    path = tmp_path / "compare.toml"
    text = text.replace(old, new)
    line = next(i for i, row in enumerate(text.splitlines(), start=1) if new in row)
    path.write_text(text.replace('config = "', f'config = "{CONFIGS_DIR}/'))  # (same lines)
    with pytest.raises(ConfigError) as info:
        load_comparison(path)
    assert info.value.key == key and info.value.path == path and info.value.line == line
    result = CliRunner().invoke(main, ["compare", str(path), "--out", str(tmp_path / "out")])
    assert result.exit_code == 2 and "Traceback" not in result.output
    assert re.search(rf"{re.escape(str(path))}:{line}: \[{re.escape(key)}\]", result.output)
    assert not (tmp_path / "out").exists() or not any((tmp_path / "out").iterdir())


def test_a_loop_named_with_a_trailing_newline_is_refused(tmp_path):
    """A loop's name names a table and a file: letters, digits, _ and - only, the whole name
    (a quoted TOML key may end in a newline, which `$` of a regular expression lets through)."""
    text = CONFIG.read_text()
    assert "[compare.environments.eye]" in text
    path = tmp_path / "compare.toml"
    path.write_text(text.replace("[compare.environments.eye]", '[compare.environments."eye\\n"]')
                    .replace('config = "', f'config = "{CONFIGS_DIR}/'))
    with pytest.raises(ConfigError, match="must be letters, digits, _ or -") as info:
        load_comparison(path)
    assert info.value.key == "compare.environments.eye\n"


def test_a_config_without_compare_is_its_own_loop_and_a_tdpa_channel_is_refused(tmp_path):
    """Any system config can be compared: without [compare], its own loop with every design and the
    defaults. A loop whose channel is already a TdpaChannel is refused (the tdpa design puts it in)."""
    comparison = load_comparison(CONFIGS_DIR / "eye_surgery.toml")
    assert [loop.name for loop in comparison.loops] == ["eye_surgery"] and comparison.designs == tuple(DESIGNS)
    assert comparison.loops[0].b == 10.0 and comparison.settings["seeds"] == (1, 2, 3, 4)
    with pytest.raises(ConfigError, match="needs a DelayChannel") as info:
        load_comparison(CONFIGS_DIR / "variants" / "eye_tdpa_wave.toml")
    assert info.value.key == "components.channel.fmu"
    # behind the PD slave the eye is not passive (delta_e = -0.465): no certified family to compare
    with pytest.raises(ConfigError, match="certified family is empty") as info:
        load_comparison(CONFIGS_DIR / "variants" / "eye_pd.toml")
    assert info.value.key == "compare.designs"
    assert load_comparison(CONFIGS_DIR / "variants" / "eye_pd.toml", ['compare.designs=["wave", "none"]']).designs == (
        "wave", "none")


def _printed_design(line):
    """``(B, theta in rad, J)`` of a demo design line (B to 4 digits, theta to 0.01 deg)."""
    B = re.search(r"B = \[\[(\S+), (\S+)\], \[(\S+), (\S+)\]\]", line).groups()
    theta = float(re.search(r"theta = (\S+) deg", line).group(1))
    J = float(re.search(r"J = (\S+)$", line).group(1))
    return np.array([float(b) for b in B]).reshape(2, 2), np.radians(theta), J


def test_demo_prints_the_best_certified_design_beside_the_papers(fmus, tmp_path):
    """telecosim demo on the shipped eye (the physical device, hand and device at step/10): the
    sampled-certified optimum of [optimize]'s class (symmetric/signed), the paper's eq. (4) optimum
    and the most transparent sampled-certified design; |Z_h| co-simulated against eq. (7) (0.1 %);
    the paper's J is the eq. (4) optimiser's (1e-5: 6 printed digits), the certified one costs at
    least as much (one constraint more) and is the J of its printed M (1e-3: B printed to 4
    digits); the stability section against the sampled loop and the certificate computed here:
    the paper's design refused and growing at 20 steps round trip (rho printed to 1e-7), the
    certified one (as printed) decaying at every tried delay."""
    from orchestrator.analysis.certificate import certify, sides
    from orchestrator.optimization import certified_optimum, design_assignments, design_values

    result = CliRunner().invoke(main, ["demo", "--out", str(tmp_path)])
    assert result.exit_code == 0, result.output
    lines = result.output.splitlines()
    assert 'the haptic device as built (hsi.scheme = "zoh": force held by the DAC)' in lines[0]
    certified = next(line for line in lines
                     if line.startswith("  certified:        symmetric/signed B under the sampled certificate"))
    assert any(line.startswith("  the paper's:      eq. (4) optimum, symmetric/signed B") for line in lines)
    best = next(line for line in lines if line.startswith("  most transparent: sampled-certified"))
    rows = [line.split() for line in lines if line[:11].strip().replace(".", "").isdigit()]
    assert len(rows) == 5 and all(len(row) == 14 for row in rows)  # w, |Z_e|, 4 designs x 3
    decays = ["decays" in line for line in lines if "rho = " in line]
    for row in rows:  # co-simulated |Z_h| equals eq. (7) for the designs whose loop decays (0.1 %)
        for i in (i for i, ok in enumerate(decays) if ok):
            assert abs(float(row[2 + 3 * i]) / float(row[3 + 3 * i]) - 1) < 1e-3
    eye = LOOPS["eye"]
    case = case_of("eye")
    paper = certified_optimum(case.env, case.T, "symmetric", "signed", 100.0, case.grid)
    felt = {line[:19].strip(): float(line.split()[-3]) for line in lines if line.startswith("  ") and "%" in line}
    J = [felt["certified"], felt["the paper's"]]
    assert J[1] == pytest.approx(paper.J, rel=1e-5) and J[0] >= paper.J * (1 - 1e-6)
    B, theta, J_printed = _printed_design(certified)
    assert J_printed == pytest.approx(J[0], rel=1e-5)
    M = rotation(theta) @ B
    assert cost_from(M, prepare(case.env, case.grid, case.T)) == pytest.approx(J[0], rel=1e-3)
    assert _printed_design(best)[2] <= J[0]

    def loop(values, N=20):
        sets = [f"{k}={v!r}" for k, v in design_assignments(values).items()]
        sets += [f"components.channel.T1={N // 2 * 1e-3!r}", f"components.channel.T2={(N - N // 2) * 1e-3!r}"]
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            return load_system(eye, sets)

    stability = lines[lines.index(next(line for line in lines if line.startswith("stability (rho"))):]
    printed = {line.split(":")[0].strip(): float(re.search(r"rho = (\S+):", line).group(1)) for line in stability[1:4]}
    paper_system = loop(design_values(paper.B, paper.theta))
    rho = sampled_loop(paper_system).spectral_radius()
    assert rho > 1 and printed["the paper's"] == pytest.approx(rho, abs=1e-7)
    assert not certify(paper.M, sides(paper_system)).certified
    assert "GROWS" in stability[2] and "refused by the sampled certificate" in stability[2]
    for N in (1, 7, 20, 64, 200):
        assert sampled_loop(loop(design_values(B, theta), N)).spectral_radius() < 1, N
    assert "certified for every whole-step delay" in stability[1] and "certified for every" in stability[3]
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["steps"] == 10000 and summary["channel_passive"]


def test_static_stiffness_of_an_interior_family_member(tmp_path):
    """Where the family's optimum lies inside (survey case A of docs/reproduction.md:
    Z_e = 0.01026 s + 3.007 + 6.345/s, T = 45.7 ms), K_h(0) is that of a line of impedance
    beta = b + c in series with the spring, beta read off the rows of M (relative 1e-9)."""
    from orchestrator.compare import measures
    from orchestrator.compare.measures import peak_band
    from orchestrator.experiment.designs import apply

    overrides = ["components.environment.m=0.01026", "components.environment.b=3.007",
                 "components.environment.k=6.345", "components.channel.T1=0.02285",
                 "components.channel.T2=0.02285", 'compare.designs=["family", "wave_optimal"]']
    path = tmp_path / "case_a.toml"
    text = CONFIG.read_text()
    path.write_text(text[:text.index("[compare.environments.section5]")] + "[output]\ndir = \"out/case_a\"\n")
    comparison = load_comparison(path, overrides)
    loop = comparison.loops[0]
    found = {}
    for name in comparison.designs:
        applied = apply(loop.doc, loop.system, comparison.recipe(name, loop), loop.case, loop.supply, loop.prepared)
        found[name] = (applied, measures.frequency(applied, loop, peak_band(loop)))
    family, f = found["family"]
    assert loop.name == "case_a" and f["J"] == pytest.approx(151.21, rel=1e-4)
    assert f["J"] < found["wave_optimal"][1]["J"] == pytest.approx(158.84, rel=1e-4)
    M = family.M
    beta = (M[0, 0] / M[0, 1] - M[1, 0] / M[1, 1]) / 2
    c = beta - M[0, 0] / M[0, 1]
    assert 0.5 * 3.007 < c < 0.6 * 3.007            # inside: c = 0.556 delta_e
    assert f["static_stiffness"] == pytest.approx(6.345 / (1 + 6.345 * 0.0457 / (2 * beta)), rel=1e-9)
