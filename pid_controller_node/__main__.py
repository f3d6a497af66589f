"""python -m pid_controller_node."""

import sys

from pid_controller_node.node import main

sys.exit(main())
