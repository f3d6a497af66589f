"""Every subcommand ends a user error with one clear line and a non-zero exit, no traceback.

Bad input of each kind a user can give: files that are not what they should be (YAML,
bags, a Monte Carlo directory), values out of range, unknown names, a domain in use.
Each case runs the installed ``heli-sil`` as a user would.
"""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

import pytest
from helpers import BIN, heli_sil

from heli_core.errors import HeliSilError
from heli_sil.tools.orchestrator import DomainLease


@pytest.fixture(scope="module")
def bad(tmp_path_factory) -> Path:
    """A folder of broken inputs."""
    d = tmp_path_factory.mktemp("bad")
    (d / "bad.yaml").write_text("not: [valid\n")
    (d / "list.yaml").write_text("- 1\n- 2\n")
    (d / "empty.mcap").write_bytes(b"")
    (d / "junk.mcap").write_bytes(bytes(range(256)) * 16)
    (d / "header_only.mcap").write_bytes(b"\x89MCAP0\r\n" + b"\x01" + bytes(20))
    (d / "not_a_bag").mkdir()
    for name, text in (("cut_meta", "rosbag2_bagfile_information:\n  version: 9\n  files: [x"),
                       ("empty_meta", ""), ("list_meta", "- 1\n"),
                       ("gone_files", "rosbag2_bagfile_information:\n  relative_file_paths:\n"
                                      "  - gone_files_0.mcap\n")):
        (d / name).mkdir()  # metadata.yaml only: nothing to fall back to
        (d / name / "metadata.yaml").write_text(text)
    mc = d / "mc_bad_json"
    mc.mkdir()
    (mc / "montecarlo.json").write_text("{not json")
    return d


CASES = {
    "simulate, broken YAML": ("simulate", "--controller", "nnpd", "--scenario", "{d}/bad.yaml"),
    "simulate, YAML not a mapping": ("simulate", "--controller", "nnpd", "--scenario",
                                     "{d}/list.yaml"),
    "simulate, unknown scenario": ("simulate", "--controller", "nnpd", "--scenario", "nope"),
    "simulate, negative duration": ("simulate", "--controller", "nnpd", "--duration", "-1"),
    "simulate, unknown controller": ("simulate", "--controller", "lqg"),
    "scenario show, broken YAML": ("scenario", "show", "--scenario", "{d}/bad.yaml"),
    "params, broken YAML": ("params", "--scenario", "{d}/bad.yaml"),
    "run, broken YAML": ("run", "--controller", "nnpd", "--scenario", "{d}/bad.yaml"),
    "run, bad parameter value": ("run", "--controller", "nnpd", "--param", "nnpd.f_gain=abc"),
    "run, unknown parameter": ("run", "--controller", "nnpd", "--param", "no.such=1"),
    "run, domain out of range": ("run", "--controller", "nnpd", "--domain-id", "300"),
    "run, remote controller without a domain": ("run", "--controller", "nnpd",
                                                "--remote-controller"),
    "run, netns with a user's controller": ("run", "--netns", "--controller-cmd", "true"),
    "controller, broken YAML": ("controller", "nnpd", "--domain-id", "5", "--scenario",
                                "{d}/bad.yaml"),
    "controller, no domain": ("controller", "pid"),
    "analyze, empty file": ("analyze", "{d}/empty.mcap"),
    "analyze, not MCAP": ("analyze", "{d}/junk.mcap"),
    "analyze, cut off before a message": ("analyze", "{d}/header_only.mcap"),
    "analyze, directory without a bag": ("analyze", "{d}/not_a_bag"),
    "analyze, missing path": ("analyze", "{d}/nowhere"),
    "analyze, cut-off metadata and no MCAP file": ("analyze", "{d}/cut_meta"),
    "analyze, empty metadata and no MCAP file": ("analyze", "{d}/empty_meta"),
    "analyze, metadata not a mapping, no MCAP file": ("analyze", "{d}/list_meta"),
    "analyze, metadata naming files not there": ("analyze", "{d}/gone_files"),
    "report, bag with cut-off metadata and no MCAP file": ("report", "--bags", "{d}/cut_meta",
                                                           "{d}/gone_files"),
    "report, bags that are not bags": ("report", "--bags", "{d}/junk.mcap", "{d}/not_a_bag"),
    "montecarlo, resume from a broken directory": ("montecarlo", "--out", "{d}/mc_bad_json",
                                                   "--runs", "2", "--no-progress"),
    "calibrate, broken YAML": ("calibrate", "--scenario", "{d}/bad.yaml", "--no-progress"),
    "paper, broken YAML": ("paper", "--scenario", "{d}/bad.yaml", "--no-progress"),
    "param set, not a value": ("param", "set", "/nobody", "x", "[1, a]", "--domain-id", "97"),
    "bench, bad option": ("bench", "lockstep", "--duration", "abc"),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_bad_input_ends_in_one_clear_line(bad, case):
    res = heli_sil(*(a.format(d=bad) for a in CASES[case]))
    assert res.returncode == 2, (res.returncode, res.stdout, res.stderr)
    assert "Traceback" not in res.stderr + res.stdout
    errors = [line for line in (res.stderr + res.stdout).splitlines() if "error" in line]
    assert errors, res.stderr  # says what is wrong ...
    assert all(len(line) < 400 for line in errors)  # ... in a line, not a dump


def test_broken_runs_table_is_refused_and_a_cut_off_last_line_redone(tmp_path):
    out = tmp_path / "mc"
    args = ("montecarlo", "--out", str(out), "--runs", "2", "--no-progress")
    assert heli_sil(*args).returncode == 0
    table = out / "runs.csv"
    lines = table.read_text().splitlines(keepends=True)
    table.write_text("".join(lines[:-1]) + lines[-1][:-9])  # the machine stopped mid-write
    res = heli_sil(*args)
    assert res.returncode == 0 and "cut off mid-write" in res.stderr, res.stderr
    assert len(table.read_text().splitlines()) == len(lines)  # redone, once
    rows = table.read_text().splitlines()
    table.write_text("\n".join([rows[0], "nnpd,0,1,nan,x", *rows[1:]]) + "\n")
    res = heli_sil(*args)
    assert res.returncode == 2 and "line 2 is not a run" in res.stderr
    assert "Traceback" not in res.stderr
    settings = json.loads((out / "montecarlo.json").read_text())["settings"]
    assert settings["runs"] == 2


def test_a_second_run_on_a_domain_in_use_is_refused():
    lease = DomainLease()  # what a first `heli-sil run` holds while it runs
    try:
        res = heli_sil("run", "--controller", "nnpd", "--duration", "1", "--domain-id",
                        str(lease.domain_id))
    finally:
        lease.release()
    assert res.returncode == 2, res.stdout + res.stderr
    assert f"ROS domain {lease.domain_id} is in use by another heli-sil run" in res.stderr
    assert "Traceback" not in res.stderr


def test_every_user_error_class_derives_from_the_one_base():
    from heli_core.config import ConfigError
    from heli_core.plant import PlantFault
    from heli_sil.contract.cdr import CdrError
    from heli_sil.contract.rosbag import BagError
    from heli_sil.contract.run_protocol import RunProtocolError
    from heli_sil.evaluation.montecarlo import MonteCarloError
    from heli_sil.ros.common import GraphNotReady
    from heli_sil.ros.swap import SwapError
    from heli_sil.tools.hosts import NetnsError
    from heli_sil.tools.orchestrator import DomainInUse
    for cls in (ConfigError, PlantFault, CdrError, RunProtocolError, BagError, MonteCarloError,
                SwapError, DomainInUse, NetnsError, GraphNotReady):
        assert issubclass(cls, HeliSilError), cls


def test_a_plant_whose_graph_never_comes_says_what_it_lacks_not_a_rejected_parameter(
        held_domain):
    """Started by hand with no controller: after its startup_timeout_s, what it has and
    wants, exit 1; its /clock count is the hand-started graph's (none), so only /voltages."""
    import os
    done = subprocess.run([str(BIN / "heli_plant_node"), "--ros-args", "-p",
                           "startup_timeout_s:=1.0", "-p", "min_subscribers:=0"],
                          env={**os.environ, "ROS_DOMAIN_ID": str(held_domain)},
                          capture_output=True, text=True, timeout=60)
    assert done.returncode == 1, done.stdout + done.stderr
    assert ("error: graph not ready after 1.0 s; matched (have, want): {'/voltages': (0, 1)}"
            in done.stderr), done.stderr
    assert "rejected parameter" not in done.stderr and "Traceback" not in done.stderr
