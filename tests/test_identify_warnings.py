"""What ``identify`` says when its input is not what it was built for, and what it refuses.

Bad input ends in one line and exit 2 before anything is fitted (a held-out bag that is
missing, lacks /voltages or has nothing to predict); input it can fit but was not designed
for gives a ``warning:`` line (a bag without the excitation experiment, a mass step inside a
bag, an estimate output error leaves at its interval's edge, a scenario rule the identified
set breaks); only an unphysical set is refused. The bags here are written in-process (a
closed loop of ``heli_core.simulate`` or a body on its table) with rosbags: no graph.
"""

import json
import re
from dataclasses import replace

import numpy as np
import pytest
import yaml

from heli_core.excitation import ExcitationReference
from heli_core.identify import estimate as est
from heli_core.identify import output_error as oe
from heli_core.identify.regressor import PHYSICAL_NAMES, PhysicalMap
from heli_core.scenario import load_scenario
from heli_core.simulate import simulate
from heli_sil.contract.run_params import run_info
from heli_sil.evaluation.identification import Identification, check_rules, parameter_set_yaml
from heli_sil.evaluation.identify_data import BagData, coverage
from heli_sil.tools.cli import main
from heli_sil.tools.cli.identify import coverage_lines, fit_warning_lines

DT = 0.01


def write_bag(path, angles, reference, volts=None, info=None):
    """An MCAP bag of /joint_states, /reference and (unless None) /voltages at 100 Hz."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore
    ts = get_typestore(Stores.ROS2_JAZZY)
    t = ts.types
    js, jt = t["sensor_msgs/msg/JointState"], t["trajectory_msgs/msg/JointTrajectory"]
    pt, hdr = t["trajectory_msgs/msg/JointTrajectoryPoint"], t["std_msgs/msg/Header"]
    stamp, dur = t["builtin_interfaces/msg/Time"], t["builtin_interfaces/msg/Duration"]
    topics = {"/joint_states": js, "/reference": jt, **({} if volts is None else
                                                       {"/voltages": js})}
    empty = np.array([])
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        if info is not None:
            w.set_custom_data("heli_sil_run_info", info)
        conns = {topic: w.add_connection(topic, ty.__msgtype__, typestore=ts)
                 for topic, ty in topics.items()}
        for k in range(len(angles)):
            ns = k * 10_000_000
            h = hdr(stamp=stamp(sec=ns // 10**9, nanosec=ns % 10**9), frame_id="pid")
            msgs = {"/joint_states": js(header=h, name=["pitch", "roll", "yaw"],
                                        position=np.array(angles[k], dtype=float),
                                        velocity=empty, effort=empty),
                    "/reference": jt(header=h, joint_names=["pitch", "yaw"], points=[pt(
                        positions=np.array(reference[k], dtype=float),
                        velocities=np.zeros(2), accelerations=np.zeros(2), effort=empty,
                        time_from_start=dur(sec=0, nanosec=0))])}
            if volts is not None:
                msgs["/voltages"] = js(header=h, name=["front_motor", "rear_motor"],
                                       position=empty, velocity=empty,
                                       effort=np.array(volts[k], dtype=float))
            for topic, msg in msgs.items():
                w.write(conns[topic], ns, ts.serialize_cdr(msg, msg.__msgtype__))
    return path


@pytest.fixture(scope="module")
def bags(tmp_path_factory):
    """A 40 s paper run of the PID (a circle and the mass step at 15 s, its run info), and
    10 s of a body resting on its table at 0 V."""
    d = tmp_path_factory.mktemp("bags")
    paper = load_scenario("paper")
    traj = simulate(paper, "pid")
    info = run_info(paper, 0, controller="pid", mode="lockstep", duration_s=40.0)
    rest = np.tile([np.deg2rad(-27.5), 0.0, 0.0], (1000, 1))
    return {"paper": write_bag(d / "paper", traj.angles_rad, traj.reference_rad, traj.volts,
                               info),
            "novolts": write_bag(d / "novolts", traj.angles_rad[:500],
                                 traj.reference_rad[:500]),
            "rest": write_bag(d / "rest", rest, rest[:, [0, 2]], np.zeros((1000, 2)))}


def cli(capsys, *args):
    code = main([str(a) for a in args])
    out = capsys.readouterr()
    return code, out.out, out.err


# the held-out bag: read and checked before anything is fitted or written
@pytest.mark.parametrize("holdout,message", [
    ("missing", "--holdout {}: .*no such file or directory"),
    ("novolts", "--holdout {}: .*lacks /voltages"),
    ("rest", r"--holdout {}: no valid 1 s window to predict \(0 valid samples"),
])
def test_a_bad_holdout_ends_in_one_line_before_anything_is_fitted(bags, tmp_path, capsys,
                                                                   holdout, message):
    path = bags.get(holdout, tmp_path / "missing")
    out = tmp_path / "set.yaml"
    code, stdout, stderr = cli(capsys, "identify", bags["paper"], "--holdout", path,
                               "--out", out, "--scenario", "paper", "--no-output-error")
    assert code == 2, stdout + stderr
    lines = stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("heli-sil: error: "), stderr
    assert re.search(message.format(re.escape(str(path))), lines[0]), lines[0]
    assert "step 1" not in stdout and not out.exists()  # nothing fitted, nothing written


# a bag without the excitation experiment
def bag_of(pos, info=None, path="b"):
    n = len(pos)
    return BagData(path, np.arange(n) * DT, np.zeros((n, 3)), np.zeros((n, 2)), pos,
                   np.ones(n, dtype=bool), [], info)


def excitation(**kw):
    ref = ExcitationReference(np.deg2rad(-27.0), 0.0, seed=0, **kw)
    return ref.sample(np.arange(0.0, ref.duration_s, DT))[0]


MULTISINE, SWEEPS, ELEVATION, STEPS = (
    "the multi-sine", "the slow travel sweeps", "the elevation sweep", "the elevation pulses")


@pytest.mark.parametrize("pos,missing", [
    (excitation(), ()),
    # the multi-sine: a bag of the experiment says so in its run info (the drop and the pulses
    # fill the multi-sine's band too: the recorded reference alone cannot tell)
    ((excitation(elevation_accel_rad_s2=0.0, travel_accel_rad_s2=0.0),
      {"reference.kind": "excitation", "reference.excitation.elevation_accel_rad_s2": 0.0,
       "reference.excitation.travel_accel_rad_s2": 0.0,
       "reference.excitation.multisine_s": 40.0}), (MULTISINE,)),
    (excitation()[:-int(36.5 / DT)], (STEPS,)),  # cut before its three pulses (36 s)
    (excitation()[:6000], (SWEEPS, STEPS)),  # `excite --duration 60`: it has the drop
])
def test_what_a_bag_lacks_of_the_excitation_is_named(pos, missing):
    pos, settings = pos if isinstance(pos, tuple) else (pos, None)
    info = None if settings is None else {"scenario": {"reference.lead_in_s": 10.0, **settings}}
    found = coverage(bag_of(pos, info), DT).missing
    assert [m.split(" (")[0] for m in found] == list(missing), found


def test_a_paper_run_is_named_for_what_it_lacks_and_for_its_mass_step():
    paper = load_scenario("paper")
    pos = paper.reference().sample(np.arange(0.0, 40.0, DT))[0]
    info = json.loads(run_info(paper, 0, controller="pid"))
    c = coverage(bag_of(pos, info, "paper_bag"), DT)
    assert [m.split(" (")[0] for m in c.missing] == [MULTISINE, SWEEPS, STEPS]
    assert c.mass_step_s == 15.0
    lines = coverage_lines([c])
    assert lines[0].startswith("warning: paper_bag: not the whole excitation experiment")
    assert "(missing: the multi-sine (elevation 0.08-0.4 Hz), the slow travel" in lines[0]
    assert lines[1] == ("warning: paper_bag: a mass step inside the fitted samples (run info: "
                        "imbalance_fraction 0.178 at t = 15 s): the fit mixes two rigs, "
                        "before and after it")
    no_step = json.loads(run_info(replace(paper, scenario=replace(
        paper.scenario, mass_step=replace(paper.scenario.mass_step, time_s=50.0))), 0))
    assert coverage(bag_of(pos, no_step), DT).mass_step_s is None  # after the bag's end


def test_identify_of_a_paper_run_says_so_and_still_writes_the_set(bags, tmp_path, capsys):
    out = tmp_path / "paper_rig.yaml"
    code, stdout, stderr = cli(capsys, "identify", bags["paper"], "--scenario", "paper",
                               "--no-output-error", "--out", out)
    assert code == 0, stdout + stderr
    warnings = [ln for ln in stdout.splitlines() if ln.startswith("warning:")]
    assert f"warning: {bags['paper']}: not the whole excitation experiment" in warnings[0]
    assert "the fit mixes two rigs" in warnings[1], warnings
    assert out.exists()


# output error at its interval's edge
def test_an_estimate_output_error_takes_to_its_edge_keeps_step_1s_value():
    """The windows of a rig with 3x the nominal elevation Coulomb friction, fitted inside a
    box of +-10 %: output error runs to the box's edge; the result is step 1's value."""
    nominal = load_scenario("paper")
    pmap = PhysicalMap(nominal.parameters.params)
    theta0 = pmap.theta_of(nominal.parameters.params, nominal.scenario.friction)
    truth = theta0.copy()
    truth[5] *= 3.0
    cfg = nominal.plant_config()
    rng = np.random.default_rng(0)

    def model(t):
        return pmap.params_of(t), pmap.friction_of(t, 0.01)
    n, length = 40, int(round(oe.WINDOW_S / DT))
    x0 = np.column_stack([rng.uniform(-0.3, 0.3, n), np.zeros(n), np.zeros(n),
                          rng.uniform(-0.3, 0.3, (n, 3))])
    volts = 2.35 + rng.normal(0.0, 0.5, (n, length, 2))
    w = oe.Windows(x0, volts, np.zeros((n, length + 1, 3)))
    w = replace(w, angles=oe.simulate_windows(cfg, *model(truth), w))
    free = np.zeros(8, dtype=bool)
    free[5] = True
    fit = oe.fit(cfg, w, theta0, free, model, 0.9 * theta0, 1.1 * theta0)
    assert fit.at_edge.tolist() == free.tolist()
    assert fit.reached[5] == pytest.approx(1.1 * theta0[5], rel=1e-3)
    assert fit.theta[5] == theta0[5]  # step 1's kept
    wide = oe.fit(cfg, w, theta0, free, model, 0.5 * theta0, 4.0 * theta0)
    assert not wide.at_edge.any() and wide.theta[5] == pytest.approx(truth[5], rel=0.02)


def identification(theta, fit=None, why_not=None):
    nominal = load_scenario("excite", check=False)
    pmap = PhysicalMap(nominal.parameters.params)
    ok = np.array([n not in (why_not or {}) for n in PHYSICAL_NAMES])
    e = est.Estimate(PHYSICAL_NAMES, theta, 0.99 * theta, 1.01 * theta, np.eye(8), 10.0, ok,
                     why_not or {}, 100, 10)
    return Identification(("b1",), e, theta, fit, theta, {}, pmap, 0.01, (),
                          np.zeros((3, 3)), np.zeros(3)), nominal


def test_the_set_says_what_happened_to_each_value(tmp_path):
    nominal = load_scenario("excite", check=False)
    theta = PhysicalMap(nominal.parameters.params).theta_of(nominal.parameters.params,
                                                             nominal.scenario.friction)
    final, reached = theta.copy(), theta.copy()
    final[7] = reached[7] = theta[7] * 1.005  # coulomb_psi moved inside its interval
    reached[5] = theta[5] * 1.01  # coulomb_theta to its edge: step 1's kept
    edge = np.zeros(8, dtype=bool)
    edge[5] = True
    free = np.arange(8) >= 2
    fit = oe.OutputErrorFit(final, free, np.ones(3), np.ones(3), 5, edge, reached)
    ident, nominal = identification(theta, fit, {"viscous_phi": "too little excitation"})
    ident = replace(ident, theta=final)
    doc = yaml.safe_load(parameter_set_yaml(ident, nominal, "lab"))
    assert "refined by output error" not in json.dumps(doc)
    mass = doc["values"]["body_mass_kg"]["source"]
    assert "step 1 IV estimate 1.426" in mass and "it moves the friction only" in mass
    coulomb = doc["friction"]["coulomb_n_m"]["source"]
    assert f"coulomb_theta: step 1 IV estimate {theta[5]:.6g}" in coulomb
    assert "output error reached" in coulomb and "edge: step 1's value kept" in coulomb
    assert f"output error moved it from {theta[7]:.6g} to {final[7]:.6g}" in coulomb
    viscous = doc["friction"]["viscous_n_m_s_per_rad"]["source"]
    assert "viscous_phi: not identifiable (too little excitation): nominal value kept" in viscous
    line, = fit_warning_lines(ident, [])
    assert line.startswith("warning: output error took coulomb_theta to ")
    assert "at the edge of its interval" in line and "step 1's" in line
    from heli_sil.evaluation.identify_report import write_report  # defers matplotlib
    summary = json.loads((write_report(ident, nominal, tmp_path, None) / "summary.json")
                         .read_text())
    assert list(summary["output_error_at_edge"]) == ["coulomb_theta"]
    assert summary["output_error_at_edge"]["coulomb_theta"]["kept"] == theta[5]


# the set is refused only when it is unphysical; a scenario rule it breaks is a warning
@pytest.mark.parametrize("body_mass_kg,kf,message", [
    (1.55, None, r"refused \(it cannot hover\): hover voltage per motor \+\d.\d\d V, at or "
                 r"beyond the 5 V saturation; caused by the estimates body_mass_kg = 1.55"),
    (1.426, -0.1, r"refused \(not physical\): .*thrust_per_volt_n_per_v = -0.1 N/V"),
])
def test_an_unphysical_set_is_refused_naming_the_estimates(body_mass_kg, kf, message):
    """(Counterweight-heavy: tests/test_identify.py.)"""
    from heli_core.config import ConfigError
    nominal = load_scenario("excite", check=False)
    theta = PhysicalMap(nominal.parameters.params).theta_of(nominal.parameters.params,
                                                             nominal.scenario.friction)
    theta[0] = body_mass_kg
    theta[1] = theta[1] if kf is None else kf
    ident, nominal = identification(theta)
    with pytest.raises(ConfigError, match=message):
        check_rules(ident, nominal)


def test_a_set_that_breaks_a_scenario_rule_is_written_with_a_warning():
    """m_h 1.48 kg: hover 4.5 V per motor, inside the 5 V saturation, outside its 80 %."""
    nominal = load_scenario("excite", check=False)
    theta = PhysicalMap(nominal.parameters.params).theta_of(nominal.parameters.params,
                                                             nominal.scenario.friction)
    theta[0] = 1.48
    ident, nominal = identification(theta)
    rules = check_rules(ident, nominal)
    assert "hover inside the saturation margin" in [w.rule for w in rules]
    lines = fit_warning_lines(ident, rules)
    assert any(ln.startswith("warning: with scenario excite, the identified set breaks the "
                             "rule 'hover inside the saturation margin': hover voltage")
               for ln in lines), lines


# an interval wholly below zero
def test_an_interval_below_zero_is_named_for_the_wrong_sign(rng):
    x = rng.normal(size=(2000, 3, 2))
    y = x @ np.array([1.0, -0.5]) + 0.01 * rng.normal(size=(2000, 3))
    e = est.estimate(est.make_blocks(x, y, x, np.arange(2000) // 100, np.ones(3)), ("a", "b"),
                     n_boot=200, seed=0)
    assert e.identifiable.tolist() == [True, False]
    assert e.high[1] < 0.0
    assert "excludes the physical sign (< 0): the model's term does not fit" in e.why_not["b"]
    assert "too little excitation" not in e.why_not["b"]
