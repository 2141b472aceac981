"""Lazy re-exports: a package's public names are imported from their modules on first use.

Importing a package then costs only what its caller uses: a sweep worker's forkserver imports
``ringsim.sweep.tasks`` and the simulator without the driver, the summary or the grid and
submodularity studies (median 20 ms of CPU, about 3 % of the server's start, which every
sweep waits for), and the CLI starts without scipy, numba or h5py.
"""

import importlib
import sys

__all__ = ["lazy_exports"]


def lazy_exports(package, exports, extra=None):
    """The ``__getattr__``, ``__dir__`` and ``__all__`` of a package re-exporting names lazily.

    Parameters
    ----------
    package : str
        The package's ``__name__`` (called from its ``__init__``).
    exports : dict of str to list of str
        Module, dotted and relative to the package (``"design.h2"``), → the names it exports.
    extra : dict of str to callable, optional
        Further names, each computed by its function on first use (``ringsim.__version__``).

    Returns
    -------
    tuple
        ``(__getattr__, __dir__, __all__)``; a name, once looked up, is stored in the package
        so the next lookup is an ordinary attribute.

    Examples
    --------
    In a package's ``__init__.py``::

        __getattr__, __dir__, __all__ = lazy_exports(__name__, {"h2": ["cooperative_gain"]})
    """
    where = {name: module for module, names in exports.items() for name in names}
    extra = dict(extra or {})
    namespace = sys.modules[package].__dict__
    names = [*extra, *where]

    def __getattr__(name):
        if name in extra:
            value = extra[name]()
        elif name in where:
            value = getattr(importlib.import_module(f".{where[name]}", package), name)
        else:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        namespace[name] = value
        return value

    def __dir__():
        return sorted(set(namespace) | set(names))

    return __getattr__, __dir__, names
