"""ROS domain leases: one ROS_DOMAIN_ID per graph on this machine, held with an flock.

A graph leases a domain by locking ``/tmp/heli-sil-domains/<domain>.lock`` and writes into it
who leased it (``LeaseRecord``: pid, the pid's start time, uid, command, wall time). Its nodes
inherit the locked descriptor, so the domain stays leased until the last of them has gone,
not only while its supervisor runs. Nodes die with their supervisor (heli_sil.process), so a
lease normally ends with its graph; one that does not (a process that escaped) is *stale*: its
leaser is gone, another process still holds the lock. ``domains_in_use`` finds the holders
(psutil: each process's open files), ``end_stale`` ends those that are this user's
(``heli-sil domains``).
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import os
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import IO

import psutil

from heli_core.errors import HeliSilError

# One place per machine, as DDS domains are: not under TMPDIR, or two processes with different
# TMPDIRs (a test that moves one, a user's shell) would lease the same domain twice.
DOMAIN_LOCK_DIR = Path("/tmp") / "heli-sil-domains"
DOMAIN_RANGE = range(1, 101)
# "<domain>:<fd>": a lease a parent holds and passed down (run --netns: the plant host's run,
# a process of its own, runs on the domain its parent leased; had the parent released it
# first, another run could take the domain in between, and did)
INHERITED_LEASE_ENV = "HELI_SIL_DOMAIN_LEASE_FD"
END_STALE_HINT = "`heli-sil domains --end-stale` ends it"


class DomainInUse(HeliSilError):
    """The ROS domain asked for is held by another heli-sil run on this machine."""


@dataclass(frozen=True)
class LeaseRecord:
    """Who leased a domain, as its lock file records it."""

    pid: int
    started_s: float  # the pid's start, s after boot (started_s): a reused pid is not the leaser
    uid: int
    command: str
    leased_at: float  # wall time (s since the epoch)

    def alive(self) -> bool:
        """Whether the process that leased the domain still runs."""
        return started_s(self.pid) == self.started_s


@dataclass(frozen=True)
class Holder:
    """A process that holds a domain's lock (its descriptor of the lock file)."""

    pid: int
    uid: int
    command: str
    started_s: float = -1.0  # its start, s after boot (started_s): who is ended, if it is ended

    def describe(self) -> str:
        """'pid 123 (heli_recorder --ros-args ...)' (with its user if it is not ours)."""
        user = "" if self.uid == os.getuid() else f", user {self.uid}"
        return f"pid {self.pid} ({_short(self.command)}{user})"


@dataclass(frozen=True)
class DomainUse:
    """A domain that is leased now: its record and the processes that hold its lock."""

    domain: int
    record: LeaseRecord | None
    holders: tuple[Holder, ...]

    @property
    def stale(self) -> bool:
        """Held while the process that leased it is gone: its graph is gone, a process not.

        A lease with no record (taken by a heli-sil that wrote none) is not known to be
        stale, and is never taken for one.
        """
        return self.record is not None and not self.record.alive()

    @property
    def ours(self) -> bool:
        """Every holder is this user's (one may end them)."""
        return bool(self.holders) and all(h.uid == os.getuid() for h in self.holders)

    def describe(self) -> str:
        """One line: the domain, its leaser and age, its holders, and what can be done."""
        return f"ROS domain {self.domain}: {self.details()}"

    def details(self) -> str:
        """Its leaser and age, its holders, and what can be done."""
        rec = self.record
        who = ("leaser unknown (no record: an older heli-sil's lease)" if rec is None else
               f"leased by pid {rec.pid} ({_short(rec.command)}) {_age(rec.leased_at)} ago"
               + ("" if rec.alive() else ", which has exited"))
        held = ", ".join(h.describe() for h in self.holders) or "holders not visible"
        line = f"{who}; held by {held}"
        if not self.stale:
            return line
        if self.ours:
            return f"{line}; stale: {END_STALE_HINT}"
        return f"{line}; stale, not this user's: its owner (or root) must end it"


class DomainLease:
    """Exclusive use of one ROS_DOMAIN_ID on this machine (an flock held while running)."""

    def __init__(self, domain_id: int | None = None, kind: str = "") -> None:
        """``kind``: a lease of its own on the domain (``netns-``: a --netns run's names)."""
        DOMAIN_LOCK_DIR.mkdir(parents=True, exist_ok=True)
        if not kind and (inherited := _inherited_lease(domain_id)) is not None:
            self.domain_id, self._fh = inherited
            return
        candidates = [domain_id] if domain_id is not None else list(DOMAIN_RANGE)
        for d in candidates:
            path = lock_path(d, kind)
            fh = _open_lock(path)
            try:
                fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                fh.close()
                if domain_id is None and not kind:
                    _warn_if_stale(d)
                continue
            self.domain_id, self._fh = d, fh
            _write_record(fh)
            return
        if domain_id is not None:
            use = describe_domain(domain_id) if not kind else None
            raise DomainInUse(f"ROS domain {domain_id} is in use by another heli-sil run"
                              + (f": {use.details()}" if use is not None else "")
                              + "; without --domain-id a run takes a free one")
        raise DomainInUse("no free ROS domain in 1..100")

    def release(self) -> None:
        """Give the domain back (nodes that inherited the lease keep it until they exit)."""
        self._fh.close()

    def passed_down(self) -> dict[str, str]:
        """The environment that lets a child process's DomainLease take this one over.

        The child must inherit ``fileno()`` (Graph passes it to every process it starts).
        """
        return {INHERITED_LEASE_ENV: f"{self.domain_id}:{self.fileno()}"}

    def fileno(self) -> int:
        """The locked file's descriptor, for a graph's nodes to inherit (Graph).

        The domain then stays leased until the last of them has exited, not only while the
        process that leased it runs.
        """
        return self._fh.fileno()


def lock_path(domain: int, kind: str = "") -> Path:
    """The lock file of ``domain``."""
    return DOMAIN_LOCK_DIR / f"{kind}{domain}.lock"


def _open_lock(path: Path) -> IO[str]:
    """The lock file, opened without truncating it (a holder's record stays as it is)."""
    try:
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o666)
    except PermissionError:  # another user's file: it can be locked all the same
        fd = os.open(path, os.O_RDONLY)
    return open(fd, "r+" if os.access(path, os.W_OK) else "r")  # noqa: SIM115 (the lease's)


def _write_record(fh: IO[str]) -> None:
    """Record this process as the lease's holder (in the file it has just locked)."""
    if not fh.writable():
        return
    pid = os.getpid()
    fh.seek(0)
    fh.truncate()
    record = {"pid": pid, "started_s": started_s(pid), "uid": os.getuid(),
              "command": _command(psutil.Process(pid)), "leased_at": time.time()}
    fh.write(json.dumps(record) + "\n")
    fh.flush()


def read_record(domain: int, kind: str = "") -> LeaseRecord | None:
    """What the lock file of ``domain`` says of its leaser (None: nothing readable)."""
    try:
        raw = json.loads(lock_path(domain, kind).read_text(encoding="utf-8"))
        # an older heli-sil's record: its leaser's start in clock ticks since boot
        started = (float(raw["started_s"]) if "started_s" in raw
                   else round(int(raw["start_ticks"]) / os.sysconf("SC_CLK_TCK"), 2))
        return LeaseRecord(int(raw["pid"]), started, int(raw["uid"]), str(raw["command"]),
                           float(raw["leased_at"]))
    except (OSError, ValueError, KeyError, TypeError):
        return None


def started_s(pid: int) -> float:
    """When ``pid`` started, s after boot, to the clock tick (-1: no such process, or ended).

    After boot, not since the epoch: psutil's create_time adds the boot time, which it reads
    again each time and which moves when the wall clock is stepped (NTP, a resumed VM); a
    live leaser would then read as gone, and its lease as stale.
    """
    try:
        proc = psutil.Process(pid)
        if proc.status() == psutil.STATUS_ZOMBIE:
            return -1.0
        return round(proc.create_time() - psutil.boot_time(), 2)  # both read now: one btime
    except psutil.Error:
        return -1.0


def _command(proc: psutil.Process) -> str:
    try:
        return " ".join(proc.cmdline()).strip() or "?"
    except psutil.Error:
        return "?"


def _age(since: float) -> str:
    seconds = max(0.0, time.time() - since)
    return f"{seconds:.0f} s" if seconds < 120 else f"{seconds / 60:.0f} min"


def holders(path: Path) -> tuple[Holder, ...]:
    """The processes with ``path`` open (those whose descriptors this user may read)."""
    try:
        target = path.resolve(strict=True)
    except OSError:
        return ()
    found = []
    for proc in psutil.process_iter():
        if proc.pid == os.getpid():
            continue
        try:
            held = any(Path(f.path) == target for f in proc.open_files())
            if held and proc.status() != psutil.STATUS_ZOMBIE:  # a zombie holds nothing
                found.append(Holder(proc.pid, proc.uids().effective, _command(proc),
                                    started_s(proc.pid)))
        except psutil.Error:  # gone, or not ours to look into
            continue
    return tuple(found)


def is_leased(domain: int, kind: str = "") -> bool:
    """Whether ``domain``'s lock is held now (/proc/locks: without taking it)."""
    try:
        inode = os.stat(lock_path(domain, kind)).st_ino
        locks = Path("/proc/locks").read_text()
    except OSError:
        return False
    return any(line.split()[5].rsplit(":", 1)[-1] == str(inode)
               for line in locks.splitlines() if "FLOCK" in line and len(line.split()) > 5)


def _short(command: str, width: int = 60) -> str:
    """A command line cut at a word's end, never mid-word, and marked when cut (issue 38)."""
    if len(command) <= width:
        return command
    cut = command[:width].rsplit(" ", 1)[0]
    return cut + " ..."


def describe_domain(domain: int) -> DomainUse | None:
    """The use of ``domain`` now (None: free)."""
    if not is_leased(domain):
        return None
    return DomainUse(domain, read_record(domain), holders(lock_path(domain)))


def domains_in_use() -> list[DomainUse]:
    """Every leased domain of DOMAIN_RANGE, with its record and holders."""
    return [use for d in DOMAIN_RANGE if (use := describe_domain(d)) is not None]


def end_stale(use: DomainUse, timeout_s: float = 5.0) -> bool:
    """End the holders of a stale lease of ours (SIGTERM, then SIGKILL); True once it is free.

    Refused (False) for a lease that is not stale or not this user's.
    """
    if not (use.stale and use.ours):
        return False
    procs = []
    for h in use.holders:  # the very processes that were seen: a pid reused since is not
        with contextlib.suppress(psutil.Error):
            if started_s(h.pid) == h.started_s:
                procs.append(psutil.Process(h.pid))
    for end in (psutil.Process.terminate, psutil.Process.kill):
        for proc in procs:
            with contextlib.suppress(psutil.Error):
                end(proc)
        deadline = time.monotonic() + timeout_s
        while is_leased(use.domain) and time.monotonic() < deadline:  # a zombie holds none
            procs = psutil.wait_procs(procs, timeout=0.05)[1]
        if not is_leased(use.domain):
            return True
    return not is_leased(use.domain)


_warned: set[int] = set()


def _warn_if_stale(domain: int) -> None:
    """Say once per process that a busy domain passed over is held by a stale lease."""
    record = read_record(domain)
    if domain in _warned or record is None or record.alive():
        return
    _warned.add(domain)
    use = describe_domain(domain)
    if use is not None and use.stale:
        print(f"heli-sil: {use.describe()}", file=sys.stderr)


def _inherited_lease(domain_id: int | None) -> tuple[int, IO[str]] | None:
    """The lease a parent passed down (INHERITED_LEASE_ENV) for ``domain_id``, if there is one.

    Taken only when the descriptor is open and is the domain's lock file; the lock then stays
    held as long as any process holds the descriptor. Anything else: None (lease as usual).
    """
    value = os.environ.get(INHERITED_LEASE_ENV, "")
    domain_text, _, fd_text = value.partition(":")
    if not (domain_text.isdigit() and fd_text.isdigit()):
        return None
    domain, fd = int(domain_text), int(fd_text)
    if domain_id is not None and domain != domain_id:
        return None
    try:
        held, lock_file = os.fstat(fd), os.stat(lock_path(domain))
    except OSError:
        return None
    if (held.st_dev, held.st_ino) != (lock_file.st_dev, lock_file.st_ino):
        return None
    os.environ.pop(INHERITED_LEASE_ENV)  # taken once: this process's own children get theirs
    return domain, open(fd, "w")  # noqa: SIM115 (held for the run, as a lease's file is)
