"""The graph's contract without running a graph: params file, stamps, command parsing."""

from pathlib import Path

import pytest

from heli_core.scenario import load_scenario
from heli_sil.contract.graph import TOPIC_TYPES, parse_command
from heli_sil.tools.cli import main, params_yaml

ROOT = Path(__file__).resolve().parents[1]


def test_committed_params_file_is_the_paper_scenario():
    committed = (ROOT / "config" / "paper.params.yaml").read_text()
    regenerate = "run: heli-sil params --out config/paper.params.yaml"
    assert committed == params_yaml(load_scenario()), regenerate


def test_every_topic_starts_with_a_stamp_the_recorder_can_read():
    import numpy as np
    from rclpy.serialization import serialize_message

    from heli_sil.contract.cdr import leading_stamp_ns
    from heli_sil.contract.graph import CONTROLLERS, PLANT, RECORDER, RUN_SUMMARY, GraphSpec
    from heli_sil.ros.common import joint_state, message_class, to_time
    stamp = 12 * 10**9 + 345_678_901
    # the run summary has no stamp: it is never recorded (nor offered to the recorder)
    every = GraphSpec((PLANT, *CONTROLLERS.values(), RECORDER))
    assert RUN_SUMMARY in every.published() and RUN_SUMMARY not in every.recorded()
    for topic, type_name in TOPIC_TYPES.items():
        if topic == RUN_SUMMARY:
            continue
        cls = message_class(type_name)
        msg = cls()
        if hasattr(msg, "header"):
            msg.header.stamp = to_time(stamp)
        elif hasattr(msg, "stamp"):  # rcl_interfaces/ParameterEvent (written at the last
            msg.stamp = to_time(stamp)  # sample's stamp all the same: contract.recording)
        else:
            msg.clock = to_time(stamp)
        assert leading_stamp_ns(serialize_message(msg)) == stamp, topic
    data = serialize_message(joint_state(stamp, ["a"], position=np.array([1.0])))
    assert leading_stamp_ns(data) == stamp
    with pytest.raises(ValueError):
        leading_stamp_ns(b"\x00\x01\x00\x00")


@pytest.mark.parametrize("names,effort,reason", [
    (["front_motor", "rear_motor"], [1.0, 2.0], ""),
    (["rear_motor", "front_motor"], [2.0, 1.0], ""),
    (["front_motor", "rear_motor"], [float("nan"), 1.0], "non_finite"),
    (["front_motor", "rear_motor"], [float("inf"), 1.0], "non_finite"),
    (["front_motor", "rear_motor"], [1.0], "length"),
    (["front_motor"], [1.0], "names"),
    (["front_motor", "tail_motor"], [1.0, 2.0], "names"),
    (["front_motor", "front_motor"], [1.0, 2.0], "names"),
])
def test_command_parsing(names, effort, reason):
    volts, why = parse_command(names, effort)
    assert why == reason
    if not reason:
        assert volts == (1.0, 2.0)


def test_run_rejects_bad_overrides_before_starting_anything(capsys, tmp_path):
    code = main(["run", "--controller", "pid", "--bag", str(tmp_path / "b"),
                 "--param", "mass_step.interpretation=half"])
    assert code == 2
    assert "mass_step.interpretation must be one of" in capsys.readouterr().err
    assert not (tmp_path / "b").exists()
    with pytest.raises(SystemExit):
        main(["run", "--controller", "pid", "--param", "no-equals-sign"])
