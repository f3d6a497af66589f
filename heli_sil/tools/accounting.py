"""CPU and memory accounting of processes: psutil, getrusage and /proc/stat (Linux).

What a process, its reaped children and the whole machine used: the benchmarks' per-node
figures and the soak's machine line (``heli_sil.tools.bench``), and the suite's CPU per test
(``tests/conftest.py``). Measures only; no graph is started here.
"""

from __future__ import annotations

import os
import re
import resource
from pathlib import Path

import psutil

from heli_sil.tools.forkserver import SERVER_MODULE, console_scripts


def proc_cpu_s(pid: int) -> float:
    """User + system CPU seconds of a running process."""
    times = psutil.Process(pid).cpu_times()
    return float(times.user + times.system)


class CpuWindow:
    """Each process's CPU per sample between two moments whose sample counts are known.

    Measured from outside (/proc), so every node of a graph is measured alike, whatever it is:
    the window opens at the plant's first status with samples and closes at its run summary,
    start-up and shutdown left out.
    """

    def __init__(self) -> None:
        self._opened: tuple[int, dict[str, float]] | None = None

    @property
    def open(self) -> bool:
        """Whether the window has been opened."""
        return self._opened is not None

    def start(self, samples: int, pids: dict[str, int]) -> None:
        """Open the window: ``samples`` published so far."""
        self._opened = samples, _cpu_of(pids)

    def end(self, samples: int, pids: dict[str, int]) -> dict[str, float]:
        """{name: CPU us per sample} since ``start``.

        Empty if it never opened or no sample passed; a process that ended is left out.
        """
        if self._opened is None or samples <= self._opened[0]:
            return {}
        first, before = self._opened
        now = _cpu_of(pids)
        return {n: (now[n] - before[n]) / (samples - first) * 1e6
                for n in now if n in before}


def _cpu_of(pids: dict[str, int]) -> dict[str, float]:
    out = {}
    for name, pid in pids.items():
        try:
            out[name] = proc_cpu_s(pid)
        except psutil.Error:  # it ended (or is a zombie being reaped)
            continue
    return out


def own_cpu_s() -> float:
    """CPU seconds of this process and of its reaped descendants (a graph's nodes)."""
    return sum(u.ru_utime + u.ru_stime for u in (resource.getrusage(resource.RUSAGE_SELF),
                                                 resource.getrusage(resource.RUSAGE_CHILDREN)))


def machine_cpu_s() -> tuple[float, float]:
    """(busy, steal) CPU seconds of the whole machine since boot, all cores (/proc/stat)."""
    fields = [float(v) for v in Path("/proc/stat").read_text().split("\n", 1)[0].split()[1:]]
    user, nice, system, _idle, _iowait, irq, softirq, steal = (fields + [0.0] * 8)[:8]
    tick_s = 1.0 / os.sysconf("SC_CLK_TCK")
    return (user + nice + system + irq + softirq) * tick_s, steal * tick_s


def machine_line(busy_s: float, steal_s: float, ours_s: float, wall_s: float) -> str:
    """What else ran during a real-time run: a missed deadline is the graph's or the machine's.

    A real-time deadline depends on the CPU the graph gets when it needs it: other processes
    (counted: the machine's busy time less the graph's) and, on a virtual machine, the
    hypervisor's other guests (steal time) take it away.
    """
    others = max(busy_s - ours_s, 0.0)
    return (f"machine over the run: the graph and this process used {ours_s / wall_s:.2f} of a "
            f"core, other processes {others / wall_s:.2f}, steal time {steal_s / wall_s:.3f} "
            f"(of {os.cpu_count()} cores)")


def child_rss_mb() -> dict[str, float]:
    """{executable: resident set size in MB} of the graph's nodes.

    They are this process's children, and the fork server's (heli_sil.tools.forkserver_loop),
    which is not itself counted.
    """
    # a forked node's title is its argv joined by spaces (forkserver), which psutil splits at
    # every space: find our script in the joined line by name (a venv's path may hold a space)
    titled = re.compile(r"/bin/(" + "|".join(map(re.escape, console_scripts())) + r")(?: |$)")
    procs: dict[int, tuple[int, str, float]] = {}  # pid: (parent, name, MB)
    for proc in psutil.process_iter(["ppid", "cmdline", "memory_info"]):
        argv, memory = proc.info["cmdline"], proc.info["memory_info"]
        if not argv or memory is None:  # gone meanwhile, or a kernel thread
            continue
        line = " ".join(argv)
        if f" -m {SERVER_MODULE}" in line:
            name = SERVER_MODULE
        elif m := titled.search(line):  # our console script, forked or exec'd
            name = m.group(1)
        else:  # another executable (a user's controller): "python x.py" is named x.py
            interpreter = Path(argv[0]).name.startswith("python")
            name = Path(argv[1] if len(argv) > 1 and interpreter else argv[0]).name
        procs[proc.pid] = (proc.info["ppid"], name, memory.rss / 2**20)
    me = os.getpid()
    servers = {pid for pid, (parent, name, _) in procs.items()
               if parent == me and name == SERVER_MODULE}
    out: dict[str, float] = {}
    for pid, (parent, name, mb) in procs.items():
        if pid not in servers and (parent == me or parent in servers):
            out[name] = mb
    return out
