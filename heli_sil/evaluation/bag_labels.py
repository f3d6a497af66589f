"""Which controller a bag records, read off the bag itself, not off the order it was given in.

``report --bags PID NNPD`` took the order on trust: given the NNPD's bag first it labelled the
NNPD's figures "PID" (issue 38). Every bag of ``heli-sil run`` records its controller, mode
and duration in its run info (heli_sil.contract.run_params.run_info); a bag of another tool
still says who answered each state (the commands' writer, ``header.frame_id``). A bag with a
swap in it is two controllers' and is refused as one's.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from heli_core.config import ConfigError
from heli_sil.evaluation.analysis import BagReport, BagTrajectory, read_analysed

LAWS = ("pid", "nnpd")


@dataclass(frozen=True)
class BagLabel:
    """What a bag says it is: its controller, mode and duration, and where that was read."""

    path: Path
    controller: str
    mode: str | None
    duration_s: float
    read_from: str  # "its run info" or "its commands' writer"
    trajectory: BagTrajectory | None = field(default=None, repr=False, compare=False)

    def describe(self) -> str:
        """``nnpd, lockstep, 40 s``."""
        return ", ".join([self.controller, *([self.mode] if self.mode else []),
                          f"{self.duration_s:g} s"])


def label_of(path: Path, report: BagReport, traj: BagTrajectory | None = None) -> BagLabel:
    """The bag's controller from its run info, else from its commands.

    ConfigError: a swap in it, nothing to tell by, or a bag that cannot be read.
    """
    if report.error is not None:
        raise ConfigError(report.error)
    writers = [s for s in report.segments if s["controller"] != "(no command)"]
    if len({s["controller"] for s in writers}) > 1:
        swaps = ", ".join(f"{a['controller']} -> {b['controller']} at t = {b['from_s']:.2f} s"
                          for a, b in zip(writers, writers[1:], strict=False))
        raise ConfigError(f"{path}: a bag with a swap in it ({swaps}) is not one controller's "
                          "run: give a bag of each controller without a swap")
    info = report.run_info or {}
    if isinstance(info.get("controller"), str):
        return BagLabel(path, info["controller"], info.get("mode"), report.duration_s,
                        "its run info", traj)
    if writers:
        return BagLabel(path, str(writers[0]["controller"]).removesuffix("_controller"), None,
                        report.duration_s, "its commands' writer", traj)
    raise ConfigError(f"{path}: says neither its controller (no run info) nor who answered its "
                      "states (no commands)")


def pid_and_nnpd(bags: list[Path]) -> tuple[dict[str, BagLabel], list[str]]:
    """{"pid": its bag's label, "nnpd": ...} by what each bag records, and what was noticed.

    ConfigError when the bags are not one PID and one NNPD run. Given in the other order,
    they are taken by what they record, and the note says so.
    """
    labels = [label_of(b, *read_analysed(b)) for b in bags]  # one reading each
    kinds = [lab.controller for lab in labels]
    if sorted(kinds) != sorted(LAWS):
        found = "; ".join(f"{lab.path}: {lab.describe()} ({lab.read_from})" for lab in labels)
        raise ConfigError(f"--bags needs one pid and one nnpd run, got {found}")
    notes = []
    if kinds != list(LAWS):
        notes.append(f"--bags given {kinds[0]} first: each taken as the controller it records "
                     f"({labels[0].path}: {labels[0].describe()}, {labels[0].read_from})")
    modes = {lab.mode for lab in labels if lab.mode is not None}
    if len(modes) > 1:
        notes.append("the two bags were run in different modes: "
                     + ", ".join(f"{lab.controller} {lab.mode}" for lab in labels))
    return {lab.controller: lab for lab in labels}, notes
