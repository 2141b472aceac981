"""Declarative, strict validation of configuration dataclass fields (used by scenario.py).

A field declared with :func:`_num`, :func:`_int`, :func:`_flag` or :func:`_word` carries its
kind, unit and constraint as metadata; :class:`_Section` checks and converts every such field in
``__post_init__`` and names the dotted key in every error.
"""

from __future__ import annotations

import math
from dataclasses import field, fields

from .errors import ScenarioError

# A time is a whole number of steps when time/dt is this close to an integer (relative):
# 0.2 / 0.01 is 20.000000000000004 in floating point.
_STEP_RTOL = 1e-6


def _type_name(value):
    return {bool: "boolean", int: "integer", float: "number", str: "string", list: "array",
            tuple: "array", dict: "table"}.get(type(value), type(value).__name__)


_SIGN = {"positive": (lambda x: x > 0, "> 0"), "nonneg": (lambda x: x >= 0, ">= 0"),
         "negative": (lambda x: x < 0, "< 0"), None: (lambda x: True, "")}


def _number(key, value, unit, check=None):
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ScenarioError(f"{key} must be a number [{unit}], got {_type_name(value)} "
                            f"{value!r}")
    value = float(value)
    if not math.isfinite(value):
        raise ScenarioError(f"{key} must be finite, got {value!r}")
    ok, text = _SIGN[check]
    if not ok(value):
        raise ScenarioError(f"{key} must be {text} [{unit}], got {value:g}")
    return value


def _integer(key, value, minimum=None):
    if isinstance(value, bool) or not isinstance(value, int):
        raise ScenarioError(f"{key} must be an integer, got {_type_name(value)} {value!r}")
    if minimum is not None and value < minimum:
        raise ScenarioError(f"{key} must be >= {minimum}, got {value}")
    return int(value)


def _steps(key, value, dt):
    """``value / dt`` as an int, or a ScenarioError if it is not a whole number of steps."""
    ratio = value / dt
    steps = round(ratio)
    if abs(ratio - steps) > _STEP_RTOL * max(1.0, abs(ratio)):
        raise ScenarioError(f"{key} = {value:g} s is not a whole number of integrator steps "
                            f"(integrator.dt = {dt:g} s)")
    return int(steps)


def _num(default, unit, check=None):
    return field(default=default, metadata={"kind": "number", "unit": unit, "check": check})


def _int(default, minimum=None):
    return field(default=default, metadata={"kind": "integer", "minimum": minimum})


def _flag(default):
    return field(default=default, metadata={"kind": "boolean"})


def _word(default, choices):
    return field(default=default, metadata={"kind": "choice", "choices": choices})


def _convert(key, value, md):
    kind = md["kind"]
    if kind == "number":
        return _number(key, value, md["unit"], md["check"])
    if kind == "integer":
        return _integer(key, value, md["minimum"])
    if kind == "boolean":
        if not isinstance(value, bool):
            raise ScenarioError(f"{key} must be true or false, got {_type_name(value)} "
                                f"{value!r}")
        return value
    if not isinstance(value, str) or value not in md["choices"]:
        raise ScenarioError(f"{key} must be one of "
                            f"{', '.join(repr(c) for c in md['choices'])}, got {value!r}")
    return value


class _Section:
    """Validation shared by the section dataclasses: every field with check metadata is
    type-checked and converted (None means "not given" and is kept), then ``_check`` runs."""

    _name = ""

    def __post_init__(self):
        for f in fields(self):
            value = getattr(self, f.name)
            if f.metadata and value is not None:
                object.__setattr__(self, f.name,
                                   _convert(f"{self._key}.{f.name}", value, f.metadata))
        self._check()

    @property
    def _key(self):
        return self._name

    def _check(self):
        pass
