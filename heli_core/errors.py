"""The project's one error base class.

Every error that a user's input can cause (a bad scenario or parameter, a bag that is not
one, a graph that cannot start, a run that fails) derives from ``HeliSilError``; the
command-line tool ends such an error with one line and exit code 2, never a traceback.
Anything else that escapes is a bug in heli-sil and is shown in full.
"""

from __future__ import annotations


class HeliSilError(Exception):
    """An error heli-sil reports to its user in one line."""
