"""A user's controller in Table 1: the Monte Carlo through the graph with external controllers,
failed runs with their reasons, resume, and the paired report with its figures (issue 14)."""

import csv
import math
import sys
from pathlib import Path

from helpers import heli_sil

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "examples" / "lqr_feedforward" / "lqr_feedforward_controller.py"

# answers like a hover controller, but at state 10 sends NaN (rejected) or exits (a crash)
FAULTY = '''
import os
import sys
import rclpy
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
rclpy.init()
node = rclpy.create_node("faulty_controller")
qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
pub = node.create_publisher(JointState, "/voltages", qos)
pending, seen = [], [0]
def answer(state=None):
    if state is not None:
        pending.append(state)
    while pending and pub.get_subscription_count() >= int(os.environ["HELI_SIL_MIN_SUBSCRIBERS"]):
        s = pending.pop(0)
        seen[0] += 1
        if seen[0] == 10 and sys.argv[1] == "crash":
            sys.exit(3)
        theta = s.position[list(s.name).index("pitch")]
        v = float("nan") if seen[0] == 10 else 2.35 - 8.0 * theta
        cmd = JointState(name=["front_motor", "rear_motor"], effort=[v, v])
        cmd.header.stamp = s.header.stamp
        pub.publish(cmd)
node.create_subscription(JointState, "/joint_states", answer, qos)
node.create_timer(0.05, answer)
try:
    rclpy.spin(node)
except KeyboardInterrupt:
    pass
'''


def montecarlo(out, faulty):
    py = sys.executable
    return heli_sil(
        "montecarlo", "--through-graph", "--runs", "2", "--duration", "3", "--jobs", "1",
        "--no-progress", "--out", str(out), "--controllers", "pid",
        "--label", "lqr_ff", "--controller-cmd", f"{py} {EXAMPLE}",
        "--label", "nan_once", "--controller-cmd", f"{py} {faulty} nan",
        "--label", "crasher", "--controller-cmd", f"{py} {faulty} crash", timeout=600)


def test_external_controllers_run_on_the_same_seeds_and_failures_are_reported(tmp_path):
    faulty = tmp_path / "faulty.py"
    faulty.write_text(FAULTY)
    out = tmp_path / "mc"
    res = montecarlo(out, faulty)
    assert res.returncode == 0, res.stdout + res.stderr
    with (out / "runs.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    by = {(r["controller"], int(r["run"])): r for r in rows}
    assert sorted(by) == [(c, i) for c in ("crasher", "lqr_ff", "nan_once", "pid")
                          for i in range(2)]
    for i in range(2):  # one seed per run index, whoever controls
        assert len({by[(c, i)]["seed"] for c in ("pid", "lqr_ff", "nan_once", "crasher")}) == 1
        ok = by[("lqr_ff", i)]
        assert ok["failure"] == "" and 0 < float(ok["mae_theta_deg"]) < 5
        assert by[("nan_once", i)]["failure"] == ("1 samples missing; commands rejected "
                                                  "{'non_finite': 1}")
        crash = by[("crasher", i)]["failure"]
        assert "the controller exited: exit 3 before the end of the run" in crash, crash
        assert math.isnan(float(by[("crasher", i)]["mae_theta_deg"]))
    table = res.stdout
    assert "failed" in table and "failed: crasher run 0" in table
    assert [ln.split()[0:2] for ln in table.splitlines()[1:5]] == [
        ["pid", "2"], ["lqr_ff", "2"], ["nan_once", "0"], ["crasher", "0"]]
    # a resume with the same settings keeps every row, the failed ones too
    again = montecarlo(out, faulty)
    assert again.returncode == 0, again.stderr
    assert "8 runs in" in again.stdout and "graph" not in again.stderr
    with (out / "runs.csv").open() as fh:
        assert len(list(csv.DictReader(fh))) == 8
    rep = heli_sil("report", "--montecarlo", str(out), timeout=300)
    assert rep.returncode == 0, rep.stdout + rep.stderr
    report = out / "report"
    paired = (report / "paired.md").read_text()
    assert "| lqr_ff | PID | 2 |" in paired and "crasher 2" in paired
    md = (report / "report.md").read_text()
    assert "| lqr_ff | 2 | 0 |" in md and "| crasher | 0 | 2 |" in md
    assert "## Failed runs" in md and "nan_once run 1" in md
    for fig in ("fig4_path_of_point_c", "fig5_generalized_coordinates", "fig6_tracking_errors",
                "fig7_control_inputs", "fig8_per_run_mae_vs_pid"):
        assert (report / "figures" / f"{fig}.png").stat().st_size > 10_000, fig
