"""HDF5 plumbing shared by every ringsim file: atomic writes, root attributes, labelled axes.

A result is written to a temporary file beside its destination and renamed into place only
when complete, so an interrupted or failed write never leaves a half-written result; an existing
file is refused unless the caller passes ``force=True``.
"""

from __future__ import annotations

import contextlib
import datetime as _dt
import os
import tempfile
from pathlib import Path

import h5py
import numpy as np

from .errors import ResultFileError

__all__ = ["atomic_h5", "write_root_attrs", "add_dataset", "check_format", "check_writable",
           "open_checked"]


def check_writable(path, force=False):
    """Check, before any work is done, that a result can be written to ``path``.

    Raises :class:`ResultFileError` if ``path`` exists and ``force`` is false, is a directory,
    or its folder cannot be created or written to.  Creates the folder.
    """
    path = Path(path)
    if path.is_dir():
        raise ResultFileError(f"{path} is a directory, not a result file")
    if path.exists() and not force:
        raise ResultFileError(f"{path} exists; pass --force (force=True) to overwrite it")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ResultFileError(f"cannot create the folder of {path}: {exc.strerror or exc}") \
            from None
    if not os.access(path.parent, os.W_OK):
        raise ResultFileError(f"cannot write to the folder {path.parent}")
    return path


@contextlib.contextmanager
def atomic_h5(path, force=False):
    """Open a temporary HDF5 file that becomes ``path`` when the block ends without error."""
    path = check_writable(path, force)
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".part", dir=path.parent)
    except OSError as exc:
        raise ResultFileError(f"cannot write {path}: {exc.strerror or exc}") from None
    os.close(fd)
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp, 0o666 & ~umask)  # mkstemp's 0600 would make results private to the user
    try:
        with h5py.File(tmp, "w") as f:
            yield f
        with open(tmp, "rb") as fh:  # on disk before the rename makes it visible
            os.fsync(fh.fileno())
        if path.exists() and not force:  # appeared while we were writing
            raise ResultFileError(f"{path} appeared while writing; not overwritten")
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


def write_root_attrs(f, fmt, version, **attrs):
    """Format name and version, software version, creation time and extra attributes."""
    from . import __version__

    f.attrs["format"] = fmt
    f.attrs["format_version"] = version
    f.attrs["software"] = "ringsim"
    f.attrs["software_version"] = __version__
    f.attrs["created"] = _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")
    for key, value in attrs.items():
        f.attrs[key] = value


def add_dataset(group, name, data, units, dims=None, description=None, **kwargs):
    """Create a dataset with a ``units`` attribute, attaching dimension scales by name.

    Parameters
    ----------
    dims : sequence of str, optional
        Names of existing 1-D datasets in ``group`` that are (or become) dimension scales of
        each axis, so xarray (engine ``h5netcdf``) labels the axes.
    """
    ds = group.create_dataset(name, data=data, **kwargs)
    ds.attrs["units"] = units
    if description:
        ds.attrs["long_name"] = description
    for axis, dim in enumerate(dims or ()):
        scale = group[dim]
        if not scale.is_scale:
            scale.make_scale(dim)
        ds.dims[axis].attach_scale(scale)
    return ds


def check_format(f, fmt, path=""):
    """Raise :class:`ResultFileError` unless ``f`` is a ringsim file of format ``fmt``."""
    found = f.attrs.get("format")
    if isinstance(found, bytes):
        found = found.decode()
    if found != fmt:
        raise ResultFileError(f"{path or f.filename} is not a {fmt} file (format "
                              f"attribute {found!r})")


def open_checked(path, fmt, kind):
    """Open ``path`` read-only after checking it exists, is HDF5 and has format ``fmt``.

    ``kind`` names the file in messages (``"run file"``).  Every failure is a
    :class:`ResultFileError`.
    """
    path = Path(path)
    if not path.is_file():
        raise ResultFileError(f"{kind} {path} does not exist")
    try:
        f = h5py.File(path, "r")
    except OSError as exc:
        raise ResultFileError(f"cannot read {kind} {path}: {exc}") from None
    try:
        check_format(f, fmt, str(path))
    except ResultFileError:
        f.close()
        raise
    return f


def as_str(value):
    """Attribute value as ``str`` (h5py may return bytes)."""
    return value.decode() if isinstance(value, bytes) else str(value)


def ids_attr(ids):
    """Vehicle ids as an int64 array attribute (empty allowed)."""
    return np.asarray(list(ids), dtype=np.int64)
