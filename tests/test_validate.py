"""``heli-sil validate``: Table 1 predicted on a parameter set against Table 1 measured on a rig.

The comparison (heli_sil.evaluation.validation) with made-up MAEs; the dress-rehearsal
driver's motor model against its closed forms and its two truths against their rules; one
small run end to end with the driver (examples/rig_driver/actuated_rig_driver.py) in the
plant's place, and the same comparison from its bags.
"""

import dataclasses
import importlib.util
import json
import math
import sys
from pathlib import Path

import pytest
import yaml
from helpers import heli_sil

from heli_core.scenario import load_scenario, with_parameter_set
from heli_sil.evaluation.validation import (
    RunMae,
    Validation,
    ValidationError,
    ValidationSettings,
    format_table,
    validate,
)

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "examples" / "rig_driver"
SETTINGS = ValidationSettings(parameter_set="quanser_body_heavy", scenario="paper",
                              plant_cmd="driver", seed=0, duration_s=None, tolerance=0.10)


def driver_module():
    spec = importlib.util.spec_from_file_location("actuated_rig_driver",
                                                  EXAMPLE / "actuated_rig_driver.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def runs(controller, maes, failures=()):
    return [RunMae(controller, i, 100 + i, *(m if i not in failures else (None, None)),
                   failure="driver died" if i in failures else None)
            for i, m in enumerate(maes)]


def test_the_figures_are_the_means_and_their_relative_error():
    measured = runs("pid", [(1.0, 4.0), (3.0, 6.0)]) + runs("nnpd", [(2.0, 2.0), (2.0, 2.0)])
    predicted = runs("pid", [(1.1, 4.0), (3.1, 3.0)]) + runs("nnpd", [(2.2, 1.8), (2.3, 1.7)])
    v = validate(SETTINGS, measured, predicted)
    got = {(f.controller, f.axis): f for f in v.figures}
    assert list(got) == [("pid", "theta"), ("pid", "psi"), ("nnpd", "theta"), ("nnpd", "psi")]
    assert got["pid", "theta"].measured_mean_deg == pytest.approx(2.0)
    assert got["pid", "theta"].predicted_mean_deg == pytest.approx(2.1)
    assert got["pid", "theta"].relative_error == pytest.approx(0.05)
    assert got["pid", "psi"].relative_error == pytest.approx(-0.3)
    assert got["nnpd", "theta"].relative_error == pytest.approx(0.125)
    assert got["nnpd", "psi"].relative_error == pytest.approx(-0.125)
    assert [f.within for f in got.values()] == [True, False, False, False]
    assert not v.all_within
    table = format_table(v)
    assert "+5.0%" in table and "-30.0%" in table and table.splitlines()[-1].startswith(
        "1 of 4 figures within 10%")


def test_the_tolerance_is_inclusive_and_all_within_needs_every_figure():
    settings = dataclasses.replace(SETTINGS, tolerance=0.125)  # exact in binary, as are these
    measured = runs("pid", [(2.0, 4.0)])
    inside = validate(settings, measured, runs("pid", [(2.25, 3.5)]))  # +12.5 %, -12.5 %
    assert inside.all_within and all(f.within for f in inside.figures)
    outside = validate(settings, measured, runs("pid", [(2.2501, 3.5)]))
    assert [f.within for f in outside.figures] == [False, True] and not outside.all_within


def test_a_run_that_failed_on_the_rig_is_left_out_of_both_means_and_fails_its_figures():
    measured = runs("pid", [(1.0, 4.0), (9.0, 9.0), (3.0, 6.0)], failures=(1,))
    predicted = runs("pid", [(1.0, 4.0), (50.0, 50.0), (3.0, 6.0)])
    v = validate(SETTINGS, measured, predicted)
    assert [f.predicted_mean_deg for f in v.figures] == pytest.approx([2.0, 5.0])
    assert [f.relative_error for f in v.figures] == pytest.approx([0.0, 0.0])
    assert [(f.runs, f.failed_runs, f.within) for f in v.figures] == [(2, 1, False)] * 2
    assert "1 of 3 runs failed on the rig" in format_table(v)


def test_every_measured_run_needs_its_predicted_twin_and_a_run_its_mae_or_failure():
    with pytest.raises(ValidationError, match="without a predicted run"):
        validate(SETTINGS, runs("pid", [(1.0, 1.0)]), runs("nnpd", [(1.0, 1.0)]))
    with pytest.raises(ValidationError, match="its MAE or a failure"):
        RunMae("pid", 0, 1, 1.0, 2.0, failure="both")
    with pytest.raises(ValidationError, match="tolerance"):
        ValidationSettings("s", "paper", None, None, None, tolerance=0.0)


def test_the_json_reads_back_with_no_nan_in_it():
    measured = runs("pid", [(1.0, 1.0)], failures=(0,))
    v = validate(SETTINGS, measured, runs("pid", [(1.0, 1.0)]))
    text = v.to_json()
    assert "NaN" not in text and json.loads(text)["all_within"] is False
    back = Validation.from_json(text)
    assert back.settings == v.settings and back.measured == v.measured
    assert math.isnan(back.figures[0].measured_mean_deg)
    with pytest.raises(ValidationError, match="not a validation.json"):
        Validation.from_json('{"settings": {}}')


def exact_mean(d, w0, target, motors, n=20000):
    """The sub-step's mean of w + c w|w| by the midpoint rule on the exact w(t)."""
    tau, c, h = motors.lag_time_constant_s, motors.thrust_curvature_per_v, 1e-3
    total = 0.0
    for j in range(n):
        w = target + (w0 - target) * math.exp(-(j + 0.5) * h / n / tau)
        total += w + c * w * abs(w)
    return total / n


@pytest.mark.parametrize("w0, target", [(0.0, 2.0), (2.5, 2.5), (1.0, -1.5), (0.01, -5.0),
                                        (-0.3, 0.5), (-2.0, -1.0)])
def test_the_drivers_motor_substep_is_its_closed_form(w0, target):
    d = driver_module()
    motors = d.Motors(0.06, 0.25, 0.06)
    w1, mean = d.motor_substep(w0, target, 1e-3, motors)
    assert w1 == pytest.approx(target + (w0 - target) * math.exp(-1e-3 / 0.06), abs=1e-15)
    assert mean == pytest.approx(exact_mean(d, w0, target, motors), rel=1e-7, abs=1e-12)


def test_the_drivers_dead_band_and_hover_command_invert_its_curve():
    import numpy as np
    d = driver_module()
    assert d.dead_band(np.array([0.2, -0.2, 1.0, -3.0]), 0.25).tolist() == [0, 0, 0.75, -2.75]
    truth = d.load_truth(EXAMPLE / "lighter.yaml")
    v = d.hover_command_volts(truth)
    w = v - truth.motors.dead_band_volts
    c = truth.motors.thrust_curvature_per_v
    assert w + c * w * w == pytest.approx(
        d.Rig.from_params(truth.values).hover_volts(), rel=1e-12)


@pytest.mark.parametrize("name", ["lighter", "heavier"])
def test_both_dress_rehearsal_truths_rest_on_their_table_and_hover_inside_4_volts(name):
    d = driver_module()
    truth = d.load_truth(EXAMPLE / f"{name}.yaml")
    loaded = with_parameter_set(load_scenario("paper", check=False), "quanser_body_heavy")
    rules = d.truth_rules(truth, loaded)
    assert all(ok for _, ok, _ in rules), rules
    for added in (0.0, loaded.added_mass_kg()):
        assert 0.0 < d.hover_command_volts(truth, added) < d.HOVER_LIMIT_VOLTS
    nominal = loaded.parameters.params
    ratio = truth.values.body_mass_kg / nominal.body_mass_kg
    assert (ratio < 1.0) == (name == "lighter")
    data = yaml.safe_load((EXAMPLE / f"{name}.yaml").read_text())
    sections = [*data["values"].values(), *data["friction"].values(), *data["motors"].values()]
    assert all("dress-rehearsal truth" in v["source"] for v in sections)


def test_a_bad_input_is_refused_in_one_line_before_any_graph(tmp_path):
    driver = f"{sys.executable} {EXAMPLE / 'actuated_rig_driver.py'}"
    for args, message in (
            (["--plant-cmd", "no-such-driver --x", "--parameter-set", "quanser_body_heavy"],
             "no executable 'no-such-driver'"),
            (["--plant-cmd", f"{sys.executable} {tmp_path / 'gone.py'}", "--parameter-set",
              "quanser_body_heavy"], "no file"),
            (["--plant-cmd", driver, "--parameter-set", "no_such_set"],
             "unknown parameter set 'no_such_set'"),
            (["--parameter-set", "quanser_body_heavy"], "give one of --plant-cmd")):
        r = heli_sil("validate", *args, "--out", str(tmp_path / "v"), timeout=60)
        assert r.returncode == 2, r.stdout + r.stderr
        assert message in r.stderr and len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert not (tmp_path / "v").exists()


def test_a_small_validation_on_the_dress_rehearsal_driver_end_to_end(tmp_path):
    driver = (f"{sys.executable} {EXAMPLE / 'actuated_rig_driver.py'} --truth "
              f"{EXAMPLE / 'lighter.yaml'}")
    out = tmp_path / "v"
    r = heli_sil("validate", "--plant-cmd", driver, "--parameter-set", "quanser_body_heavy",
                 "--runs", "1", "--controllers", "pid", "--duration", "5", "--out", str(out),
                 timeout=120)
    assert r.returncode in (0, 1), r.stdout + r.stderr
    assert "controller   axis" in r.stdout and "figures within 10%" in r.stdout, r.stdout
    v = Validation.from_json((out / "validation.json").read_text())
    assert (r.returncode == 0) == v.all_within
    assert [(f.controller, f.axis) for f in v.figures] == [("pid", "theta"), ("pid", "psi")]
    (run,) = v.measured
    assert run.failure is None and (out / "measured" / "pid_0" / "metadata.yaml").exists()
    assert math.isfinite(run.mae_theta_deg) and math.isfinite(run.mae_psi_deg)
    assert v.predicted[0].seed == run.seed and v.settings.duration_s == 5.0
    log = (out / "measured" / "pid_0.log").read_text()
    assert "actuated rig driver" in log
    again = heli_sil("validate", "--from-bags", str(out), "--out", str(tmp_path / "again"),
                     timeout=60)
    assert again.returncode == r.returncode, again.stdout + again.stderr
    redone = Validation.from_json((tmp_path / "again" / "validation.json").read_text())
    assert redone.figures == v.figures and redone.settings.plant_cmd is None
