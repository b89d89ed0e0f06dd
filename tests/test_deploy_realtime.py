"""The eye loop split over loopback in real time with the links' emulation (the show's path,
orchestrator.deploy.show, for 1.5 s): one clock on one machine, so the true clock offset is 0
and the two ends must measure the same one-way delay, the emulated one (docs/deploy.md, "The
clock offset"). Every figure is checked against the recorded rows and the emulation's seeded
draws, recomputed here (tests/test_fmu_link.py: emulation_draw); nothing is timed.

The bounds (RFC 5905, section 8, with one clock): a kept sample pairs the peer's DATA q, sent
at T1 and released at T2, with this end's DATA p, sent at T3 and released here at T4; each leg
is its drawn extra delay (>= D = emulate_delay) plus the wait for the receiving end's step
(>= 0), so rtt = (T2 - T1) + (T4 - T3) >= 2 D, and the offset (T2 - T1 - (T4 - T3)) / 2 lies
within rtt / 2 - D of 0. The delay the link reports is the true one plus its offset estimate,
so a delivered packet's is at least its drawn extra less that bound, and on the mean above it by
at most that bound, the wait for the step (a step h plus the receiving half's largest lateness)
and the loopback's own transit (allowed 1 ms)."""

import numpy as np
import pytest

from orchestrator.deploy.show import show
from orchestrator.results import read

from test_deploy_lockstep import free_ports
from test_fmu_link import emulation_draw

pytestmark = pytest.mark.slow  # two processes paced for 1.5 s

D, J, LOSS, SEED, H = 0.01, 0.002, 0.02, 1, 0.001  # the eye loop's T1 = T2, the show's jitter


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    out = tmp_path_factory.mktemp("show")
    figures = show(out, seconds=1.5, mode="realtime", jitter=J, loss=LOSS, seed=SEED, names=["eq4"],
                   network=free_ports())["eq4"]
    return figures, read(out / "eq4")


@pytest.mark.parametrize("side", ["operator", "patient"])
def test_the_clock_offset_on_one_machine_is_within_its_bound_of_zero(run, side):
    figures, joined = run
    assert figures["status"] == "ok", figures["failed"]
    rtt = joined[f"{side}:channel.rtt"].to_numpy()
    offset = joined[f"{side}:channel.offset"].to_numpy()
    timed = rtt > 0
    assert timed.mean() > 0.9  # the first round trip within the first 10 % of the run
    assert np.all(rtt[timed] >= 2 * D - 1e-9)  # never below the emulated round trip
    assert np.all(np.abs(offset[timed]) <= rtt[timed] / 2 - D + 1e-9)


@pytest.mark.parametrize("side", ["operator", "patient"])
def test_each_end_measures_the_emulated_delay_of_its_draws(run, side):
    figures, joined = run
    k = np.arange(len(joined))
    age, delay = (joined[f"{side}:channel.{s}"].to_numpy() for s in ("age", "delay"))
    rtt, received = (joined[f"{side}:channel.{s}"].to_numpy() for s in ("rtt", "received"))
    # the rows that deliver a packet, after a round trip before it (the bound of the estimate
    # any packet of the step was corrected with: the kept rtt only falls)
    new = np.flatnonzero((np.diff(received, prepend=0.0) > 0) & (np.roll(rtt, 1) > 0))
    new = new[new > 0]
    seq = (k - age)[new].astype(int)
    draws = [emulation_draw(SEED, int(s), D, J, LOSS) for s in seq]
    assert not any(lost for lost, _ in draws)  # what is delivered is never a packet drawn lost
    extra = np.array([e for _, e in draws])
    bound = rtt[new - 1] / 2 - D  # |offset| of any estimate in that step
    assert np.all(delay[new] >= extra - bound - 1e-9)
    late = figures["lateness_max_s"][side] or 0.0
    wait = H + late + 1e-3
    # the mean: emulate_delay + jitter / 2, moved by which draws were delivered (the stale are
    # the late ones: computed from the draws) and by at most the offset's bound and the wait
    drawn = extra.mean()
    assert abs(drawn - (D + J / 2)) < J / 4  # the premise: the selection moves it by less
    mean = delay[new].mean()
    assert drawn - bound.max() - 1e-9 <= mean <= drawn + bound.max() + wait, (mean, drawn, bound.max(), wait)
    link = figures["link"][side]
    assert abs(link["delay_mean"] - (D + J / 2)) <= abs(drawn - (D + J / 2)) + bound.max() + wait
