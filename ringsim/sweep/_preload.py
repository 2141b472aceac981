"""Imported by a process pool's forkserver before it forks the workers: loads the simulator and
its compiled kernel once, so every worker starts with them in memory instead of loading them
itself.

The server cannot fork a worker before this import ends, so its time is the sweep's start-up.
numba's first call builds numba's typing registry, and on the way it imports ``scipy.linalg``
(to offer ``np.dot`` through BLAS; it brings ``numpy.f2py`` with it) and ``cffi`` (to type cffi
functions): about 0.25 s of the server's ~0.9 s, for features the kernel does not use.  They are
hidden during that one call (``sys.modules[name] = None`` makes ``import name`` raise
ImportError, which numba catches) and restored after it, so a worker still imports them
normally if it needs them.
"""

import contextlib
import sys

from .tasks import warm_up

__all__ = ["UNUSED_BY_KERNEL"]

#: Modules numba's first call imports for features the kernel does not use.
UNUSED_BY_KERNEL = ("scipy.linalg", "cffi")


@contextlib.contextmanager
def _hidden(names):
    hide = [name for name in names if name not in sys.modules]
    for name in hide:
        sys.modules[name] = None
    try:
        yield
    finally:
        for name in hide:
            if name in sys.modules and sys.modules[name] is None:
                del sys.modules[name]


try:
    with _hidden(UNUSED_BY_KERNEL):
        warm_up()
except ImportError:  # a numba that needs them after all: the ordinary, slower start
    warm_up()
