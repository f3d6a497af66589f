"""CPU and memory accounting of processes, read from /proc and getrusage (Linux).

What a process, its reaped children and the whole machine used: the benchmarks' per-node
figures and the soak's machine line (``heli_sil.tools.bench``), and the suite's CPU per test
(``tests/conftest.py``). Measures only; no graph is started here.
"""

from __future__ import annotations

import os
import re
import resource
from pathlib import Path

from heli_sil.tools.forkserver import SERVER_MODULE, console_scripts


def proc_cpu_s(pid: int) -> float:
    """User + system CPU seconds of a running process (/proc/PID/stat)."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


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
        except (OSError, IndexError, ValueError):  # it ended (or is a zombie being reaped)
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
    # a forked node's title is its argv joined by spaces (forkserver): find our script in it
    # by name, since the venv's path may hold a space too
    titled = re.compile(r"/bin/(" + "|".join(map(re.escape, console_scripts())) + r")(?: |$)")
    procs: dict[str, tuple[str, list[str], float]] = {}  # pid: (parent, argv, MB)
    for status in Path("/proc").glob("[0-9]*/status"):
        try:
            fields = dict(line.split(":", 1) for line in status.read_text().splitlines()
                          if ":" in line)
            argv = (status.parent / "cmdline").read_bytes().rstrip(b"\0").decode().split("\0")
        except OSError:  # gone meanwhile
            continue
        if len(argv) == 1 and f" -m {SERVER_MODULE} " in argv[0]:  # its title
            argv = [SERVER_MODULE]
        elif len(argv) == 1 and (m := titled.search(argv[0])):  # a forked node's title
            argv = [m.group(1)]
        procs[status.parent.name] = (fields.get("PPid", "").strip(), argv,
                                     float(fields.get("VmRSS", "0 kB").split()[0]) / 1024.0)
    me = str(os.getpid())
    servers = {pid for pid, (parent, argv, _) in procs.items()
               if parent == me and SERVER_MODULE in argv}
    out: dict[str, float] = {}
    for pid, (parent, argv, mb) in procs.items():
        if pid in servers or not (parent == me or parent in servers):
            continue
        # a console script runs as "<venv>/bin/python[3[.11]] <script>": name the script
        interpreter = Path(argv[0]).name.startswith("python")
        out[Path(argv[1] if len(argv) > 1 and interpreter else argv[0]).name] = mb
    return out
