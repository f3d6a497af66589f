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
from heli_sil.process import console_script, yield_to_the_graph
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
    _fill_help(parser)
    return parser


def main(argv: Sequence[str] | None = None, own_process: bool = False) -> int:
    """Entry point of ``heli-sil``.

    ``own_process``: the command's own process (the console script), where an inspection
    command may fork to yield to the graph it inspects.
    """
    args = build_parser().parse_args(argv)
    if own_process and getattr(args, "behind_the_graph", False):
        yield_to_the_graph()  # heli_sil.process: why, and HELI_SIL_INSPECTION_NICE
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
    except BrokenPipeError:  # `heli-sil scenario show | head`: the reader has all it wanted
        _quiet_stdout()
        return 0
    except OSError as err:  # a path the user gave that cannot be read or written
        where = f": {err.filename}" if err.filename else ""
        print(f"heli-sil: error: {err.strerror or err}{where}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"heli-sil: interrupted{' (SIGTERM)' if terminated['flag'] else ''}",
              file=sys.stderr)
        return 143 if terminated["flag"] else 130


# The help of options many subcommands share, in one place (issue 38: --duration and --seed
# had none); an option's own help, where it has one, says more and is kept.
COMMON_HELP = {  # option: (what it is, what it is when not given and it has no default)
    "--duration": ("simulated seconds of each run", "the scenario's"),
    "--seed": ("seed of every random draw", "the scenario's"),
    "--jobs": ("processes side by side", "the machine's cores"),
    "--no-progress": ("no progress bar", None),
    "--controller": ("which of our controllers", None),
    "--domain-id": ("the ROS domain", "a free one, leased for the run"),
    "--swap-to": ("the controller to swap to at --swap-at (both are started)", None),
    "--to": ("the controller to make active", None),
    "--out": ("where to write", "standard output"),
    "--no-sensitivity": ("leave out the sensitivity study", None),
    "--sensitivity-runs": ("runs per point of the sensitivity study", None),
    "--show-types": ("each topic's message type too", None),
    "--window": ("samples the rate is taken over", None),
}


def _fill_help(parser: argparse.ArgumentParser) -> None:
    """Every option says what it does: COMMON_HELP where it has no help of its own."""
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for sub in action.choices.values():
                _fill_help(sub)
        elif action.option_strings and not action.help:
            known = next((COMMON_HELP[o] for o in action.option_strings if o in COMMON_HELP),
                         None)
            if known is None:
                continue
            what, unset = known
            if action.nargs == 0:  # a flag
                action.help = what
            elif action.default is not None:
                action.help = f"{what} (default: %(default)s)"
            else:
                action.help = what + (f" (default: {unset})" if unset else "")


def _quiet_stdout() -> None:
    """After EPIPE: stdout to /dev/null, so the flush at exit does not raise it again."""
    import os
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, sys.stdout.fileno())
    os.close(devnull)


console = console_script(  # the console script heli-sil (heli_sil.process)
    lambda: main(own_process=True))
