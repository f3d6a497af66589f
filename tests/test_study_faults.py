"""A study survives its graphs' faults (issue 26; marker ``faults``).

A through-graph Monte Carlo whose graphs stay up: a node SIGKILLed during a run costs that
run one retry on a fresh graph, and the redone run's row is the in-process run's (lockstep is
deterministic); a node that dies on every run stops the study at --max-failures with one line
and exit 1, the rows kept. On the local pool and on a local Dask cluster of 2 workers. The
terminal shows no traceback and no Dask log record. The processes of a case carry a tag in
their environment; a run's graph is found by the recorder that holds its bag open.
"""

from __future__ import annotations

import math
import os
import random
import signal
import subprocess
import threading
import time
from pathlib import Path

import psutil
import pytest
from graph_run import clean_stale_shm
from helpers import BIN, TAG, cmdline, gone, ppid, run_table, tagged

from heli_sil.evaluation.montecarlo import run_montecarlo, settings_for
from heli_sil.tools.inprocess import InProcessPool

pytestmark = pytest.mark.faults
RUNS, DURATION_S, SEED = 6, 4.0, 5
JOBS = 2  # graphs that stay up, side by side
EXECUTABLES = {"heli_plant": "heli_plant_node", "nnpd_controller": "nnpd_controller_node",
               "pid_controller": "pid_controller_node", "reference": "reference_node",
               "recorder": "heli_recorder"}
WHOLE = len(EXECUTABLES) + 1  # a graph's nodes and its fork server


class _Graphs:
    """The graphs of a study (``jobs`` of them), found in its process tree, watched cheaply.

    A lockstep run keeps its bag open for a fraction of a second, and a search of the study's
    processes (psutil: its descendants, then their command lines) takes milliseconds on an
    idle machine and more on a loaded one: a run could pass between two searches unseen (one
    did, in a merged suite, and every later kill of its plan waited for it in vain). So the
    search runs only while some graph is not known whole (at the start, and after a kill
    replaced one); in between only the known recorders' descriptors are read.
    """

    def __init__(self, root: int, jobs: int) -> None:
        self.root, self.jobs = root, jobs
        self.by_recorder: dict[int, dict[str, int]] = {}

    def in_flight(self) -> dict[int, dict[str, int]]:
        """{run: {node: pid}} of the runs whose bag a recorder holds open now."""
        known = {r: g for r, g in self.by_recorder.items() if not gone(r)}
        if len(known) < self.jobs or any(len(g) < WHOLE for g in known.values()):
            known = self._search()
        self.by_recorder = known
        return {run: graph for recorder, graph in known.items()
                if (run := _open_run(recorder)) is not None}

    def _search(self) -> dict[int, dict[str, int]]:
        procs = {pid: cmdline(pid) for pid in _descendants(self.root)}
        graphs: dict[str, dict[str, int]] = {}  # by --params-file: a graph's nodes share it
        for pid, argv in procs.items():
            if "--params-file " not in argv:
                continue
            params = argv.split("--params-file ", 1)[1].split()[0]
            for node, exe in EXECUTABLES.items():
                if f"/{exe} " in argv or argv.startswith(f"{exe} "):
                    graphs.setdefault(params, {})[node] = pid
        for graph in graphs.values():
            server = ppid(graph.get("recorder", 0))
            if "heli_sil.tools.forkserver" in procs.get(server, ""):
                graph["fork server"] = server
        return {g["recorder"]: g for g in graphs.values() if "recorder" in g}


def _descendants(root: int) -> list[int]:
    """The processes under ``root`` (none once it has ended)."""
    try:
        return [p.pid for p in psutil.Process(root).children(recursive=True)]
    except psutil.Error:
        return []


def _open_run(recorder: int) -> int | None:
    """The run whose bag ``recorder`` holds open (``.../nnpd_0003/...``), if any."""
    try:
        fds = [os.readlink(f) for f in Path(f"/proc/{recorder}/fd").iterdir()]
    except OSError:
        return None
    for fd in fds:
        for part in Path(fd).parts[:-1]:
            if part.startswith("nnpd_") and part[5:].isdigit():
                return int(part[5:])
    return None


def _in_process(tmp_path: Path) -> dict[int, tuple[float, float]]:
    out = tmp_path / "in_process"
    _, rows = run_montecarlo(settings_for(None, RUNS, ("nnpd",), SEED, False, DURATION_S), out,
                             InProcessPool(1), progress=False)
    return {int(r["run"]): (float(r["mae_theta_deg"]), float(r["mae_psi_deg"])) for r in rows}


def _study(tmp_path: Path, tag: str, engine: str, *extra: str) -> subprocess.Popen:
    scratch = tmp_path / "tmp"
    scratch.mkdir(exist_ok=True)
    return subprocess.Popen(
        [str(BIN / "heli-sil"), "montecarlo", "--through-graph", "--engine", engine,
         "--runs", str(RUNS), "--controllers", "nnpd", "--duration", str(DURATION_S),
         "--seed", str(SEED), "--jobs", str(JOBS), "--no-progress",
         "--out", str(tmp_path / "study"),
         *extra], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        env={**os.environ, TAG: tag, "TMPDIR": str(scratch)})


def _no_engine_noise(text: str) -> None:
    assert "Traceback" not in text, text
    assert not [ln for ln in text.splitlines() if ln.startswith(("distributed.", "tornado."))
                or " - distributed." in ln or "CommClosedError" in ln], text


def _assert_nothing_left(tag: str, within_s: float = 30.0) -> None:
    deadline = time.monotonic() + within_s
    while left := tagged(tag):
        assert time.monotonic() < deadline, [cmdline(p)[:120] for p in left]
        time.sleep(0.1)


def _finish(proc: subprocess.Popen, killer: threading.Thread, done: threading.Event
            ) -> tuple[str, str]:
    """The study's output, with its killer running meanwhile; the killer stopped after."""
    killer.start()
    try:
        return proc.communicate(timeout=900)
    finally:
        done.set()
        if proc.poll() is None:
            proc.kill()
        killer.join(timeout=30)


def _kill_plan(root: int, plan: dict[int, str], rng: random.Random, done: threading.Event,
               killed: list[tuple[int, str]]) -> None:
    """For each (run, node) of ``plan``: in that run, or the first later one seen while its
    bag is open, hold its plant and after a seeded random while SIGKILL that graph's node.
    ``killed``: (run, node) of each kill that struck."""
    graphs = _Graphs(root, JOBS)
    struck: set[int] = set()
    for first_run, node in sorted(plan.items()):
        target: tuple[int, dict[str, int]] | None = None
        while target is None and not done.is_set():
            target = min(((run, graph) for run, graph in graphs.in_flight().items()
                          if run >= first_run and run not in struck and node in graph),
                         default=None, key=lambda item: item[0])
            time.sleep(0.005)
        if target is None:
            return
        run, graph = target
        struck.add(run)
        # The kill must land inside the run: a kill after the bag is closed is the next
        # run's fault. The plant paces the lockstep graph, so holding it (SIGSTOP) from the
        # moment its run is seen keeps the run from ending before the kill. The other nodes
        # go on for a seeded while (what they are doing when it strikes varies), then the
        # node dies and the plant goes on (SIGCONT).
        plant = graph.get("heli_plant")
        if plant is not None:
            _signal(plant, signal.SIGSTOP)
        try:
            time.sleep(rng.uniform(0.01, 0.1))
            if _signal(graph[node], signal.SIGKILL):
                killed.append((run, node))
        finally:
            if plant is not None and plant != graph[node]:
                _signal(plant, signal.SIGCONT)


def _signal(pid: int, sig: signal.Signals) -> bool:
    """Send ``sig`` to ``pid``; False if it is gone."""
    try:
        os.kill(pid, sig)
        return True
    except ProcessLookupError:
        return False


def _case_retries(tmp_path: Path, engine: str, plan: dict[int, str]) -> None:
    expected = _in_process(tmp_path)
    tag = f"study-{engine}-{os.getpid()}"
    killed: list[tuple[int, str]] = []
    done = threading.Event()
    proc = _study(tmp_path, tag, engine)
    killer = threading.Thread(target=_kill_plan, args=(proc.pid, plan, random.Random(engine),
                                                       done, killed), daemon=True)
    out, err = _finish(proc, killer, done)
    assert proc.returncode == 0, out + err
    _no_engine_noise(out + err)
    rows = run_table(tmp_path / "study")
    assert [int(r["run"]) for r in rows] == list(range(RUNS)), rows
    for r in rows:
        assert not r["failure"], r
        th, ps = expected[int(r["run"])]
        assert math.isclose(float(r["mae_theta_deg"]), th, abs_tol=1e-9), (r, th)
        assert math.isclose(float(r["mae_psi_deg"]), ps, abs_tol=1e-9), (r, ps)
    assert len(killed) == len(plan), killed  # every planned kill struck
    lines = [ln for ln in err.splitlines() if "retried on a fresh graph" in ln]
    for run, node in killed:
        assert any(ln.startswith(f"run {run} (seed ") and ln.endswith(": done")
                   and "killed by SIGKILL" in ln for ln in lines), (run, node, err)
    assert f"retries: {len(killed)}; runs failed after their retry: 0" in out, out
    _assert_nothing_left(tag)
    clean_stale_shm()


def _case_every_run_fails(tmp_path: Path, engine: str) -> None:
    tag = f"doomed-{engine}-{os.getpid()}"
    done = threading.Event()
    study = tmp_path / "study"
    proc = _study(tmp_path, tag, engine, "--max-failures", "1")

    def kill_every_plant() -> None:  # once two rows are in: every plant, as soon as it runs
        while not done.is_set():
            rows = study / "runs.csv"
            if rows.exists() and len(rows.read_text().splitlines()) >= 3:
                for pid in _descendants(proc.pid):
                    if cmdline(pid).split(" ")[0].endswith("/heli_plant_node"):
                        _signal(pid, signal.SIGKILL)
            time.sleep(0.02)

    killer = threading.Thread(target=kill_every_plant, daemon=True)
    out, err = _finish(proc, killer, done)
    assert proc.returncode == 1, out + err
    _no_engine_noise(out + err)
    stopped = [ln for ln in err.splitlines() if ln.startswith("heli-sil: ")]
    assert len(stopped) == 1 and "the study stopped: 2 runs failed, more than " \
        "--max-failures 1" in stopped[0], err
    rows = run_table(study)  # whole rows only: the file reads back as a run table
    good = [r for r in rows if not r["failure"]]
    bad = [r for r in rows if r["failure"]]
    assert len(good) >= 2 and len(bad) == 2, rows
    assert all("heli_plant killed by SIGKILL" in r["failure"] for r in bad), bad
    expected = _in_process(tmp_path)
    for r in good:
        assert math.isclose(float(r["mae_theta_deg"]), expected[int(r["run"])][0],
                            abs_tol=1e-9), r
    _assert_nothing_left(tag)
    clean_stale_shm()


# each node of the graph, and the fork server, struck in some run (on one engine or the other)
def test_a_killed_node_costs_its_run_one_retry_and_the_rows_stay_exact(tmp_path):
    _case_retries(tmp_path, "pool", {1: "heli_plant", 2: "pid_controller", 3: "recorder",
                                     4: "fork server"})


def test_a_node_that_dies_on_every_run_stops_the_study_at_max_failures(tmp_path):
    _case_every_run_fails(tmp_path, "pool")


def test_on_dask_a_killed_node_costs_its_run_one_retry_and_the_rows_stay_exact(tmp_path):
    _case_retries(tmp_path, "dask", {1: "nnpd_controller", 2: "reference", 4: "heli_plant"})


def test_on_dask_a_node_that_dies_on_every_run_stops_the_study_at_max_failures(tmp_path):
    _case_every_run_fails(tmp_path, "dask")
