"""How heli-sil's processes end: with their supervisor, and without the last collection.

At exit, CPython runs one more full garbage collection over every object it holds
(Py_FinalizeEx), then clears the modules. With NumPy, SciPy, Numba and rclpy loaded that
collection is a large part of a short process's CPU: py-spy ``--native`` of a 1 s graph run
found 44 % of all its samples in ``gc_collect_main`` with no Python frame above it. A graph
start stops five such processes, and the test suite starts graphs by the hundred.

So every console script ends through ``console_script``: once ``main`` has returned,
``gc.freeze()`` moves every object to the permanent generation, which that collection skips.
Everything else about the exit stays as it was: threads joined, atexit handlers, buffers
flushed, and the modules cleared, which is what destroys a process's DDS participant so that
it leaves the domain at once. (Ending with ``os._exit`` instead was measured and rejected: a
participant then outlived its process by the peers' lease time, 20 s, unless every executor
was torn down in one particular order.) Measured on a 1 s graph run, three each, in turn:
13.6 s of CPU with the collection, 11.5 s without it.
"""

from __future__ import annotations

import ctypes
import errno
import gc
import os
import resource
import signal
import sys
from collections.abc import Callable
from typing import NoReturn


def console_script(main: Callable[[], int | None]) -> Callable[[], NoReturn]:
    """``main`` as a console-script entry point that ends without the final collection.

    Code that calls ``main`` itself (tests) is not affected.
    """
    def entry() -> NoReturn:
        try:
            code = main()
        finally:
            gc.freeze()  # also after an exception: its traceback is printed all the same
        sys.exit(code)

    entry.__doc__ = main.__doc__
    return entry


# --- how a node's process is bound to its supervisor (issue 27) ---------------------------------
#
# The kernel ends a node when the process that supervises it dies: PR_SET_PDEATHSIG with
# SIGKILL, set in the child before it does anything else, then a check that its parent is still
# the process that forked it. The check closes the window between fork and prctl: a parent that
# died in it has made the child an orphan already (its parent is then init or a subreaper), and
# the child ends itself. After the prctl the kernel's guarantee holds: the parent's death sends
# SIGKILL, which no handler can catch or delay (with SIGTERM a node inside rclpy's shutdown
# could catch it and spin on: an orphaned recorder did, for 40 minutes, on a core). A graph's
# nodes are so chained to its supervisor: supervisor -> fork server -> node, or supervisor ->
# node (exec'd: the setting survives exec). The "parent" the kernel watches is the thread that
# forked the child: a graph that outlives its starting thread must be started from a thread
# that lives as long as it (tools.cluster's GraphKeeper). A node ended so leaves its bag cut off
# (the analyzer reads it to where it ends): its supervisor, which would have stopped it in
# order, is gone.

_LIBC = ctypes.CDLL(None, use_errno=True) if sys.platform == "linux" else None
_PR_SET_PDEATHSIG = 1
ORPHANED_EXIT = 128 + signal.SIGKILL  # a child whose parent died before it was bound to it


def bind_to_parent(parent_pid: int) -> None:
    """In a just-forked child: SIGKILL when the parent thread dies; end now if it has died.

    ``parent_pid``: the pid of the process that forked it, taken before the fork. Only C calls
    (the child of a threaded parent, before exec).
    """
    if _LIBC is None:
        return
    _LIBC.prctl(_PR_SET_PDEATHSIG, signal.SIGKILL)
    if os.getppid() != parent_pid:  # the parent died before the prctl: nobody supervises us
        os._exit(ORPHANED_EXIT)


def set_autogroup_nice(autogroup_nice: bytes) -> None:
    """Give this process's session (an autogroup) the niceness ``autogroup_nice`` (b"": none).

    With the kernel's autogroups (sched_autogroup_enabled, the default) a new session is
    scheduled as a group of niceness 0 whatever its processes' own, so `nice heli-sil run` did
    not make its graph yield. (The suite's real-time soak, beside a niced rest, missed 619 of
    12,000 deadlines so.) Only C calls; after setsid.
    """
    if _LIBC is None or not autogroup_nice:
        return
    fd = _LIBC.open(b"/proc/self/autogroup", os.O_WRONLY)
    if fd < 0:  # no such file: no autogroups, and the niceness applies as it is
        return
    # Without CAP_SYS_ADMIN the kernel takes one autogroup write per 100 ms machine-wide and
    # refuses the rest with EAGAIN (nodes forked together): try again, for up to 0.5 s
    for _ in range(25):
        if _LIBC.write(fd, autogroup_nice, len(autogroup_nice)) >= 0 \
                or ctypes.get_errno() != errno.EAGAIN:
            break
        _LIBC.usleep(20_000)
    _LIBC.close(fd)


def own_autogroup_nice() -> bytes:
    """The niceness of this process, as ``set_autogroup_nice`` takes it (b"" for 0 or less)."""
    niceness = os.getpriority(os.PRIO_PROCESS, 0)
    return str(niceness).encode() if niceness > 0 else b""


def node_setup(autogroup_nice: bytes | None = None) -> Callable[[], None]:
    """A ``preexec_fn`` for a node or fork server (after its setsid): bound to us, our nice.

    Made in the process that will fork: its pid is the parent the child checks for.
    """
    parent_pid = os.getpid()
    nice = own_autogroup_nice() if autogroup_nice is None else autogroup_nice

    def setup() -> None:
        bind_to_parent(parent_pid)
        set_autogroup_nice(nice)
    return setup


# --- who goes first on a busy machine (issue 38, point 3) ---------------------------------------
#
# What held a real-time run up beside inspection was not CPU but shared memory (heli_sil.ros.
# dds.inspection_env: tools now reach the graph over UDP). These settings are the rest: the
# tools take a low priority, the graph a high one where the machine allows it. With the
# kernel's autogroups each session is scheduled as one, whatever its processes' niceness, so a
# tool must leave the terminal's session to yield (nicing that session would nice the user's
# shell too); a node already has a session of its own.

INSPECTION_NICE = 10  # inspection tools: a niceness any user may take (0: do not yield)
INSPECTION_NICE_ENV = "HELI_SIL_INSPECTION_NICE"  # e.g. 0 to keep a tool at the shell's
REALTIME_NICE = -10  # a real-time graph's nodes, where the machine allows (root, CAP_SYS_NICE)
REALTIME_NICE_ENV = "HELI_SIL_REALTIME_NICE"  # set by the orchestrator for real-time runs
_CAP_SYS_NICE = 23


def may_raise_priority(nice: int = REALTIME_NICE) -> bool:
    """Whether this process may take niceness ``nice`` < 0: CAP_SYS_NICE or RLIMIT_NICE."""
    limit = resource.getrlimit(resource.RLIMIT_NICE)[0]  # its ceiling: 20 - limit
    if limit == resource.RLIM_INFINITY or limit >= 20 - nice:
        return True
    try:  # psutil does not read capabilities
        with open("/proc/self/status", encoding="ascii") as status:
            caps = next(line for line in status if line.startswith("CapEff:"))
    except (OSError, StopIteration):
        return False
    return bool(int(caps.split()[1], 16) >> _CAP_SYS_NICE & 1)


def ask_realtime_priority(env: dict[str, str]) -> str:
    """For a real-time run: ask its nodes (``env``) for REALTIME_NICE where the machine allows.

    Returns the orchestrator's line saying what they get. A run the user niced stays niced.
    """
    if os.getpriority(os.PRIO_PROCESS, 0) > 0:
        return "real time: the run was niced, and its nodes keep that niceness"
    if not may_raise_priority():
        return (f"real time: the nodes stay at niceness 0 (going ahead of other work needs "
                f"root, CAP_SYS_NICE or an RLIMIT_NICE of {20 - REALTIME_NICE}); heli-sil's "
                f"inspection tools yield at {inspection_nice()}")
    env[REALTIME_NICE_ENV] = str(REALTIME_NICE)
    return (f"real time: the nodes run at niceness {REALTIME_NICE}, each session too, ahead of "
            f"other work; heli-sil's inspection tools yield at {inspection_nice()}")


def take_realtime_priority() -> int | None:
    """In a node, before its threads start: the niceness REALTIME_NICE_ENV asks for, if it may.

    For the process and its session (the node's own autogroup): its DDS and executor threads,
    made later, inherit it. Returns the niceness taken (None: none asked, or not allowed).
    """
    wanted = os.environ.get(REALTIME_NICE_ENV, "")
    if not wanted or not may_raise_priority(int(wanted)):
        return None
    import psutil  # defers psutil: every node imports this module at start, few run real time

    for thread in psutil.Process().threads():  # each thread: a niceness is a thread's
        try:
            os.setpriority(os.PRIO_PROCESS, thread.id, int(wanted))
        except OSError:  # a thread that ended meanwhile
            continue
    set_autogroup_nice(wanted.encode())
    return int(wanted)


def inspection_nice() -> int:
    """The niceness an inspection tool yields at (INSPECTION_NICE_ENV, else INSPECTION_NICE)."""
    text = os.environ.get(INSPECTION_NICE_ENV, "")
    try:
        return min(19, int(text)) if text else INSPECTION_NICE
    except ValueError:
        raise SystemExit(f"heli-sil: error: {INSPECTION_NICE_ENV}={text!r}: not an integer "
                         f"niceness (0: do not yield; default {INSPECTION_NICE})") from None


def yield_to_the_graph() -> None:
    """Run the rest of this command behind a graph: at ``inspection_nice()``, in its own session.

    The process forks. The child leaves the terminal's session (setsid), takes the niceness
    for itself and its new session, is bound to the parent (PDEATHSIG) and returns to do the
    work. The parent never returns: it passes the signals a terminal or a supervisor sends
    (Ctrl-C, hang-up, TERM; not Ctrl-Z: the worker goes on) on to the child and exits as the
    child did. Output is shared. Call it before any thread starts (before rclpy); only from a
    command's own process.
    """
    nice = inspection_nice()
    if nice <= 0 or _LIBC is None:
        return
    sys.stdout.flush()  # nothing buffered twice
    sys.stderr.flush()
    passed_on = [sig for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)
                 if signal.getsignal(sig) is not signal.SIG_IGN]  # nohup's stay ignored
    # held from before the fork until each side is set up: a Ctrl-C between is not lost
    held = signal.pthread_sigmask(signal.SIG_BLOCK, passed_on)
    parent = os.getpid()
    child = os.fork()
    if child == 0:
        os.setsid()
        bind_to_parent(parent)
        nice = max(nice, os.getpriority(os.PRIO_PROCESS, 0))  # `nice -n 15 heli-sil …`: 15
        os.setpriority(os.PRIO_PROCESS, 0, nice)
        set_autogroup_nice(str(nice).encode())
        signal.pthread_sigmask(signal.SIG_SETMASK, held)
        return

    def pass_on(signum: int, _frame: object) -> None:
        try:
            os.kill(child, signum)
        except ProcessLookupError:  # it has just ended: waitpid tells how
            pass
    for sig in passed_on:
        signal.signal(sig, pass_on)
    signal.pthread_sigmask(signal.SIG_SETMASK, held)
    code = os.waitstatus_to_exitcode(os.waitpid(child, 0)[1])
    if code < 0:  # killed by a signal: end the same way, as a shell expects
        try:
            signal.signal(-code, signal.SIG_DFL)
            os.kill(os.getpid(), -code)
        except OSError:  # SIGKILL and SIGSTOP take no handler: the shell's code for it
            pass
    os._exit(code if code >= 0 else 128 - code)
