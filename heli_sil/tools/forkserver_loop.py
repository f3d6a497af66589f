"""The fork server's own process: it imports the nodes' scripts once, forks, and reaps.

Started by a graph as ``python -m heli_sil.tools.forkserver_loop FD SCRIPT...`` (the graph's side,
and what a forked node becomes, are described in tools.forkserver). Each child is bound to the
server before anything else (heli_sil.process.bind_to_parent), then becomes its node.
"""

from __future__ import annotations

import ctypes
import json
import os
import select
import signal
import socket
import sys
import threading
from collections.abc import Callable
from pathlib import Path
from typing import Any

from heli_sil.process import bind_to_parent, own_autogroup_nice, set_autogroup_nice
from heli_sil.tools.forkserver import MAX_MESSAGE, console_scripts

_LIBC = ctypes.CDLL(None) if sys.platform == "linux" else None

def _preload(scripts: list[str]) -> dict[str, Callable[[], Any]]:
    """Import each console script's module; {name: its entry function}."""
    import gc
    from importlib import import_module

    # setproctitle set up now: once the child has replaced its environment (os.environ.clear),
    # setting the title for the first time silently does nothing. SPT_NOENV: in the argv's
    # room only, so that /proc/PID/environ still shows the environment the node started with.
    os.environ["SPT_NOENV"] = "1"
    import setproctitle
    setproctitle.setproctitle(setproctitle.getproctitle().rstrip())
    del os.environ["SPT_NOENV"]
    table = console_scripts()
    entries = {}
    for name in scripts:
        module, _, attr = table[name].partition(":")
        entries[name] = getattr(import_module(module), attr)
    # Numba loads a cached kernel at its first call, 0.9 s of CPU for the core's: once, here.
    kernels = sys.modules.get("heli_core.kernels")
    if kernels is not None:
        kernels.warm()
    # The message types' C type support is loaded at first use: load it here, once.
    for mod in ("sensor_msgs.msg", "std_msgs.msg", "trajectory_msgs.msg", "rosgraph_msgs.msg",
                "diagnostic_msgs.msg", "rcl_interfaces.msg", "rcl_interfaces.srv",
                "lifecycle_msgs.msg", "lifecycle_msgs.srv"):
        loaded = sys.modules.get(mod)
        for cls in vars(loaded).values() if loaded is not None else ():
            support = getattr(cls, "__import_type_support__", None)
            if callable(support):
                support()
    # what is loaded now stays: the children's collections skip it and so do not write to
    # (and copy) the pages they share with the server
    gc.freeze()
    return entries


def _reap(sock: socket.socket, live: set[int]) -> None:
    while live:
        try:
            pid, status = os.waitpid(-1, os.WNOHANG)
        except ChildProcessError:
            live.clear()
            return
        if pid == 0:
            return
        live.discard(pid)
        try:
            sock.send(json.dumps({"exit": pid,
                                  "code": os.waitstatus_to_exitcode(status)}).encode())
        except OSError:  # the graph has gone: nobody to tell
            pass


def _child(request: dict[str, Any], fds: list[int], entries: dict[str, Callable[[], Any]],
           sock: socket.socket, closing: list[int], autogroup_nice: bytes
           ) -> Callable[[], Any]:
    """In the forked child (bound to the server already): become the node; its entry."""
    signal.set_wakeup_fd(-1)
    sock.close()
    for fd in closing:
        os.close(fd)
    # what a started Python process has: SIGINT as KeyboardInterrupt, SIGCHLD and SIGTERM by
    # default (SIGPIPE and SIGXFSZ stay ignored, as Python sets them at start-up)
    for sig in (signal.SIGCHLD, signal.SIGTERM):
        signal.signal(sig, signal.SIG_DFL)
    signal.signal(signal.SIGINT, signal.default_int_handler)
    os.setsid()
    set_autogroup_nice(autogroup_nice)
    out = fds[0]
    devnull = os.open(os.devnull, os.O_RDONLY)
    os.dup2(devnull, 0)
    os.dup2(out, 1)
    os.dup2(out, 2)
    os.close(devnull)
    os.close(out)  # the rest (the lease) stay open as long as the node runs
    argv = [str(a) for a in request["argv"]]
    os.environ.clear()
    os.environ.update(request["env"])
    os.chdir(request["cwd"])
    sys.argv = argv
    import setproctitle
    setproctitle.setproctitle(" ".join(argv))
    # /proc/PID/comm too, which pgrep, pkill and top show: the script's name, as when exec'd
    setproctitle.setthreadtitle(Path(argv[0]).name[:15])
    return entries[Path(argv[0]).name]


def serve(fd: int, scripts: list[str]) -> Callable[[], Any] | None:
    """The server's loop; in a forked child, returns the node's entry (None: the server ends).

    The child returns out of here rather than running its node inside the loop, so that it
    unwinds the server's frames and then exits the interpreter as a started script does.
    """
    sock = socket.socket(fileno=fd)
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the orchestrator's to pass on
    entries = _preload(scripts)
    nice = own_autogroup_nice()
    wake_r, wake_w = os.pipe()
    os.set_blocking(wake_w, False)
    signal.set_wakeup_fd(wake_w)
    signal.signal(signal.SIGCHLD, lambda *_: None)
    sock.send(json.dumps({"ready": sorted(entries)}).encode())
    accepting = True
    live: set[int] = set()
    while accepting or live:
        watched: list[socket.socket | int] = [sock, wake_r] if accepting else [wake_r]
        ready, _, _ = select.select(watched, [], [], 1.0)
        if wake_r in ready:
            os.read(wake_r, 4096)
        _reap(sock, live)
        if sock not in ready:
            continue
        msg, fds, _, _ = socket.recv_fds(sock, MAX_MESSAGE, 16)
        if not msg:  # the graph has no more nodes to start
            accepting = False
            _close_all(fds)
            continue
        request = json.loads(msg)
        if "signal" in request:  # for a child not reaped yet: still ours, not a reused pid
            _signal_child(request, live)
            _close_all(fds)
            continue
        why = _refusal(request, entries, fds)
        if why is not None:
            sock.send(json.dumps({"error": why}).encode())
            _close_all(fds)
            continue
        entry = _fork(request, fds, entries, sock, (wake_r, wake_w), nice, live)
        if entry is not None:  # in the child
            return entry
    return None


def _close_all(fds: list[int]) -> None:
    for fd in fds:
        os.close(fd)


def _signal_child(request: dict[str, Any], live: set[int]) -> None:
    """Pass a signal on to a child of ours that has not been reaped (never a reused pid)."""
    if int(request["signal"]) in live:
        try:
            os.kill(int(request["signal"]), int(request["number"]))
        except ProcessLookupError:
            pass


def _refusal(request: dict[str, Any], entries: dict[str, Any], fds: list[int]) -> str | None:
    """Why this node cannot be forked (None: it can)."""
    name = Path(request["argv"][0]).name
    threads = _threads()
    if name not in entries:
        return f"not one of {sorted(entries)}"
    if threads > 1:
        return f"{threads} threads: forking is not safe"
    return None if fds else "no output pipe"


def _fork(request: dict[str, Any], fds: list[int], entries: dict[str, Any],
          sock: socket.socket, wake: tuple[int, int], nice: bytes,
          live: set[int]) -> Callable[[], Any] | None:
    """Fork the node: in the child, its entry; in the server, None once its pid is sent."""
    sys.stdout.flush()
    sys.stderr.flush()
    if _LIBC is not None:
        _LIBC.fflush(None)  # C stdio too: what it holds would be written by every child
    set_up_r, set_up_w = os.pipe()
    server_pid = os.getpid()
    pid = os.fork()
    if pid == 0:
        bind_to_parent(server_pid)  # first: no moment of the child outlives the server
        os.close(set_up_r)
        entry = _child(request, fds, entries, sock, list(wake), nice)
        os.close(set_up_w)
        return entry
    live.add(pid)
    # the pid goes out once the child is what it will be (session, title, niceness): a
    # `pgrep -f` on its argv right after "started" finds it (EOF: set up, or dead)
    os.close(set_up_w)
    os.read(set_up_r, 1)
    os.close(set_up_r)
    _close_all(fds)
    sock.send(json.dumps({"pid": pid}).encode())
    return None


def _threads() -> int:
    """The Python threads of this process.

    Native ones are not counted: the imports leave an OpenBLAS pool thread each for NumPy and
    SciPy, which OpenBLAS shuts down around a fork itself (pthread_atfork), and two LTTng-UST
    listener threads (loaded with rmw_fastrtps), which only wait for a tracing session daemon;
    a forked child is then not traced, which is all LTTng says of a fork without its
    liblttng-ust-fork preload.
    """
    return threading.active_count()


def main() -> int:
    """``python -m heli_sil.tools.forkserver_loop FD SCRIPT...`` (started by a graph)."""
    entry = serve(int(sys.argv[1]), [a for a in sys.argv[2:] if a.strip()])
    if entry is None:
        return 0
    return int(entry() or 0)  # a console script ends in sys.exit: this returns only if not


if __name__ == "__main__":  # the server process, as a graph starts it
    sys.exit(main())
