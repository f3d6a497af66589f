"""A newcomer's small stumbles (issue 38, point 6): help texts, a quiet pipe, whole words.

Every option of every subcommand says what it does; ``heli-sil scenario show | head`` ends
quietly; a command line shortened in a message is cut at a word's end.
"""

import argparse
import subprocess

from helpers import BIN

from heli_sil.tools.cli import build_parser
from heli_sil.tools.leases import _short


def _options(parser: argparse.ArgumentParser, path: tuple[str, ...] = ()):
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                yield from _options(sub, (*path, name))
        elif action.option_strings and action.dest != "help":
            yield " ".join(path), action


def test_every_option_of_every_subcommand_has_a_help_text():
    missing = [(cmd, a.option_strings) for cmd, a in _options(build_parser()) if not a.help]
    assert not missing, missing
    run = build_parser().parse_args(["run", "--controller", "pid"])  # still parses
    assert run.seed is None and run.duration is None


def test_a_closed_pipe_ends_the_output_quietly():
    proc = subprocess.Popen([str(BIN / "heli-sil"), "scenario", "show"], text=True,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    assert proc.stdout is not None and proc.stderr is not None
    first = proc.stdout.readline()  # `| head -1`: the reader goes after one line
    proc.stdout.close()
    err = proc.stderr.read()
    assert proc.wait(timeout=120) == 0, err
    assert first.startswith("scenario: ") and err == "", err


def test_a_shortened_command_line_ends_at_a_word():
    long = "ros_ws/.venv/bin/python examples/rig_driver/actuated_rig_driver.py --truth x.yaml"
    short = _short(long)
    assert short.endswith(" ...") and long.startswith(short[:-4])
    assert long[len(short) - 4] == " "  # the cut is at a space
    assert _short("heli-sil run") == "heli-sil run"
