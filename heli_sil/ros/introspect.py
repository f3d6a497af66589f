"""ros2cli-like inspection for pip-only installs: topic list|info|echo|hz, node list, param.

Each command joins the given ROS domain (``--domain-id``, default: ROS_DOMAIN_ID) with a
short-lived node, waits for discovery to settle within ``--spin-time`` (heli_sil.ros.discovery:
until what was asked for is found, or nothing new has come for a while) and answers like its
ros2cli counterpart: same arguments where they exist, YAML-like echo output, ``hz`` with
min/max/std of the period, ``param set`` exiting non-zero on rejection. Finding nothing is
said with the domain, exit 1 (ros2cli prints an empty list).
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from collections import deque
from typing import Any

import yaml

from heli_sil.contract.graph import CONTROLLERS
from heli_sil.ros.discovery import InspectionNode, Verdict

PARAMETER_SERVICE_TIMEOUT_S = 10.0  # a node's parameter services must answer within this
SPIN_TIME_S = 5.0  # --spin-time: the bound on discovery (a loaded 2-core machine took > 2 s)


def message_to_plain(msg: Any) -> Any:
    """A ROS message as nested dicts and lists (field order kept)."""
    if hasattr(msg, "get_fields_and_field_types"):
        return {name: message_to_plain(getattr(msg, name))
                for name in msg.get_fields_and_field_types()}
    if isinstance(msg, list | tuple) or type(msg).__name__ in ("array", "ndarray"):
        return [message_to_plain(v) for v in msg]
    if isinstance(msg, float) and math.isnan(msg):
        return ".nan"
    return msg.item() if hasattr(msg, "item") else msg


def _types(s: InspectionNode, topic: str | None = None, bound_s: float | None = None
           ) -> dict[str, list[str]] | None:
    """{topic: types} once discovery settled: at once when ``topic`` is found; None if absent.

    Without ``topic``: once some other node is seen and nothing new comes (our own node has
    topics too, so the nodes say whether there is a graph).
    """
    if topic is not None:
        verdict, types = s.settle(lambda: dict(s.node.get_topic_names_and_types()),
                                  found=lambda t: topic in t, at_once=True, bound_s=bound_s)
    else:
        verdict, (_, types) = s.settle(lambda: (s.node_names(), dict(
            s.node.get_topic_names_and_types())), found=lambda v: bool(v[0]))
    return types if verdict is Verdict.FOUND else None


def cmd_topic_list(s: InspectionNode, args: argparse.Namespace) -> int:
    """ros2 topic list [-t]."""
    types = _types(s)
    if types is None:
        print(s.nothing("no topics of any node"), file=sys.stderr)
        return 1
    for topic, names in sorted(types.items()):
        print(f"{topic} [{', '.join(names)}]" if args.show_types else topic)
    return 0


def _qos_text(q: Any) -> list[str]:
    return [f"  Reliability: {q.reliability.name}", f"  History (Depth): {q.history.name} "
            f"({q.depth})", f"  Durability: {q.durability.name}",
            f"  Lifespan: {q.lifespan}", f"  Deadline: {q.deadline}",
            f"  Liveliness: {q.liveliness.name}"]


def cmd_topic_info(s: InspectionNode, args: argparse.Namespace) -> int:
    """ros2 topic info TOPIC [-v]."""
    found = _types(s, args.topic)
    if found is None:
        print(s.nothing(f"Unknown topic '{args.topic}': no endpoint of it"), file=sys.stderr)
        return 1
    # the topic is there: now until its endpoints stop coming (quiet), within the bound
    s.settle(lambda: [sorted(i.node_name for i in side) for side in (
        s.node.get_publishers_info_by_topic(args.topic),
        s.node.get_subscriptions_info_by_topic(args.topic))], found=lambda _v: True)
    pubs = s.node.get_publishers_info_by_topic(args.topic)
    subs = s.node.get_subscriptions_info_by_topic(args.topic)
    print(f"Type: {', '.join(found[args.topic])}")
    for label, infos in (("Publisher", pubs), ("Subscription", subs)):
        print(f"{label} count: {len(infos)}")
        if args.verbose:
            for info in infos:
                print(f"\nNode name: {info.node_name}\nNode namespace: {info.node_namespace}\n"
                      f"Topic type: {info.topic_type}\nEndpoint type: {label.upper()}\n"
                      "QoS profile:")
                print("\n".join(_qos_text(info.qos_profile)))
    return 0


def _subscribe(s: InspectionNode, topic: str, callback: Any, wait_s: float | None) -> bool:
    """Subscribe once the topic has a publisher, and let the writers seen by then match.

    Like ros2 topic echo, wait for one to appear (``wait_s`` at most, or for ever), saying
    so once; then up to ``--spin-time`` for the subscription to match them.
    """
    from heli_sil.ros.common import graph_qos, message_class  # defers rclpy
    end = None if wait_s is None else time.monotonic() + wait_s
    types = (_types(s, topic, wait_s) or {}).get(topic)
    if not types:
        print(f"WARNING: topic [{topic}] does not appear to be published yet (is --domain-id "
              "right?); waiting for it", file=sys.stderr, flush=True)
    while not types:
        if end is not None and time.monotonic() > end:
            print(f"Unknown topic '{topic}': no publisher seen", file=sys.stderr)
            return False
        s.spin_for(0.1)
        types = dict(s.node.get_topic_names_and_types()).get(topic)
    sub = s.node.create_subscription(message_class(types[0]), topic, callback, graph_qos(100))
    # the writers seen so far matched first, so that --duration counts from there (a loaded
    # machine's endpoint matching took seconds: a 3 s window got one status of two writers)
    bound_s = s.rule.bound_s if wait_s is None else min(wait_s, s.rule.bound_s)
    until = time.monotonic() + bound_s
    while (sub.get_publisher_count() < s.node.count_publishers(topic)
           and time.monotonic() < until):
        s.spin_for(0.05)
    return True


def cmd_topic_echo(s: InspectionNode, args: argparse.Namespace) -> int:
    """ros2 topic echo TOPIC [--once] [--field F] [--times N]: YAML documents split by ---."""
    received: deque[Any] = deque()
    if not _subscribe(s, args.topic, lambda m: received.append(m), args.timeout):
        return 1
    shown = 0
    end = None if args.timeout is None else time.monotonic() + args.timeout
    limit = 1 if args.once else args.times
    while limit is None or shown < limit:
        if end is not None and time.monotonic() > end:
            return 0 if shown else 1
        s.executor.spin_once(timeout_sec=0.05)
        while received and (limit is None or shown < limit):
            plain = message_to_plain(received.popleft())
            for part in (args.field.split(".") if args.field else []):
                plain = plain[part]
            text = yaml.safe_dump(plain, sort_keys=False, default_flow_style=False)
            print(text.rstrip("\n").replace("'.nan'", ".nan"))
            print("---", flush=True)
            shown += 1
    return 0


def hz_summary(arrivals_s: list[float]) -> str:
    """ros2 topic hz's lines for a window of arrival times."""
    import numpy as np
    periods = np.diff(np.asarray(arrivals_s))
    mean = periods.mean()
    return (f"average rate: {1.0 / mean:.3f}\n\tmin: {periods.min():.3f}s max: "
            f"{periods.max():.3f}s std dev: {periods.std():.5f}s window: {len(periods) + 1}")


def cmd_topic_hz(s: InspectionNode, args: argparse.Namespace) -> int:
    """ros2 topic hz TOPIC [--window N]: rate, min/max/std of the period, once a second."""
    arrivals: deque[float] = deque(maxlen=args.window)
    if not _subscribe(s, args.topic, lambda _: arrivals.append(time.monotonic()), args.duration):
        return 1
    end = None if args.duration is None else time.monotonic() + args.duration
    next_print = time.monotonic() + 1.0
    printed = False
    while end is None or time.monotonic() < end:
        s.executor.spin_once(timeout_sec=0.05)
        if time.monotonic() >= next_print:
            next_print += 1.0
            if len(arrivals) > 1:
                print(hz_summary(list(arrivals)), flush=True)
                printed = True
    return 0 if printed else 1


LEVELS = {0: "OK", 1: "WARN", 2: "ERROR", 3: "STALE"}


def format_status(stamp_s: float, status: Any) -> str:
    """One diagnostic status as a line."""
    level = status.level if isinstance(status.level, int) else int.from_bytes(status.level)
    pairs = " ".join(f"{kv.key}={kv.value}" for kv in status.values)
    return f"[t={stamp_s:8.2f} s] {status.name} {LEVELS.get(level, level)} ({status.message}): " \
           f"{pairs}"


def cmd_diagnostics(s: InspectionNode, args: argparse.Namespace) -> int:
    """Print /diagnostics live, one line per status."""
    received: deque[Any] = deque()
    # every node has its status: first until their writers stop appearing (as topic info)
    s.settle(lambda: sorted(i.node_name for i in s.node.get_publishers_info_by_topic(
        "/diagnostics")), found=bool)
    if not _subscribe(s, "/diagnostics", lambda m: received.append(m), args.duration):
        return 1
    end = None if args.duration is None else time.monotonic() + args.duration
    shown = 0
    while end is None or time.monotonic() < end:
        s.executor.spin_once(timeout_sec=0.05)
        while received:
            msg = received.popleft()
            stamp = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
            for status in msg.status:
                print(format_status(stamp, status), flush=True)
                shown += 1
    return 0 if shown else 1


def cmd_swap(s: InspectionNode, args: argparse.Namespace) -> int:
    """Deactivate the active controller, activate --to."""
    from heli_sil.ros.swap import SwapError, controller_nodes, swap  # defers rclpy
    target, every = CONTROLLERS[args.to].name, {f"/{c}" for c in controller_nodes()}
    # every controller at once; else what came once discovery settled, within --spin-time
    _, nodes = s.settle(s.node_names, found=lambda n: every <= n, at_once=True)
    if f"/{target}" not in nodes:
        print(s.nothing(f"swap failed: no /{target}") + "; a run starts the other controller "
              "with --standby or --swap-to", file=sys.stderr)
        return 1
    try:
        print(swap(s, target, present=[n.lstrip("/") for n in nodes & every]))
    except SwapError as err:
        print(f"swap failed: {err}", file=sys.stderr)
        return 1
    return 0


def cmd_node_list(s: InspectionNode, args: argparse.Namespace) -> int:
    """ros2 node list."""
    verdict, nodes = s.settle(s.node_names)
    if verdict is Verdict.ABSENT:
        print(s.nothing("no nodes"), file=sys.stderr)
        return 1
    for name in sorted(nodes):
        print(name)
    return 0


def _param_client(s: InspectionNode, node: str) -> Any:
    from rclpy.parameter_client import AsyncParameterClient
    name = "/" + node.lstrip("/")
    verdict, _ = s.settle(s.node_names, found=lambda n: name in n, at_once=True)
    if verdict is Verdict.ABSENT:
        print(s.nothing(f"Node not found: {name}"), file=sys.stderr)
        return None
    client = AsyncParameterClient(s.node, node.lstrip("/"))
    if not client.wait_for_services(timeout_sec=PARAMETER_SERVICE_TIMEOUT_S):
        print(f"Node {name} has no parameter services (after "
              f"{PARAMETER_SERVICE_TIMEOUT_S:.0f} s)", file=sys.stderr)
        return None
    return client


def cmd_param_list(s: InspectionNode, args: argparse.Namespace) -> int:
    """ros2 param list NODE."""
    client = _param_client(s, args.node)
    if client is None:
        return 1
    result = s.wait(client.list_parameters(), 10.0)
    if result is None:
        return 1
    print(f"{args.node if args.node.startswith('/') else '/' + args.node}:")
    for name in sorted(result.result.names):
        print(f"  {name}")
    return 0


def parameter_value_plain(value: Any) -> Any:
    """A rcl_interfaces/ParameterValue as a Python value."""
    from rclpy.parameter import parameter_value_to_python
    v = parameter_value_to_python(value)
    return list(v) if isinstance(v, list | tuple) or type(v).__name__ == "array" else v


def cmd_param_get(s: InspectionNode, args: argparse.Namespace) -> int:
    """ros2 param get NODE NAME."""
    client = _param_client(s, args.node)
    if client is None:
        return 1
    result = s.wait(client.get_parameters([args.name]), 10.0)
    if result is None or not result.values or result.values[0].type == 0:
        print(f"Parameter not set: {args.name}", file=sys.stderr)
        return 1
    value = parameter_value_plain(result.values[0])
    kind = type(value).__name__ if not isinstance(value, list) else "array"
    names = {"float": "Double", "int": "Integer", "str": "String", "bool": "Boolean",
             "array": "Array"}
    print(f"{names.get(kind, kind)} value is: {value}")
    return 0


def cmd_param_set(s: InspectionNode, args: argparse.Namespace) -> int:
    """ros2 param set NODE NAME VALUE (YAML value); exit 1 when the node rejects it."""
    from rclpy.parameter import Parameter
    try:  # the value first: a typo should not wait for the node
        value = yaml.safe_load(args.value)
        Parameter(args.name, value=value)
    except (yaml.YAMLError, TypeError, ValueError) as err:  # not a value a parameter can hold
        print(f"heli-sil: error: {args.value!r} is not a parameter value "
              f"({str(err).splitlines()[0]})", file=sys.stderr)
        return 2
    client = _param_client(s, args.node)
    if client is None:
        return 1
    if isinstance(value, list) and value and all(isinstance(v, int | float) for v in value) \
            and any(isinstance(v, float) for v in value):
        value = [float(v) for v in value]
    result = s.wait(client.set_parameters([Parameter(args.name, value=value)]), 10.0)
    if result is None:
        print("Setting parameter failed: no answer", file=sys.stderr)
        return 1
    r = result.results[0]
    if not r.successful:
        print(f"Setting parameter failed: {r.reason}", file=sys.stderr)
        return 1
    print("Set parameter successful")
    return 0


def add_parsers(sub: Any, domain_arg: Any) -> None:
    """Add the topic, node and param subcommands to the heli-sil parser."""
    def common(p: argparse.ArgumentParser) -> None:
        p.add_argument("--domain-id", type=domain_arg, default=None, metavar="N",
                       help="ROS domain (default: ROS_DOMAIN_ID, else 0)")
        p.set_defaults(behind_the_graph=True)  # yields to a real-time graph (heli_sil.process)
        p.add_argument("--spin-time", type=float, default=SPIN_TIME_S, metavar="S",
                       help="at most this long to wait for discovery: until what was asked "
                            f"for is found, or nothing new comes (default {SPIN_TIME_S:.0f})")

    topic = sub.add_parser("topic", help="like ros2 topic: list, info, echo, hz")
    tsub = topic.add_subparsers(dest="topic_command", required=True, metavar="VERB")
    p = tsub.add_parser("list", help="topics on the domain")
    p.add_argument("-t", "--show-types", action="store_true")
    common(p)
    p.set_defaults(func=run_inspect, inspect=cmd_topic_list)
    p = tsub.add_parser("info", help="type and endpoints of a topic")
    p.add_argument("topic")
    p.add_argument("-v", "--verbose", action="store_true", help="endpoints with their QoS")
    common(p)
    p.set_defaults(func=run_inspect, inspect=cmd_topic_info)
    p = tsub.add_parser("echo", help="print messages as YAML documents")
    p.add_argument("topic")
    p.add_argument("--once", action="store_true", help="print one message and exit")
    p.add_argument("--times", type=int, default=None, metavar="N", help="print N messages")
    p.add_argument("--field", default=None, help="print only this field (dotted)")
    p.add_argument("--timeout", type=float, default=None, metavar="S",
                   help="give up after S seconds (exit 1 if nothing came)")
    common(p)
    p.set_defaults(func=run_inspect, inspect=cmd_topic_echo)
    p = tsub.add_parser("hz", help="publishing rate with min/max/std of the period")
    p.add_argument("topic")
    p.add_argument("-w", "--window", type=int, default=10000, metavar="N")
    p.add_argument("--duration", type=float, default=None, metavar="S",
                   help="stop after S seconds (default: until Ctrl-C)")
    common(p)
    p.set_defaults(func=run_inspect, inspect=cmd_topic_hz)

    p = sub.add_parser("diagnostics", help="print /diagnostics live (plant and controllers)")
    p.add_argument("--duration", type=float, default=None, metavar="S",
                   help="stop after S seconds (default: until Ctrl-C)")
    common(p)
    p.set_defaults(func=run_inspect, inspect=cmd_diagnostics)

    p = sub.add_parser("swap", help="swap the active controller (lifecycle services)")
    p.add_argument("--to", required=True, choices=list(CONTROLLERS))
    common(p)
    p.set_defaults(func=run_inspect, inspect=cmd_swap)

    node = sub.add_parser("node", help="like ros2 node: list")
    nsub = node.add_subparsers(dest="node_command", required=True, metavar="VERB")
    p = nsub.add_parser("list", help="nodes on the domain")
    common(p)
    p.set_defaults(func=run_inspect, inspect=cmd_node_list)

    param = sub.add_parser("param", help="like ros2 param: list, get, set")
    psub = param.add_subparsers(dest="param_command", required=True, metavar="VERB")
    p = psub.add_parser("list", help="a node's parameters")
    p.add_argument("node")
    common(p)
    p.set_defaults(func=run_inspect, inspect=cmd_param_list)
    p = psub.add_parser("get", help="one parameter's value")
    p.add_argument("node")
    p.add_argument("name")
    common(p)
    p.set_defaults(func=run_inspect, inspect=cmd_param_get)
    p = psub.add_parser("set", help="set a parameter (exit 1 when the node rejects it)")
    p.add_argument("node")
    p.add_argument("name")
    p.add_argument("value", help="YAML value, e.g. 10.0 or '[5.0, 5.0]'")
    common(p)
    p.set_defaults(func=run_inspect, inspect=cmd_param_set)


def run_inspect(args: argparse.Namespace) -> int:
    """Start an inspection node on the domain and run the chosen inspection command."""
    s = InspectionNode(args.domain_id, args.spin_time)
    try:
        return int(args.inspect(s, args))
    finally:
        s.close()
