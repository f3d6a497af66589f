"""The rule the inspection verbs wait on discovery with (heli_sil.ros.discovery): time passed
in; and what a verb says when it finds nothing."""

import pytest

from heli_sil.ros.discovery import HINT, SettleRule, Verdict

RULE = SettleRule(bound_s=5.0, quiet_s=2.0)


def test_a_list_waits_until_nothing_new_has_come_for_the_quiet_time():
    # a node seen at 1.0 s, another at 1.8 s: not settled until 2 s after the last one
    assert RULE.verdict(elapsed_s=2.5, quiet_for_s=0.7, found=True) is Verdict.WAIT
    assert RULE.verdict(elapsed_s=3.79, quiet_for_s=1.99, found=True) is Verdict.WAIT
    assert RULE.verdict(elapsed_s=3.8, quiet_for_s=2.0, found=True) is Verdict.FOUND


def test_nothing_found_is_absent_only_at_the_bound():
    # an empty graph is as quiet as a settled one: quiet alone never ends an empty wait
    assert RULE.verdict(elapsed_s=4.99, quiet_for_s=4.99, found=False) is Verdict.WAIT
    assert RULE.verdict(elapsed_s=5.0, quiet_for_s=5.0, found=False) is Verdict.ABSENT
    assert RULE.verdict(elapsed_s=5.0, quiet_for_s=5.0, found=False,
                        at_once=True) is Verdict.ABSENT


def test_what_is_there_at_the_bound_is_the_answer_even_if_it_still_changes():
    assert RULE.verdict(elapsed_s=5.0, quiet_for_s=0.1, found=True) is Verdict.FOUND


def test_a_named_node_or_topic_is_enough_as_soon_as_it_is_there():
    assert RULE.verdict(elapsed_s=0.3, quiet_for_s=0.0, found=True,
                        at_once=True) is Verdict.FOUND
    assert RULE.verdict(elapsed_s=0.3, quiet_for_s=0.0, found=False,
                        at_once=True) is Verdict.WAIT


@pytest.mark.parametrize("bound_s", [0.5, 2.0, 10.0])
def test_the_bound_is_the_spin_time_whatever_the_quiet_time(bound_s):
    rule = SettleRule(bound_s=bound_s, quiet_s=2.0)
    assert rule.verdict(bound_s - 1e-6, 0.0, False) is Verdict.WAIT
    assert rule.verdict(bound_s, 0.0, False) is Verdict.ABSENT


def test_the_hint_names_the_command_that_prints_the_domain():
    assert "`heli-sil run` prints its domain" in HINT


@pytest.mark.parametrize("verb", [("node", "list"), ("topic", "list"),
                                  ("topic", "info", "/voltages"),
                                  ("param", "get", "/nnpd_controller", "nnpd.f_gain"),
                                  ("swap", "--to", "nnpd")])
def test_a_verb_on_a_domain_without_a_graph_says_so_within_its_spin_time(verb, held_domain):
    """Not an empty answer with exit 0: the domain, the wait and the hint, exit 1, in time."""
    import time

    from helpers import heli_sil
    start = time.monotonic()
    res = heli_sil(*verb, "--domain-id", str(held_domain), "--spin-time", "2", timeout=60)
    wall = time.monotonic() - start
    assert res.returncode == 1, res.stdout + res.stderr
    assert res.stdout == ""
    assert f"on ROS domain {held_domain} after 2.0 s ({HINT})" in res.stderr, res.stderr
    # the bound, plus the interpreter's start and leaving the domain (swap: 17.8 s before)
    assert wall < 2.0 + 8.0, wall
