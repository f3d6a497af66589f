"""Supervision of a graph's processes: start them, echo their output, stop them in order.

Every node is started bound to the process that supervises it (heli_sil.process: SIGKILL on
its death, checked from the child's first instruction on), in a session of its own (the
terminal's Ctrl-C reaches only the supervisor), holding the graph's domain lease
(tools.leases). Our console scripts' nodes are forked by the graph's fork server
(tools.forkserver), which is bound to the supervisor the same way; any other node is exec'd.
Nodes are stopped as launch does: SIGINT, then SIGTERM, then SIGKILL, each after a timeout.
"""

from __future__ import annotations

import io
import signal
import subprocess
import sys
import threading
from collections import deque
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO

from heli_sil.process import node_setup, own_autogroup_nice
from heli_sil.ros.dds import remove_broken_shm_ports
from heli_sil.tools import forkserver
from heli_sil.tools.forkserver import ForkedProcess, ForkServer, ForkServerError
from heli_sil.tools.leases import DomainLease


@dataclass
class NodeProcess:
    """One supervised process."""

    name: str
    argv: list[str]
    process: subprocess.Popen[str] | ForkedProcess | None = None
    tail: deque[str] = field(default_factory=lambda: deque(maxlen=20))
    reader: threading.Thread | None = None
    stopped_by_us: bool = False

    def describe_exit(self) -> str:
        """'exit 0', 'exit 2' or 'killed by SIGKILL'."""
        assert self.process is not None
        code = self.process.returncode
        if code is None:
            return "running"
        if code < 0:
            return f"killed by {signal.Signals(-code).name}"
        return f"exit {code}"



class Discard(io.TextIOBase):
    """A text sink that keeps nothing and takes no lock: a graph's output nobody reads.

    Not ``open(os.devnull)``: its buffered writer has a lock, and a node's reader thread (a
    daemon) that holds it while the interpreter shuts down (a Dask worker that ends) aborts
    the process with "Fatal Python error: _enter_buffered_busy", printed over the study's
    stderr (issue 33: a broken line in test_study_faults).
    """

    def writable(self) -> bool:  # noqa: D102
        return True

    def write(self, text: str) -> int:  # noqa: D102
        return len(text)


def _pump(stream: IO[str], node: NodeProcess, out: IO[str], lock: threading.Lock) -> None:
    for line in stream:
        line = line.rstrip("\n")
        node.tail.append(line)  # shown when the node dies; nothing acts on its text
        with lock:
            print(f"[{node.name}] {line}", file=out, flush=True)


class Graph:
    """The processes of one run."""

    def __init__(self, nodes: list[NodeProcess], env: dict[str, str], out: IO[str],
                 lease: DomainLease | None = None) -> None:
        self.nodes = nodes
        self.env = env
        self.out = out
        self._lock = threading.Lock()
        # Every node holds the domain's lease too: a killed orchestrator or Monte Carlo
        # worker releases its own at once, while its nodes take a while to go (SIGKILL on the
        # parent's death, then their exit). A graph that took the domain meanwhile met them
        # (once the nodes got SIGTERM: a dying controller answered its plant).
        self._inherit = () if lease is None else (lease.fileno(),)
        self._autogroup_nice = own_autogroup_nice()
        self._forks: ForkServer | None = None  # our console scripts' nodes are forked by it
        self._forking = True  # False once it has failed to fork one
        self._bindir = Path(sys.executable).parent

    def say(self, text: str) -> None:
        """Print an orchestrator line."""
        with self._lock:
            print(f"[heli-sil] {text}", file=self.out, flush=True)

    def start(self) -> None:
        """Start every node (own session: the terminal's Ctrl-C reaches only us)."""
        removed = remove_broken_shm_ports()  # a killed node's half-made port would hang ours
        if removed:
            self.say(f"removed {len(removed)} shared-memory port file(s) a killed process left "
                     f"uninitialised in /dev/shm ({', '.join(removed)})")
        forkable = [name for n in self.nodes
                    if (name := forkserver.script_name(n.argv, self._bindir))]
        # one node alone (a controller host) gains nothing: the server imports what it would
        if len(forkable) > 1 and forkserver.enabled(self.env) and self._forks is None:
            try:
                room = max(len(" ".join(n.argv)) for n in self.nodes) + 512
                self._forks = ForkServer(sorted(set(forkable)), self.env,
                                         node_setup(self._autogroup_nice), room)
                self.say(f"fork server (pid {self._forks.process.pid}) forks the nodes of "
                         f"{', '.join(sorted(set(forkable)))}")
            except ForkServerError as exc:  # the nodes are exec'd then, as without it
                self.say(f"{exc}; starting each node on its own")
        for node in self.nodes:
            self.start_one(node)

    def start_one(self, node: NodeProcess, env: dict[str, str] | None = None) -> None:
        """Start ``node`` (a graph's own, or one that joins it for a while: ``env``)."""
        node.process = None
        if (self._forks is not None and self._forking and env in (None, self.env)
                and forkserver.script_name(node.argv, self._bindir) is not None):
            try:
                node.process = self._forks.spawn(node.argv, self.env, self._inherit)
            except (ForkServerError, OSError) as exc:  # this node and the later ones: exec'd
                # (the server stays until close(): the nodes it forked are its children)
                self.say(f"{exc}; starting {node.name} and the nodes after it on their own")
                self._forking = False
        if node.process is None:
            node.process = subprocess.Popen(
                node.argv, env=self.env if env is None else env, stdout=subprocess.PIPE,
                stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, text=True, bufsize=1,
                start_new_session=True, preexec_fn=node_setup(self._autogroup_nice),
                pass_fds=self._inherit)
        assert node.process.stdout is not None
        node.reader = threading.Thread(target=_pump, args=(node.process.stdout, node,
                                                           self.out, self._lock), daemon=True)
        node.reader.start()
        self.say(f"started {node.name} (pid {node.process.pid})")

    def fork_server_exit(self) -> str | None:
        """How the graph's fork server ended ('killed by SIGKILL'); None: it runs, or none."""
        p = self._forks.process if self._forks is not None else None
        if p is None or p.poll() is None:
            return None
        code = p.returncode
        return f"killed by {signal.Signals(-code).name}" if code < 0 else f"exit {code}"

    def find(self, name: str) -> NodeProcess:
        """The node called ``name``."""
        return next(n for n in self.nodes if n.name == name)

    def stop(self, node: NodeProcess, sigint_timeout_s: float = 5.0,
             sigterm_timeout_s: float = 3.0) -> None:
        """SIGINT, wait, SIGTERM, wait, SIGKILL (as launch does)."""
        p = node.process
        if p is None or p.poll() is not None:
            return
        node.stopped_by_us = True
        for sig, timeout in ((signal.SIGINT, sigint_timeout_s),
                             (signal.SIGTERM, sigterm_timeout_s), (signal.SIGKILL, 5.0)):
            try:
                p.send_signal(sig)
            except ProcessLookupError:
                return
            try:
                p.wait(timeout=timeout)
                return
            except subprocess.TimeoutExpired:
                if sig is not signal.SIGKILL:
                    self.say(f"{node.name} did not stop after {sig.name} within {timeout} s")

    def stop_all(self, order: list[str]) -> None:
        """Stop nodes in ``order`` (names), then any left."""
        for name in order:
            self.stop(self.find(name))
        for node in self.nodes:
            self.stop(node)
        for node in self.nodes:
            if node.reader is not None:
                node.reader.join(timeout=2.0)
        self.close()

    def close(self) -> None:
        """No more nodes to start: the fork server ends (once its children have)."""
        if self._forks is not None:
            self._forks.close()
            self._forks = None

    def report(self) -> bool:
        """Print each node's exit status; True if all ended well (0, or stopped by us)."""
        ok = True
        for node in self.nodes:
            status = node.describe_exit()
            assert node.process is not None
            code = node.process.returncode
            good = code == 0 or (node.stopped_by_us and code in (-signal.SIGINT, 130))
            ok = ok and good
            self.say(f"{node.name}: {status}{'' if good else '  <-- failed'}")
        return ok



@dataclass
class Interrupt:
    """The signal that asked the run to stop (SIGINT or SIGTERM), once one came."""

    received: signal.Signals | None = None

    def __bool__(self) -> bool:
        return self.received is not None

    def request(self, sig: signal.Signals = signal.SIGINT) -> None:
        """Stop as after ``sig`` (a ``stop`` event: as after Ctrl-C)."""
        self.received = sig

    @property
    def exit_code(self) -> int:
        """128 + the signal: 130 after SIGINT, 143 after SIGTERM."""
        assert self.received is not None
        return 128 + int(self.received)


@contextmanager
def supervising(processes: list[NodeProcess]) -> Iterator[Interrupt]:
    """While ``processes`` run: SIGINT and SIGTERM only set the ``Interrupt`` yielded.

    Ctrl-C, or a SIGTERM from a supervisor (systemd, docker stop, CI): the caller sees the flag
    and stops its processes in order, finishing the bag, and exits 128 + the signal. Signals
    are caught in the main thread only (a worker thread's run has ``stop`` instead). On the way
    out, any process still running is killed.
    """
    interrupted = Interrupt()

    def on_signal(signum: int, _frame: object) -> None:
        interrupted.request(signal.Signals(signum))

    in_main = threading.current_thread() is threading.main_thread()
    previous = ({sig: signal.signal(sig, on_signal) for sig in (signal.SIGINT, signal.SIGTERM)}
                if in_main else {})
    try:
        yield interrupted
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        for n in processes:
            if n.process is not None and n.process.poll() is None:
                n.process.kill()
