"""``python -m heli_sil.tools.cli``: the same as the ``heli-sil`` console script."""

from heli_sil.tools.cli import console

console()
