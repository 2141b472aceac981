"""The gains file: a cooperative design written by ``ringsim design -o``, read by the simulator."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ._h5util import add_dataset, as_str, atomic_h5, open_checked, write_root_attrs
from .errors import ResultFileError

__all__ = ["write_gains", "read_gains", "Gains"]

FORMAT = "ringsim-gains"
FORMAT_VERSION = 1


def write_gains(path, design, force=False, **inputs):
    """Write a :class:`~ringsim.linear.CooperativeDesign` to ``path`` (HDF5, atomic).

    Parameters
    ----------
    design : CooperativeDesign
    force : bool
        Overwrite an existing file.
    **inputs
        Further design inputs stored as root attributes (e.g. the HDV model and equilibrium).
    """
    ring = design.ring
    with atomic_h5(path, force=force) as f:
        write_root_attrs(
            f, FORMAT, FORMAT_VERSION, n=ring.n, avs=np.asarray(ring.avs, dtype=np.int64),
            alpha1=ring.alpha1, alpha2=ring.alpha2, alpha3=ring.alpha3,
            gamma=np.asarray(design.gamma), method=design.method, J=design.J,
            h2_squared=design.h2_squared, max_real_pole=design.max_real_pole,
            **{k: v for k, v in inputs.items() if v is not None})
        f.create_dataset("av", data=np.asarray(ring.avs, dtype=np.int64)).attrs["units"] = "1"
        f["av"].attrs["long_name"] = "AV id (1-based), row of K"
        state = np.arange(1, 2 * ring.n + 1, dtype=np.int64)
        f.create_dataset("state", data=state).attrs["units"] = "1"
        f["state"].attrs["long_name"] = ("state index: 1..n spacing errors of vehicles 1..n, "
                                         "n+1..2n speed errors")
        add_dataset(f, "K", design.K, units="1/s^2 (spacing columns), 1/s (speed columns)",
                    dims=("av", "state"), description="full-state gain, u = -K x")
        add_dataset(f, "poles_real", design.poles.real, units="1/s")
        add_dataset(f, "poles_imag", design.poles.imag, units="rad/s")


@dataclass(frozen=True)
class Gains:
    """A gain read from a gains file.

    Attributes
    ----------
    K : ndarray, shape (k, 2n)
    n : int
    avs : tuple of int
    attrs : dict
        Every root attribute (design inputs).
    """

    K: np.ndarray
    n: int
    avs: tuple
    attrs: dict


def read_gains(path):
    """Read a gains file written by :func:`write_gains`."""
    path = Path(path)
    with open_checked(path, FORMAT, "gains file") as f:
        attrs = {k: (as_str(v) if isinstance(v, (bytes, str)) else v) for k, v in f.attrs.items()}
        if "K" not in f or "avs" not in attrs or "n" not in attrs:
            raise ResultFileError(f"gains file {path} is incomplete: it needs the dataset K and "
                                  f"the attributes n and avs")
        K = f["K"][()]
    avs = tuple(int(i) for i in np.atleast_1d(attrs["avs"]))
    n = int(attrs["n"])
    if K.shape != (len(avs), 2 * n):
        raise ResultFileError(f"gains file {path}: K has shape {K.shape}, expected "
                              f"({len(avs)}, {2 * n})")
    return Gains(K=K, n=n, avs=avs, attrs=attrs)
