"""Foreign writers on the graph's own topics: a second /reference, /joint_states or /clock.

The plant guards /voltages (heli_sil.contract.commands: one owner at a time); the graph's
other topics each have exactly one writer of the graph's own: the reference node writes
/reference, the plant /joint_states and /clock. A hand-started second reference_node on a
run's domain went unnoticed beside the graph's (issue 38): two circles on one topic, and a
controller following whichever spoke last. The plant counts each topic's writers (the DDS
graph, ``get_publishers_info_by_topic``) every ``CHECK_PERIOD_S`` and reports a writer more
than the graph has as an ERROR on /diagnostics at once, and in its run summary.
"""

from __future__ import annotations

from heli_sil.contract.graph import CLOCK, JOINT_STATES, REFERENCE

CHECK_PERIOD_S = 0.25  # a foreign writer is said within this (plus DDS discovery)
OWN_WRITERS = {REFERENCE: 1, JOINT_STATES: 1, CLOCK: 1}  # the graph's own writers per topic


def foreign_writers(writers: dict[str, list[str]]) -> list[str]:
    """What is wrong, one text per topic with more writers than the graph's own.

    ``writers``: topic -> the writing nodes' names (namespace/name), as DDS lists them.
    """
    found = []
    for topic, own in OWN_WRITERS.items():
        names = writers.get(topic, [])
        if len(names) > own:
            found.append(f"{len(names)} writers on {topic} ({', '.join(sorted(names))}), the "
                         f"graph has {own}: a node that is not the graph's writes it")
    return found
