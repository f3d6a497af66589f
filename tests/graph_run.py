"""A `heli-sil run` in the background, as the graph tests drive it."""

import os
import re
import signal
import subprocess
import threading

from helpers import BIN, heli_sil, wait_for

from heli_sil.ros.dds import remove_broken_shm_ports

__all__ = ["GraphRun", "RosClient", "clean_stale_shm", "cli",
           "free_domain", "wait_until_answering"]


class GraphRun:
    """Starts ``heli-sil run ARGS``, returns once the plant says "graph ready", and keeps
    reading the output (a full pipe would block the orchestrator and stall the graph)."""

    def __init__(self, *args: str, timeout_s: float = 180.0, lease: object = None) -> None:
        """``lease``: a DomainLease the run takes over (its ``--domain-id`` is the lease's).

        ``timeout_s`` catches a hang, not a slow start: a graph that starts in 7 s on an idle
        machine took over 60 s beside three busy loops with the suite niced.
        """
        env, fds = None, ()
        if lease is not None:
            env, fds = {**os.environ, **lease.passed_down()}, (lease.fileno(),)
        self.proc = subprocess.Popen([str(BIN / "heli-sil"), "run", *args], env=env,
                                     pass_fds=fds, stdout=subprocess.PIPE,
                                     stderr=subprocess.STDOUT, text=True)
        self.lines: list[str] = []
        self._ready, self._ended = threading.Event(), threading.Event()
        self._drain = threading.Thread(target=self._read, daemon=True)
        self._drain.start()
        # the deadline holds even while the run prints nothing (a read of the pipe would not)
        if not wait_for(lambda: self._ready.is_set() or self._ended.is_set(), timeout_s):
            self.proc.kill()
            raise AssertionError("no 'graph ready' in time:\n" + "".join(self.lines))
        if not self._ready.is_set():  # the run ended before its graph was ready
            self.proc.wait(timeout=30)
            raise AssertionError(f"the run ended (exit {self.proc.returncode}) before 'graph "
                                 "ready':\n" + "".join(self.lines))

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            self.lines.append(line)
            if "graph ready" in line:
                self._ready.set()
        self._ended.set()

    def interrupt(self) -> None:
        """What a terminal's Ctrl-C sends."""
        self.proc.send_signal(signal.SIGINT)

    def __enter__(self) -> "GraphRun":
        return self

    def __exit__(self, *exc: object) -> None:
        """A failed test must not leave its graph running: Ctrl-C, then kill."""
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(timeout=30)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(timeout=10)

    def wait(self, timeout_s: float = 120.0) -> str:
        """Wait for the end; the whole output."""
        self.proc.wait(timeout=timeout_s)
        self._drain.join(timeout=10)
        return "".join(self.lines)


def wait_until_answering(domain: str, controller: str, at_least: int,
                         timeout_s: float = 60.0, prefix: tuple[str, ...] = (),
                         env: dict[str, str] | None = None) -> None:
    """Block until ``controller``'s diagnostics say it is active and has answered at least
    ``at_least`` states (a fixed wait races a slow start on a loaded machine). ``prefix`` and
    ``env``: where to ask from (another network namespace).

    One ``heli-sil diagnostics`` listens for the whole bound and its lines are read as they
    come: polling with short windows raced the listener's own discovery, which on a loaded
    machine took longer than the window again and again (a CI run failed so).
    """
    pattern = re.compile(rf"{controller}: law OK \(ok\): state=active answered=(\d+)")
    proc = subprocess.Popen([*prefix, str(BIN / "heli-sil"), "diagnostics", "--duration",
                             str(timeout_s), "--domain-id", domain], stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True, env=env)
    seen: list[str] = []
    reached = threading.Event()

    def read() -> None:
        assert proc.stdout is not None
        for line in proc.stdout:
            seen.append(line)
            m = pattern.search(line)
            if m and int(m.group(1)) >= at_least:
                reached.set()
        reached.set()  # the listener ended: the caller looks at what came

    reader = threading.Thread(target=read, daemon=True)
    reader.start()
    try:
        reached.wait(timeout_s + 30.0)
    finally:
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
            try:
                proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait(timeout=10)
        reader.join(timeout=10)
    answered = [int(m.group(1)) for line in seen if (m := pattern.search(line))]
    assert answered and answered[-1] >= at_least, \
        f"{controller} did not report {at_least} answers within {timeout_s} s:\n" + "".join(seen)


def free_domain() -> int:
    """A ROS domain no heli-sil run holds right now.

    Taken from this test process's own range: pytest-xdist workers (make test runs two) take
    disjoint ranges at the top, while a run that picks its own domain takes the lowest free
    one. The lease is given back at once (the test's run takes it), so without the ranges a
    domain one worker found free could be found free by the other too, and its run refused.
    """
    from heli_sil.tools.orchestrator import DomainInUse, DomainLease
    worker = int(os.environ.get("PYTEST_XDIST_WORKER", "gw0").removeprefix("gw"))
    workers = int(os.environ.get("PYTEST_XDIST_WORKER_COUNT", "1"))
    for domain in range(51 + worker, 101, workers):
        try:
            DomainLease(domain).release()
        except DomainInUse:
            continue
        return domain
    raise AssertionError("no free ROS domain in this test process's range")


class RosClient:
    """A test-side rclpy node on a given domain."""

    def __init__(self, domain):
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        self.rclpy = rclpy
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain)
        self.node = rclpy.create_node("heli_sil_test", context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)

    def wait(self, future, timeout=20.0):
        self.executor.spin_until_future_complete(future, timeout_sec=timeout)
        assert future.done(), "no answer in time"
        return future.result()

    def close(self):
        self.executor.shutdown()
        self.node.destroy_node()
        self.rclpy.shutdown(context=self.context)


def clean_stale_shm() -> None:
    """Remove the shared-memory files a SIGKILLed node leaves in /dev/shm (ROS_NOTES: later
    participants then fail to open those ports); live ones are kept (``fastdds shm clean``)."""
    subprocess.run([str(BIN / "fastdds"), "shm", "clean"], capture_output=True, timeout=60,
                   check=False)
    remove_broken_shm_ports()  # the half-made ones `fastdds shm clean` leaves


def cli(domain: str, *args: str, timeout: float = 60, spin_time_s: float = 10
        ) -> subprocess.CompletedProcess[str]:
    """``heli-sil ARGS --domain-id DOMAIN`` with a bound of 10 s on discovery (the ROS
    commands answer once what they ask for is found, or discovery is quiet: the bound costs
    only an answer of "nothing"; 3 s missed a running node on a loaded machine)."""
    return heli_sil(*args, "--domain-id", domain, "--spin-time", str(spin_time_s),
                    timeout=timeout)
