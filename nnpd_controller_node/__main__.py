"""python -m nnpd_controller_node."""

import sys

from nnpd_controller_node.node import main

sys.exit(main())
