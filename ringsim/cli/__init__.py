"""Command-line front end: ``ringsim COMMAND …``.

Each command lives in a submodule with ``register(subparsers)``; it parses, calls the library
and returns a JSON-able dict which is printed as one JSON object (``--json``) or a table.
Every :class:`~ringsim.errors.RingsimError` becomes one line on stderr and exit code 2.
Heavy modules are imported inside the commands so ``ringsim --help`` stays fast.
"""

from __future__ import annotations

import importlib
import os
import sys
import warnings

# The CLI solves small dense problems (n ≤ a few hundred): threaded BLAS only adds contention
# (a 79 × 79 Riccati solve took 1.8 s threaded vs 0.05 s single-threaded on a busy machine).
# Set before numpy is first imported; an explicit user setting wins.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

from ..errors import RingsimError
from ._common import OneLineParser, emit

__all__ = ["main"]

_COMMAND_MODULES = ("design", "studies", "run", "sweep", "plot")


def build_parser():
    """The argparse parser with every command registered."""
    from .. import __version__

    parser = OneLineParser(prog="ringsim", description="AV formations on mixed-traffic "
                           "ring roads: H2 design, formation studies, nonlinear simulation.")
    parser.add_argument("--version", action="version", version=f"ringsim {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=OneLineParser)
    sub.required = True
    for name in _COMMAND_MODULES:
        try:
            module = importlib.import_module(f"{__name__}.{name}")
        except ModuleNotFoundError as exc:
            if exc.name != f"{__name__}.{name}":
                raise
            continue
        module.register(sub)
    return parser


def main(argv=None):
    """Entry point of the ``ringsim`` console script; returns the exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    # Numerical warnings (overflow in an ill-posed design, …) are held back: a failing command
    # prints its one error line only, a succeeding one reports each warning on one line.
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("default")
        try:
            result = args.func(args)
        except RingsimError as exc:
            print(f"ringsim {args.command}: error: {exc}", file=sys.stderr)
            return 2
        except KeyboardInterrupt:
            print(f"ringsim {args.command}: interrupted", file=sys.stderr)
            return 130
    for w in caught:
        print(f"ringsim {args.command}: warning: {w.message}", file=sys.stderr)
    if result is not None:
        try:
            emit(result, args)
            sys.stdout.flush()
        except BrokenPipeError:
            # stdout closed early (`ringsim … | head`): not an error; silence the final flush
            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
