"""Evaluation: bag analysis and the Monte Carlo."""

import os
import re
import signal
import subprocess
from pathlib import Path

import numpy as np
import pytest
from helpers import BIN, assert_no_graph_left, heli_sil, rows, wait_for

from heli_sil.evaluation.analysis import analyze_bag, read_trajectory

FIXTURES = Path(__file__).resolve().parent / "fixtures" / "rosbag2_reference"  # see its README


def write_rosbags_bag(path: Path, n: int, theta_err: float, psi_err: np.ndarray) -> None:
    """A bag written by the independent `rosbags` library: states and references."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore
    ts = get_typestore(Stores.ROS2_JAZZY)
    t = ts.types
    js, jt = t["sensor_msgs/msg/JointState"], t["trajectory_msgs/msg/JointTrajectory"]
    pt, hdr = t["trajectory_msgs/msg/JointTrajectoryPoint"], t["std_msgs/msg/Header"]
    stamp, dur = t["builtin_interfaces/msg/Time"], t["builtin_interfaces/msg/Duration"]
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        c_js = w.add_connection("/joint_states", js.__msgtype__, typestore=ts)
        c_ref = w.add_connection("/reference", jt.__msgtype__, typestore=ts)
        for k in range(n):
            t = k * 10_000_000
            h = hdr(stamp=stamp(sec=t // 10**9, nanosec=t % 10**9), frame_id="")
            ref = np.array([0.1 * np.sin(k / 50), 0.2 * np.cos(k / 70)])
            state = js(header=h, name=["pitch", "roll", "yaw"],
                       position=np.array([ref[0] - theta_err, 0.0, ref[1] - psi_err[k]]),
                       velocity=np.array([]), effort=np.array([]))
            point = pt(positions=ref, velocities=np.zeros(2), accelerations=np.zeros(2),
                       effort=np.array([]), time_from_start=dur(sec=0, nanosec=0))
            traj = jt(header=h, joint_names=["pitch", "yaw"], points=[point])
            w.write(c_js, t, ts.serialize_cdr(state, js.__msgtype__))
            w.write(c_ref, t, ts.serialize_cdr(traj, jt.__msgtype__))


def test_mae_of_a_synthetic_bag_written_by_rosbags_has_the_known_answer(tmp_path):
    n = 400
    psi_err = np.where(np.arange(n) % 2 == 0, 0.02, -0.04)  # |e| averages 0.03 rad
    write_rosbags_bag(tmp_path / "syn", n, theta_err=0.01, psi_err=psi_err)
    report = analyze_bag(tmp_path / "syn")
    assert report.error is None
    assert report.samples == n
    assert report.mae_theta_deg == pytest.approx(np.rad2deg(0.01), rel=1e-9)
    assert report.mae_psi_deg == pytest.approx(np.rad2deg(0.03), rel=1e-9)
    assert "lacks /voltages" in report.warnings


@pytest.mark.parametrize("name", ["talker.mcap", "only_topics.mcap"])
def test_real_rosbag2_bags_are_read_and_what_is_missing_is_said(name):
    report = analyze_bag(FIXTURES / name)
    assert report.error is not None and "lacks /joint_states, /reference" in report.error
    if name == "talker.mcap":
        assert "(has: /rosout, /topic)" in report.error  # every message was read


def test_gaps_are_reported_and_the_rest_is_analysed(tmp_path):
    n = 300
    write_rosbags_bag(tmp_path / "full", n, 0.01, np.full(n, 0.02))
    # drop samples 100..149 from a copy by re-writing only the others
    from rosbags.highlevel import AnyReader
    from rosbags.rosbag2 import StoragePlugin, Writer
    with AnyReader([tmp_path / "full"]) as r, \
            Writer(tmp_path / "gappy", version=9, storage_plugin=StoragePlugin.MCAP) as w:
        conns = {c.topic: w.add_connection(c.topic, c.msgtype, typestore=r.typestore)
                 for c in r.connections}
        for c, t, raw in r.messages():
            if not 100 * 10_000_000 <= t < 150 * 10_000_000:
                w.write(conns[c.topic], t, raw)
    report = analyze_bag(tmp_path / "gappy")
    assert report.samples == 250
    assert any("gap: no /joint_states from t = 0.990 s to 1.500 s (50 samples)" in w
               for w in report.warnings), report.warnings
    assert report.mae_theta_deg == pytest.approx(np.rad2deg(0.01))


@pytest.mark.parametrize("reference_ahead", [False, True])
def test_a_truncated_bag_is_analysed_up_to_its_last_complete_record(tmp_path, reference_ahead):
    """Cut at 60 %: the samples up to there count, and the warning says where they end.

    ``reference_ahead``: the reference's chunks logged first with their (later) stamps, as
    the reference node sends its horizon at start; the log time then runs ahead of the run.
    """
    from rclpy.serialization import serialize_message
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

    from heli_sil.contract.rosbag import BagWriter, qos_profile_dict
    from heli_sil.ros.common import joint_state, to_time
    bag = tmp_path / "cut"
    with BagWriter(bag, chunk_size=4096) as w:
        w.add_topic("/joint_states", "sensor_msgs/msg/JointState", [qos_profile_dict()])
        w.add_topic("/reference", "trajectory_msgs/msg/JointTrajectory", [qos_profile_dict()])
        def reference(k: int) -> None:
            ref = JointTrajectory(joint_names=["pitch", "yaw"])
            ref.header.stamp = to_time(k * 10_000_000)
            ref.points = [JointTrajectoryPoint(positions=[0.01 * (k % 7), 0.0])]
            w.write("/reference", serialize_message(ref), k * 10_000_000)
        if reference_ahead:
            for k in range(0, 2000, 2):  # half the horizon up front, half along the run
                reference(k)
        for k in range(2000):
            t = k * 10_000_000
            w.write("/joint_states", serialize_message(joint_state(
                t, ["pitch", "roll", "yaw"], position=np.array([0.0, 0.0, 0.0]))), t)
            if not reference_ahead or k % 2:
                reference(k)
    whole = read_trajectory(bag)
    mcap = bag / "cut_0.mcap"
    mcap.write_bytes(mcap.read_bytes()[: int(mcap.stat().st_size * 0.6)])
    (bag / "metadata.yaml").unlink()
    report = analyze_bag(bag)
    assert report.error is None
    assert any("cut off mid-write" in w for w in report.warnings), report.warnings
    assert any("recorder did not finish" in w for w in report.warnings)
    assert 500 < report.samples < 2000
    # where it ends: the last paired sample, not the last record's log time
    traj = read_trajectory(bag)
    end_s = traj.stamp_ns[-1] * 1e-9
    assert any(f"the paired samples end at t = {end_s:.3f} s" in w for w in report.warnings), \
        report.warnings
    n = report.samples
    np.testing.assert_array_equal(traj.stamp_ns, whole.stamp_ns[:n])
    expected = np.rad2deg(np.abs(whole.reference_rad[:n, 0]).mean())
    assert report.mae_theta_deg == pytest.approx(expected)


def _break_metadata(bag: Path, how: str) -> None:
    meta = bag / "metadata.yaml"
    text = meta.read_text()
    if how == "cut off":  # rosbag2 writes it last: a killed recorder leaves the start
        meta.write_text(text[: text.index("relative_file_paths")] + "relative_file_paths: [b")
    elif how == "empty":
        meta.write_text("")
    elif how == "not a mapping":
        meta.write_text("- rosbag2_bagfile_information\n")
    else:  # names a file that is not there (the MCAP file was renamed)
        (mcap,) = bag.glob("*.mcap")
        mcap.rename(bag / "renamed.mcap")


@pytest.mark.parametrize("how", ["cut off", "empty", "not a mapping", "names files not there"])
def test_a_bag_with_broken_metadata_is_read_from_its_mcap_file_and_says_so(tmp_path, how):
    bag = tmp_path / "b"
    write_rosbags_bag(bag, 200, 0.01, np.full(200, 0.02))
    _break_metadata(bag, how)
    traj = read_trajectory(bag)
    assert len(traj.stamp_ns) == 200 and len(traj.notes) == 1, traj.notes
    assert "metadata.yaml" in traj.notes[0] and "without it" in traj.notes[0]
    res = heli_sil("analyze", str(bag), timeout=120)
    assert res.returncode == 0 and "Traceback" not in res.stdout + res.stderr, res.stderr
    said = [ln for ln in res.stdout.splitlines() if "metadata.yaml" in ln]
    assert said == [f"    warning: {traj.notes[0]}"], res.stdout
    assert re.search(r"200\s+1\.99\s+0\.572958\s+1\.145916", res.stdout), res.stdout


def run_mc(*args, timeout=300):
    return heli_sil("montecarlo", "--no-progress", *args, timeout=timeout)


def test_montecarlo_is_deterministic(tmp_path):
    a = run_mc("--runs", "3", "--duration", "3", "--seed", "5", "--out", str(tmp_path / "a"))
    b = run_mc("--runs", "3", "--duration", "3", "--seed", "5", "--out", str(tmp_path / "b"))
    c = run_mc("--runs", "3", "--duration", "3", "--seed", "6", "--out", str(tmp_path / "c"))
    assert a.returncode == b.returncode == c.returncode == 0, a.stderr
    assert rows(tmp_path / "a") == rows(tmp_path / "b")
    assert rows(tmp_path / "a") != rows(tmp_path / "c")
    table_a = a.stdout.splitlines()[:3]
    assert table_a == b.stdout.splitlines()[:3]


def test_in_process_and_through_graph_agree_and_an_interrupted_run_resumes(tmp_path):
    local = run_mc("--runs", "2", "--duration", "2", "--seed", "9", "--out", str(tmp_path / "l"))
    assert local.returncode == 0, local.stderr
    out = tmp_path / "g"
    args = [str(BIN / "heli-sil"), "montecarlo", "--no-progress", "--runs", "2", "--duration",
            "2", "--seed", "9", "--through-graph", "--jobs", "1", "--out", str(out)]
    graphs_tmp = tmp_path / "tmp"  # the session graph's files: which processes are its own
    graphs_tmp.mkdir()
    proc = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=dict(os.environ, TMPDIR=str(graphs_tmp)))
    csv_path = out / "runs.csv"
    assert wait_for(lambda: proc.poll() is not None or (
        csv_path.exists() and len(csv_path.read_text().splitlines()) >= 2), 120, 0.1)
    assert proc.poll() is None, proc.communicate()  # a row is in and the study still runs
    # a supervisor's stop after the first finished run: as Ctrl-C (the same path), the graph
    # goes down with it and the rows stay
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=90)
    assert proc.returncode == 143 and "interrupted (SIGTERM)" in err, err
    assert_no_graph_left(graphs_tmp)
    if len(rows(out)) == 4:  # the short runs all finished first: cut back as an interrupt would
        lines = csv_path.read_text().splitlines(keepends=True)
        csv_path.write_text("".join(lines[:3]))
    first = rows(out)
    assert 1 <= len(first) < 4
    resumed = subprocess.run(args, capture_output=True, text=True, timeout=300)
    assert resumed.returncode == 0, resumed.stderr
    graph = rows(out)
    assert len(graph) == 4 and set(first) <= set(graph)  # kept, not redone
    for g, p in zip(graph, rows(tmp_path / "l"), strict=True):
        assert g[:3] == p[:3]
        assert g[3] == pytest.approx(p[3], abs=1e-9) and g[4] == pytest.approx(p[4], abs=1e-9)
    bags = sorted(p.name for p in (out / "bags").iterdir() if p.is_dir())
    assert bags == ["nnpd_0000", "nnpd_0001", "pid_0000", "pid_0001"]
    assert all((out / "bags" / b / "metadata.yaml").exists() for b in bags)


def test_resume_refuses_other_settings(tmp_path):
    assert run_mc("--runs", "2", "--duration", "1", "--out", str(tmp_path / "x")).returncode == 0
    other = run_mc("--runs", "3", "--duration", "1", "--out", str(tmp_path / "x"))
    assert other.returncode == 2 and "holds a Monte Carlo with other settings" in other.stderr



def drawn_columns(image, colour):
    """The share of an RGB(A) image's pixel columns in which ``colour`` is drawn (within 0.1
    of it in each channel: lines are antialiased)."""
    import matplotlib.colors as mcolors
    near = np.abs(image[..., :3] - np.array(mcolors.to_rgb(colour))).max(axis=-1) < 0.1
    return near.any(axis=0).mean()


def test_report_files_exist_and_figures_are_real_images(tmp_path):
    import json

    import matplotlib.image as mpimg
    out = tmp_path / "rep"
    res = heli_sil("report", "--runs", "3", "--duration", "16",
                   "--out", str(out), "--sensitivity", "--sensitivity-runs", "2",
                   "--no-progress", timeout=600)
    assert res.returncode == 0, res.stderr
    report = out / "report"
    table = json.loads((report / "table1.json").read_text())["table"]
    assert table["pid"]["theta"]["n"] == 3 and table["nnpd"]["psi"]["n"] == 3
    md = (report / "table1.md").read_text()
    assert "| PID | 3 |" in md and "| NNPD | 3 |" in md and "±" in md
    text = (report / "report.md").read_text()
    assert "mass_step.interpretation" in text  # the assumptions are listed
    versus = (report / "table1_vs_paper.md").read_text()
    assert "| PID | 2.6283 | 0.5832 |" in versus and "| NNPD | 0.7428 | 0.6149 |" in versus
    assert "`paper` θ" in versus and "`paper_calibrated` θ" in versus
    assert "## The calibration study" in text and "(calibration_study.md)" in text
    assert "What stands in the way" not in text  # the study has its own file (issue 38)
    study = (report / "calibration_study.md").read_text()
    assert study.startswith("# The calibration study") and "What stands in the way" in study
    # Table 1's reading beside it: the ratios to the paper's means and the reason
    assert "**Reading Table 1.**" in versus and "the period moves ψ more than" in versus
    sens = json.loads((report / "sensitivity.json").read_text())
    assert any("infeasible" in r for r in sens)  # 17.8 % of the body mass
    assert all("ratio_theta" in r for r in sens if "infeasible" not in r)
    # each figure draws its lines across the plot in their colours: the PID's (tab:blue) and
    # the NNPD's (tab:red) path and time series, both motors' volts (C0, C1) in figure 7. A
    # line spans over half the image's pixel columns (the legend's swatch alone, 3 %).
    for name, colours in (("fig4_path_of_point_c", ("tab:blue", "tab:red")),
                          ("fig5_generalized_coordinates", ("tab:blue", "tab:red")),
                          ("fig6_tracking_errors", ("tab:blue", "tab:red")),
                          ("fig7_control_inputs", ("C0", "C1"))):
        image = mpimg.imread(report / "figures" / f"{name}.png")
        assert image.shape[0] > 300 and image.shape[1] > 500
        for colour in colours:
            assert drawn_columns(image, colour) > 0.5, (name, colour)
