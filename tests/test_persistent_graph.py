"""A graph that stays up across runs: every run equals a fresh graph's and the in-process run."""

import json
import sys
import threading

import numpy as np
import pytest
from helpers import heli_sil

from heli_core.scenario import load_scenario
from heli_core.simulate import simulate
from heli_sil.contract.run_protocol import (
    RunOrder,
    RunProtocolError,
    RunStatus,
    Tally,
    missing,
    surplus,
    unmatched,
    unserved,
)
from heli_sil.evaluation.analysis import read_trajectory

SEED, DURATION_S = 11, 2.0


# --- the protocol without a graph ---------------------------------------------------------

def test_orders_and_reports_round_trip_and_bad_ones_are_named():
    order = RunOrder(3, "reset", "/x.yaml", {"seed": 4}, {"pid_controller": {"autostart":
                                                                             "active"}}, "/b")
    assert RunOrder.from_json(order.to_json()) == order
    assert order.settings("pid_controller") == {"seed": 4, "autostart": "active"}
    status = RunStatus("heli_plant", 3, "done", {"/joint_states": 5}, {"/voltages": 5}, "ok",
                       "complete")
    assert RunStatus.from_json(status.to_json()) == status
    for text, reason in (("[1]", "JSON object"), ("{", "not JSON"),
                         (json.dumps({"run_id": 1, "action": "jump"}), "action"),
                         (json.dumps({"run_id": -1, "action": "go"}), "run_id"),
                         (json.dumps({"run_id": 1, "action": "go", "x": 1}), "fields")):
        with pytest.raises(RunProtocolError, match=reason):
            RunOrder.from_json(text)
    with pytest.raises(RunProtocolError, match="state"):
        RunStatus.from_json(json.dumps({"node": "a", "run_id": 1, "state": "asleep"}))


def test_a_run_starts_only_when_readers_and_writers_know_each_other():
    # discovery is not symmetric: the reader's view alone let a first /diagnostics be lost
    rec = RunStatus("recorder", 0, "ready", matched={"/diagnostics": 2})
    ctrl = RunStatus("nnpd_controller", 0, "ready", matched={"/joint_states": 1},
                     serving={"/diagnostics": 0, "/voltages": 3})
    writers, readers = {"/diagnostics": 2, "/joint_states": 1}, {
        "nnpd_controller": {"/diagnostics": 1, "/voltages": 3}}
    assert unmatched({"recorder": rec, "nnpd_controller": ctrl}, writers) == {}
    assert unserved({"recorder": rec, "nnpd_controller": ctrl}, readers) == {
        "nnpd_controller": {"/diagnostics": (0, 1)}}
    ctrl.serving["/diagnostics"] = 1
    assert unserved({"recorder": rec, "nnpd_controller": ctrl}, readers) == {}
    assert unmatched({"x": RunStatus("x", 0, "ready", matched={"/joint_states": 0})},
                     writers) == {"x": {"/joint_states": (0, 1)}}


def test_a_run_is_drained_when_every_reader_has_every_message():
    plant = Tally(subscribed=("/voltages",))
    plant.published.update({"/joint_states": 3})
    ctrl = Tally(subscribed=("/joint_states", "/voltages"))
    ctrl.published.update({"/voltages": 3})
    ctrl.received.update({"/joint_states": 3, "/voltages": 3})
    rec = Tally(subscribed=("/joint_states", "/voltages"))
    rec.received.update({"/joint_states": 3, "/voltages": 2})

    def reports():
        return {n: t.report(n, 0, "done") for n, t in
                (("plant", plant), ("ctrl", ctrl), ("rec", rec))}

    assert missing(reports()) == {"plant": {"/voltages": 3}, "rec": {"/voltages": 1}}
    plant.received["/voltages"] += 3
    rec.received["/voltages"] += 1
    assert missing(reports()) == {} and surplus(reports()) == {}
    rec.received["/voltages"] += 1  # someone outside the session published on /voltages
    assert surplus(reports()) == {"rec": {"/voltages": 1}}
    plant.reset()
    assert plant.report("plant", 1, "ready").received == {"/voltages": 0}


# --- a session graph ----------------------------------------------------------------------

@pytest.fixture(scope="module")
def session(tmp_path_factory):
    from heli_sil.tools.persistent_graph import PersistentGraph
    log = (tmp_path_factory.mktemp("session") / "graph.log").open("w")
    with PersistentGraph(load_scenario().path, out=log) as graph:
        yield graph
    log.close()


@pytest.fixture(scope="module")
def bags(tmp_path_factory):
    return tmp_path_factory.mktemp("session_bags")


def session_run(graph, bags, name, controller="nnpd", seed=SEED, **kw):
    from heli_sil.tools.persistent_graph import PersistentRun
    return graph.run(PersistentRun(controller, seed, bags / name, duration_s=kw.pop("duration_s",
                                                                                 DURATION_S),
                                **kw))


def assert_equals_in_process(bag, controller="nnpd", seed=SEED):
    graph = read_trajectory(bag)
    local = simulate(load_scenario(), controller, seed=seed, duration_s=DURATION_S)
    np.testing.assert_allclose(graph.angles_rad, local.angles_rad, rtol=0, atol=1e-12)
    np.testing.assert_allclose(graph.volts, local.volts, rtol=0, atol=1e-9)


def test_a_session_run_equals_a_fresh_graph_and_the_in_process_run(session, bags, tmp_path):
    result = session_run(session, bags, "first")
    assert result.outcome == "complete" and not result.lost, result
    assert_equals_in_process(result.bag_dir)
    fresh = tmp_path / "fresh"
    res = heli_sil("run", "--controller", "nnpd", "--duration",
                   str(DURATION_S), "--seed", str(SEED), "--bag", str(fresh), timeout=180)
    assert res.returncode == 0, res.stdout + res.stderr
    a, b = read_trajectory(result.bag_dir), read_trajectory(fresh)
    np.testing.assert_array_equal(a.angles_rad, b.angles_rad)
    np.testing.assert_array_equal(a.volts, b.volts)
    assert a.mae_deg() == b.mae_deg()


@pytest.mark.parametrize("before", ["swap", "fault", "interrupt"])
def test_a_reset_after_a_swap_a_fault_or_an_interrupt_is_a_fresh_run(session, bags, before):
    if before == "swap":
        prior = session_run(session, bags, f"{before}_prior", controller="pid", seed=3,
                            swap_to="nnpd", swap_at_s=1.0)
        assert prior.outcome == "complete"
        voltages = read_trajectory(prior.bag_dir)
        assert len(voltages.stamp_ns) == 200  # every sample answered across the swap
    elif before == "fault":
        prior = session_run(session, bags, f"{before}_prior", seed=3,
                            overrides={"fault_injection.nonfinite_state_at_s": 0.5})
        assert prior.outcome == "fault", prior.summary
        assert prior.summary.fault_time_s == pytest.approx(0.5, abs=0.011), prior.summary
        assert prior.summary.fault and "plant fault at t = 0.5" in prior.summary.fault
        assert "stopped by a fault at t = 0.5" in prior.summary.line()
        assert prior.summary.problems() == (f"stopped by a fault at t = "
                                            f"{prior.summary.fault_time_s:.2f} s"), prior.summary
    else:
        stop = threading.Event()
        timer = threading.Timer(0.5, stop.set)  # wall time: the run is 60 s simulated
        timer.start()
        prior = session_run(session, bags, f"{before}_prior", seed=3, duration_s=60.0,
                            stop=stop)
        timer.cancel()
        assert prior.outcome == "stopped", prior.summary
    after = session_run(session, bags, f"{before}_after")
    assert after.outcome == "complete" and not after.lost
    # the done report's RunSummary (a JSON object, not a line): this run's counts only
    assert after.summary.problems() is None, after.summary
    assert after.summary.states == after.summary.commands_applied == len(
        read_trajectory(after.bag_dir).stamp_ns), after.summary
    assert_equals_in_process(after.bag_dir)
    pid = session_run(session, bags, f"{before}_pid", controller="pid", seed=SEED + 1)
    assert_equals_in_process(pid.bag_dir, "pid", SEED + 1)


def test_a_run_the_nodes_refuse_names_the_reason_and_the_graph_goes_on(session, bags):
    with pytest.raises(RunProtocolError, match="reference: rejected run settings: radii must be"):
        session_run(session, bags, "refused", overrides={"reference.radius_pitch_deg": -5.0})
    after = session_run(session, bags, "after_refusal")
    assert after.outcome == "complete"
    assert_equals_in_process(after.bag_dir)


def test_an_external_controller_that_never_connects_fails_its_run_and_the_graph_goes_on(
        session, bags):
    session.order_timeout_s, saved = 5.0, session.order_timeout_s
    try:
        result = session_run(session, bags, "unconnected", controller="sleeper",
                             controller_cmd=[sys.executable, "-c", "import time; "
                                             "time.sleep(600)"])
    finally:
        session.order_timeout_s = saved
    assert result.outcome == "stopped", result
    assert result.controller_exit.startswith("did not connect to the graph within 5.0 s")
    after = session_run(session, bags, "after_unconnected")  # the graph is fine
    assert after.outcome == "complete" and not after.lost, after
    assert_equals_in_process(after.bag_dir)
