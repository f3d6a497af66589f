"""The paper's Monte Carlo: N runs per controller, in-process (vectorised) or through the graph.

Run i of a controller uses seed ``run_seeds(S, N)[i]`` (heli_core.seeding), the same
in-process and through the graph, so both give the same per-run MAE. Results go to
``<out>/runs.csv`` one row per finished run (appended as runs finish); re-running with the
same settings resumes: finished runs are kept, the rest is done (an unfinished bag is removed
and redone). ``<out>/montecarlo.json`` holds the settings and the table.

Through the graph, a user's controller node (``external``: a label and the command that starts
it) takes part like ours, on the same seeds. A run that does not end well (the controller
crashed, stopped answering, sent rejected commands, or a fault stopped the plant) is a row
with its ``failure`` reason: it counts as done (a resume does not redo it), is reported, and
is left out of the means (``table``) and of the paired comparisons (evaluation.paired).
"""

from __future__ import annotations

import csv
import hashlib
import json
import os
import re
import sys
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from heli_core.config import ConfigError
from heli_core.errors import HeliSilError
from heli_core.law import law_names
from heli_core.scenario import LoadedScenario, load_scenario, with_overrides
from heli_core.seeding import run_seeds
from heli_sil.contract.run_params import run_info
from heli_sil.contract.run_protocol import (
    GraphOfRuns,
    Outcome,
    PersistentRun,
    PersistentRunResult,
)
from heli_sil.evaluation.study import (
    Engine,
    MonteCarloSettings,
    Study,
    default_max_failures,
)

CSV_FIELDS = ["controller", "run", "seed", "mae_theta_deg", "mae_psi_deg", "failure"]
LABEL = re.compile(r"[A-Za-z][A-Za-z0-9_-]{0,39}")  # an external controller's name: file-safe


@dataclass(frozen=True)
class Stat:
    """Mean and sample standard deviation (ddof = 1) of one column."""

    mean: float
    std: float
    n: int


class MonteCarloError(HeliSilError):
    """A Monte Carlo that cannot go on: a graph run failed or its bag is short."""


def table(rows: list[dict[str, Any]], controllers: tuple[str, ...]
          ) -> dict[str, dict[str, Stat]]:
    """{controller: {"theta": Stat, "psi": Stat}} over the finished rows (failed: ``failed``)."""
    out: dict[str, dict[str, Stat]] = {}
    for c in controllers:
        mine = [r for r in rows if r["controller"] == c and not r.get("failure")]
        cols = {}
        for angle in ("theta", "psi"):
            values = np.array([float(r[f"mae_{angle}_deg"]) for r in mine])
            std = float(values.std(ddof=1)) if len(values) > 1 else float("nan")
            cols[angle] = Stat(float(values.mean()) if len(values) else float("nan"), std,
                               len(values))
        out[c] = cols
    return out


def failed(rows: list[dict[str, Any]], controllers: tuple[str, ...]) -> dict[str, int]:
    """{controller: number of its failed runs}."""
    return {c: sum(1 for r in rows if r["controller"] == c and r.get("failure"))
            for c in controllers}


def format_table(t: dict[str, dict[str, Stat]], failures: dict[str, int] | None = None) -> str:
    """Table 1 as text: mean +- std (deg) per controller and angle (and failed runs)."""
    lines = [f"{'controller':<12} {'N':>5} {'MAE theta (deg)':>22} {'MAE psi (deg)':>22}"
             + ("  failed" if failures else "")]
    for c, cols in t.items():
        th, ps = cols["theta"], cols["psi"]
        lines.append(f"{c:<12} {th.n:>5} {th.mean:>12.4f} ± {th.std:<7.4f} "
                     f"{ps.mean:>12.4f} ± {ps.std:<7.4f}"
                     + (f"  {failures.get(c, 0):>6}" if failures else ""))
    return "\n".join(lines)


def _file_sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _read_rows(path: Path, settings: MonteCarloSettings) -> list[dict[str, Any]]:
    """The finished runs of ``path`` (ConfigError for a file that is not a run table).

    A last line cut off mid-write (the machine stopped) is dropped and its run redone; a bad
    line anywhere else means the file is not this Monte Carlo's, and is refused.
    """
    if not path.exists():
        return []
    with path.open(newline="", encoding="utf-8") as fh:
        lines = fh.read().splitlines(keepends=True)
    if not lines:
        return []
    if lines[0].strip() != ",".join(CSV_FIELDS):
        raise ConfigError(f"{path}: not a Monte Carlo run table (header {lines[0].strip()!r}, "
                          f"expected {','.join(CSV_FIELDS)!r}); use another --out")
    rows: list[dict[str, Any]] = []
    for number, line in enumerate(lines[1:], start=2):
        row = next(csv.DictReader([lines[0], line]), None)
        # rows are written whole with their line end: one without it was cut off, even if
        # what is left parses (a number cut short is still a number)
        problem = _row_problem(row, settings) if line.endswith("\n") else "no line end"
        if problem is None:
            rows.append(row)  # type: ignore[arg-type]
        elif number == len(lines) and not line.endswith("\n"):
            print(f"{path}: line {number} was cut off mid-write ({problem}); redoing its run",
                  file=sys.stderr)
            path.write_text("".join(lines[:-1]), encoding="utf-8")
        else:
            raise ConfigError(f"{path}: line {number} is not a run of this Monte Carlo "
                              f"({problem}); use another --out")
    return rows


def _row_problem(row: dict[str, Any] | None, settings: MonteCarloSettings) -> str | None:
    """Why ``row`` is not a finished run of ``settings`` (None if it is one)."""
    if row is None or row.get("failure") is None or any(
            row.get(f) in (None, "") for f in CSV_FIELDS if f != "failure"):  # "": no failure
        return "fields missing"
    if row["controller"] not in settings.controllers:
        return f"controller {row['controller']!r}"
    try:
        run, seed = int(row["run"]), int(row["seed"])
        maes = [float(row["mae_theta_deg"]), float(row["mae_psi_deg"])]
    except ValueError as err:
        return str(err)
    if not 0 <= run < settings.runs or seed != run_seeds(settings.seed, settings.runs)[run]:
        return f"run {run} with seed {seed}"
    if not row.get("failure") and not all(m >= 0.0 for m in maes):  # NaN fails too
        return f"MAE {maes}"
    return None


def bag_row(loaded: LoadedScenario, settings: MonteCarloSettings, controller: str, run: int,
            seed: int, bag: Path) -> dict[str, Any]:
    """A through-graph run's row: its MAE from its bag by the analyzer (every sample in it)."""
    from heli_sil.evaluation.analysis import read_trajectory  # defers mcap
    traj = read_trajectory(bag, commands=False)
    expected = loaded.scenario.samples_in(settings.duration_s)
    if len(traj.stamp_ns) != expected:  # a run counts only with every sample in its bag
        raise MonteCarloError(f"graph run {controller} #{run}: bag {bag} holds "
                           f"{len(traj.stamp_ns)} of {expected} samples")
    th, ps = traj.mae_deg()
    return {"controller": controller, "run": run, "seed": seed, "mae_theta_deg": repr(th),
            "mae_psi_deg": repr(ps), "failure": ""}


def failed_row(controller: str, run: int, seed: int, reason: str) -> dict[str, Any]:
    """A run that did not end well: no MAE, the reason (one line, for the CSV)."""
    return {"controller": controller, "run": run, "seed": seed, "mae_theta_deg": "nan",
            "mae_psi_deg": "nan", "failure": " ".join(reason.split())[:300]}


def run_failure(result: PersistentRunResult) -> str | None:
    """Why a persistent run is not a valid result, or None."""
    if result.controller_exit is not None:
        return f"the controller {result.controller_exit}"
    problems = result.summary.problems()
    if result.outcome is not Outcome.COMPLETE:
        return f"the run ended with a {result.outcome}" + (f": {problems}" if problems else "")
    if result.lost:
        return f"messages lost (reader: topic: count): {result.lost}"
    return problems


def run_in_graph(graph: GraphOfRuns, settings: MonteCarloSettings, controller: str, run: int,
                 seed: int, bag: Path, stop: Any = None, loaded: LoadedScenario | None = None
                 ) -> dict[str, Any] | None:
    """One run in a graph that stays up (tools.persistent_graph's, passed in): its row.

    None when ``stop`` stopped it (not a result); a failed row when it did not end well.
    """
    loaded = loaded or scenario_of(settings.scenario_file, dict(settings.overrides))
    command = settings.command_of(controller)
    extra = {} if command is None else {"controller_cmd": command}
    result = graph.run(PersistentRun(
        controller, seed, bag, run_info(loaded, seed, controller=controller, mode="lockstep",
                                        montecarlo_run=run, **extra),
        settings.duration_s, dict(settings.overrides), stop=stop, controller_cmd=command,
        number=run))
    if result.outcome is Outcome.STOPPED and result.controller_exit is None:
        return None
    failure = run_failure(result)
    return (failed_row(controller, run, seed, failure) if failure is not None
            else bag_row(loaded, settings, controller, run, seed, bag))


def run_montecarlo(settings: MonteCarloSettings, out_dir: Path, engine: Engine,
                   progress: bool = True,
                   max_failures: int | None = None, study_out: list[Study] | None = None
                   ) -> tuple[dict[str, dict[str, Stat]], list[dict[str, Any]]]:
    """Run (or resume) a Monte Carlo; returns the table and every run's row.

    ``engine`` runs the pending runs (evaluation.study.Engine): the tools layer makes them
    (tools.engines.make_engine: in-process, graphs that stay up, Dask), the Monte Carlo never
    imports one. ``max_failures``: the failed runs this
    invocation allows (default: a small fraction of the runs); one more stops it with
    TooManyFailures, the rows kept. ``study_out`` (if given) gets the Study: its faults,
    failures and summary. The engines' own log records go to ``<out>/engine.log``.
    """
    out_dir.mkdir(parents=True, exist_ok=True)
    meta_path, rows_path = out_dir / "montecarlo.json", out_dir / "runs.csv"
    if meta_path.exists():
        previous = _saved_settings(meta_path, "; use another --out")
        if previous != json.loads(json.dumps(asdict(settings))):
            raise ConfigError(f"{out_dir} holds a Monte Carlo with other settings "
                              f"({previous}); use another --out")
    meta_path.write_text(json.dumps({"settings": asdict(settings)}, indent=2))
    rows = _read_rows(rows_path, settings)
    done = {(r["controller"], int(r["run"])) for r in rows}
    seeds = run_seeds(settings.seed, settings.runs)
    todo = [(c, i, seeds[i]) for i in range(settings.runs) for c in settings.controllers
            if (c, i) not in done]  # run by run, the controllers interleaved
    total = settings.runs * len(settings.controllers)
    new_file = not rows_path.exists()
    with rows_path.open("a", newline="", encoding="utf-8") as fh, \
            tqdm(total=total, initial=len(done), desc="Monte Carlo", unit="run",
                 disable=not progress, file=sys.stderr, dynamic_ncols=True) as bar:
        writer = csv.DictWriter(fh, fieldnames=CSV_FIELDS)
        if new_file:
            writer.writeheader()

        def record(new_rows: list[dict[str, Any]]) -> None:
            for row in new_rows:
                writer.writerow(row)
                rows.append(row)
            fh.flush()
            os.fsync(fh.fileno())
            bar.update(len(new_rows))

        study = Study(record, lambda line: bar.write(line, file=sys.stderr),
                      default_max_failures(total) if max_failures is None else max_failures,
                      out_dir / "engine.log", len(settings.controllers))
        if study_out is not None:
            study_out.append(study)
        if todo:
            engine.run(settings, todo, out_dir, study)
    t = table(rows, settings.controllers)
    meta = {"settings": asdict(settings),
            "table": {c: {a: asdict(s) for a, s in cols.items()} for c, cols in t.items()}}
    meta_path.write_text(json.dumps(meta, indent=2))
    return t, rows


def _saved_settings(meta_path: Path, hint: str = "") -> dict[str, Any]:
    """The settings (as JSON) that ``montecarlo.json`` holds (ConfigError if it holds none)."""
    try:
        raw = json.loads(meta_path.read_text(encoding="utf-8"))["settings"]
        if not isinstance(raw, dict):
            raise TypeError(f"settings are a {type(raw).__name__}")
        return raw
    except (ValueError, KeyError, TypeError) as err:
        raise ConfigError(f"{meta_path}: not a Monte Carlo's settings file ({err!r}){hint}"
                          ) from None


def load_results(out_dir: Path) -> tuple[MonteCarloSettings, list[dict[str, Any]]]:
    """The settings and finished rows of the Monte Carlo in ``out_dir`` (ConfigError if none)."""
    meta_path = out_dir / "montecarlo.json"
    if not meta_path.exists():
        raise ConfigError(f"{out_dir}: no montecarlo.json (not a Monte Carlo's directory)")
    raw = _saved_settings(meta_path)
    try:
        settings = MonteCarloSettings(**{
            **raw, "controllers": tuple(raw["controllers"]),
            "overrides": tuple(tuple(o) for o in raw.get("overrides", ())),
            "external": tuple((label, tuple(argv)) for label, argv in raw.get("external", ()))})
    except (KeyError, TypeError) as err:
        raise ConfigError(f"{meta_path}: not a Monte Carlo's settings file ({err!r})") from None
    return settings, _read_rows(out_dir / "runs.csv", settings)


def scenario_of(scenario: str | Path | None, overrides: dict[str, Any]) -> LoadedScenario:
    """A study's scenario: its file with its overrides, then checked (every engine's runs).

    Checked after the overrides, so one can apply the remedy that the file's refusal names.
    """
    if not overrides:
        return load_scenario(scenario)
    return with_overrides(load_scenario(scenario, check=False), overrides)


def settings_for(scenario: Path | None, runs: int, controllers: tuple[str, ...], seed: int,
                 through_graph: bool, duration_s: float | None = None,
                 overrides: dict[str, Any] | None = None,
                 external: dict[str, list[str]] | None = None) -> MonteCarloSettings:
    """Settings with the scenario file's hash (so a resume notices an edited file).

    ``overrides``: scenario settings (and ``parameter_set``) every run applies, checked with
    the file (``scenario_of``). ``external`` maps a label to the argv of a user's controller
    node (through the graph only); the labels follow ``controllers`` in the table.
    """
    loaded = scenario_of(scenario, overrides or {})
    if runs < 1:
        raise ConfigError(f"--runs must be >= 1, got {runs}")
    for c in controllers:
        if c not in law_names():
            raise ConfigError(f"unknown controller {c!r}; choose from {', '.join(law_names())}")
    external = external or {}
    if external and not through_graph:
        raise ConfigError("--controller-cmd needs --through-graph (a node runs in a graph)")
    for label, argv in external.items():
        if not LABEL.fullmatch(label) or label in law_names():
            raise ConfigError(f"--label {label!r}: give a name of letters, digits, '_' or '-' "
                              f"(up to 40, a letter first) other than {', '.join(law_names())}")
        if not argv:
            raise ConfigError(f"--controller-cmd for {label!r} is empty")
    if len(set(controllers)) != len(controllers):
        raise ConfigError(f"a controller is named twice in {list(controllers)}")
    if not controllers and not external:
        raise ConfigError("no controller to run: give --controllers and/or --controller-cmd")
    return MonteCarloSettings(runs=runs, controllers=(*controllers, *external), seed=seed,
                              through_graph=through_graph,
                              scenario_file=str(loaded.path.resolve()),
                              scenario_sha256=_file_sha256(loaded.path), duration_s=duration_s,
                              overrides=tuple(sorted((overrides or {}).items())),
                              external=tuple((k, tuple(v)) for k, v in external.items()))
