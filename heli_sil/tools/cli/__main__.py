"""``python -m heli_sil.tools.cli``: the same as the ``heli-sil`` console script."""

import sys

from heli_sil.tools.cli import main

sys.exit(main())
