"""The recorder's rules on their own (heli_sil.contract.recording): the order of its
subscriptions, and its bags (stamps, a message without one, a session's gaps, a full disk)."""

import errno
import json

import pytest
from mcap.reader import make_reader

from heli_core.config import ConfigError
from heli_sil.contract import cdr
from heli_sil.contract.graph import (
    DIAGNOSTICS,
    JOINT_STATES,
    PARAMETER_EVENTS,
    REFERENCE,
    VOLTAGES,
)
from heli_sil.contract.recording import Recording, SubscriptionPlan

TOPICS = [DIAGNOSTICS, JOINT_STATES, REFERENCE, VOLTAGES]


def test_a_run_reads_the_reference_first_and_joint_states_once_the_writers_are_heard():
    plan = SubscriptionPlan(TOPICS, [3, 1, 1, 2], session=False, publisher_wait_s=20.0)
    assert plan.first == [REFERENCE]
    assert plan.next(False, dict, 0.0) == ([], None)  # the reference has not come
    assert plan.next(True, dict, 1.0) == ([DIAGNOSTICS, VOLTAGES], None)
    counts = {REFERENCE: 1, DIAGNOSTICS: 3, VOLTAGES: 1}
    assert plan.next(True, lambda: counts, 2.0) == ([], None)  # one controller not heard
    counts[VOLTAGES] = 2
    assert plan.next(True, lambda: counts, 3.0) == ([JOINT_STATES], None)
    assert plan.next(True, lambda: counts, 4.0) == ([], None)  # all subscribed


def test_after_the_wait_it_records_what_comes_and_says_what_is_missing():
    plan = SubscriptionPlan(TOPICS, [3, 1, 1, 2], session=False, publisher_wait_s=20.0)
    plan.next(True, dict, 0.0)
    counts = {REFERENCE: 1, DIAGNOSTICS: 2, VOLTAGES: 2}
    assert plan.next(True, lambda: counts, 20.0) == ([], None)
    topics, note = plan.next(True, lambda: counts, 20.01)
    assert topics == [JOINT_STATES]
    assert note.text == ("after 20.0 s these topics have not matched all their publishers "
                         "(have, want): {'/diagnostics': (2, 3)}; recording what comes")


def test_a_session_or_a_run_without_the_reference_subscribes_to_everything_at_once():
    for topics, session in ((TOPICS, True), ([JOINT_STATES, VOLTAGES], False)):
        plan = SubscriptionPlan(topics, [0], session=session, publisher_wait_s=20.0)
        assert plan.first == topics
        assert plan.next(True, dict, 0.0) == ([], None)


def test_unknown_topics_and_a_wrong_count_of_publishers_are_refused():
    with pytest.raises(ValueError, match=r"no known type for topic\(s\) \['/nope'\]"):
        SubscriptionPlan(["/nope"], [0], session=False, publisher_wait_s=1.0)
    with pytest.raises(ValueError, match="min_publishers has 2 entries for 4 topics"):
        SubscriptionPlan(TOPICS, [1, 2], session=False, publisher_wait_s=1.0)


def qos(topic):
    return [{"history": 1, "depth": 1000}]


def messages(bag_dir):
    with open(next(bag_dir.glob("*.mcap")), "rb") as f:
        return [(c.topic, m.log_time, m.data) for _, c, m in make_reader(f).iter_messages()]


def test_messages_are_written_unchanged_at_their_own_stamps(tmp_path):
    rec = Recording(flush_period_s=0.2, now_s=0.0)
    rec.open(str(tmp_path / "bag"), json.dumps({"seed": 1}))
    state = cdr.encode_joint_state(20_000_000, ["pitch", "roll", "yaw"], [0.1, 0.2, 0.3])
    assert rec.write(JOINT_STATES, state, 0.1, qos) == []
    notes = rec.write(VOLTAGES, b"\x00\x01\x00", 0.2, qos)  # no stamp in it
    assert [n.text for n in notes] == ["1 message(s) on /voltages hold no stamp; recorded at "
                                       "the last stamp"] and not notes[0].error
    assert rec.close() == ("bag closed: 2 messages {'/joint_states': 1, '/voltages': 1}")
    assert messages(tmp_path / "bag") == [(JOINT_STATES, 20_000_000, state),
                                          (VOLTAGES, 20_000_000, b"\x00\x01\x00")]


def test_a_parameter_event_is_written_at_the_last_samples_stamp_not_its_wall_clock(tmp_path):
    rec = Recording(flush_period_s=0.2, now_s=0.0)
    rec.open(str(tmp_path / "bag"), json.dumps({"seed": 1}))
    state = cdr.encode_joint_state(30_000_000, ["pitch", "roll", "yaw"], [0.1, 0.2, 0.3])
    assert rec.write(JOINT_STATES, state, 0.1, qos) == []
    wall = (1_798_000_000 * 10**9).to_bytes(8, "little")  # a node's clock: the epoch
    event = b"\x00\x01\x00\x00" + wall  # CDR header, then the event's own stamp
    assert rec.write(PARAMETER_EVENTS, event, 0.2, qos) == []  # not counted as stampless
    rec.close()
    assert messages(tmp_path / "bag")[1] == (PARAMETER_EVENTS, 30_000_000, event)


def test_a_bag_is_never_written_over_and_its_run_info_must_be_json(tmp_path):
    rec = Recording(flush_period_s=0.2, now_s=0.0)
    with pytest.raises(ConfigError, match="run_info is not JSON"):
        rec.open(str(tmp_path / "bag"), "{")
    (tmp_path / "there").mkdir()
    with pytest.raises(ConfigError, match="must not exist"):
        rec.open(str(tmp_path / "there"), "{}")


def test_a_session_counts_what_comes_between_runs_and_closes_one_bag_per_run(tmp_path):
    rec = Recording(flush_period_s=0.2, now_s=0.0)
    state = cdr.encode_joint_state(0, ["pitch", "roll", "yaw"], [0.0, 0.0, 0.0])
    assert rec.write(JOINT_STATES, state, 0.0, qos)[0].text.startswith("1 messages came "
                                                                       "while no run's bag")
    assert rec.close() == "no bag open"
    for run in ("run1", "run2"):
        rec.open(str(tmp_path / run), "{}")
        rec.write(JOINT_STATES, state, 0.0, qos)
    assert rec.close() == "bag closed: 1 messages {'/joint_states': 1}"
    assert len(messages(tmp_path / "run1")) == len(messages(tmp_path / "run2")) == 1
    assert rec.outside_runs == 1


def test_a_full_disk_stops_recording_with_one_error(tmp_path):
    rec = Recording(flush_period_s=0.2, now_s=0.0)
    rec.open(str(tmp_path / "bag"), "{}")
    state = cdr.encode_joint_state(10_000_000, ["pitch", "roll", "yaw"], [0.0, 0.0, 0.0])
    rec.write(JOINT_STATES, state, 0.0, qos)

    def full(*args):
        raise OSError(errno.ENOSPC, "No space left on device")

    rec.writer.write = full
    [note] = rec.write(JOINT_STATES, state, 0.1, qos)
    assert note.error and note.text == (
        "cannot write the bag (No space left on device) after t = 0.01 s; recording stopped, "
        "the records before stay readable (analyze)")
    assert rec.write(JOINT_STATES, state, 0.2, qos) == []  # said once
    assert rec.write_error == note.text


def test_the_bag_is_flushed_every_period(tmp_path):
    rec = Recording(flush_period_s=0.2, now_s=0.0)
    rec.open(str(tmp_path / "bag"), "{}")
    flushed = []
    rec.writer.flush = lambda: flushed.append(True)
    assert rec.flush_if_due(0.19) is None and not flushed
    rec.flush_if_due(0.2)
    rec.flush_if_due(0.3)
    assert flushed == [True]
