"""The calibration study (heli-sil calibrate): its space, its one-at-a-time table, its search."""

import json
import re

import numpy as np
import pytest
from helpers import heli_sil

from heli_core.scenario import load_scenario, with_overrides
from heli_sil.evaluation.calibrate_space import (
    NNPD,
    PID,
    PLANT,
    controller_variant,
    one_at_a_time_alternatives,
)


def test_every_single_alternative_is_a_valid_change_of_the_paper(paper):
    rows = one_at_a_time_alternatives(paper)
    changed = {k for _, ov in rows for k in ov}
    for key in [*PLANT, *PID, *NNPD]:
        assert key in changed or key == "friction_scale"
    for c in ("pid", "nnpd"):  # each rate estimate of each controller has its own row
        assert {f"{c}.rate_estimate", f"{c}.derivative_cutoff_rad_s"} <= changed
    assert any(ov == {"reference.period_s": 120.0} for _, ov in rows)
    for label, ov in rows:
        if label != "mass_step.interpretation=body_mass_fraction":  # refused by the hover rule
            with_overrides(paper, ov)


def test_controller_variants_are_seeded_and_stay_in_their_space():
    a = [controller_variant("nnpd", np.random.default_rng(3)) for _ in range(2)]
    b = [controller_variant("nnpd", np.random.default_rng(3)) for _ in range(2)]
    assert a == b
    kinds = {controller_variant("pid", np.random.default_rng(i))["pid.rate_estimate"]
             for i in range(30)}
    assert kinds == {"first_order", "second_order", "backward_difference"}
    for i in range(30):
        v = controller_variant("pid", np.random.default_rng(i))
        if v["pid.rate_estimate"] == "first_order":
            assert 10.0 <= v["pid.derivative_cutoff_rad_s"] <= 100.0


def test_the_calibration_study_reports_its_readings_and_writes_a_scenario(tmp_path):
    """A small study end to end: one at a time, screened, refined, confirmed; the rules refuse
    what breaks them; the closest reading becomes a scenario file that loads and says what
    it is."""
    scenario = tmp_path / "calibrated.yaml"
    res = heli_sil("calibrate", "--oat-runs", "2", "--plants", "3", "--shapes", "2",
                   "--pid-variants", "2", "--nnpd-variants", "2", "--screen-runs", "2",
                   "--refine-best", "1", "--refine-shapes", "2", "--confirm-best", "2",
                   "--confirm-runs", "2", "--duration", "1", "--out", str(tmp_path / "cal"),
                   "--write-scenario", str(scenario), "--no-progress", timeout=600)
    assert res.returncode == 0, res.stdout + res.stderr
    result = json.loads((tmp_path / "cal" / "calibration.json").read_text())
    oat = result["one_at_a_time"]
    assert oat[0]["choice"] == "base" and len(oat) > 30
    body = next(r for r in oat if r["choice"] == "mass_step.interpretation=body_mass_fraction")
    assert body["refused"] == "hover inside the saturation margin"
    pid_only = next(r for r in oat if r["choice"] == "pid.feed_reference_rates=False")
    assert pid_only["means"]["nnpd"] == oat[0]["means"]["nnpd"]  # the NNPD is not rerun
    refused = sum(result["refused"].values())
    assert result["evaluated"] + 4 * refused >= 3 * 2 * 4  # every pairing, or its refusal
    best = result["best"][0]
    assert len(best["residuals"]) == 4 and best["score"] <= result["best"][-1]["score"]
    assert set(result["spread"]["paper"]) == {"variance", "std"}
    md = (tmp_path / "cal" / "calibration.md").read_text()
    assert md.index("One choice at a time") < md.index("Joint search")
    assert "What stands in the way" in md and "|S(jω)|" in md and "nn_voltages" in md
    loaded = load_scenario(scenario)
    assert loaded.scenario.name == "paper_calibrated"
    assert "CALIBRATION STUDY" in loaded.scenario.description
    assert loaded.scenario.reference.radius_yaw_deg == pytest.approx(
        best["shape"]["reference.radius_yaw_deg"])
    assert "calibration study" in loaded.reasons["reference.radius_yaw_deg"]
    assert scenario.with_suffix(".md").read_text() == md
    assert re.search(r"mae_theta_deg=\S+ mae_psi_deg=\S+$", res.stdout.strip())


def test_the_cli_defaults_are_the_studys():
    import dataclasses

    from heli_sil.evaluation.calibrate import CalibrationSettings
    from heli_sil.tools.cli.studies import CALIBRATION_COUNTS
    defaults = {f.name: f.default for f in dataclasses.fields(CalibrationSettings)}
    assert {n: d for n, (d, _) in CALIBRATION_COUNTS.items()} == {
        n: defaults[n] for n in CALIBRATION_COUNTS}
