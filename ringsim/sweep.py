"""Sweep files: a base scenario and axes over scenario keys, expanded to a cartesian product.

A sweep file is TOML (``scenarios/paper_sweep.toml`` is the spec §9 study, with a comment on
every key)::

    description = "uniform vs platoon, every braking position"   # optional free text
    base = "paper_uniform.toml"     # the base scenario, relative to this file ...
    # [base]                        # ... or an inline scenario document (same keys)

    [axes]                              # the cartesian product, first axis outermost
    formation = ["uniform", "platoon"]  # a named axis: names of [variants.formation.*]
    "perturbation.1.vehicle" = "1..40"  # a scenario key: an inclusive range ...
    "hdv.seed" = [0, 1, 2]              # ... or an array of distinct values

    [variants.formation.uniform]        # the overrides of formation = "uniform"
    "av.formation" = "uniform"
    "av.start" = 3

    [variants.formation.platoon]
    "av.formation" = "platoon"
    "av.start" = 17

Rules:

- An **axis key** is a scenario key in the dotted override syntax of :mod:`ringsim.scenario`
  (``av.delay``, ``hdv.seed``, ``av.ids``, ``perturbation.1.vehicle`` for the first
  perturbation), or the name of a table of ``[variants]``; then its values are variant names
  and each variant is a table of overrides (quoted dotted keys or nested tables, values as in a
  scenario file, e.g. ``"av.ids" = [1, 5, 9]``).
- **Values**: an array of distinct TOML values, or a range string ``"A..B"`` (inclusive) or
  ``"A..B:STEP"``; integers when A, B and STEP are, else exact decimal steps
  (``"0..0.4:0.1"`` is 0.0, 0.1, 0.2, 0.3, 0.4).
- **Points**: the product in row-major order (the last axis varies fastest), numbered by their
  *index* 0..N-1.  The **run id** of a point is the first 16 hex digits of the SHA-256 of its
  canonical JSON ``{axis: value}`` (sorted keys): the same on every machine and resume, and
  independent of the order of the axes in the file.
- A point is the base scenario with the overrides of every axis applied in axis order (a
  relative ``av.gains_file`` is taken relative to the sweep file); no two axes may set the same
  key.  Every point is validated as a scenario when the sweep is loaded, before anything runs.
- The **definition hash** (:attr:`Sweep.hash`) covers the resolved base scenario and the axes
  with their variants, not comments or layout: a resume refuses a changed definition.

Every mistake is a :class:`~ringsim.errors.SweepError` that names the key and lists the valid
ones.  Running a sweep: :func:`ringsim.sweeprun.run_sweep`; reading the result:
:func:`ringsim.sweepfile.sweep_table`.
"""

from __future__ import annotations

import decimal
import hashlib
import itertools
import json
import math
import re
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

from .errors import ScenarioError, SweepError
from .overrides import EXCLUSIVE_KEYS, read_text, toml_value
from .scenario import Scenario, apply_overrides, load_scenario, scenario_from_dict, \
    scenario_to_toml

__all__ = ["Sweep", "Axis", "SweepPoint", "load_sweep", "sweep_from_text", "parse_range"]

MAX_POINTS = 1_000_000
"""Largest number of points a sweep may expand to (a guard against a typo in a range)."""

RUN_ID_LENGTH = 16
"""Hex digits of a run id (64 bits: the odds of any collision among 10⁶ points are ~3e-8;
uniqueness is checked at expansion anyway)."""

_TOP_KEYS = ("description", "base", "axes", "variants")
_SCENARIO_SECTIONS = ("description", "ring", "hdv", "av", "limits", "perturbation",
                      "integrator", "metrics")
_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")
_NUM = r"[-+]?(?:\d+(?:\.\d*)?|\.\d+)(?:[eE][-+]?\d+)?"
_RANGE = re.compile(rf"^\s*({_NUM})\s*\.\.\s*({_NUM})\s*(?::\s*({_NUM})\s*)?$")


# -- values ----------------------------------------------------------------------------------

def canonical_json(value):
    """Compact JSON with sorted keys: the text run ids and the definition hash are made of.

    Raises :class:`SweepError` for values JSON cannot hold exactly (NaN, infinities, dates).
    """
    try:
        return json.dumps(value, sort_keys=True, separators=(",", ":"), ensure_ascii=False,
                          allow_nan=False)
    except (TypeError, ValueError) as exc:
        raise SweepError(f"cannot use {value!r} as a sweep value ({exc}); use finite numbers, "
                         f"strings, booleans, arrays or tables") from None


def parse_range(text, key="axis"):
    """Values of a range string ``"A..B"`` or ``"A..B:STEP"`` (inclusive of B).

    Integers when A, B and STEP are integers; otherwise the values ``A + i·STEP`` computed in
    decimal, so ``"0..0.3:0.1"`` gives exactly 0.0, 0.1, 0.2, 0.3.

    Returns
    -------
    tuple of int or tuple of float
    """
    m = _RANGE.match(text)
    if not m:
        raise SweepError(f"axes.{key}: {text!r} is not a range; write \"A..B\" or "
                         f"\"A..B:STEP\" (e.g. \"1..40\", \"0..0.4:0.1\"), or give an array "
                         f"of values")
    start, stop, step = m.group(1), m.group(2), m.group(3) or "1"
    integral = all(re.fullmatch(r"[-+]?\d+", s) for s in (start, stop, step))
    a, b, h = (decimal.Decimal(s) for s in (start, stop, step))
    if h <= 0:
        raise SweepError(f"axes.{key}: the step of {text!r} must be > 0")
    if b < a:
        raise SweepError(f"axes.{key}: the range {text!r} is empty (stop < start)")
    count = int((b - a) / h) + 1
    if count > MAX_POINTS:
        raise SweepError(f"axes.{key}: the range {text!r} has {count} values (more than "
                         f"{MAX_POINTS})")
    values = [a + i * h for i in range(count)]
    return tuple(int(v) for v in values) if integral else tuple(float(v) for v in values)


def _flatten(prefix, table, out):
    """Nested variant tables to ``(dotted key, value)`` pairs (arrays stay values)."""
    for k, v in table.items():
        key = f"{prefix}.{k}" if prefix else k
        if isinstance(v, dict):
            if not v:
                raise SweepError(f"{key} is an empty table; give a value")
            _flatten(key, v, out)
        else:
            out.append((key, v))
    return out


def _overlap(a, b):
    """Whether two dotted keys address the same or nested parts of the document."""
    return a == b or a.startswith(b + ".") or b.startswith(a + ".")


def _exclusive_pairs():
    # The scenario module knows which keys replace each other (av.ids vs av.formation, ...);
    # two axes setting such a pair would silently depend on the axis order.
    return {(".".join(k), f"{k[0]}.{o}") for k, others in EXCLUSIVE_KEYS.items()
            for o in others}


# -- axes and points -------------------------------------------------------------------------

@dataclass(frozen=True)
class Axis:
    """One axis of a sweep.

    Parameters
    ----------
    key : str
        A dotted scenario key (``"av.delay"``) or, for a named axis, the variants name.
    values : tuple
        The axis values in order (variant names for a named axis), distinct.
    variants : tuple of (str, tuple of (str, object))
        For a named axis: each variant name with its ``(dotted key, value)`` overrides; empty
        for a key axis.
    """

    key: str
    values: tuple
    variants: tuple = ()

    def __post_init__(self):
        if not isinstance(self.key, str) or not self.key or not all(self.key.split(".")):
            raise SweepError(f"axis key {self.key!r} must be a dotted scenario key such as "
                             f"av.delay, or a variants name")
        object.__setattr__(self, "values", tuple(self.values))
        object.__setattr__(self, "variants", tuple((n, tuple(o)) for n, o in self.variants))
        if not self.values:
            raise SweepError(f"axes.{self.key} has no values; give at least one")
        seen = {}
        for v in self.values:
            text = canonical_json(v)
            if text in seen:
                raise SweepError(f"axes.{self.key} repeats the value {v!r}; each value may "
                                 f"appear once")
            seen[text] = v
        if self.named:
            names = [n for n, _ in self.variants]
            for v in self.values:
                if v not in names:
                    raise SweepError(f"axes.{self.key}: unknown variant {v!r}; valid "
                                     f"variants in [variants.{self.key}]: {', '.join(names)}")
            for name, overrides in self.variants:
                if not overrides:
                    raise SweepError(f"variants.{self.key}.{name} sets nothing; give at "
                                     f"least one scenario key")
                for k, v in overrides:
                    toml_value(v)  # rejects values an override cannot carry
        else:
            for v in self.values:
                toml_value(v)

    @property
    def named(self):
        """Whether this is a named axis (its values pick variants)."""
        return bool(self.variants)

    @property
    def keys(self):
        """Dotted scenario keys this axis sets."""
        if not self.named:
            return (self.key,)
        return tuple(dict.fromkeys(k for _, o in self.variants for k, _ in o))

    def overrides(self, value):
        """``(dotted key, value)`` pairs of the axis at ``value``."""
        if not self.named:
            return ((self.key, value),)
        return dict(self.variants)[value]

    def canonical(self):
        """JSON-able description used by the definition hash."""
        return {"key": self.key, "values": list(self.values),
                "variants": [[n, [[k, v] for k, v in o]] for n, o in self.variants]}


@dataclass(frozen=True, eq=False)
class SweepPoint:
    """One point of a sweep: a validated scenario and where it sits in the product.

    Attributes
    ----------
    index : int
        Position in the row-major expansion, 0..N-1 (the row of the results table).
    run_id : str
        Stable id (see the module docstring).
    coords : tuple of (str, object)
        ``(axis key, value)`` in axis order.
    overrides : tuple of str
        ``"key=value"`` overrides applied to the base scenario.
    scenario : Scenario
    """

    index: int
    run_id: str
    coords: tuple
    overrides: tuple
    scenario: Scenario

    @property
    def label(self):
        """``"formation=uniform, perturbation.1.vehicle=3"``."""
        return ", ".join(f"{k}={canonical_json(v)}" for k, v in self.coords) or "(base)"


def run_id(coords):
    """Run id of ``coords`` (``(axis, value)`` pairs): hash of the sorted canonical JSON."""
    text = canonical_json({k: v for k, v in coords})
    return hashlib.sha256(text.encode()).hexdigest()[:RUN_ID_LENGTH]


def _resolve_gains(d, base_dir):
    av = d.get("av")
    if isinstance(av, dict):
        path = av.get("gains_file")
        if isinstance(path, str) and path and not Path(path).is_absolute():
            av["gains_file"] = str((Path(base_dir) / path).resolve())
    return d


@dataclass(frozen=True, eq=False)
class Sweep:
    """A validated sweep definition and its expansion (build with :func:`load_sweep`).

    Parameters
    ----------
    base : Scenario
        The base scenario.
    axes : tuple of Axis
    text : str
        The sweep file as written (stored with the results).
    description : str
    base_dir : str
        Folder relative ``av.gains_file`` overrides are resolved against.

    Attributes
    ----------
    points : tuple of SweepPoint
        Every point, by index.
    hash : str
        SHA-256 (hex) of the definition (see the module docstring).
    """

    base: Scenario
    axes: tuple = ()
    text: str = ""
    description: str = ""
    base_dir: str = "."
    points: tuple = field(init=False, repr=False)
    hash: str = field(init=False)

    def __post_init__(self):
        if not isinstance(self.base, Scenario):
            raise SweepError(f"base must be a Scenario, got {type(self.base).__name__}")
        axes = tuple(self.axes)
        object.__setattr__(self, "axes", axes)
        for a in axes:
            if not isinstance(a, Axis):
                raise SweepError(f"axes must be Axis objects, got {type(a).__name__}")
        self._check_axes()
        size = math.prod(len(a.values) for a in axes)
        if size > MAX_POINTS:
            raise SweepError(f"the sweep expands to {size} points, more than {MAX_POINTS}; "
                             f"sizes: " + ", ".join(f"{a.key} {len(a.values)}" for a in axes))
        base_toml = scenario_to_toml(self.base)
        definition = {"base": base_toml, "axes": [a.canonical() for a in axes]}
        object.__setattr__(self, "hash", hashlib.sha256(
            canonical_json(definition).encode()).hexdigest())
        object.__setattr__(self, "points", self._expand(tomllib.loads(base_toml)))

    def _check_axes(self):
        seen = {}
        exclusive = _exclusive_pairs()
        for a in self.axes:
            for key in a.keys:
                for other, owner in seen.items():
                    if _overlap(key, other) or (key, other) in exclusive:
                        where = lambda ax, k: k if ax == k else f"{k} (in variants.{ax})"
                        raise SweepError(f"axes {a.key!r} and {owner!r} both set "
                                         f"{where(a.key, key)} / {where(owner, other)}; "
                                         f"each key may be set by one axis only")
            for key in a.keys:
                seen[key] = a.key

    def _expand(self, base_dict):
        points, ids = [], {}
        for index, combo in enumerate(itertools.product(*(a.values for a in self.axes))):
            coords = tuple((a.key, v) for a, v in zip(self.axes, combo))
            pairs = [kv for a, v in zip(self.axes, combo) for kv in a.overrides(v)]
            overrides = tuple(f"{k}={toml_value(v)}" for k, v in pairs)
            rid = run_id(coords)
            if rid in ids:  # practically impossible; a silent merge would lose a run
                raise SweepError(f"run id {rid} of point {index} collides with point "
                                 f"{ids[rid]}; change an axis value")
            ids[rid] = index
            try:
                d = _resolve_gains(apply_overrides(base_dict, overrides), self.base_dir)
                scenario = scenario_from_dict(d)
            except ScenarioError as exc:
                label = ", ".join(f"{k}={canonical_json(v)}" for k, v in coords)
                raise SweepError(f"point {index} ({label}): {exc}") from None
            points.append(SweepPoint(index=index, run_id=rid, coords=coords,
                                     overrides=overrides, scenario=scenario))
        return tuple(points)

    @property
    def size(self):
        """Number of points."""
        return len(self.points)

    @property
    def axis_keys(self):
        """Axis keys in order."""
        return tuple(a.key for a in self.axes)

    def axis(self, key):
        """The :class:`Axis` of ``key``."""
        for a in self.axes:
            if a.key == key:
                return a
        raise SweepError(f"no axis {key!r}; axes: {', '.join(self.axis_keys) or '(none)'}")


# -- parsing ---------------------------------------------------------------------------------

def _type_name(value):
    return {bool: "boolean", int: "integer", float: "number", str: "string", list: "array",
            dict: "table"}.get(type(value), type(value).__name__)


def _parse_variants(d):
    from .sweepfile import RESERVED_NAMES

    if "variants" not in d:
        return {}
    table = d["variants"]
    if not isinstance(table, dict):
        raise SweepError(f"variants must be a table of named axes ([variants.NAME.VARIANT]), "
                         f"got {_type_name(table)}")
    out = {}
    for name, variants in table.items():
        if not _NAME.match(name):
            raise SweepError(f"variants.{name}: a variants name must be a plain word "
                             f"(letters, digits, _), e.g. formation")
        if name in _SCENARIO_SECTIONS:
            raise SweepError(f"variants.{name}: {name!r} is a scenario section; choose "
                             f"another name")
        if name in RESERVED_NAMES:
            raise SweepError(f"variants.{name}: {name!r} is a column of the results; choose "
                             f"another name (reserved: {', '.join(RESERVED_NAMES)})")
        if not isinstance(variants, dict) or not variants:
            raise SweepError(f"variants.{name} must be a table of variants, each a table of "
                             f"overrides ([variants.{name}.VARIANT])")
        parsed = []
        for vname, overrides in variants.items():
            if not isinstance(overrides, dict):
                raise SweepError(f"variants.{name}.{vname} must be a table of scenario "
                                 f"overrides, got {_type_name(overrides)} {overrides!r}")
            parsed.append((vname, tuple(_flatten("", overrides, []))))
        out[name] = tuple(parsed)
    return out


def _parse_axes(d, variants):
    table = d.get("axes", {})
    if not isinstance(table, dict):
        raise SweepError(f"axes must be a table of axis = values, got {_type_name(table)}")
    axes = []
    for key, spec in table.items():
        if isinstance(spec, dict):
            raise SweepError(f"axes.{key} is a table: quote a dotted key (\"{key}.KEY\" = "
                             f"[...]; a bare dotted key nests tables in TOML), or for named "
                             f"variants define [variants.{key}.VARIANT] and list their names")
        if isinstance(spec, str):
            values = parse_range(spec, key)
        elif isinstance(spec, list):
            values = tuple(spec)
        else:
            raise SweepError(f"axes.{key} must be an array of values or a range string "
                             f"\"A..B\", got {_type_name(spec)} {spec!r}")
        if key in variants:
            axes.append(Axis(key=key, values=values, variants=variants[key]))
            continue
        section = key.split(".")[0]
        if section not in _SCENARIO_SECTIONS:
            valid = [*_SCENARIO_SECTIONS[1:], *(f"{n} (variants)" for n in variants)]
            raise SweepError(f"axes.{key}: unknown key {section!r}; an axis is a scenario key "
                             f"in one of {', '.join(valid)} (e.g. av.delay), or a name "
                             f"defined in [variants]")
        axes.append(Axis(key=key, values=values))
    unused = [n for n in variants if n not in table]
    if unused:
        raise SweepError(f"variants.{unused[0]} is defined but no axis uses it; add "
                         f"{unused[0]} = [...] to [axes]")
    return tuple(axes)


def sweep_from_text(text, base_dir=".", name="sweep"):
    """Parse and validate a sweep document.

    Parameters
    ----------
    text : str
        The TOML text.
    base_dir : str or Path
        Folder the base path and relative gains files are resolved against.
    name : str
        Name of the document in messages.

    Returns
    -------
    Sweep
    """
    try:
        d = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise SweepError(f"{name} is not valid TOML: {exc}") from None
    unknown = [k for k in d if k not in _TOP_KEYS]
    if unknown:
        raise SweepError(f"unknown key {unknown[0]!r} in {name}; valid keys at the top level: "
                         f"{', '.join(_TOP_KEYS)}")
    description = d.get("description", "")
    if not isinstance(description, str):
        raise SweepError(f"description must be a string, got {_type_name(description)}")
    if "base" not in d:
        raise SweepError(f"{name} has no base scenario: give base = \"scenario.toml\" or an "
                         f"inline [base] table")
    base_dir = Path(base_dir)
    spec = d["base"]
    if isinstance(spec, str):
        path = base_dir / spec
        try:
            base = load_scenario(path)
        except ScenarioError as exc:
            raise SweepError(f"base = {spec!r}: {exc}") from None
    elif isinstance(spec, dict):
        try:
            base = scenario_from_dict(_resolve_gains(dict(spec), base_dir))
        except ScenarioError as exc:
            raise SweepError(f"[base]: {exc}") from None
    else:
        raise SweepError(f"base must be a path (string) or an inline [base] table, got "
                         f"{_type_name(spec)}")
    variants = _parse_variants(d)
    axes = _parse_axes(d, variants)
    return Sweep(base=base, axes=axes, text=text, description=description,
                 base_dir=str(base_dir.resolve()))


def load_sweep(path):
    """Read and validate a sweep file (every point is validated as a scenario).

    Returns
    -------
    Sweep
    """
    path = Path(path)
    text = read_text(path, "sweep file", SweepError)
    return sweep_from_text(text, base_dir=path.parent, name=str(path))
