"""The soak benchmark's 2-minute version, with loose bounds (the 30-minute goals are for an
idle machine: `heli-sil bench soak`; this checks that it runs and nothing grows or slips
grossly on a loaded one)."""

from __future__ import annotations

import re

import pytest

from heli_sil.tools.bench import bench_soak
from heli_sil.tools.inspection_load import run_beside_load

pytestmark = [pytest.mark.faults, pytest.mark.soak]


def test_a_two_minute_soak_loses_nothing_grossly_and_grows_no_memory():
    text = bench_soak(2.0)
    print(text)  # the figures, for the log (pytest -rA shows them)
    m = re.search(r"(\d+) missing, (\d+) late, (\d+) samples at 0 V; loop jitter p50 ([\d.]+) "
                  r"ms, p99 ([\d.]+) ms", text)
    assert m, text
    missing, _late, zero_volt, _p50, p99 = (float(g) for g in m.groups())
    # Gross slips only: a controller that cannot keep up misses nearly every deadline. A
    # machine that holds the graph off the CPU for tens of ms misses some: CI's machine once
    # missed 158 of 12,000 (1.3 %; 40 plant overruns, up to 24 ms) where this one, idle,
    # misses none. The "machine over the run" line says what else took the CPU.
    assert missing <= 600, text  # <= 5 % of the 12,000 samples
    assert zero_volt <= 120, text  # <= 1 %: the command timeout (0 V) is the watchdog's
    assert p99 < 20.0, text
    rows = re.findall(r"^  (\S+)\s+([\d.]+)\s+([\d.]+)\s+([+-][\d.]+)$", text, re.M)
    assert {r[0] for r in rows} >= {"heli_plant_node", "nnpd_controller_node", "reference_node",
                                    "heli_recorder"}, text
    for name, _start, _end, growth in rows:
        assert float(growth) < 30.0, (name, text)  # MB over the two minutes


def test_a_real_time_run_beside_inspection_and_a_busy_loop_loses_no_command():
    # issue 38: `topic echo`, `topic hz` and `diagnostics` join the run's domain 10 s into it,
    # beside a busy loop on this 2-core machine; the plant must never time its commands out
    run = run_beside_load("nnpd", 60.0, busy_loops=1)
    print(run.summary.line())
    assert not run.tools_exited, run.output  # they watched the whole run
    rates = sorted(run.hz_rates_hz)  # and saw it: a tool that never matched is no load
    assert len(rates) >= 30 and 90.0 < rates[len(rates) // 2] < 110.0, rates
    assert run.summary.timeout_samples == 0, run.output
    assert run.summary.states == 6000
