"""The raw CDR codecs against rclpy's serializer (and rosbags' strict reader)."""

import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from heli_sil.contract import cdr
from heli_sil.ros.common import joint_state, to_time

STAMP = 12 * 10**9 + 345_678_901


def same_but_padding(theirs: bytes, ours: bytes) -> bool:
    """rclpy's bytes equal ours wherever ours are not alignment padding.

    serialize_message leaves its padding bytes uninitialised and pads the end to 8 bytes;
    ours pad with zeros and end at the last field (what a raw subscription receives).
    """
    return 0 <= len(theirs) - len(ours) <= 16 and all(
        a == b or b == 0 for a, b in zip(theirs, ours, strict=False))


@pytest.mark.parametrize("names,position,effort,frame", [
    (("pitch", "roll", "yaw"), (0.1, -0.2, 3.0), (), ""),
    (("front_motor", "rear_motor"), (), (2.35, -1.0), "nnpd_controller"),
    (("a",), (1.0,), (2.0,), "x"),
    ((), (), (), ""),
])
def test_joint_state_bytes_are_rclpys(names, position, effort, frame):
    ours = cdr.encode_joint_state(STAMP, names, position=position, effort=effort,
                                  frame_id=frame)
    msg = joint_state(STAMP, names, position=np.array(position) if position else None,
                      effort=np.array(effort) if effort else None, frame_id=frame)
    assert same_but_padding(serialize_message(msg), ours)
    back = deserialize_message(ours, JointState)
    assert list(back.name) == list(names) and list(back.position) == list(position)
    assert list(back.effort) == list(effort) and back.header.frame_id == frame
    decoded = cdr.decode_joint_state(serialize_message(msg))
    assert decoded == cdr.JointStateData(STAMP, frame, tuple(names), tuple(position), (),
                                         tuple(effort))


def test_clock_bytes_are_rclpys():
    assert cdr.encode_clock(STAMP) == serialize_message(Clock(clock=to_time(STAMP)))


def test_joint_trajectory_bytes_are_rclpys():
    points = [((0.1, 0.2), (0.3, 0.4), (0.5, 0.6), 0), ((1.1, 1.2), (1.3, 1.4), (1.5, 1.6),
                                                        10_000_000)]
    ours = cdr.encode_joint_trajectory(STAMP, ("pitch", "yaw"), points)
    msg = JointTrajectory(joint_names=["pitch", "yaw"])
    msg.header.stamp = to_time(STAMP)
    for pos, vel, acc, dt in points:
        p = JointTrajectoryPoint(positions=list(pos), velocities=list(vel),
                                 accelerations=list(acc))
        p.time_from_start.nanosec = dt
        msg.points.append(p)
    assert same_but_padding(serialize_message(msg), ours)
    assert deserialize_message(ours, JointTrajectory) == msg
    decoded = cdr.decode_joint_trajectory(ours)
    assert decoded.joint_names == ("pitch", "yaw") and decoded.stamp_ns == STAMP
    assert [p.positions for p in decoded.points] == [(0.1, 0.2), (1.1, 1.2)]
    assert decoded.points[1].time_from_start_ns == 10_000_000
    assert cdr.decode_joint_trajectory(serialize_message(msg)) == decoded


@pytest.mark.parametrize("shapes", [
    [(2, 2, 2, 0)] * 300,  # the reference's horizon: one shape, read as columns
    [(1, 0, 0, 0)] * 5,  # a stride that is not a multiple of 8: point by point
    [(2, 2, 2, 0)] * 3 + [(2, 0, 0, 0)] + [(2, 2, 2, 0)] * 3,  # one point of another shape
    [(3, 1, 0, 2)] * 4 + [(3, 1, 0, 0)],
])
def test_joint_trajectory_decoder_reads_what_rclpy_wrote(shapes):
    rng = np.random.default_rng(len(shapes))
    msg = JointTrajectory(joint_names=["elevation", "travel", "x"][:max(s[0] for s in shapes)])
    msg.header.stamp = to_time(STAMP)
    for k, shape in enumerate(shapes):
        seqs = [list(rng.normal(size=n)) for n in shape]
        p = JointTrajectoryPoint(positions=seqs[0], velocities=seqs[1], accelerations=seqs[2],
                                 effort=seqs[3])
        p.time_from_start.sec, p.time_from_start.nanosec = k // 3, (k * 10_000_000) % 10**9
        msg.points.append(p)
    decoded = cdr.decode_joint_trajectory(serialize_message(msg))
    assert len(decoded.points) == len(msg.points)
    for ours, theirs in zip(decoded.points, msg.points, strict=True):
        assert ours.positions == tuple(theirs.positions)
        assert ours.velocities == tuple(theirs.velocities)
        assert ours.accelerations == tuple(theirs.accelerations)
        assert ours.effort == tuple(theirs.effort)
        assert ours.time_from_start_ns == (theirs.time_from_start.sec * 10**9
                                           + theirs.time_from_start.nanosec)


def test_rosbags_reads_the_bytes_strictly():
    from rosbags.typesys import Stores, get_typestore
    store = get_typestore(Stores.ROS2_JAZZY)
    js = store.deserialize_cdr(cdr.encode_joint_state(STAMP, ("pitch",), position=(1.5,)),
                               "sensor_msgs/msg/JointState")
    assert list(js.name) == ["pitch"] and js.position[0] == 1.5
    cmd = store.deserialize_cdr(cdr.encode_joint_state(STAMP, ("front_motor",), effort=(2.0,)),
                                "sensor_msgs/msg/JointState")
    assert cmd.effort[0] == 2.0


@pytest.mark.parametrize("bad", [b"", b"\x01\x00\x00\x00", b"\x00\x01\x00\x00\x05"])
def test_broken_bytes_are_a_clear_error(bad):
    with pytest.raises(cdr.CdrError):
        cdr.decode_joint_state(bad)


@pytest.mark.parametrize("names,field,frame", [
    (("pitch", "roll", "yaw"), "position", ""),
    (("front_motor", "rear_motor"), "effort", "nnpd_controller"),
    (("front_motor", "rear_motor"), "effort", "pid_controller"),
])
def test_the_fixed_layout_encoder_writes_the_same_bytes(names, field, frame):
    enc = cdr.JointStateEncoder(names, field, frame)
    values = (0.25, -1.5, 3.0)[:len(names)]
    assert enc.encode(STAMP, values) == cdr.encode_joint_state(
        STAMP, names, frame_id=frame, **{field: values})


def test_the_layout_fast_path_decodes_as_the_general_reader():
    from heli_sil.contract.cdr import _decode_joint_state
    first = cdr.encode_joint_state(STAMP, ("pitch", "roll", "yaw"), position=(1.0, 2.0, 3.0))
    cdr.decode_joint_state(first)  # learns the layout
    for position in ((0.5, -0.25, 7.0), (float("nan"), 0.0, 1e300)):
        data = cdr.encode_joint_state(STAMP + 7, ("pitch", "roll", "yaw"), position=position)
        fast, slow = cdr.decode_joint_state(data), _decode_joint_state(data)
        assert fast.stamp_ns == slow.stamp_ns and fast.name == slow.name
        np.testing.assert_array_equal(fast.position, slow.position)
    other = cdr.encode_joint_state(STAMP, ("yaw", "pitch", "roll"), position=(3.0, 1.0, 2.0))
    assert cdr.decode_joint_state(other).name == ("yaw", "pitch", "roll")  # not mistaken
