"""Every subcommand ends a user error with one clear line and a non-zero exit, no traceback.

Bad input of each kind a user can give: files that are not what they should be (YAML,
bags, a Monte Carlo directory), values out of range, unknown names, a domain in use.
Each case runs the installed ``heli-sil`` as a user would.
"""

from __future__ import annotations

import json
import re
import subprocess
from pathlib import Path

import pytest
import yaml
from helpers import BIN, heli_sil

from heli_core.errors import HeliSilError
from heli_core.scenario import default_scenario_path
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
    "simulate, bad parameter value": ("simulate", "--controller", "nnpd", "--param",
                                      "nnpd.f_gain=abc"),  # run's: tests/test_typed_params.py
    "run, unknown parameter": ("run", "--controller", "nnpd", "--param", "no.such=1"),
    "simulate, unknown parameter": ("simulate", "--controller", "nnpd", "--param",
                                    "disturbance.valeu=0.01"),
    "simulate, a node's parameter": ("simulate", "--controller", "nnpd", "--param",
                                     "startup_timeout_s=5"),
    "montecarlo, unknown parameter": ("montecarlo", "--runs", "2", "--no-progress", "--out",
                                      "{d}/mc_unknown", "--param", "no.such=1"),
    "scenario show, unknown parameter": ("scenario", "show", "--param", "no.such=1"),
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


REMEDIES = {  # a scenario file that a rule refuses: (edit, the --param its refusal names)
    "disturbance lifts the body": (lambda d: d["disturbance"]["value"].update(value=1.0),
                                   r"remedy: --param (disturbance\.value=[\d.]+),"),
    "roll beyond the margin": (lambda d: d["reference"]["radius_yaw_deg"].update(value=32.0),
                               r"remedy: --param (hover_margin_fraction=0\.\d\d) \("),
}


@pytest.mark.parametrize("case", sorted(REMEDIES))
def test_a_refused_scenario_runs_with_the_param_its_refusal_names(tmp_path, case):
    """Refused naming its remedy; with that --param it runs (simulate, montecarlo, scenario
    show); the same name misspelt is refused in one line, before the scenario's rules.

    Through the graph the nodes check the file with their own settings only: `run` hands
    them a copy of the scenario file with the --param written in."""
    edit, remedy = REMEDIES[case]
    data = yaml.safe_load(default_scenario_path().read_text())
    edit(data)
    path = tmp_path / "refused.yaml"
    path.write_text(yaml.safe_dump(data))
    simulate = ("simulate", "--controller", "nnpd", "--duration", "1", "--scenario", str(path))
    res = heli_sil(*simulate)
    assert res.returncode == 2 and f"{path}: refused: " in res.stderr, res.stderr
    found = re.search(remedy, res.stderr)
    assert found, res.stderr
    res = heli_sil(*simulate, "--param", found[1])
    assert res.returncode == 0, res.stderr
    assert res.stdout.strip().splitlines()[-1].startswith("mae_theta_deg=")
    res = heli_sil("montecarlo", "--runs", "2", "--duration", "1", "--no-progress",
                   "--scenario", str(path), "--out", str(tmp_path / "mc"), "--param", found[1])
    assert res.returncode == 0, res.stderr
    settings = json.loads((tmp_path / "mc" / "montecarlo.json").read_text())["settings"]
    name, value = found[1].split("=")
    assert settings["overrides"] == [[name, float(value)]]
    res = heli_sil("scenario", "show", "--scenario", str(path), "--param", found[1])
    assert res.returncode == 0 and "BROKEN" not in res.stdout, res.stdout
    # through the graph: the nodes get a copy of the file with the --param in it
    bag = tmp_path / "bag"
    res = heli_sil("run", "--controller", "pid", "--scenario", str(path), "--param", found[1],
                   "--duration", "1", "--bag", str(bag))
    assert res.returncode == 0, res.stdout[-2000:] + res.stderr[-2000:]
    meta = yaml.safe_load((bag / "metadata.yaml").read_text())
    info = json.loads(meta["rosbag2_bagfile_information"]["custom_data"]["heli_sil_run_info"])
    ran = yaml.safe_load(Path(info["scenario_file"]).read_text())
    leaf = ran
    for key in name.split("."):
        leaf = leaf[key]
    assert leaf["value"] == float(value) and "--param" in leaf["reason"], leaf
    typo = name.replace(".", "_") if "." in name else name + "s"
    res = heli_sil(*simulate, "--param", f"{typo}={value}")
    assert res.returncode == 2 and "Traceback" not in res.stderr, res.stderr
    assert res.stderr.strip().splitlines() == [
        f"heli-sil: error: unknown scenario setting(s) in --param: {typo} "
        "(`heli-sil scenario show` lists them)"], res.stderr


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
    assert "without --domain-id a run takes a free one" in res.stderr  # the way out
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
