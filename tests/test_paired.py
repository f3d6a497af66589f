"""Paired statistics over the same seeds (heli_sil.evaluation.paired), and the failed-run rules."""

import numpy as np
import pytest

from heli_sil.evaluation.montecarlo import failed, table
from heli_sil.evaluation.paired import (
    bootstrap_mean_ci,
    paired_differences,
    paired_markdown,
    paired_table,
)


def rows_of(controller, maes, failures=()):
    return [{"controller": controller, "run": i, "seed": 100 + i, "mae_theta_deg": repr(float(t)),
             "mae_psi_deg": repr(float(p)), "failure": "crashed" if i in failures else ""}
            for i, (t, p) in enumerate(maes)]


def test_a_shift_shared_by_every_run_is_found_exactly_and_inside_its_interval():
    rng = np.random.default_rng(1)
    base = rng.uniform(1.0, 3.0, size=(200, 2))  # a large spread between runs...
    rows = rows_of("pid", base) + rows_of("mine", base - [0.2, -0.1])  # ...the same shift
    th, ps = paired_differences(rows, "mine", "pid", seed=0)
    assert th.n_pairs == ps.n_pairs == 200
    assert th.mean_diff_deg == pytest.approx(-0.2) and ps.mean_diff_deg == pytest.approx(0.1)
    # no spread in the differences: the interval collapses onto the shift
    assert th.ci_low_deg == pytest.approx(-0.2) and th.ci_high_deg == pytest.approx(-0.2)
    assert th.fraction_better == 1.0 and ps.fraction_better == 0.0


def test_the_bootstrap_interval_covers_the_mean_as_often_as_it_says():
    # 95 % intervals of the mean of N(0.3, 1) samples of 60: about 95 of 100 cover 0.3
    rng = np.random.default_rng(7)
    covered = 0
    for _ in range(100):
        d = rng.normal(0.3, 1.0, size=(60, 2))
        lo, hi = bootstrap_mean_ci(d, np.random.default_rng(0), resamples=2000)
        covered += int(lo[0] <= 0.3 <= hi[0])
    assert 88 <= covered <= 100


def test_failed_runs_are_counted_never_paired_or_averaged():
    pid = rows_of("pid", [(1.0, 2.0)] * 10)
    mine = rows_of("mine", [(0.5, 1.0)] * 10, failures={2, 5})
    for r in mine:
        if r["failure"]:
            r["mae_theta_deg"] = r["mae_psi_deg"] = "nan"
    rows = pid + mine
    assert failed(rows, ("pid", "mine")) == {"pid": 0, "mine": 2}
    t = table(rows, ("pid", "mine"))
    assert t["mine"]["theta"].n == 8 and t["mine"]["theta"].mean == 0.5
    th, _ = paired_differences(rows, "mine", "pid", seed=0)
    assert th.n_pairs == 8 and th.mean_diff_deg == -0.5
    text = paired_markdown(paired_table(rows, ("pid", "mine"), seed=0),
                           failed(rows, ("pid", "mine")))
    assert "| mine | PID | 8 |" in text and "mine 2" in text


def test_the_same_rows_give_the_same_interval_and_other_controllers_do_not_move_it():
    rng = np.random.default_rng(3)
    rows = (rows_of("pid", rng.uniform(1, 2, (50, 2))) + rows_of("a", rng.uniform(1, 2, (50, 2)))
            + rows_of("b", rng.uniform(1, 2, (50, 2))))
    one = paired_differences(rows, "a", "pid", seed=5)
    assert one == paired_differences(rows, "a", "pid", seed=5)
    assert one == [d for d in paired_table(rows, ("pid", "a", "b"), seed=5)
                   if d.controller == "a" and d.baseline == "pid"]
    assert one != paired_differences(rows, "a", "pid", seed=6)
