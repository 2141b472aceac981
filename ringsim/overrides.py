"""TOML documents of the user: reading them, ``"dotted.key=value"`` overrides, writing values.

Shared by scenario files (``--set``) and sweep files (axes and variants).  The value is read as
a TOML value (a bare word that is not valid TOML is taken as a string); an empty value removes
the key.  ``perturbation.N.key`` addresses the N-th perturbation (1-based; N = count + 1 appends
one).  Keys that replace each other (:data:`EXCLUSIVE_KEYS`) drop their counterpart.
"""

from __future__ import annotations

import copy
import json
import math
import re
import tomllib

from .errors import ScenarioError

__all__ = ["apply_overrides", "parse_value", "toml_value", "read_text", "EXCLUSIVE_KEYS"]

#: Setting the key on the left removes the keys on the right from the same table.
EXCLUSIVE_KEYS = {("av", "ids"): ("formation", "count", "start"),
                  ("av", "formation"): ("ids",), ("av", "count"): ("ids",),
                  ("av", "start"): ("ids",),
                  ("ring", "length"): ("v_eq",), ("ring", "v_eq"): ("length",)}


def read_text(path, kind, error=ScenarioError):
    """Text of a user's file; a missing or unreadable file is ``error`` naming ``kind``."""
    try:
        return path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise error(f"{kind} {path} does not exist") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise error(f"cannot read {kind} {path}: {exc}") from None


def _bare_key(key):
    return bool(re.fullmatch(r"[A-Za-z0-9_-]+", key))


def toml_value(value):
    """TOML text of a value (inline tables included) that reads back to an equal value.

    Raises :class:`ScenarioError` for values TOML cannot hold (NaN, infinities, None, …).
    """
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if not math.isfinite(value):
            raise ScenarioError(f"values must be finite, got {value!r}")
        return repr(value)  # shortest text that reads back to the same float
    if isinstance(value, str):
        # A JSON string is a TOML basic string, except that TOML wants DEL escaped too.
        return json.dumps(value, ensure_ascii=False).replace("\x7f", "\\u007f")
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(toml_value(v) for v in value) + "]"
    if isinstance(value, dict):
        items = (f"{k if _bare_key(k) else toml_value(k)} = {toml_value(v)}"
                 for k, v in value.items())
        return "{" + ", ".join(items) + "}"
    raise ScenarioError(f"cannot write {value!r} ({type(value).__name__}) as a TOML value")


def parse_value(text):
    """A TOML value from override text; a bare word that is not TOML is a string."""
    text = text.strip()
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text  # a bare word such as idm or acc: a string


def apply_overrides(d, overrides):
    """Copy of the scenario document ``d`` with ``"dotted.key=value"`` overrides applied.

    Raises :class:`ScenarioError` for a malformed override; unknown keys are reported by the
    validation of the result (:func:`scenario_from_dict`).
    """
    d = copy.deepcopy(d)
    if isinstance(overrides, str):
        overrides = [overrides]
    for item in overrides:
        if not isinstance(item, str) or "=" not in item:
            raise ScenarioError(f"override {item!r} must look like key=value, e.g. "
                                f"av.delay=0.1")
        key, text = item.split("=", 1)
        parts = key.strip().split(".")
        if not all(parts):
            raise ScenarioError(f"override {item!r}: malformed key {key.strip()!r}")
        if parts[0] == "perturbation" and len(parts) > 1:
            if len(parts) != 3:
                raise ScenarioError(f"override {item!r}: give perturbation.N.key (N from 1) "
                                    f"or perturbation = [...]")
            table = _perturbation_slot(d, parts[1], item)
        else:
            table = d
            for j, part in enumerate(parts[:-1]):
                node = table.setdefault(part, {})
                if not isinstance(node, dict):
                    raise ScenarioError(f"override {item!r}: {'.'.join(parts[:j + 1])} is "
                                        f"not a table")
                table = node
        last = parts[-1]
        if text.strip() == "":
            table.pop(last, None)
        else:
            table[last] = parse_value(text)
            for other in EXCLUSIVE_KEYS.get(tuple(parts), ()):
                table.pop(other, None)
    return d


def _perturbation_slot(d, number, item):
    perts = d.setdefault("perturbation", [])
    if not isinstance(perts, list):
        raise ScenarioError(f"override {item!r}: perturbation is not an array of tables")
    try:
        index = int(number)
    except ValueError:
        raise ScenarioError(f"override {item!r}: perturbations are addressed as "
                            f"perturbation.N.key with N = 1, 2, ...") from None
    if not 1 <= index <= len(perts) + 1:
        raise ScenarioError(f"override {item!r}: perturbation.{index} does not exist (the "
                            f"scenario has {len(perts)}; N = {len(perts) + 1} appends one)")
    if index == len(perts) + 1:
        perts.append({})
    return perts[index - 1]
