import re
import subprocess
import sys
from pathlib import Path

import pytest
from helpers import heli_sil

from heli_sil.tools.cli import build_parser, main

MAE_LINE = re.compile(r"^mae_theta_deg=\d+\.\d+ mae_psi_deg=\d+\.\d+$")


def test_simulate_prints_the_mae_line_last_and_writes_the_trajectory(tmp_path):
    out = tmp_path / "traj.csv"
    res = heli_sil("simulate", "--controller", "pid", "--duration", "1", "--seed", "2",
                  "--out", str(out))
    assert res.returncode == 0, res.stderr
    assert MAE_LINE.match(res.stdout.strip().splitlines()[-1])
    lines = out.read_text().splitlines()
    assert lines[0].startswith("time_s,theta_rad,phi_rad,psi_rad,theta_ref_rad")
    assert len(lines) == 101


def test_the_main_job_in_process_writes_its_report_and_ends_with_the_nnpd_mae_line(tmp_path):
    """--runs and --out are honoured in-process too: the same report as through the graph."""
    out = tmp_path / "paper"
    res = heli_sil("paper", "--in-process", "--runs", "4", "--sensitivity-runs", "2",
                  "--duration", "5", "--no-progress", "--out", str(out))
    assert res.returncode == 0, res.stderr
    lines = res.stdout.strip().splitlines()
    assert MAE_LINE.match(lines[-1]), lines
    assert lines[-2].startswith("nnpd ") and lines[-2].endswith(lines[-1])
    report = out / "report"
    written = sorted(p.name + ("/" if p.is_dir() else "") for p in report.iterdir())
    assert {"report.md", "table1.md", "table1_vs_paper.md", "table1.json", "sensitivity.md",
            "figures/"} <= set(written), written
    assert f"report written under {report} ({', '.join(written)})" in res.stdout
    assert "in-process, 4 runs" in (report / "table1.md").read_text()
    assert "**Reading Table 1.** `paper` takes the paper's words" in res.stdout  # make run's


def test_every_subcommand_has_help(capsys):
    for argv in (["--help"], ["simulate", "--help"], ["scenario", "--help"],
                 ["scenario", "show", "--help"], ["paper", "--help"]):
        with pytest.raises(SystemExit) as exc:
            build_parser().parse_args(argv)
        assert exc.value.code == 0
        assert "usage:" in capsys.readouterr().out


def test_a_file_that_cannot_be_read_is_a_clear_error(tmp_path, capsys):
    """(An unknown controller and a negative duration: tests/test_user_errors.py.)"""
    assert main(["simulate", "--controller", "pid", "--scenario", str(tmp_path / "x.yaml")]) == 2
    assert "cannot read" in capsys.readouterr().err


def test_scenario_show_prints_hover_and_gain():
    res = heli_sil("scenario", "show")
    assert res.returncode == 0, res.stderr
    assert "hover voltage per motor: before +2.353 V, after +2.772 V" in res.stdout
    assert "rest angle at 0 V: -27.50 deg" in res.stdout
    assert "rule 'rests on its table at 0 V': holds" in res.stdout
    assert "closed-loop poles" in res.stdout


def test_a_whole_number_for_a_plant_setting_in_seconds_is_taken():
    """`--param lockstep_wait_s=60`: YAML reads an int, which rclpy refuses for a double
    parameter (the plant would exit 2); the run's parameter file holds 60.0, and leaves
    counts ints."""
    from heli_sil.tools.orchestrator import RunRequest, graph_spec, node_parameters
    req = RunRequest(controller="pid", mode="lockstep", seed=0, scenario_file=Path("x.yaml"),
                     bag_dir=Path("b"), duration_s=1.0, domain_id=None, run_info="{}",
                     overrides={"lockstep_wait_s": 60, "min_clock_subscribers": 2})
    values, _ = node_parameters(req, graph_spec(req))
    got = {k: values[k] for k in ("lockstep_wait_s", "min_clock_subscribers")}
    assert got == {"lockstep_wait_s": 60.0, "min_clock_subscribers": 2}
    assert isinstance(got["lockstep_wait_s"], float) and isinstance(got["min_clock_subscribers"],
                                                                     int)


def test_recording_other_topics_derives_their_writer_counts():
    """`--param topics=[...]` alone: the recorder's min_publishers follow those topics (one
    count per topic), as they follow the default ones."""
    from heli_sil.tools.orchestrator import RunRequest, graph_spec, node_parameters
    req = RunRequest(controller="nnpd", mode="lockstep", seed=0, scenario_file=Path("x.yaml"),
                     bag_dir=Path("b"), duration_s=1.0, domain_id=None, run_info="{}",
                     overrides={"topics": ["/joint_states", "/voltages", "/nnpd/nn_voltages"]})
    _, per_node = node_parameters(req, graph_spec(req))
    assert per_node["recorder"]["topics"] == ["/joint_states", "/voltages", "/nnpd/nn_voltages"]
    assert per_node["recorder"]["min_publishers"] == [1, 1, 1]
    req.overrides["min_publishers"] = [0, 0, 0]  # said by the user: kept
    _, per_node = node_parameters(req, graph_spec(req))
    assert per_node["recorder"]["min_publishers"] == [0, 0, 0]


def test_a_standby_starts_the_other_controller_inactive_with_no_swap_scheduled():
    """`run --standby nnpd`: both controllers, the NNPD inactive, for a swap by hand."""
    from heli_sil.tools.orchestrator import RunRequest, graph_spec, node_parameters
    req = RunRequest(controller="pid", mode="lockstep", seed=0, scenario_file=Path("x.yaml"),
                     bag_dir=Path("b"), duration_s=1.0, domain_id=None, run_info="{}",
                     swap_to="nnpd")
    spec = graph_spec(req)
    assert [d.name for d in spec.controllers()] == ["pid_controller", "nnpd_controller"]
    _, per_node = node_parameters(req, spec)
    assert per_node["nnpd_controller"]["autostart"] == "inactive"
    assert "autostart" not in per_node["pid_controller"]  # active, its default
    assert not any(k.startswith("swap.") for c in ("pid_controller", "nnpd_controller")
                   for k in per_node[c])


@pytest.mark.parametrize("argv, message", [
    (["--standby", "pid"], "--standby pid is the controller already running"),
    (["--standby", "nnpd", "--swap-at", "3", "--swap-to", "nnpd"],
     "--standby and --swap-to both start the other controller"),
    (["--swap-to", "nnpd"], "--standby starts the other controller for a swap by hand")])
def test_a_standby_that_cannot_be_is_refused(argv, message):
    res = heli_sil("run", "--controller", "pid", *argv)
    assert res.returncode == 2 and message in res.stderr, res.stderr


def test_the_ros_commands_start_without_the_model():
    """`heli-sil topic`, `node`, `param`, `diagnostics` and `swap` need rclpy, not Numba or
    SciPy: the model is imported by the commands that use it (1.3 s of the CLI's start)."""
    code = ("import sys; from heli_sil.tools.cli import build_parser; build_parser(); "
            "print(sorted(m for m in ('numba', 'scipy', 'heli_core.scenario', 'heli_core.model')"
            " if m in sys.modules))")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=120)
    assert res.returncode == 0 and res.stdout.strip() == "[]", res.stdout + res.stderr


def test_the_bench_cpu_table_shows_a_node_absent_from_a_run_as_a_dash_not_nan():
    from heli_sil.tools.bench import cpu_table
    text = cpu_table({"nnpd": {"heli_plant": 300.0, "nnpd_controller": 340.0},
                      "pid": {"heli_plant": 290.0, "pid_controller": float("nan")}})
    assert "nan" not in text
    rows = {ln.split()[0]: ln.split()[1:] for ln in text.splitlines()[2:-1]}
    assert rows["nnpd_controller"] == ["340.0", "-"] and rows["pid_controller"] == ["-", "-"]
    assert text.splitlines()[-2].split()[-2:] == ["640.0", "290.0"]  # whole graph
