"""The one range syntax of ringsim: ``"A..B"`` or ``"A..B:STEP"``, inclusive of B.

Used by sweep axes (``"perturbation.1.vehicle" = "1..40"``) and by every CLI option that takes
a range (``--sizes 8..40:4``).  The older CLI form ``A:B:STEP`` (``--sizes 8:40:4``) is read
the same way.  Values are integers when A, B and STEP are; otherwise ``A + i·STEP`` computed in
decimal, so ``"0..0.3:0.1"`` gives exactly 0.0, 0.1, 0.2, 0.3.
"""

from __future__ import annotations

import decimal
import re

from ..errors import ParameterError

__all__ = ["parse_range", "is_range", "MAX_VALUES"]

#: Most values one range may expand to (a guard against a typo).
MAX_VALUES = 1_000_000

_NUM = r"[-+]?(?:\d+(?:\.\d*)?|\.\d+)(?:[eE][-+]?\d+)?"
_DOTS = re.compile(rf"^\s*({_NUM})\s*\.\.\s*({_NUM})\s*(?::\s*({_NUM})\s*)?$")
_COLONS = re.compile(rf"^\s*({_NUM})\s*:\s*({_NUM})\s*:\s*({_NUM})\s*$")


def is_range(text):
    """Whether ``text`` is written in the range syntax."""
    return isinstance(text, str) and bool(_DOTS.match(text) or _COLONS.match(text))


def parse_range(text, name="range", error=ParameterError, limit=MAX_VALUES):
    """Values of a range string (see the module docstring).

    Parameters
    ----------
    text : str
    name : str
        What the range is for, in messages (``"axes.hdv.seed"``, ``"--sizes"``).
    error : type
        Exception raised for a malformed or empty range.
    limit : int
        Most values accepted.

    Returns
    -------
    tuple of int or tuple of float
    """
    m = _DOTS.match(text) if isinstance(text, str) else None
    m = m or (_COLONS.match(text) if isinstance(text, str) else None)
    if not m:
        raise error(f"{name}: {str(text)[:40]!r} is not a range; write \"A..B\" or "
                    f"\"A..B:STEP\" (e.g. \"1..40\", \"0.1..1.5:0.2\")")
    start, stop, step = m.group(1), m.group(2), m.group(3) or "1"
    integral = all(re.fullmatch(r"[-+]?\d+", s) for s in (start, stop, step))
    a, b, h = (decimal.Decimal(s) for s in (start, stop, step))
    if not all(x.is_finite() and abs(x.adjusted()) < 300 for x in (a, b, h) if x != 0):
        raise error(f"{name}: the numbers of {text!r} are out of range")
    if h <= 0:
        raise error(f"{name}: the step of {text!r} must be > 0")
    if b < a:
        raise error(f"{name}: the range {text!r} is empty (stop < start)")
    count = int((b - a) / h) + 1
    if count > limit:
        raise error(f"{name}: the range {text!r} has {count:.3g} values (at most {limit})")
    values = [a + i * h for i in range(count)]
    return tuple(int(v) for v in values) if integral else tuple(float(v) for v in values)
