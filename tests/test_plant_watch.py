"""heli_sil.ros.plant_watch: the DDS environment a watch's participant is made in."""

import os
import threading
import time

from heli_sil.ros.dds import participant_environment as _environment


def test_the_graphs_dds_settings_hold_while_a_participant_is_made_and_go_after(monkeypatch):
    monkeypatch.setenv("ROS_DOMAIN_ID", "0")
    monkeypatch.setenv("FASTDDS_BUILTIN_TRANSPORTS", "DEFAULT")
    monkeypatch.setenv("HOME_OF_SOMETHING_ELSE", "kept")
    monkeypatch.delenv("ROS_AUTOMATIC_DISCOVERY_RANGE")  # the suite's (conftest), not here
    with _environment({"ROS_DOMAIN_ID": "17", "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}):
        assert os.environ["ROS_DOMAIN_ID"] == "17"
        assert os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
        assert "FASTDDS_BUILTIN_TRANSPORTS" not in os.environ  # not the graph's: not seen
        assert os.environ["HOME_OF_SOMETHING_ELSE"] == "kept"  # not a DDS setting: untouched
    assert os.environ["ROS_DOMAIN_ID"] == "0"
    assert os.environ["FASTDDS_BUILTIN_TRANSPORTS"] == "DEFAULT"
    assert "ROS_AUTOMATIC_DISCOVERY_RANGE" not in os.environ


def test_two_watches_made_from_two_threads_each_see_their_own_graphs_settings(monkeypatch):
    monkeypatch.delenv("ROS_DOMAIN_ID", raising=False)
    seen: dict[str, list[str | None]] = {"3": [], "4": []}
    entered = threading.Event()

    def make(domain: str) -> None:
        with _environment({"ROS_DOMAIN_ID": domain}):
            entered.set()
            for _ in range(5):  # while rcl would read it: the other thread tries to swap now
                seen[domain].append(os.environ.get("ROS_DOMAIN_ID"))
                time.sleep(0.02)

    first = threading.Thread(target=make, args=("3",))
    first.start()
    entered.wait(5.0)
    second = threading.Thread(target=make, args=("4",))
    second.start()
    first.join()
    second.join()
    assert seen == {"3": ["3"] * 5, "4": ["4"] * 5}
    assert "ROS_DOMAIN_ID" not in os.environ
