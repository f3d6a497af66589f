"""``heli-sil``: the project's command-line tool.

Runners print ``mae_theta_deg=<x> mae_psi_deg=<y>`` as their last line (the project's
contract with scripts and checks). One module per subcommand group; this one assembles them.
A subcommand imports the model (Numba, SciPy), bags (mcap) and figures (matplotlib) where it
runs, each such import saying what it defers, so the ROS commands start without them.

May import: every layer below (the tools package's rule).
"""

from __future__ import annotations

import argparse
import signal
import sys
from collections.abc import Callable, Sequence

from heli_core.errors import HeliSilError
from heli_sil.process import console_script
from heli_sil.ros.introspect import add_parsers
from heli_sil.tools.cli import (
    bench,
    domains,
    evaluate,
    graph,
    identify,
    scenario,
    studies,
    validate,
)
from heli_sil.tools.cli.common import domain_id, mae_line
from heli_sil.tools.cli.scenario import params_yaml

__all__ = ["build_parser", "console", "main", "mae_line", "params_yaml"]


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with all subcommands."""
    parser = argparse.ArgumentParser(prog="heli-sil", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for group in (scenario, graph, evaluate, studies, bench, domains, identify, validate):
        group.add_parsers(sub)
    add_parsers(sub, domain_id)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``heli-sil``."""
    args = build_parser().parse_args(argv)
    func: Callable[[argparse.Namespace], int] = args.func
    terminated = {"flag": False}

    def on_sigterm(signum: int, frame: object) -> None:
        # a supervisor's stop (systemd, docker stop, kill): as Ctrl-C, so that a Monte Carlo
        # stops its graphs and keeps its rows (``run`` handles it itself, in order)
        terminated["flag"] = True
        raise KeyboardInterrupt

    signal.signal(signal.SIGTERM, on_sigterm)
    try:
        return func(args)
    except HeliSilError as err:  # a user error (heli_core.errors): one line, never a traceback
        print(f"heli-sil: error: {err}", file=sys.stderr)
        return 2
    except OSError as err:  # a path the user gave that cannot be read or written
        where = f": {err.filename}" if err.filename else ""
        print(f"heli-sil: error: {err.strerror or err}{where}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"heli-sil: interrupted{' (SIGTERM)' if terminated['flag'] else ''}",
              file=sys.stderr)
        return 143 if terminated["flag"] else 130


console = console_script(main)  # the console script heli-sil (heli_sil.process)
