"""How heli-sil's processes end: the interpreter's last garbage collection skipped.

At exit, CPython runs one more full garbage collection over every object it holds
(Py_FinalizeEx), then clears the modules. With NumPy, SciPy, Numba and rclpy loaded that
collection is a large part of a short process's CPU: py-spy ``--native`` of a 1 s graph run
found 44 % of all its samples in ``gc_collect_main`` with no Python frame above it. A graph
start stops five such processes, and the test suite starts graphs by the hundred.

So every console script ends through ``console_script``: once ``main`` has returned,
``gc.freeze()`` moves every object to the permanent generation, which that collection skips.
Everything else about the exit stays as it was: threads joined, atexit handlers, buffers
flushed, and the modules cleared, which is what destroys a process's DDS participant so that
it leaves the domain at once. (Ending with ``os._exit`` instead was measured and rejected: a
participant then outlived its process by the peers' lease time, 20 s, unless every executor
was torn down in one particular order.) Measured on a 1 s graph run, three each, in turn:
13.6 s of CPU with the collection, 11.5 s without it.
"""

from __future__ import annotations

import gc
import sys
from collections.abc import Callable
from typing import NoReturn


def console_script(main: Callable[[], int | None]) -> Callable[[], NoReturn]:
    """``main`` as a console-script entry point that ends without the final collection.

    Code that calls ``main`` itself (tests) is not affected.
    """
    def entry() -> NoReturn:
        try:
            code = main()
        finally:
            gc.freeze()  # also after an exception: its traceback is printed all the same
        sys.exit(code)

    entry.__doc__ = main.__doc__
    return entry
