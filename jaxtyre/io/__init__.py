"""Reading and writing files: the result writers (`results`).

Every writer here replaces its target atomically (a unique temporary file in the same
folder, then `os.replace`), so a reader never sees half a file and two processes writing
the same folder never share a temporary name.
"""

from __future__ import annotations

from .results import atomic_path, atomic_write, write_csv, write_json, write_table

__all__ = ["atomic_path", "atomic_write", "write_csv", "write_json", "write_table"]
