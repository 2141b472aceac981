"""The work directory of a running sweep: an append-only journal that survives ``kill -9``.

An HDF5 file that is being written when its process is killed can be left unreadable, so a
running sweep never writes its final file.  Its results go to ``<output>.work/``::

    <output>.work/
      sweep.json        what is being run: definition hash, number of runs, the sweep text,
                        whether trajectories are saved (written once, atomically)
      journal.jsonl     one JSON line per finished run, appended by the driver as results
                        arrive (a single write each; fsync'ed at most once a second and at
                        the end, so a kill -9 loses nothing and a power loss at most ~1 s)
      trajectories/     <run_id>.npz per run with --save-trajectories, each written to a
                        temporary name and renamed into place *before* its journal line
      lock              flock'ed by the driver (released by the kernel if it dies)

A kill can only tear the journal's last line; :meth:`WorkDir.records` drops a torn line (and
truncates it away before appending), so every line read back is a complete run.  When every
run is in the journal, the driver writes the final HDF5 file (temporary name, then rename) and
removes the work directory.
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import time
from pathlib import Path

import numpy as np

from .errors import SweepError

__all__ = ["WorkDir"]

_FSYNC_INTERVAL = 1.0  # [s] between fsyncs of the journal
_META_FORMAT = "ringsim-sweep-work"


def _atomic_write(path, data):
    tmp = path.with_name(f".{path.name}.tmp")
    with open(tmp, "wb") as f:
        f.write(data)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


class WorkDir:
    """The work directory ``<output>.work/`` of a sweep writing to ``output``.

    Parameters
    ----------
    output : str or Path
        The final sweep file.
    """

    def __init__(self, output):
        self.output = Path(output)
        self.path = Path(str(self.output) + ".work")
        self.meta_path = self.path / "sweep.json"
        self.journal_path = self.path / "journal.jsonl"
        self.traj_path = self.path / "trajectories"
        self._fd = None
        self._lock_fd = None
        self._last_sync = 0.0

    def exists(self):
        """Whether a work directory is there (an unfinished or a crashed sweep)."""
        return self.path.is_dir()

    def create(self, sweep, save_trajectories):
        """Start a fresh work directory for ``sweep`` (an existing one is removed)."""
        from . import __version__

        if self.exists():
            with self.locked():  # refuses while another driver is using it
                pass
            self.remove()
        self.path.mkdir(parents=True)
        self.traj_path.mkdir()
        meta = {"format": _META_FORMAT, "sweep_hash": sweep.hash, "n_runs": sweep.size,
                "save_trajectories": bool(save_trajectories), "sweep": sweep.text,
                "software_version": __version__,
                "created": time.strftime("%Y-%m-%dT%H:%M:%S%z")}
        _atomic_write(self.meta_path, json.dumps(meta, indent=1).encode())
        self.journal_path.touch()

    def meta(self):
        """The ``sweep.json`` of the work directory."""
        try:
            meta = json.loads(self.meta_path.read_text(encoding="utf-8"))
        except (OSError, ValueError) as exc:
            raise SweepError(f"{self.path} is not a ringsim sweep work directory ({exc}); "
                             f"remove it or pass --force") from None
        if not isinstance(meta, dict) or meta.get("format") != _META_FORMAT:
            raise SweepError(f"{self.path} is not a ringsim sweep work directory; remove it "
                             f"or pass --force")
        return meta

    @contextlib.contextmanager
    def locked(self):
        """Hold an exclusive lock on the work directory (one driver per sweep)."""
        try:
            import fcntl
        except ImportError:  # not POSIX: no lock, one driver per output is the user's job
            yield
            return
        fd = os.open(self.path / "lock", os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            os.close(fd)
            raise SweepError(f"another ringsim sweep is writing {self.output} (its work "
                             f"directory {self.path} is locked)") from None
        try:
            yield
        finally:
            os.close(fd)  # releases the lock

    def records(self, points):
        """Finished runs of the journal, by index, checked against ``points``.

        A torn last line (the driver was killed mid-write) is dropped and cut off the file;
        a run whose trajectory file is missing counts as not finished.

        Returns
        -------
        dict of int to dict
        """
        data = self.journal_path.read_bytes() if self.journal_path.exists() else b""
        end = data.rfind(b"\n") + 1
        if end < len(data):
            with open(self.journal_path, "r+b") as f:
                f.truncate(end)
        save_traj = self.meta().get("save_trajectories", False)
        out = {}
        for number, line in enumerate(data[:end].splitlines(), start=1):
            try:
                rec = json.loads(line)
                index = rec["index"]
                ok = 0 <= index < len(points) and points[index].run_id == rec["run_id"]
            except (ValueError, KeyError, TypeError):
                ok = False
            if not ok:
                raise SweepError(f"{self.journal_path} line {number} is not a run of this "
                                 f"sweep; remove {self.path} or pass --force to start over")
            if save_traj and not self.trajectory_file(rec["run_id"]).exists():
                continue
            out.setdefault(index, rec)
        for tmp in self.traj_path.glob(".*.tmp*"):  # a trajectory torn by the kill
            tmp.unlink()
        return out

    def trajectory_file(self, run_id):
        return self.traj_path / f"{run_id}.npz"

    def append(self, record, trajectory=None):
        """Journal one finished run (its trajectory, if any, is in place first)."""
        if trajectory is not None:
            final = self.trajectory_file(record["run_id"])
            tmp = final.with_name(f".{final.stem}.tmp.npz")
            np.savez(tmp, **{k: np.asarray(v) for k, v in trajectory.items()})
            os.replace(tmp, final)
        if self._fd is None:
            self._fd = os.open(self.journal_path, os.O_WRONLY | os.O_APPEND | os.O_CREAT,
                               0o644)
        line = (json.dumps(record, separators=(",", ":")) + "\n").encode()
        os.write(self._fd, line)  # one write: a kill leaves at most this line torn
        now = time.monotonic()
        if now - self._last_sync > _FSYNC_INTERVAL:
            os.fsync(self._fd)
            self._last_sync = now

    def trajectory(self, run_id):
        """The journaled trajectory of a run, or None."""
        path = self.trajectory_file(run_id)
        if not path.exists():
            return None
        with np.load(path) as z:
            return {k: z[k] for k in z.files}

    def close(self):
        """Flush the journal to disk and close it."""
        if self._fd is not None:
            os.fsync(self._fd)
            os.close(self._fd)
            self._fd = None

    def remove(self):
        """Delete the work directory (after the final file is in place, or with force)."""
        self.close()
        if self.path.exists():
            shutil.rmtree(self.path)
