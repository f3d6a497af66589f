"""python -m heli_plant_node."""

import sys

from heli_plant_node.node import main

sys.exit(main())
