"""``heli-sil domains``: the ROS domains leased on this machine, and an end to stale ones.

A lease is stale when the process that leased the domain is gone while another still holds its
lock: a node that outlived its graph. ``--end-stale`` ends those holders that are this user's
(SIGTERM, then SIGKILL); another user's are reported and left to them.
"""

from __future__ import annotations

import argparse
from typing import Any


def cmd_domains(args: argparse.Namespace) -> int:
    """List the leased domains; with --end-stale, end this user's stale ones."""
    from heli_sil.tools.leases import domains_in_use, end_stale  # defers psutil (CLI start)

    uses = domains_in_use()
    if not uses:
        print("no ROS domain is leased by heli-sil on this machine")
    for use in uses:
        print(use.describe())
    if args.end_stale:
        for use in uses:
            if use.stale and use.ours:
                ended = end_stale(use)
                print(f"ROS domain {use.domain}: "
                      + ("ended its holders; the domain is free" if ended
                         else "its holders did not end"))
    return 0


def add_parsers(sub: Any) -> None:
    """Register ``domains``."""
    dom = sub.add_parser("domains", help="the ROS domains leased on this machine: holders, "
                         "age; --end-stale ends the stale ones of this user")
    dom.add_argument("--end-stale", action="store_true",
                     help="end the processes that hold a stale lease (this user's only)")
    dom.set_defaults(func=cmd_domains)
