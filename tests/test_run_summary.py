"""The plant's run summary as data (heli_sil.contract.run_summary): JSON, its line, problems."""

import json

import pytest

from heli_sil.contract.run_protocol import RunProtocolError, RunStatus
from heli_sil.contract.run_summary import Jitter, RunSummary, RunSummaryError

GOOD = RunSummary(states=4000, commands_applied=4000, missing=0, late=0, timeout_samples=0,
                  simulated_s=40.0, wall_s=9.1, steady_rate=452.4, cpu_us_per_sample=312.5)
BAD = RunSummary(states=4000, commands_applied=3000, missing=1000, late=2, timeout_samples=990,
                 rejected={"non_finite": 3, "names": 1}, simulated_s=40.0, wall_s=60.0,
                 jitter=Jitter(0.0123, 0.456, 2.5, 3, 0.042),
                 fault="plant fault at t = 12.34 s: non-finite state", fault_time_s=12.34)


def test_the_line_is_the_plants_done_line():
    assert GOOD.line() == (
        "done: 4000 states, 4000 commands applied, 0 missing, 0 late, 0 samples at 0 V "
        "(timeout), rejected 0; 40.00 s simulated in 9.10 s wall (4.4x real time); steady 452 "
        "samples/s (from state 100 on)")
    assert BAD.line() == (
        "done: 4000 states, 3000 commands applied, 1000 missing, 2 late, 990 samples at 0 V "
        "(timeout), rejected {'non_finite': 3, 'names': 1}; 40.00 s simulated in 60.00 s wall "
        "(0.7x real time); loop period jitter p50 0.012 ms, p99 0.456 ms, max 2.500 ms; 3 "
        "overruns (0.042 s slipped); stopped by a fault at t = 12.34 s")


def test_a_summary_goes_through_json_unchanged():
    for summary in (GOOD, BAD):
        again = RunSummary.from_json(summary.to_json())
        assert again == summary and again.line() == summary.line()
    assert list(RunSummary.from_json(BAD.to_json()).rejected) == ["non_finite", "names"]


def test_problems_say_what_went_wrong():
    assert GOOD.problems() is None
    assert BAD.problems() == ("1000 samples missing; 990 samples at 0 V (timeout); commands "
                              "rejected {'non_finite': 3, 'names': 1}; stopped by a fault at "
                              "t = 12.34 s")
    late_only = RunSummary(10, 10, 0, 3, 0)  # late answers were held, every sample applied
    assert late_only.problems() is None


@pytest.mark.parametrize("text, match", [
    ("not json", "not JSON"),
    ("[1, 2]", "must be a JSON object, got list"),
    ('{"states": 1}', r"missing \['commands_applied', 'late', 'missing', 'timeout_samples'\]"),
    (json.dumps({**GOOD.to_dict(), "colour": "red"}), r"unknown \['colour'\]"),
    (json.dumps({**GOOD.to_dict(), "missing": "0"}), "missing must be an integer, got '0'"),
    (json.dumps({**GOOD.to_dict(), "missing": True}), "missing must be an integer"),
    (json.dumps({**GOOD.to_dict(), "late": -1}), "late must be >= 0"),
    (json.dumps({**GOOD.to_dict(), "wall_s": None}), "wall_s must be a number, got None"),
    (json.dumps({**GOOD.to_dict(), "steady_rate": "fast"}), "steady_rate must be a number or "
                                                             "null"),
    (json.dumps({**GOOD.to_dict(), "rejected": {"names": 1.5}}), "rejected must map reasons"),
    (json.dumps({**GOOD.to_dict(), "jitter": {"p50_ms": 1}}), "jitter must be an object with"),
    (json.dumps({**BAD.to_dict(), "jitter": {**BAD.to_dict()["jitter"], "overruns": 0.5}}),
     "jitter.overruns must be an integer"),
])
def test_a_malformed_summary_is_refused_with_the_reason(text, match):
    with pytest.raises(RunSummaryError, match=match):
        RunSummary.from_json(text)


def test_the_done_report_carries_the_summary_as_an_object():
    done = RunStatus("heli_plant", 3, "done", outcome="fault", summary=BAD)
    text = done.to_json()
    assert json.loads(text)["summary"]["missing"] == 1000  # an object, not a line to parse
    assert RunStatus.from_json(text) == done
    broken = json.loads(text)
    broken["summary"]["states"] = "many"
    with pytest.raises(RunProtocolError, match="heli_plant's report: .*states must be an int"):
        RunStatus.from_json(json.dumps(broken))
    assert RunStatus.from_json(RunStatus("reference", 3, "done").to_json()).summary is None
    with pytest.raises(RunProtocolError, match="heli_plant's done report of run 4 carries no"):
        RunStatus("heli_plant", 4, "done").run_summary()
