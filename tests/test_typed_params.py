"""Values checked where they are typed (issue 38): --param and params files, before any start.

An integer for a double is converted as a node needs it; a wrong type, a value outside the
range the nodes declare or a design the controllers would refuse ends ``heli-sil run`` with one
``heli-sil: error:`` line and exit 2 before any process starts. A node that still refuses at
start-up ends the run at once (no readiness timeout, nothing to land) with its reason last.
"""

import math
import select
import subprocess
import time

import pytest
from helpers import BIN, heli_sil, node_env

from heli_core.config import ConfigError
from heli_sil.contract.parameter_types import FLOAT_RANGES, typed


def test_an_integer_for_a_double_is_converted_and_other_types_are_refused():
    assert typed("nnpd.f_gain", 10, 20.0) == 10.0 and isinstance(typed("nnpd.f_gain", 10, 20.0),
                                                                  float)
    assert typed("lqr.r_weights", [5, 6], [5.0, 5.0]) == [5.0, 6.0]
    assert all(isinstance(v, float) for v in typed("lqr.r_weights", [5, 6.5], [5.0, 5.0]))
    assert typed("nnpd.n_hidden", 12, 10) == 12
    for name, value, default, words in (
            ("nnpd.f_gain", "abc", 20.0, "a string, but nnpd.f_gain is a double"),
            ("nnpd.f_gain", True, 20.0, "a bool, but nnpd.f_gain is a double"),
            ("nnpd.n_hidden", 2.5, 10, "a double, but nnpd.n_hidden is an integer"),
            ("lqr.r_weights", ["a"], [5.0, 5.0], "a string array, but lqr.r_weights is a "
             "double array"),
            ("nnpd.f_gain", math.nan, 20.0, "not a finite number")):
        with pytest.raises(ConfigError, match=words):
            typed(name, value, default)


@pytest.mark.parametrize("name", sorted(FLOAT_RANGES))
def test_each_declared_range_refuses_just_outside_and_takes_its_ends(name):
    lo, hi = FLOAT_RANGES[name]
    assert typed(name, lo, 1.0) == lo and typed(name, hi, 1.0) == hi
    for outside in (lo - max(abs(lo), 1.0) * 1e-6, hi * (1 + 1e-9) + 1e-12):
        with pytest.raises(ConfigError, match=f"{name}=.*outside the range the nodes declare"):
            typed(name, outside, 1.0)


@pytest.mark.faults
@pytest.mark.parametrize(("param", "words"), [
    ("nnpd.f_gain=-5", "--param nnpd.f_gain=-5: outside the range the nodes declare for it, "
                       "[1e-09, 1e+06]"),
    ("nnpd.f_gain=abc", "--param nnpd.f_gain='abc': a string, but nnpd.f_gain is a double"),
    ("nnpd.n_hidden=2.5", "a double, but nnpd.n_hidden is an integer"),
    ("lockstep_wait_s=true", "--param lockstep_wait_s=True: a bool, but lockstep_wait_s is a "
                             "double"),
    ("lqr.r_weights=[5.0, -1.0]", "--param lqr.r_weights=[5.0, -1.0]: R needs 2 weights > 0"),
])
def test_a_bad_value_ends_the_run_with_one_line_before_any_process_starts(tmp_path, param,
                                                                          words):
    r = heli_sil("run", "--controller", "nnpd", "--param", param, "--duration", "1", "--bag",
                 str(tmp_path / "bag"), timeout=60)
    assert r.returncode == 2, r.stdout + r.stderr
    assert r.stdout == "" and "started" not in r.stderr, r.stdout + r.stderr  # nothing ran
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("heli-sil: error:"), r.stderr
    assert words in lines[0], lines[0]
    assert not (tmp_path / "bag").exists()


def test_an_integer_for_a_double_runs(tmp_path):
    r = heli_sil("run", "--controller", "nnpd", "--param", "nnpd.f_gain=10", "--duration",
                 "0.5", "--bag", str(tmp_path / "bag"))
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    assert r.stdout.strip().splitlines()[-1].startswith("mae_theta_deg=")


@pytest.mark.faults
def test_a_node_that_refuses_at_start_ends_the_run_at_once_with_its_reason_last(tmp_path):
    """``autostart`` is the controller node's own setting: only the node checks it."""
    r = heli_sil("run", "--controller", "nnpd", "--param", "autostart=bogus", "--duration", "1",
                 "--bag", str(tmp_path / "bag"), timeout=120)
    assert r.returncode == 2, r.stdout[-2000:] + r.stderr[-2000:]
    last = r.stderr.strip().splitlines()[-1]
    assert last == ("heli-sil: error: nnpd_controller refused to start (exit 2): rejected "
                    "parameter: autostart must be active, inactive or unconfigured, got "
                    "'bogus'"), last
    # the plant was stopped while it waited for the graph: no readiness timeout, no landing
    assert "graph not ready" not in r.stderr + r.stdout
    assert "bring the body to rest" not in r.stderr + r.stdout
    assert "nnpd_controller died before the run began" in r.stdout + r.stderr


@pytest.mark.parametrize(("value", "refused"), [(10, False), (-5, True)])
def test_a_params_file_value_is_typed_as_the_cli_types_it(tmp_path, held_domain, value,
                                                          refused):
    params = tmp_path / "params.yaml"
    params.write_text(f"nnpd_controller:\n  ros__parameters:\n    nnpd.f_gain: {value}\n")
    proc = subprocess.Popen([str(BIN / "nnpd_controller_node"), "--ros-args", "--params-file",
                             str(params)], env=node_env(held_domain), text=True,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    lines: list[str] = []
    try:
        deadline = time.monotonic() + 120
        assert proc.stdout is not None
        while time.monotonic() < deadline:
            ready, _, _ = select.select([proc.stdout], [], [], 0.5)
            line = proc.stdout.readline() if ready else ""
            if ready and not line:  # it exited
                break
            lines.append(line)
            if "active: answering /joint_states" in line:  # up: it took the value
                break
        else:
            pytest.fail("neither up nor refused within 120 s: " + "".join(lines))
    finally:
        proc.terminate()
        rest, _ = proc.communicate(timeout=30)
    out = "".join(lines) + rest
    if not refused:
        assert "active: answering /joint_states" in out, out
        return
    assert proc.returncode == 2, out
    assert ("parameter nnpd.f_gain=-5: outside the range the nodes declare for it, "
            "[1e-09, 1e+06]") in out, out
