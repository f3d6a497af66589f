"""Live parameter changes in the bag (issue 38): /parameter_events recorded, MAE split at them.

A run paced at real time; 2 s in, the NNPD's F gain is set live (``heli-sil param set``,
what ``ros2 param set`` does). The bag holds the standard rcl_interfaces/ParameterEvent at the
sample it came at, and ``analyze`` reports two segments of the NNPD: before and after.
"""

import json

from graph_run import GraphRun, cli, wait_until_answering
from helpers import heli_sil

from heli_sil.evaluation.analysis import analyze_bag


def test_a_live_parameter_change_is_in_the_bag_and_splits_the_mae(tmp_path):
    from heli_sil.tools.orchestrator import DomainLease

    lease = DomainLease()
    domain = str(lease.domain_id)
    bag = tmp_path / "bag"
    # 20 s at real time: the change must land inside the run even when `param set` takes
    # 9 s to start beside busy loops (it came at 11.3 s of a 12 s run so)
    with GraphRun("--controller", "nnpd", "--duration", "20", "--domain-id", domain, "--bag",
                  str(bag), "--param", "lockstep_speed_limit=1", lease=lease) as run:
        lease.release()  # the run holds it now
        wait_until_answering(domain, "nnpd_controller", 200)
        done = cli(domain, "param", "set", "/nnpd_controller", "nnpd.f_gain", "10.0")
        assert done.returncode == 0 and "Set parameter successful" in done.stdout, done
        assert run.wait(120) is not None and run.proc.returncode == 0, "".join(run.lines)
    report = analyze_bag(bag)
    changes = [c for c in report.parameter_changes if c["node"] == "/nnpd_controller"]
    assert [c["names"] for c in changes] == [["nnpd.f_gain"]], report.parameter_changes
    at = changes[0]["time_s"]
    assert 2.0 <= at <= 19.0, at  # the sample it came at, simulated time
    segments = [s for s in report.segments if s["controller"] == "nnpd_controller"]
    assert len(segments) == 2, report.segments
    before, after = segments
    assert before["parameters_changed"] is None
    assert after["parameters_changed"] == "/nnpd_controller: nnpd.f_gain"
    assert abs(after["from_s"] - at) < 0.011 and before["to_s"] < after["from_s"]
    assert before["samples"] + after["samples"] == report.samples
    table = heli_sil("analyze", str(bag))
    assert "(after /nnpd_controller: nnpd.f_gain)" in table.stdout, table.stdout
    out = json.loads(heli_sil("analyze", "--json", str(bag)).stdout)
    assert out[0]["parameter_changes"][0]["names"] == ["nnpd.f_gain"] or any(
        c["names"] == ["nnpd.f_gain"] for c in out[0]["parameter_changes"])
