"""Every shell block of README.md runs as written, and ends as the README says (issue 28).

A block is found by the comment line above its fence, ``<!-- block: NAME; exit N; last line:
TEXT -->``: the block's exit code, and a text its last line of output (stdout) holds. Each
block is run with ``bash -c`` in a scratch copy of the checkout (links to this one; its own
``bags/`` and ``results/``), in README order, one after the other: a block that reads what an
earlier one wrote (``analyze bags/*/nnpd`` after ``make run``) gets it.

``PLAN`` is the one table of what the test changes in a block before it runs it: durations,
run counts and output paths, and the machine-wide resources two runs on one machine must not
share (the ROS domain, a TCP port, an address), nothing else. A block that cannot run here
(the suite itself, ros2cli, a second machine) is in the table with the reason. A block that is
not in the table fails the test, with how to add it. The times the README quotes are not
asserted (timings are for the benchmarks); each block runs within a loose timeout.
"""

from __future__ import annotations

import os
import re
import signal
import socket
import subprocess
import time
from dataclasses import dataclass, field
from pathlib import Path

import pytest
from graph_run import GraphRun

from heli_sil.tools.orchestrator import DomainLease

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
MARKER = re.compile(r"<!-- block: (?P<name>[\w-]+); exit (?P<exit>\d+)"
                    r"(?:; last line: (?P<last>.*?))? -->")
FENCE = re.compile(r"^```sh\n(.*?)^```", re.M | re.S)
NETNS = ("two machines: tests/test_netns.py runs these blocks as written, each side in a "
         "network namespace of its own (root)")


@dataclass(frozen=True)
class Plan:
    """What the test does with one block: its substitutions (each must occur), or why not."""

    subs: tuple[tuple[str, str], ...] = ()
    not_run: str | None = None
    also: tuple[str, ...] = ()  # texts its output holds besides the last line
    needs: tuple[str, ...] = ()  # blocks whose output it reads (run first)
    graph: bool = False  # run against a real-time graph on {domain} (the test starts it)
    # numbers the README gives that can be bounded loosely: (regex of the number, low, high)
    bounds: tuple[tuple[str, float, float], ...] = ()
    timeout_s: float = 300.0


# The substitution table. {domain}: a free ROS domain; {port}: a free TCP port.
PLAN: dict[str, Plan] = {
    "make-run": Plan(subs=(("make run", 'make run PAPER_ARGS="--runs 4 --sensitivity-runs 2 '
                                         '--duration 5"'),),
                     also=("report written under results/",), timeout_s=900.0),
    "make-test": Plan(not_run="the suite itself: this test is part of it"),
    "hand-started": Plan(subs=(("ROS_DOMAIN_ID=42", "ROS_DOMAIN_ID={domain}"),),
                         also=("done: 1000 states, 1000 commands applied",
                               "cpu per sample: heli_plant")),
    "offline": Plan(subs=(("montecarlo --runs 500 ", "montecarlo --runs 20 "),
                          ("--runs 20 --through-graph", "--runs 1 --duration 5 --through-graph"),
                          ("report --runs 500 --sensitivity",
                           "report --runs 4 --duration 5 --sensitivity --sensitivity-runs 2")),
                    needs=("make-run",), also=("40 runs in results/montecarlo_inprocess_n20",),
                    timeout_s=600.0),
    # as written but the fitted bag's length: its first 120 s (the multi-sine, the drop and
    # part of the sweeps) keep the suite's time; tests/test_identify_graph.py fits a whole one
    "identify": Plan(subs=(("excite --seed 1 --bag $D/excite1",
                            "excite --seed 1 --bag $D/excite1 --duration 120"),),
                     also=("held-out", "wrote ", "report: "), timeout_s=900.0),
    "rig-table1": Plan(not_run="a rig's own driver ($MY_DRIVER) and 20 graph runs: "
                       "examples/rig_driver/dress_rehearsal.sh runs these commands on the "
                       "dress-rehearsal driver (docs/identify.md, its numbers)"),
    "swap-live": Plan(subs=(("--duration 60", "--duration 20"), ("--domain-id 3",
                                                                 "--domain-id {domain}")),
                      also=("pid_controller -> nnpd_controller",)),
    "swap-ros2": Plan(not_run="ros2cli is not on PyPI: it needs a full ROS 2 Jazzy install"),
    "swap-scheduled": Plan(subs=(("--swap-at 20", "--swap-at 2 --duration 4"),),
                           also=("scheduled swap: activated at t = 2.00 s",)),
    "own-controller": Plan(subs=(("--runs 500", "--runs 1 --duration 5"),),
                           also=("lqr_ff",), timeout_s=600.0),
    "inspect": Plan(subs=(("--domain-id 3", "--domain-id {domain}"),), graph=True,
                    also=("/heli_plant", "Subscription count: 3", "average rate:",
                          "Setting parameter failed: R needs 2 weights > 0"),
                    # the plant's 100 Hz as received: a stall of the loaded machine delivers
                    # a burst (162 Hz over one second was seen), lockstep would be ~1000s
                    bounds=((r"average rate: ([\d.]+)", 50.0, 250.0),)),
    "two-hosts-both": Plan(not_run=NETNS),
    "two-hosts-plant": Plan(not_run=NETNS),
    "two-hosts-controller": Plan(not_run=NETNS),
    "cluster": Plan(subs=(("--runs 500", "--runs 1 --duration 5 --out results/mc_cluster"),
                          ("8786", "{port}")),
                    also=("2 runs in results/mc_cluster",), timeout_s=600.0),
    "colcon": Plan(not_run="tests/test_operate.py::test_colcon_builds_a_workspace_that_runs_on_"
                   "its_own builds it and runs a graph from it; `ros2 run` needs a full ROS 2 "
                   "Jazzy install"),
}


@dataclass(frozen=True)
class Block:
    """A shell block of the README and what its marker says it ends with."""

    name: str
    text: str
    exit_code: int
    last_line: str | None
    line: int  # where its fence is in README.md


def readme_blocks(text: str) -> tuple[list[Block], list[int]]:
    """The marked blocks, in order, and the lines of the fences that have no marker."""
    blocks, unmarked = [], []
    for fence in FENCE.finditer(text):
        line = text.count("\n", 0, fence.start()) + 1
        above = text[:fence.start()].rstrip("\n").splitlines()[-3:]
        marker = next((m for ln in reversed(above) if (m := MARKER.fullmatch(ln.strip()))),
                      None)
        if marker is None:
            unmarked.append(line)
            continue
        blocks.append(Block(marker["name"], fence.group(1), int(marker["exit"]),
                            marker["last"], line))
    return blocks, unmarked


BLOCKS, UNMARKED = readme_blocks(README.read_text(encoding="utf-8"))
HOW_TO_ADD = ("put `<!-- block: NAME; exit N; last line: TEXT -->` on a line of its own above "
              "the fence (its exit code, a text of its last output line), and add NAME to "
              "PLAN in tests/test_readme.py: its substitutions (durations, run counts, output "
              "paths) or, if it cannot run in the suite, the reason")


def test_every_readme_block_is_marked_and_planned():
    assert not UNMARKED, f"README.md lines {UNMARKED}: a shell block without a marker; " \
        + HOW_TO_ADD
    names = [b.name for b in BLOCKS]
    assert len(set(names)) == len(names), f"two blocks of one name: {names}"
    unknown = [n for n in names if n not in PLAN]
    assert not unknown, f"README blocks {unknown} are not in PLAN; " + HOW_TO_ADD
    gone = sorted(set(PLAN) - set(names))
    assert not gone, f"PLAN names blocks the README no longer has: {gone}"


def test_a_block_is_found_by_its_marker_and_one_without_is_reported():
    text = ("# T\n\n<!-- block: a-b; exit 1; last line: done -->\n<!-- other: x -->\n```sh\n"
            "echo hi\n```\n\ntext\n\n```sh\nls\n```\n")
    blocks, unmarked = readme_blocks(text)
    assert [(b.name, b.exit_code, b.last_line, b.text) for b in blocks] == [
        ("a-b", 1, "done", "echo hi\n")]
    assert unmarked == [11]  # the line of its fence
    with pytest.raises(AssertionError, match="no longer holds 'echo ho'"):
        script_of(blocks[0], Plan(subs=(("echo ho", "echo"),)))


def script_of(block: Block, plan: Plan, **fill: object) -> str:
    """The block with the plan's substitutions (each must still be in it)."""
    text = block.text
    for old, new in plan.subs:
        assert old in text, (f"README block {block.name!r} (line {block.line}) no longer holds "
                             f"{old!r}: update its entry in PLAN")
        text = text.replace(old, new.format(**fill))
    return text


@dataclass
class Outcome:
    """What a block's run gave."""

    code: int
    stdout: str
    stderr: str
    wall_s: float = 0.0
    lines: list[str] = field(default_factory=list)


@pytest.fixture(scope="module")
def checkout(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A scratch copy of the checkout: links to this one's files, its own bags/ and results/."""
    work = tmp_path_factory.mktemp("readme")
    for entry in ROOT.iterdir():
        if entry.name not in (".git", "bags", "results"):
            (work / entry.name).symlink_to(entry)
    return work


def _run(script: str, cwd: Path, timeout_s: float, name: str, lease: DomainLease) -> Outcome:
    """``bash -c script`` in a session of its own; what it left running is stopped after.

    The block's ``heli-sil run`` takes ``lease`` over (another run on this machine could
    take a domain between a look for a free one and the run's own lease).
    """
    # a user's shell: no ROS settings of the suite's, and not inside `make test` (a nested
    # make prints "make[1]: Leaving directory" after the block's last line)
    env = {k: v for k, v in os.environ.items() if not k.startswith(
        ("ROS_", "FASTDDS_", "RMW_", "PYTEST_", "MAKE", "MFLAGS"))}
    env.update(lease.passed_down())
    out, err = cwd / f"{name}.stdout", cwd / f"{name}.stderr"
    start = time.monotonic()
    with out.open("w") as fo, err.open("w") as fe:
        proc = subprocess.Popen(["bash", "-c", script], cwd=cwd, env=env, stdout=fo,
                                stderr=fe, start_new_session=True, pass_fds=(lease.fileno(),))
        try:
            code = proc.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            code = -1
        finally:
            _stop_group(proc.pid)
    wall = time.monotonic() - start
    stdout = out.read_text(errors="replace")
    return Outcome(code, stdout, err.read_text(errors="replace"), wall,
                   [ln for ln in stdout.splitlines() if ln.strip()])


def _stop_group(pgid: int) -> None:
    """SIGTERM to the block's process group (what it started with &), SIGKILL after 20 s."""
    for sig, wait_s in ((signal.SIGTERM, 20.0), (signal.SIGKILL, 5.0)):
        try:
            os.killpg(pgid, sig)
        except ProcessLookupError:
            return
        deadline = time.monotonic() + wait_s
        while time.monotonic() < deadline:
            try:
                os.killpg(pgid, 0)
            except ProcessLookupError:
                return
            time.sleep(0.2)


def _free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])


_DONE: dict[str, Outcome] = {}


def run_block(block: Block, checkout: Path) -> Outcome:
    """Run ``block`` (after the blocks it needs), once per module."""
    if block.name in _DONE:
        return _DONE[block.name]
    plan = PLAN[block.name]
    for need in plan.needs:
        run_block(next(b for b in BLOCKS if b.name == need), checkout)
    lease, graph = DomainLease(), None  # {domain}: held by the test, taken over by the run
    try:
        if plan.graph:
            graph = GraphRun("--controller", "nnpd", "--mode", "realtime", "--duration", "600",
                             "--domain-id", str(lease.domain_id), "--bag",
                             str(checkout / "bags" / f"{block.name}_graph"), lease=lease)
        script = script_of(block, plan, domain=lease.domain_id, port=_free_port())
        _DONE[block.name] = _run(script, checkout, plan.timeout_s, block.name, lease)
    finally:
        if graph is not None:
            graph.interrupt()
            graph.wait(60)
        lease.release()
    return _DONE[block.name]


@pytest.mark.parametrize("block", BLOCKS, ids=[b.name for b in BLOCKS])
def test_the_readme_block_runs_and_ends_as_the_readme_says(block, checkout):
    plan = PLAN.get(block.name)
    if plan is None:
        pytest.fail(f"README block {block.name!r} is not in PLAN; " + HOW_TO_ADD)
    if plan.not_run is not None:
        pytest.skip(f"not run here: {plan.not_run}")
    got = run_block(block, checkout)
    said = f"exit {got.code} after {got.wall_s:.0f} s\n{got.stdout[-3000:]}\n{got.stderr[-3000:]}"
    assert got.code == block.exit_code, said
    if block.last_line is not None:
        assert got.lines and block.last_line in got.lines[-1], said
    for text in plan.also:
        assert text in got.stdout + got.stderr, f"{text!r} not in the output:\n{said}"
    for pattern, low, high in plan.bounds:
        values = [float(v) for v in re.findall(pattern, got.stdout)]
        assert values and all(low <= v <= high for v in values), (pattern, values)


def _help(words: list[str]) -> str:
    """The --help text of ``heli-sil WORDS`` (its parser, no process)."""
    import argparse

    from heli_sil.tools.cli import build_parser
    parser = build_parser()
    for word in words:
        sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
        parser = sub.choices[word]
    return parser.format_help()


def command_table(text: str) -> list[str]:
    """The code spans of the command table's first column that name a heli-sil command."""
    section = text.split("## The command-line tool", 1)[1].split("\n## ", 1)[0]
    rows = [ln for ln in section.splitlines() if ln.startswith("| `heli-sil")]
    cells = [re.split(r"(?<!\\)\|", row)[1] for row in rows]
    return [span.replace("\\|", "|") for cell in cells for span in re.findall(r"`([^`]+)`", cell)
            if span.startswith("heli-sil ")]


def test_every_option_the_command_table_shows_exists():
    spans = command_table(README.read_text(encoding="utf-8"))
    assert len(spans) > 15, spans
    for span in spans:
        tokens = span.split()[1:]
        words = []
        for token in tokens:
            if not re.fullmatch(r"[a-z][a-z|]*", token):
                break
            words.append(token)
        for choice in (words[1].split("|") if len(words) > 1 else [None]):
            path = [words[0]] + ([choice] if choice else [])
            text = _help(path)
            for option in re.findall(r"(?<![\w-])(--[a-z][a-z-]*)", span):
                assert option in text, f"`heli-sil {' '.join(path)}` has no {option} ({span})"
