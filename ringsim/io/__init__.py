"""Files: atomic writes that never leave a partial result or replace what they should not,
and the HDF5 helpers shared by every ringsim file format (floor 2)."""

from .atomic import (atomic_path, atomic_write_bytes, check_output, file_kind, make_folder,
                     remove_stale_parts)

__all__ = ["atomic_path", "atomic_write_bytes", "check_output", "file_kind", "make_folder",
           "remove_stale_parts"]
