"""Result writers: JSON, numeric CSV, mixed-cell CSV tables, each replaced atomically.

A file is first written to a temporary name in the target's own folder (made unique by
`tempfile.mkstemp`, prefix `.NAME.`, so it is hidden and two processes writing the same
folder never collide) and then renamed onto the target with `os.replace`, which is atomic
within one file system: a reader sees the old file or the new one, never half of one. On
an error the temporary file is removed and the target is left as it was.
"""

from __future__ import annotations

import contextlib
import csv
import io
import json
import os
import tempfile
from typing import Iterator


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


@contextlib.contextmanager
def atomic_path(path: str, suffix: str = ".tmp") -> Iterator[str]:
    """Yield a unique temporary path beside `path`; rename it onto `path` when the block succeeds.

    The block writes the temporary file (by name: `fig.savefig(tmp)`, `open(tmp, "w")`);
    `suffix` lets a writer that infers the format from the name see the right one
    (`".png"`). The result gets the permissions of a newly created file (0666 less the
    umask), not `mkstemp`'s 0600. If the block raises, the temporary file is removed.
    """
    folder = os.path.dirname(path) or "."
    fd, tmp = tempfile.mkstemp(dir=folder, prefix="." + os.path.basename(path) + ".", suffix=suffix)
    os.close(fd)
    try:
        yield tmp
        os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


def atomic_write(path: str, text: str) -> None:
    """Write `text` (UTF-8, newlines as given) to `path` atomically."""
    with atomic_path(path) as tmp:
        with open(tmp, "w", newline="", encoding="utf-8") as fh:
            fh.write(text)


def write_json(path: str, obj) -> None:
    """`obj` as indented JSON (NumPy and JAX scalars through `float`)."""
    atomic_write(path, json.dumps(obj, indent=2, default=float) + "\n")


def write_csv(path: str, cols: dict) -> None:
    """Numeric columns `{name: 1-D array}` of equal length: a header row, then one row per
    sample, every value by `repr(float)` (round trip exact)."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    names = list(cols)
    w.writerow(names)
    n = len(cols[names[0]])
    for i in range(n):
        w.writerow([repr(float(cols[k][i])) for k in names])
    atomic_write(path, buf.getvalue())


def write_table(path: str, header, rows) -> None:
    """CSV with mixed cells: strings as they are, ints as ints, floats by repr (round trip)."""
    def cell(v):
        if isinstance(v, str):
            return v
        if isinstance(v, (bool, int)):
            return str(int(v))
        return repr(float(v))

    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(list(header))
    for r in rows:
        w.writerow([cell(v) for v in r])
    atomic_write(path, buf.getvalue())
