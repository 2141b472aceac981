"""Every public function and class documents each of its parameters (numpydoc form).

In the style of python-control's ``docstrings_test.py``: walk every public callable reachable
from ``ringsim.__all__`` and ``ringsim.plot.__all__`` — functions, classes and the public
methods of those classes — parse the numpydoc ``Parameters`` section and fail, listing them
all, on every parameter of the signature that is not documented.

Rules
-----
- ``self`` and ``cls`` are not parameters.
- ``*args`` and ``**kwargs`` must be documented too; ``*coefficients``, ``\\*coefficients`` and
  ``coefficients`` all count for a ``*coefficients`` parameter (likewise ``**kwargs``).
- Several names may share an entry (``tau, tau_spread : float``).
- A class documents the parameters of its constructor in the class docstring (or in
  ``__init__``'s); a dataclass documents each field under ``Parameters`` or ``Attributes``.
- A method's ``Parameters`` section is its own docstring's; a property has no parameters.
- Exceptions and warnings (subclasses of :class:`BaseException`) take a message, like
  Python's own, and are not checked.

The test proves it would fail: a deliberately undocumented local function goes through the
same checker and must be reported.
"""

from __future__ import annotations

import dataclasses
import inspect
import warnings

import pytest

import ringsim
import ringsim.plot

numpydoc = pytest.importorskip("numpydoc.docscrape", reason="numpydoc is needed to parse "
                               "docstrings (pip install numpydoc, or the docs extra)")

_SECTIONS = ("Parameters", "Other Parameters", "Attributes")


def _public_objects():
    """``{qualified name: object}`` of every public callable to check."""
    found = {}
    for module, names in ((ringsim, ringsim.__all__), (ringsim.plot, ringsim.plot.__all__)):
        for name in names:
            if name.startswith("_"):
                continue
            obj = getattr(module, name)
            if inspect.isclass(obj) or inspect.isfunction(obj):
                found[f"{module.__name__}.{name}"] = obj
    return found


def _documented(doc_sections):
    """Names documented in the given numpydoc sections (stars and escapes removed)."""
    names = set()
    for entries in doc_sections:
        for entry in entries:
            for name in entry.name.split(","):
                name = name.strip().replace("\\", "").lstrip("*").strip()
                if name:
                    names.add(name)
    return names


def _parse(obj, config=None):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # numpydoc warns on unknown sections; not our check
        if inspect.isclass(obj):
            return numpydoc.ClassDoc(obj, config={"show_class_members": False})
        return numpydoc.FunctionDoc(obj, config={})


def _signature_parameters(func, skip_first=False):
    try:
        sig = inspect.signature(func)
    except (TypeError, ValueError):  # a builtin without a signature
        return []
    params = list(sig.parameters.values())
    if skip_first and params:
        params = params[1:]
    return [p.name for p in params if p.name not in ("self", "cls")]


def _missing_of_function(func, where, skip_first=False):
    doc = _parse(func)
    documented = _documented([doc[s] for s in _SECTIONS[:2]])
    return [f"{where}: {p}" for p in _signature_parameters(func, skip_first)
            if p not in documented]


def _own_public_methods(cls):
    """Public methods and constructors-by-classmethod that ringsim defines on ``cls``."""
    for klass in cls.__mro__:
        if klass is object or klass.__module__ in ("builtins", "abc", "typing"):
            continue
        for name, raw in vars(klass).items():
            if name.startswith("_"):
                continue
            if isinstance(raw, (staticmethod, classmethod)):
                yield name, raw.__func__, isinstance(raw, classmethod)
            elif inspect.isfunction(raw):
                yield name, raw, False


def _missing_of_class(cls, where):
    if issubclass(cls, BaseException):
        return []
    missing = []
    doc = _parse(cls)
    documented = _documented([doc[s] for s in _SECTIONS])
    if dataclasses.is_dataclass(cls):
        wanted = [f.name for f in dataclasses.fields(cls) if f.init or f.repr]
    else:
        init = cls.__dict__.get("__init__")
        wanted = _signature_parameters(init) if init is not None else []
        if init is not None and init.__doc__:
            documented |= _documented([_parse(init)[s] for s in _SECTIONS[:2]])
    missing += [f"{where}: {p}" for p in wanted if p not in documented]
    seen = set()
    for name, func, _is_classmethod in _own_public_methods(cls):
        if name in seen:
            continue
        seen.add(name)
        missing += _missing_of_function(func, f"{where}.{name}")
    return missing


def undocumented(obj, where):
    """Every ``"where: parameter"`` of ``obj`` (function or class) that is not documented."""
    if inspect.isclass(obj):
        return _missing_of_class(obj, where)
    return _missing_of_function(obj, where)


def test_every_public_parameter_is_documented():
    missing = []
    for where, obj in sorted(_public_objects().items()):
        missing += undocumented(obj, where)
    assert not missing, ("parameters not documented in numpydoc form (Parameters section):"
                         "\n  " + "\n  ".join(missing))


def test_the_walk_reaches_every_kind_of_public_name():
    objects = _public_objects()
    assert "ringsim.simulate" in objects and "ringsim.plot.trajectories" in objects
    assert "ringsim.MixedRing" in objects and "ringsim.Scenario" in objects
    methods = {name for name, _, _ in _own_public_methods(ringsim.MixedRing)}
    assert methods, "the walk must look at methods too"
    assert len(objects) > 80


# --- the checker itself ---------------------------------------------------------------------

def _undocumented_example(vehicles, gain, *coefficients, band=0.5, **options):
    """Deliberately incomplete: ``gain``, ``band`` and ``options`` are not documented.

    Parameters
    ----------
    vehicles : int
        Number of vehicles.
    *coefficients : float
        Documented with its star.
    """


def _documented_example(vehicles, *coefficients, band=0.5, **options):
    """Every parameter documented, in each accepted spelling.

    Parameters
    ----------
    vehicles, band : float
        Two names, one entry.
    \\*coefficients : float
        Escaped star.
    **options
        Passed on.
    """


@dataclasses.dataclass(frozen=True)
class _Point:
    """A dataclass documents its fields under Parameters or Attributes.

    Parameters
    ----------
    x : float

    Attributes
    ----------
    y : float
    """

    x: float
    y: float
    z: float = 0.0

    def shift(self, dx, dy):
        """Move.

        Parameters
        ----------
        dx : float
        """


class _Plain:
    """A class documents its constructor.

    Parameters
    ----------
    a : int
    """

    def __init__(self, a, b):
        self.a, self.b = a, b

    @property
    def total(self):
        """A property has no parameters."""
        return self.a + self.b


def test_the_checker_fails_on_an_undocumented_parameter():
    assert undocumented(_undocumented_example, "f") == ["f: gain", "f: band", "f: options"]
    assert undocumented(_documented_example, "g") == []


def test_the_checker_reads_classes_dataclasses_and_methods():
    assert undocumented(_Point, "P") == ["P: z", "P.shift: dy"]
    assert undocumented(_Plain, "C") == ["C: b"]


def test_a_missing_parameters_section_is_reported():
    def bare(x):
        """No sections at all."""

    def no_doc(x):
        pass

    assert undocumented(bare, "b") == ["b: x"]
    assert undocumented(no_doc, "n") == ["n: x"]

