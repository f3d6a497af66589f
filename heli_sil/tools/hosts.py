"""The controller on another host: ``heli-sil controller`` there, ``run --netns`` here.

A run whose controller is on a second machine is two commands, one per host (README, "The
controller on a second machine"):

- the plant host: ``heli-sil run --remote-controller --controller K --domain-id D ...`` starts
  the plant, the reference and the recorder, and waits for the controller;
- the controller host: ``heli-sil controller K --domain-id D ...`` (same scenario, seed, mode
  and --param values) starts that controller with the parameters the run gives it, and ends
  when the plant has left the graph.

DDS finds the other host the standard way: ``ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET`` and
``ROS_STATIC_PEERS`` (the other host's address). ``run --netns`` (root) runs exactly these two
commands on one machine, each in a network namespace of its own joined by a veth pair, with
``FASTDDS_BUILTIN_TRANSPORTS=UDPv4`` so that no shared memory joins the two sides: every
sample crosses the veth as UDP, as it would cross a wire.

The namespaces are made with iproute2's ``ip``, not pyroute2 (issue 33 asked for one or the
reason): a node must be started inside its namespace, and ``ip netns exec`` does that as
iproute2 defines it (setns, then /sys remounted for the namespace and /etc/netns bound, then
exec: the same pid, supervised as any node); pyroute2 could make the links, but starting the
process would still need ``ip`` or a hand-written setns in a preexec hook of a threaded parent.
With ``ip`` needed either way, the nine set-up calls stay ``ip`` calls: one tool, one place.
"""

from __future__ import annotations

import dataclasses
import os
import shlex
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import IO

import yaml

from heli_core.errors import HeliSilError
from heli_core.scenario import default_scenario_path
from heli_sil.contract.graph import CONTROLLERS
from heli_sil.contract.run_params import (
    RunRequest,
    graph_spec,
    node_parameters,
    write_params_file,
)
from heli_sil.ros.dds import graph_env
from heli_sil.tools.leases import DomainLease
from heli_sil.tools.supervise import Graph, NodeProcess, supervising

# what both hosts set for DDS (README, "The controller on a second machine")
UDP_ONLY = {"FASTDDS_BUILTIN_TRANSPORTS": "UDPv4", "ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET"}
CONTROLLER_EXIT_GRACE_S = 10.0  # after the plant host ended: the controller sees it leave
PLANT_HOST_STOP_S = 90.0  # after Ctrl-C: the plant host's run stops its graph in order


class NetnsError(HeliSilError):
    """The network namespaces of a --netns run could not be made."""


def rtps_ports(domain_id: int, participants: int = 10) -> tuple[int, int]:
    """The UDP port range DDS uses on ``domain_id`` (RTPS well-known ports, PB 7400, DG 250).

    Discovery multicast 7400 + 250 D, user multicast +1; each participant p's discovery and
    user unicast 7410 + 250 D + 2p and 7411 + 250 D + 2p. The firewall opens this range.
    """
    base = 7400 + 250 * domain_id
    return base, base + 11 + 2 * (participants - 1)


def _yaml_text(value: object) -> str:
    """``value`` as the YAML text of a --param (inf and NaN stay numbers)."""
    return yaml.safe_dump(value, default_flow_style=True).removesuffix("...\n").strip()


def shared_settings(req: RunRequest) -> list[str]:
    """What both hosts' commands must agree on: mode, seed, scenario, duration, --param.

    The shipped scenario is left out (each host has its own checkout path to it).
    """
    out = ["--mode", req.mode, "--seed", str(req.seed)]
    if req.scenario_file.resolve() != default_scenario_path().resolve():
        out += ["--scenario", str(req.scenario_file)]
    if req.duration_s is not None:
        out += ["--duration", repr(req.duration_s)]
    for name, value in req.overrides.items():
        out += ["--param", f"{name}={_yaml_text(value)}"]
    return out


def controller_command(req: RunRequest) -> list[str]:
    """The controller host's command for the run ``req`` (its domain given)."""
    return ["heli-sil", "controller", req.controller, "--domain-id", str(req.domain_id),
            *shared_settings(req)]


def controller_host_line(req: RunRequest, env: dict[str, str]) -> str:
    """The controller host's command as one shell line, with the exports it needs there.

    ``env``: the plant host's graph environment. The other side's discovery range and
    transports are this side's; its static peer is this host's address towards our first
    static peer (the controller host), when there is one. The program's path is this
    checkout's (relative to the working directory when inside it): the other host has the
    same checkout.
    """
    exports = {"ROS_AUTOMATIC_DISCOVERY_RANGE": env.get("ROS_AUTOMATIC_DISCOVERY_RANGE",
                                                        "SUBNET")}
    peers = [p for p in env.get("ROS_STATIC_PEERS", "").split(";") if p.strip()]
    if peers:
        exports["ROS_STATIC_PEERS"] = _address_towards(peers[0].strip()) or "<this host>"
    if env.get("FASTDDS_BUILTIN_TRANSPORTS"):
        exports["FASTDDS_BUILTIN_TRANSPORTS"] = env["FASTDDS_BUILTIN_TRANSPORTS"]
    program = Path(sys.executable).parent / "heli-sil"
    relative = os.path.relpath(program)
    argv = [relative if not relative.startswith("..") else str(program),
            *controller_command(req)[1:]]
    return ("export " + " ".join(f"{k}={shlex.quote(v)}" for k, v in exports.items())
            + "; " + shlex.join(argv))


def _address_towards(peer: str) -> str | None:
    """The IPv4 address of this host on the route to ``peer`` (a UDP connect sends nothing)."""
    import socket
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        try:
            sock.connect((peer, 7400))
            return str(sock.getsockname()[0])
        except OSError:  # not an address, or no route to it
            return None


def plant_command(req: RunRequest) -> list[str]:
    """The plant host's command for the run ``req`` (its domain given)."""
    return ["heli-sil", "run", "--remote-controller", "--controller", req.controller,
            "--domain-id", str(req.domain_id), "--bag", str(req.bag_dir),
            *shared_settings(req)]


def run_controller_alone(req: RunRequest, out: IO[str] = sys.stdout) -> int:
    """``heli-sil controller``: one of our controllers, for a plant on another host.

    Its parameters are the ones ``heli-sil run`` would give it in the same run (same scenario,
    seed, mode, overrides), so the run is the one-host run. It ends once the plant has left.
    """
    assert req.domain_id is not None
    spec = graph_spec(req)
    controller = CONTROLLERS[req.controller]
    env = graph_env(dict(os.environ), req.domain_id, remote=True)
    with tempfile.TemporaryDirectory(prefix="heli-sil-") as tmp:
        params = Path(tmp) / "params.yaml"
        values, per_node = node_parameters(req, spec)
        write_params_file(params, values, {controller.name: {
            **per_node[controller.name], "exit_when_plant_leaves": True}})
        assert controller.executable is not None
        node = NodeProcess(controller.name, [str(Path(sys.executable).parent
                                                 / controller.executable),
                                             "--ros-args", "--params-file", str(params)])
        graph = Graph([node], env, out)
        graph.say(f"domain {req.domain_id}; controller {req.controller}; mode {req.mode}; "
                  f"seed {req.seed}; discovery {env['ROS_AUTOMATIC_DISCOVERY_RANGE']}, static "
                  f"peers {env.get('ROS_STATIC_PEERS') or 'none'}; waiting for the plant")
        return _supervise(graph, [node])


def _supervise(graph: Graph, order: list[NodeProcess],
               first_ended: NodeProcess | None = None, grace_s: float = 0.0,
               stop_timeout_s: float = 5.0) -> int:
    """Wait for the processes; Ctrl-C/SIGTERM stops them in ``order``; the first one's code.

    With ``first_ended``: once it has exited, the others get ``grace_s`` to end by themselves
    before they are stopped. Another one that fails first stops the rest. Each gets
    ``stop_timeout_s`` after SIGINT (a whole ``heli-sil run`` stops its graph in order).
    """
    failed: list[NodeProcess] = []
    with supervising(order) as interrupted:
        graph.start()
        ended_at: float | None = None
        while not interrupted:
            running = [n for n in order if n.process is not None and n.process.poll() is None]
            if not running:
                break
            failed = [n for n in order if n is not first_ended and n.process is not None
                      and n.process.poll() not in (None, 0)]
            if failed:
                graph.say(f"{failed[0].name} ended ({failed[0].describe_exit()}): stopping "
                          "the rest")
                break
            if first_ended is not None and first_ended not in running:
                ended_at = ended_at or time.monotonic()
                if time.monotonic() - ended_at > grace_s:
                    graph.say(f"{', '.join(n.name for n in running)} still running "
                              f"{grace_s:.0f} s after {first_ended.name} ended: stopping it")
                    break
            time.sleep(0.05)
        if interrupted.received is not None:
            graph.say(f"interrupted ({interrupted.received.name}): stopping")
        for n in order:
            graph.stop(n, sigint_timeout_s=stop_timeout_s)
        graph.close()
    if interrupted:
        return interrupted.exit_code
    if failed:
        return 1  # another host failed first
    first = order[0].process
    assert first is not None and first.returncode is not None
    if first.returncode == 0 and any(n.process is not None and n.process.returncode != 0
                                     and not n.stopped_by_us for n in order[1:]):
        return 1  # the plant host finished, but another host failed
    return first.returncode if first.returncode >= 0 else 1


@dataclass(frozen=True)
class Namespaces:
    """Two network namespaces joined by a veth pair: the plant host's and the controller's."""

    domain_id: int

    @property
    def plant(self) -> str:
        """The plant host's namespace."""
        return f"heli-sil-{self.domain_id}-plant"

    @property
    def controller(self) -> str:
        """The controller host's namespace."""
        return f"heli-sil-{self.domain_id}-controller"

    @property
    def plant_link(self) -> str:
        """The plant side's veth end."""
        return f"hs{self.domain_id}plant"  # interface names: at most 15 characters

    @property
    def controller_link(self) -> str:
        """The controller side's veth end."""
        return f"hs{self.domain_id}ctrl"

    @property
    def plant_ip(self) -> str:
        """The plant host's address."""
        return f"10.231.{self.domain_id}.1"

    @property
    def controller_ip(self) -> str:
        """The controller host's address."""
        return f"10.231.{self.domain_id}.2"

    def create(self) -> None:
        """Make both namespaces, the veth between them, their addresses and routes."""
        for ns in (self.plant, self.controller):
            self._clear_stale(ns)
        subprocess.run(["ip", "link", "delete", self.plant_link], capture_output=True,
                       check=False)  # a killed run's, made before it moved
        _ip("netns", "add", self.plant)
        _ip("netns", "add", self.controller)
        _ip("link", "add", self.plant_link, "type", "veth", "peer", "name",
            self.controller_link)
        for ns, link, ip in ((self.plant, self.plant_link, self.plant_ip),
                             (self.controller, self.controller_link, self.controller_ip)):
            _ip("link", "set", link, "netns", ns)
            _ip("-n", ns, "addr", "add", f"{ip}/24", "dev", link)
            _ip("-n", ns, "link", "set", "lo", "up")
            _ip("-n", ns, "link", "set", link, "up")
            # as on a LAN host: multicast (SUBNET discovery) leaves through the interface
            _ip("-n", ns, "route", "add", "224.0.0.0/4", "dev", link)

    def delete(self) -> None:
        """Remove both namespaces (the veth pair goes with them, or alone if still here)."""
        for ns in (self.plant, self.controller):
            subprocess.run(["ip", "netns", "delete", ns], capture_output=True, check=False)
        subprocess.run(["ip", "link", "delete", self.plant_link], capture_output=True,
                       check=False)

    def exec_argv(self, ns: str, argv: list[str]) -> list[str]:
        """``argv`` run inside namespace ``ns`` (``ip netns exec`` execs it: same pid)."""
        return ["ip", "netns", "exec", ns, *argv]

    def _clear_stale(self, ns: str) -> None:
        listed = subprocess.run(["ip", "netns", "list"], capture_output=True, text=True,
                                check=False).stdout.split()
        if ns not in listed:
            return
        pids = subprocess.run(["ip", "netns", "pids", ns], capture_output=True, text=True,
                              check=False).stdout.split()
        if pids:
            raise NetnsError(f"network namespace {ns} is in use (pids {' '.join(pids)}): "
                             f"another --netns run on domain {self.domain_id}?")
        _ip("netns", "delete", ns)  # left by a run that was killed


def _ip(*args: str) -> None:
    done = subprocess.run(["ip", *args], capture_output=True, text=True, check=False)
    if done.returncode != 0:
        raise NetnsError(f"`ip {' '.join(args)}` failed: {done.stderr.strip()}")


def check_netns_possible() -> None:
    """--netns needs root and iproute2's ``ip``: say which is missing."""
    if os.geteuid() != 0:
        raise NetnsError("--netns makes network namespaces: it needs root")
    if shutil.which("ip") is None:
        raise NetnsError("--netns needs `ip` from iproute2 (apt install iproute2)")


def run_in_namespaces(req: RunRequest, out: IO[str] = sys.stdout) -> int:
    """``run --netns``: the two hosts' commands, each in its namespace; the plant host's code.

    The commands are the README's for two machines (``plant_command``, ``controller_command``).
    """
    check_netns_possible()
    # held until both hosts have ended, and passed down: the plant host's run takes it over
    # (released before it started, another run took the domain in between)
    lease = DomainLease(req.domain_id)
    req = dataclasses.replace(req, domain_id=lease.domain_id)
    assert req.domain_id is not None
    try:
        names = DomainLease(req.domain_id, kind="netns-")  # the namespaces, veth, addresses
    except BaseException:
        lease.release()
        raise
    ns = Namespaces(req.domain_id)
    heli_sil = str(Path(sys.executable).parent / "heli-sil")
    try:
        ns.create()
        base = dict(os.environ, PYTHONUNBUFFERED="1", **UDP_ONLY, **lease.passed_down())
        plant = NodeProcess("plant host", ns.exec_argv(ns.plant, [heli_sil,
                                                                  *plant_command(req)[1:]]))
        controller = NodeProcess("controller host", ns.exec_argv(
            ns.controller, [heli_sil, *controller_command(req)[1:]]))
        graph = _TwoHosts([controller, plant], base, out, {
            plant.name: ns.controller_ip, controller.name: ns.plant_ip}, lease)
        graph.say(f"namespaces {ns.plant} ({ns.plant_ip}, {ns.plant_link}) and "
                  f"{ns.controller} ({ns.controller_ip}, {ns.controller_link}); domain "
                  f"{ns.domain_id}; DDS over UDP only")
        return _supervise(graph, [plant, controller], first_ended=plant,
                          grace_s=CONTROLLER_EXIT_GRACE_S, stop_timeout_s=PLANT_HOST_STOP_S)
    finally:
        ns.delete()
        names.release()
        lease.release()


class _TwoHosts(Graph):
    """A Graph whose processes each see the other host as their static peer."""

    def __init__(self, nodes: list[NodeProcess], env: dict[str, str], out: IO[str],
                 peers: dict[str, str], lease: DomainLease) -> None:
        super().__init__(nodes, env, out, lease)
        self.peers = peers

    def start_one(self, node: NodeProcess, env: dict[str, str] | None = None) -> None:
        super().start_one(node, dict(env or self.env, ROS_STATIC_PEERS=self.peers[node.name]))
