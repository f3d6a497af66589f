"""python -m reference_node."""

import sys

from reference_node.node import main

sys.exit(main())
