"""Benchmark subcommands: ``bench lockstep``, ``realtime``, ``soak``, ``montecarlo``, ``study``."""

from __future__ import annotations

import argparse
import os
from typing import Any

from heli_core.config import ConfigError
from heli_sil.tools.cli.common import (
    positive_float,
)


def cmd_bench_lockstep(args: argparse.Namespace) -> int:
    """Lockstep graph speed against the plain ping-pong rate."""
    from heli_sil.tools.bench import bench_lockstep  # defers Numba, SciPy and mcap
    print(bench_lockstep(args.duration, args.round_trips))
    return 0


def cmd_bench_realtime(args: argparse.Namespace) -> int:
    """The real-time graph's CPU in steady state, in cores."""
    if args.load:
        from heli_sil.tools.inspection_load import bench_realtime_loaded  # defers Numba, mcap
        text, lost = bench_realtime_loaded(args.duration, args.busy_loops)
        print(text)
        return 1 if lost else 0
    from heli_sil.tools.bench import bench_realtime  # defers Numba, SciPy and mcap
    print(bench_realtime(args.duration))
    return 0


def cmd_bench_soak(args: argparse.Namespace) -> int:
    """A long real-time run: missing and late samples, jitter, each node's RSS."""
    from heli_sil.tools.bench import bench_soak  # defers Numba, SciPy and mcap
    print(bench_soak(args.minutes))
    return 0


def cmd_bench_montecarlo(args: argparse.Namespace) -> int:
    """Monte Carlo speed against the plain solve_ivp way, and through-graph throughput."""
    from heli_sil.tools.bench import bench_montecarlo  # defers Numba, SciPy and mcap
    print(bench_montecarlo(args.runs, args.baseline_runs, args.graph_runs,
                           args.jobs or (os.cpu_count() or 1)))
    return 0


def cmd_bench_study(args: argparse.Namespace) -> int:
    """A soak of a through-graph study: throughput, RSS, descriptors, threads, retries."""
    from heli_sil.tools.bench_study import bench_study  # defers Numba, SciPy and mcap
    if args.runs < 1:
        raise ConfigError(f"--runs must be >= 1, got {args.runs}")
    print(bench_study(args.runs, args.duration))
    return 0


def add_parsers(sub: Any) -> None:
    """Register bench lockstep, bench realtime and bench montecarlo."""
    bench = sub.add_parser("bench", help="benchmarks (measured as ratios in one run)")
    bench_sub = bench.add_subparsers(dest="bench_command", required=True, metavar="WHAT")
    lock = bench_sub.add_parser("lockstep", help="graph speed vs the plain DDS ping-pong rate")
    lock.add_argument("--duration", type=positive_float, default=20.0, metavar="S",
                      help="simulated seconds of the graph run (default 20)")
    lock.add_argument("--round-trips", type=int, default=5000,
                      help="ping-pong round trips (default 5000)")
    lock.set_defaults(func=cmd_bench_lockstep)
    rt = bench_sub.add_parser("realtime", help="the real-time graph's CPU in steady state "
                              "(cores, per node)")
    rt.add_argument("--duration", type=positive_float, default=20.0, metavar="S",
                    help="seconds of the real-time run (default 20)")
    rt.add_argument("--load", action="store_true",
                    help="beside the run, from 10 s into it: topic echo, topic hz and "
                         "diagnostics on its domain and --busy-loops busy loops; counts the "
                         "command timeouts (exit 1 if any sample got 0 V)")
    rt.add_argument("--busy-loops", type=int, default=1, metavar="N",
                    help="--load: processes that each want a whole core (default 1)")
    rt.set_defaults(func=cmd_bench_realtime)
    soak = bench_sub.add_parser("soak", help="a long real-time run: missing and late samples, "
                                "jitter, memory (RSS) of every node")
    soak.add_argument("--minutes", type=positive_float, default=30.0, metavar="M",
                      help="minutes of the real-time run (default 30)")
    soak.set_defaults(func=cmd_bench_soak)
    mcb = bench_sub.add_parser("montecarlo", help="in-process Monte Carlo vs a solve_ivp loop, "
                               "and through-graph runs per minute")
    mcb.add_argument("--runs", type=int, default=500, help="runs per controller (default 500)")
    mcb.add_argument("--baseline-runs", type=int, default=2,
                     help="solve_ivp runs per controller to time (default 2)")
    mcb.add_argument("--graph-runs", type=int, default=4,
                     help="graph runs per controller to time (default 4)")
    mcb.add_argument("--jobs", type=int, default=None, metavar="J")
    mcb.set_defaults(func=cmd_bench_montecarlo)
    study = bench_sub.add_parser("study", help="a soak of a through-graph study in a graph "
                                 "that stays up: throughput over time, RSS, fds, threads, "
                                 "retries")
    study.add_argument("--runs", type=int, default=500, help="runs (default 500)")
    study.add_argument("--duration", type=positive_float, default=None, metavar="S",
                       help="simulated seconds per run (default: the scenario's)")
    study.set_defaults(func=cmd_bench_study)

