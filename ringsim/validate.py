"""Checks of user-supplied values: the one home of argument validation.

Every public function validates its arguments with these helpers, and the declarative scenario
fields (:mod:`ringsim.config.fields`) build on them, so a bad number reads the same everywhere:
the name of the argument or dotted key, what was expected (with units) and what was given, in
one short line.  ``error`` selects the exception class (a :class:`~ringsim.errors.RingsimError`
subclass): :class:`~ringsim.errors.ParameterError` for function arguments,
:class:`~ringsim.errors.ScenarioError` for scenario keys, and so on.
"""

from __future__ import annotations

import math
import numbers

import numpy as np

from .errors import ParameterError

__all__ = ["type_name", "short", "number", "integer", "flag", "choice", "real_array",
           "positive_int", "SIGNS", "PHYSICAL_RANGE"]

#: Magnitudes a physical quantity of a scenario may take (0 aside): beyond them a float
#: computation loses its meaning (1e300 overflows when squared, 5e-324 is a denormal), so such
#: a value is refused rather than simulated.
PHYSICAL_RANGE = (1e-12, 1e12)

#: Accepted ``sign`` constraints of :func:`number`: predicate and its text.
SIGNS = {"positive": (lambda x: x > 0, "> 0"), "nonneg": (lambda x: x >= 0, ">= 0"),
         "negative": (lambda x: x < 0, "< 0"), None: (lambda x: True, "")}

_MAX_SHOWN = 60  # characters of a value shown in a message


def type_name(value):
    """TOML-style name of a value's type (``"number"``, ``"array"``, ``"table"``, …)."""
    if isinstance(value, (bool, np.bool_)):
        return "boolean"
    if isinstance(value, numbers.Integral):
        return "integer"
    if isinstance(value, numbers.Real):
        return "number"
    if isinstance(value, numbers.Complex):
        return "complex number"
    return {str: "string", list: "array", tuple: "array", dict: "table"}.get(
        type(value), type(value).__name__)


def short(value):
    """A value as short text for a message: numbers with 6 significant digits, long reprs cut."""
    if isinstance(value, (bool, np.bool_)):
        return "true" if value else "false"
    if isinstance(value, numbers.Integral):
        text = str(int(value))
        return text if len(text) <= 20 else f"{float(value):.6g}"
    if isinstance(value, numbers.Real):
        return f"{float(value):.6g}"
    text = repr(value)
    return text if len(text) <= _MAX_SHOWN else text[:_MAX_SHOWN - 3] + "..."


def _unit(unit):
    return f" [{unit}]" if unit else ""


def number(name, value, unit=None, sign=None, error=ParameterError, magnitude=None):
    """``value`` as a finite float satisfying ``sign``; else ``error`` naming ``name``.

    Booleans, strings, complex numbers and arrays are refused (no silent casts).  With
    ``magnitude = (lo, hi)`` a non-zero value must also have ``lo <= |x| <= hi``.
    """
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Real):
        raise error(f"{name} must be a number{_unit(unit)}, got {type_name(value)} "
                    f"{short(value)}")
    try:
        x = float(value)
    except OverflowError:  # an integer beyond the float range
        raise error(f"{name} = {short(value)} is out of range for a number{_unit(unit)}") \
            from None
    if not math.isfinite(x):
        raise error(f"{name} must be finite{_unit(unit)}, got {short(x)}")
    ok, text = SIGNS[sign]
    if not ok(x):
        raise error(f"{name} must be {text}{_unit(unit)}, got {short(x)}")
    if magnitude is not None and x != 0 and not magnitude[0] <= abs(x) <= magnitude[1]:
        raise error(f"{name} = {short(x)}{_unit(unit)} is out of the range ringsim computes "
                    f"with: 0 or {magnitude[0]:g} <= |x| <= {magnitude[1]:g}")
    return x


def integer(name, value, minimum=None, maximum=None, error=ParameterError):
    """``value`` as an int in ``[minimum, maximum]``; else ``error`` naming ``name``."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Integral):
        raise error(f"{name} must be an integer, got {type_name(value)} {short(value)}")
    v = int(value)
    if (minimum is not None and v < minimum) or (maximum is not None and v > maximum):
        if minimum is not None and maximum is not None:
            want = f"in [{minimum}, {maximum}]"
        else:
            want = f">= {minimum}" if minimum is not None else f"<= {maximum}"
        raise error(f"{name} must be {want}, got {short(v)}")
    return v


def positive_int(name, value, error=ParameterError):
    """An integer >= 1 (worker counts, chunk sizes, …)."""
    return integer(name, value, minimum=1, error=error)


def flag(name, value, error=ParameterError):
    """``value`` as a bool (only ``True``/``False`` are accepted)."""
    if not isinstance(value, (bool, np.bool_)):
        raise error(f"{name} must be true or false, got {type_name(value)} {short(value)}")
    return bool(value)


def choice(name, value, choices, error=ParameterError):
    """``value`` if it is one of ``choices`` (strings); else ``error`` listing them."""
    if not isinstance(value, str) or value not in choices:
        raise error(f"{name} must be one of {', '.join(repr(c) for c in choices)}, got "
                    f"{short(value)}")
    return value


def real_array(name, value, ndim=None, shape=None, finite=True, error=ParameterError):
    """``value`` as a float64 array (no complex, strings or objects).

    Parameters
    ----------
    ndim : int, optional
        Required number of dimensions.
    shape : tuple, optional
        Required shape (``None`` entries match any length).
    finite : bool
        Refuse NaN and infinities.
    """
    arr = np.asarray(value)
    if arr.dtype.kind == "c":
        raise error(f"{name} must be real, got a complex array")
    if arr.dtype.kind not in "fiub":
        raise error(f"{name} must be an array of numbers, got {type_name(value)} of "
                    f"{arr.dtype}")
    arr = arr.astype(float, copy=False)
    if ndim is not None and arr.ndim != ndim:
        raise error(f"{name} must be {ndim}-dimensional, got shape {arr.shape}")
    if shape is not None and (arr.ndim != len(shape) or any(
            s is not None and s != a for s, a in zip(shape, arr.shape))):
        want = "(" + ", ".join("any" if s is None else str(s) for s in shape) + ")"
        raise error(f"{name} must have shape {want}, got {arr.shape}")
    if finite and not np.all(np.isfinite(arr)):
        bad = np.argwhere(~np.isfinite(arr))[0]
        where = f"[{', '.join(str(int(i)) for i in bad)}]" if arr.ndim else ""
        raise error(f"{name} must be finite; {name}{where} is {arr[tuple(bad)]}")
    return arr
