"""Identification end to end: excitation bags of a known rig recorded through the graph.

The "true" rig differs from the nominal one: body mass +0.7 %, Kf -4 %, viscous friction x2,
Coulomb x3. (The issue's example, +6 % body mass, makes this rig hover at 6.1 V per motor,
beyond the 5 V saturation: refused by the rule "hover inside the saturation margin". The
nominal rig is body-heavy by only 0.0376 kg m, so its hover is that sensitive to m_h.)
Three bags are recorded once for the module (lockstep, the scenario's disturbance): one of
the true rig to fit (a second one cost 95 s of the suite's CPU and narrowed nothing the
tests check), one of the true rig recorded with a minimal rig driver in the plant's
place (tests/rig_driver.py: 1 kHz, quantised encoders), held out and the dress rehearsal's,
and 60 s of the nominal rig (mixed rigs).
"""

import json
import sys
from concurrent.futures import ThreadPoolExecutor
from importlib import resources
from pathlib import Path

import numpy as np
import pytest
import yaml
from helpers import heli_sil

from heli_core.identify.output_error import PREDICT_WINDOW_S, rms_error_deg
from heli_core.scenario import load_scenario, with_parameter_set
from heli_sil.evaluation.identify_data import read_bag, windows

NOMINAL = yaml.safe_load((resources.files("heli_core") / "data" / "params"
                          / "quanser_body_heavy.yaml").read_text())
TRUTH = {"body_mass_kg": 1.426 * 1.007, "thrust_per_volt_n_per_v": 0.1188 * 0.96,
         "viscous_theta": 0.044, "viscous_phi": 0.0142, "viscous_psi": 0.044,
         "coulomb_theta": 0.03, "coulomb_phi": 0.006, "coulomb_psi": 0.03}


def cli(*args, timeout=300):
    return heli_sil(*map(str, args), timeout=timeout)


def true_rig(path: Path) -> Path:
    data = dict(NOMINAL, name="true_rig", description="the test's true rig")
    data["values"] = dict(NOMINAL["values"])
    for key in ("body_mass_kg", "thrust_per_volt_n_per_v"):
        data["values"][key] = {"value": TRUTH[key], "source": "test truth"}
    data["friction"] = {
        "viscous_n_m_s_per_rad": {"value": [TRUTH[f"viscous_{a}"] for a in
                                            ("theta", "phi", "psi")], "source": "x2"},
        "coulomb_n_m": {"value": [TRUTH[f"coulomb_{a}"] for a in ("theta", "phi", "psi")],
                        "source": "x3"},
        "coulomb_velocity_scale_rad_s": {"value": 0.01, "source": "nominal"}}
    path.write_text(yaml.safe_dump(data))
    return path


@pytest.fixture(scope="module")
def lab(tmp_path_factory):
    d = tmp_path_factory.mktemp("identify")
    truth = true_rig(d / "true_rig.yaml")
    driver = f"{sys.executable} {Path(__file__).resolve().parent / 'rig_driver.py'}"
    runs = [("--parameter-set", truth, "--seed", s, "--bag", d / f"b{s}") for s in (1,)]
    runs.append(("--parameter-set", truth, "--seed", 5, "--bag", d / "drv", "--plant-cmd",
                 driver, "--duration", 120))  # its first half: multi-sine, drop, sweeps
    runs.append(("--seed", 4, "--bag", d / "n4", "--duration", 60))  # m_h needs no more
    with ThreadPoolExecutor(2) as pool:  # 2 cores
        results = list(pool.map(lambda args: cli("excite", *args), runs))
    for r in results:
        assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    assert "done: 12000 states (rig driver" in results[1].stdout
    r = cli("identify", d / "b1", "--holdout", d / "drv", "--scenario", "excite",
            "--out", d / "identified.yaml", "--report", d / "report")
    assert r.returncode == 0, r.stdout + r.stderr
    print(r.stdout)  # the lab's figures (docs/identify.md's table), shown with -rP
    return {"dir": d, "truth": truth, "out": r.stdout,
            "summary": json.loads((d / "report" / "summary.json").read_text())}


def test_a_known_rig_is_recovered_within_its_intervals(lab):
    est = lab["summary"]["estimates"]
    for name, truth in TRUTH.items():
        e = est[name]
        if not e["identifiable"]:
            assert name in lab["summary"]["not_identifiable"]
            assert name.startswith(("viscous", "coulomb_phi")), name  # the weak friction only
            continue
        assert e["low95"] < truth < e["high95"], (name, e, truth)
        # Kf: its 95 % interval on one bag is +-2.6 % (m_h's +-0.13 %)
        bound = (0.15 if name.startswith(("viscous", "coulomb"))
                 else 0.03 if name == "thrust_per_volt_n_per_v" else 0.02)
        assert abs(e["identified"] / truth - 1) < bound, (name, e, truth)
    assert est["body_mass_kg"]["identifiable"] and est["thrust_per_volt_n_per_v"]["identifiable"]
    assert est["coulomb_theta"]["identifiable"] and est["coulomb_psi"]["identifiable"]
    assert "overall scale of the masses, Kf and the friction" in \
        lab["summary"]["not_identifiable_combinations"][0]
    assert "not identifiable, only in combination" in lab["out"]
    assert lab["summary"]["condition_number"] > 1.0


def test_the_identified_set_predicts_a_held_out_bag_near_the_true_rigs_noise_floor(lab):
    nominal = load_scenario("excite")
    w = windows(read_bag(lab["dir"] / "drv", nominal), 0.01, PREDICT_WINDOW_S)
    cfg = nominal.plant_config()
    rms = {}
    for label, path in (("nominal", None), ("identified", lab["dir"] / "identified.yaml"),
                        ("true", lab["truth"])):
        loaded = nominal if path is None else with_parameter_set(nominal, path, check=False)
        e = rms_error_deg(cfg, loaded.parameters.params, loaded.scenario.friction, w)
        rms[label] = float(np.sqrt((e[0] ** 2 + e[2] ** 2) / 2))  # the tracked angles
    print(rms)
    # the experiment hovers at +20 deg (heli_core.excitation), where the nominal set's static
    # mismatch shows cos 20 deg less: the nominal set is 4.7 times the true rig's floor there
    assert rms["nominal"] >= 4.0 * rms["identified"], rms
    assert rms["identified"] <= 1.5 * rms["true"], rms
    # the report's figures are real images
    for name in ("holdout.png", "residual_spectrum.png", "correlation.png"):
        assert (lab["dir"] / "report" / name).read_bytes()[:4] == b"\x89PNG"


def test_the_identified_set_closes_the_loop(lab):
    out = lab["dir"] / "identified.yaml"
    text = out.read_text()
    assert "identified from b1" in text
    r = cli("scenario", "show", "--parameter-set", out)
    assert r.returncode == 0 and "parameter set: identified" in r.stdout, r.stdout + r.stderr
    r = cli("simulate", "--controller", "pid", "--parameter-set", out, "--duration", "2")
    assert r.returncode == 0 and r.stdout.strip().splitlines()[-1].startswith("mae_theta_deg=")
    bag = lab["dir"] / "closed"
    r = cli("run", "--controller", "nnpd", "--parameter-set", out, "--duration", "1",
            "--bag", bag)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    meta = yaml.safe_load((bag / "metadata.yaml").read_text())
    info = json.loads(meta["rosbag2_bagfile_information"]["custom_data"]["heli_sil_run_info"])
    assert info["parameter_set"] == "identified"


def test_bags_of_two_rigs_are_refused(lab):
    """With the paper's motors asked for, before anything is fitted (the rule is the same
    with the motors the data choose, after their search: a minute more of the suite)."""
    r = cli("identify", lab["dir"] / "b1", lab["dir"] / "n4", "--scenario", "excite",
            "--no-output-error", "--structure", "paper")
    assert r.returncode == 2 and "the bags are not of one rig: body_mass_kg" in r.stderr, \
        r.stderr


def _copy(src: Path, dst: Path, keep) -> None:
    from rosbags.highlevel import AnyReader
    from rosbags.rosbag2 import StoragePlugin, Writer
    with AnyReader([src]) as r, Writer(dst, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        conns = {c.topic: w.add_connection(c.topic, c.msgtype, typestore=r.typestore)
                 for c in r.connections if keep(c.topic)}
        for c, t, raw in r.messages():
            if c.topic in conns:
                w.write(conns[c.topic], t, raw)


def test_a_bag_without_voltages_is_refused(lab, tmp_path):
    _copy(lab["dir"] / "b1", tmp_path / "novolts", lambda topic: topic != "/voltages")
    r = cli("identify", tmp_path / "novolts", "--scenario", "excite")
    assert r.returncode == 2 and "lacks /voltages" in r.stderr, r.stderr


def test_a_cut_off_bag_is_used_up_to_its_cut_and_says_so(lab, tmp_path):
    import shutil
    shutil.copytree(lab["dir"] / "b1", tmp_path / "cut")  # read only: the others still see b1
    mcap = next((tmp_path / "cut").glob("*.mcap"))
    mcap.write_bytes(mcap.read_bytes()[: int(mcap.stat().st_size * 0.5)])
    (tmp_path / "cut" / "metadata.yaml").unlink()
    r = cli("identify", tmp_path / "cut", "--scenario", "excite", "--no-output-error")
    assert r.returncode == 0, r.stderr
    assert "dropped: cut-off bag: its last 0.5 s" in r.stdout, r.stdout


def test_a_rig_resting_on_its_table_says_what_is_not_identifiable(tmp_path):
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore
    ts = get_typestore(Stores.ROS2_JAZZY)
    t = ts.types
    js, jt = t["sensor_msgs/msg/JointState"], t["trajectory_msgs/msg/JointTrajectory"]
    pt, hdr = t["trajectory_msgs/msg/JointTrajectoryPoint"], t["std_msgs/msg/Header"]
    stamp, dur = t["builtin_interfaces/msg/Time"], t["builtin_interfaces/msg/Duration"]
    rest = np.deg2rad(-27.5)
    with Writer(tmp_path / "rest", version=9, storage_plugin=StoragePlugin.MCAP) as w:
        conns = {topic: w.add_connection(topic, ty.__msgtype__, typestore=ts) for topic, ty in
                 (("/joint_states", js), ("/reference", jt), ("/voltages", js))}
        for k in range(1000):  # 10 s on the table at 0 V
            ns = k * 10_000_000
            h = hdr(stamp=stamp(sec=ns // 10**9, nanosec=ns % 10**9), frame_id="pid")
            state = js(header=h, name=["pitch", "roll", "yaw"],
                       position=np.array([rest, 0.0, 0.0]), velocity=np.array([]),
                       effort=np.array([]))
            volts = js(header=h, name=["front_motor", "rear_motor"], position=np.array([]),
                       velocity=np.array([]), effort=np.zeros(2))
            ref = jt(header=h, joint_names=["pitch", "yaw"], points=[pt(
                positions=np.array([rest, 0.0]), velocities=np.zeros(2),
                accelerations=np.zeros(2), effort=np.array([]),
                time_from_start=dur(sec=0, nanosec=0))])
            for topic, msg in (("/joint_states", state), ("/voltages", volts),
                               ("/reference", ref)):
                w.write(conns[topic], ns, ts.serialize_cdr(msg, msg.__msgtype__))
    r = cli("identify", tmp_path / "rest", "--scenario", "excite")
    assert r.returncode == 2, r.stdout + r.stderr
    assert "nothing is identifiable: no valid sample" in r.stderr
    assert "body_mass_kg, thrust_per_volt_n_per_v" in r.stderr


def test_a_dress_rehearsal_with_a_rig_driver_in_the_plants_place(lab):
    """The driver's bag (1 kHz, quantised encoders) alone: identify fits it and says how
    well, on a bag of the plant it has not seen."""
    d = lab["dir"]
    r = cli("identify", d / "drv", "--holdout", d / "b1", "--scenario", "excite", "--report",
            d / "drv_report")
    assert r.returncode == 0, r.stdout + r.stderr
    print(r.stdout)
    summary = json.loads((d / "drv_report" / "summary.json").read_text())
    for name in ("body_mass_kg", "thrust_per_volt_n_per_v"):
        e = summary["estimates"][name]
        assert e["low95"] < TRUTH[name] < e["high95"], (name, e)
        # 120 s behind quantised encoders: Kf's 95 % interval is +-5.6 % (m_h's +-0.25 %)
        bound = 0.06 if name == "thrust_per_volt_n_per_v" else 0.02
        assert abs(e["identified"] / TRUTH[name] - 1) < bound, (name, e)
    rms = {k: np.hypot(v[0], v[2]) for k, v in summary["rms_error_deg"].items()}
    assert rms["nominal"] >= 4.0 * rms["identified"], rms  # 4.0: as above
    assert "held-out" in r.stdout and "identified set, angle RMS error" in r.stdout
