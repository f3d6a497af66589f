"""Foreign writers on the graph's topics (issue 38): a second reference_node is an ERROR.

A run paced at real time; a reference_node started by hand on its domain writes /reference
beside the graph's own. The plant says so on /diagnostics (ERROR, naming the topic and its
writers) within a second of the second writer being visible in the DDS graph, and its run
summary carries it.
"""

import subprocess
import time

from graph_run import GraphRun, RosClient
from helpers import BIN, node_env

from heli_sil.contract.graph_writers import foreign_writers
from heli_sil.contract.run_summary import RunSummary
from heli_sil.evaluation.analysis import analyze_bag


def test_a_writer_more_than_the_graph_has_is_named_per_topic():
    assert foreign_writers({"/reference": ["/reference"], "/joint_states": ["/heli_plant"],
                            "/clock": ["/heli_plant"]}) == []
    found = foreign_writers({"/reference": ["/reference", "/reference"],
                             "/clock": ["/heli_plant", "/my_sim"], "/voltages": ["/a", "/b"]})
    assert found == ["2 writers on /reference (/reference, /reference), the graph has 1: a "
                     "node that is not the graph's writes it",
                     "2 writers on /clock (/heli_plant, /my_sim), the graph has 1: a node that "
                     "is not the graph's writes it"]  # /voltages: the plant's arbiter's
    summary = RunSummary(states=10, commands_applied=10, missing=0, late=0, timeout_samples=0,
                         foreign_writers=found[:1])
    assert RunSummary.from_json(summary.to_json()) == summary
    assert summary.problems() == "foreign writers: " + found[0]


def test_a_second_reference_node_on_a_runs_domain_is_an_error_within_a_second(tmp_path):
    from diagnostic_msgs.msg import DiagnosticArray

    from heli_sil.ros.common import graph_qos
    from heli_sil.tools.orchestrator import DomainLease

    lease = DomainLease()
    domain = lease.domain_id
    with GraphRun("--controller", "pid", "--duration", "30", "--domain-id", str(domain),
                  "--bag", str(tmp_path / "bag"), "--param", "lockstep_speed_limit=1",
                  lease=lease) as run:
        lease.release()  # the run holds it now
        client = RosClient(domain)
        errors: list[tuple[float, str]] = []

        def on_status(msg: DiagnosticArray) -> None:
            for s in msg.status:
                level = s.level[0] if isinstance(s.level, bytes) else int(s.level)
                if s.name == "heli_plant: plant" and level == 2:  # ERROR
                    errors.append((time.monotonic(), s.message))
        client.node.create_subscription(DiagnosticArray, "/diagnostics", on_status,
                                        graph_qos())
        foreign = subprocess.Popen([str(BIN / "reference_node")], env=node_env(domain),
                                   stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        try:
            seen = None
            deadline = time.monotonic() + 60
            while time.monotonic() < deadline and not (seen and errors):
                client.executor.spin_once(timeout_sec=0.01)
                if seen is None and len(
                        client.node.get_publishers_info_by_topic("/reference")) >= 2:
                    seen = time.monotonic()  # the second writer is in the DDS graph
            assert seen is not None, "the hand-started reference_node never appeared"
            assert errors, "no ERROR from the plant"
            at, message = errors[0]
            assert "2 writers on /reference" in message, message
            # the plant checks every 0.25 s and reports at once; its own discovery of the
            # writer may come a little after this client's (or before: then at < seen)
            print(f"the ERROR came {at - seen:+.3f} s after the second writer was visible")
            assert at - seen < 1.0, (at - seen, message)
        finally:
            foreign.terminate()
            foreign.wait(timeout=30)
            client.close()
        run.interrupt()
        run.wait()
    faults = analyze_bag(tmp_path / "bag").faults  # the ERROR statuses the bag recorded
    assert any(f["node"] == "heli_plant: plant" and "2 writers on /reference" in f["message"]
               for f in faults), faults
