"""Bags that say what they are (issue 38): ``report --bags`` goes by what each bag records.

Three short lockstep runs through the graph, once for the module: a PID run, an NNPD run and
a run that swaps from the PID to the NNPD half-way. Given the NNPD's bag first, the report
takes each as the controller it records and says so; a swap bag, or two bags of one
controller, are refused with the reason. A bag without run info is told by its commands'
writer.
"""

import shutil

import pytest
from helpers import heli_sil

from heli_core.config import ConfigError
from heli_sil.evaluation.analysis import read_analysed
from heli_sil.evaluation.bag_labels import label_of, pid_and_nnpd


@pytest.fixture(scope="module")
def bags(tmp_path_factory):
    d = tmp_path_factory.mktemp("labels")
    for name, extra in (("pid", ("--controller", "pid")), ("nnpd", ("--controller", "nnpd")),
                        ("swap", ("--controller", "pid", "--swap-at", "0.5", "--swap-to",
                                  "nnpd"))):
        r = heli_sil("run", *extra, "--duration", "1", "--bag", str(d / name))
        assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    return d


def test_bags_given_in_the_other_order_are_taken_by_what_they_record(bags):
    labels, notes = pid_and_nnpd([bags / "nnpd", bags / "pid"])
    assert labels["pid"].path == bags / "pid" and labels["nnpd"].path == bags / "nnpd"
    assert labels["nnpd"].describe() == "nnpd, lockstep, 0.99 s"
    assert labels["pid"].read_from == "its run info"
    assert notes == [f"--bags given nnpd first: each taken as the controller it records "
                     f"({bags / 'nnpd'}: nnpd, lockstep, 0.99 s, its run info)"]
    labels, notes = pid_and_nnpd([bags / "pid", bags / "nnpd"])
    assert notes == [] and labels["pid"].trajectory is not None


def test_a_swap_bag_and_two_bags_of_one_controller_are_refused(bags):
    with pytest.raises(ConfigError, match=r"a bag with a swap in it \(pid_controller -> "
                                          r"nnpd_controller at t = 0\.\d\d s\) is not one "
                                          r"controller's run"):
        pid_and_nnpd([bags / "swap", bags / "nnpd"])
    with pytest.raises(ConfigError, match="--bags needs one pid and one nnpd run, got .*pid, "
                                          "lockstep.*pid, lockstep"):
        pid_and_nnpd([bags / "pid", bags / "pid"])


def test_a_bag_without_run_info_is_told_by_its_commands_writer(bags, tmp_path):
    bare = tmp_path / "bare"
    bare.mkdir()
    shutil.copy(next((bags / "nnpd").glob("*.mcap")), bare / "nnpd.mcap")  # no metadata.yaml
    report, traj = read_analysed(bare)
    label = label_of(bare, report, traj)
    assert (label.controller, label.mode, label.read_from) == ("nnpd", None,
                                                               "its commands' writer")


def test_the_report_labels_reversed_bags_right_and_names_their_mode(bags, tmp_path):
    out = tmp_path / "rep"
    r = heli_sil("report", "--bags", str(bags / "nnpd"), str(bags / "pid"), "--runs", "2",
                 "--duration", "1", "--out", str(out), "--no-progress", timeout=600)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    assert "note: --bags given nnpd first" in r.stderr, r.stderr
    text = (out / "report" / "report.md").read_text()
    assert f"| PID | bag {bags / 'pid'} (pid, lockstep, 0.99 s; from its run info) |" in text
    assert f"| NNPD | bag {bags / 'nnpd'} (nnpd, lockstep, 0.99 s; from its run info) |" in text
    r = heli_sil("report", "--bags", str(bags / "swap"), str(bags / "pid"), "--runs", "2",
                 "--duration", "1", "--out", str(tmp_path / "rep2"), "--no-progress")
    assert r.returncode == 2 and "a bag with a swap in it" in r.stderr, r.stderr
    assert len(r.stderr.strip().splitlines()) == 1, r.stderr


def test_analyze_of_a_directory_of_bags_lists_and_analyses_each(bags):
    r = heli_sil("analyze", str(bags))
    assert r.returncode == 0, r.stdout + r.stderr
    assert r.stderr.strip() == f"{bags}: a directory of 3 bags, each analysed: nnpd, pid, swap"
    assert "no metadata.yaml" not in r.stdout + r.stderr
    assert len([ln for ln in r.stdout.splitlines() if ln.startswith(str(bags))]) == 3
