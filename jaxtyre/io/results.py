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
import errno
import fcntl
import io
import json
import os
import tempfile
from typing import Iterator, Sequence


class OutputError(OSError):
    """An output file or folder could not be written; `strerror` says why, `filename` where."""


def _output_error(e: OSError, path: str) -> OutputError:
    if isinstance(e, OutputError):
        return e
    return OutputError(e.errno, e.strerror or str(e), path)


LOCK_NAME = ".jaxtyre.lock"


class FolderLock:
    """An exclusive lock on an output folder: `acquire()` makes the folder and takes
    `FOLDER/.jaxtyre.lock` (`flock`, non-blocking) or raises `ValueError`
    ("{what} FOLDER is in use by another jaxtyre process (pid N)"); `release()` removes
    the file and unlocks. A process killed while holding it leaves at most the file
    (no lock: the kernel drops it), which the next `acquire` takes over; it then also
    removes the killed process's temporaries `.NAME.*` for the given `names`.
    """

    def __init__(self, folder: str, what: str = "--out", names: Sequence[str] = ()):
        self.folder, self.what, self.names = folder, what, tuple(names)
        self.path = os.path.join(folder, LOCK_NAME)
        self.fd = None

    def acquire(self) -> "FolderLock":
        if self.fd is not None:
            return self
        try:
            os.makedirs(self.folder, exist_ok=True)
        except OSError as e:
            raise _output_error(e, self.folder) from None
        while True:
            try:
                fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
            except OSError as e:
                raise _output_error(e, self.path) from None
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError as e:
                if e.errno not in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
                    os.close(fd)
                    raise _output_error(e, self.path) from None
                pid = os.read(fd, 32).decode(errors="replace").strip() or "unknown"
                os.close(fd)
                raise ValueError(f"{self.what} {self.folder} is in use by another jaxtyre process "
                                 f"(pid {pid})") from None
            try:  # the holder may have removed the file between our open and our flock
                same = os.path.samestat(os.fstat(fd), os.stat(self.path))
            except FileNotFoundError:
                same = False
            if same:
                break
            os.close(fd)
        os.ftruncate(fd, 0)
        os.write(fd, f"{os.getpid()}\n".encode())
        self.fd = fd
        self._remove_stale_temporaries()
        return self

    def _remove_stale_temporaries(self) -> None:
        prefixes = tuple("." + os.path.splitext(n)[0] + "." for n in self.names if n.endswith(".npz"))
        prefixes += tuple("." + n + "." for n in self.names)
        try:
            entries = os.listdir(self.folder)
        except OSError:
            return
        for name in entries:
            if name.startswith(prefixes):
                with contextlib.suppress(OSError):
                    os.unlink(os.path.join(self.folder, name))

    def release(self) -> None:
        if self.fd is None:
            return
        with contextlib.suppress(OSError):
            os.unlink(self.path)
        with contextlib.suppress(OSError):
            fcntl.flock(self.fd, fcntl.LOCK_UN)
        os.close(self.fd)
        self.fd = None

    def __enter__(self):
        return self.acquire()

    def __exit__(self, *exc):
        self.release()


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
    umask), not `mkstemp`'s 0600. If the block raises, the temporary file is removed (an
    `OSError` comes out as `OutputError`).
    """
    folder = os.path.dirname(path) or "."
    try:
        fd, tmp = tempfile.mkstemp(dir=folder, prefix="." + os.path.basename(path) + ".", suffix=suffix)
    except OSError as e:
        raise _output_error(e, path) from None
    os.close(fd)
    try:
        yield tmp
        os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, path)
    except OSError as e:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise _output_error(e, path) from None
    except BaseException:
        with contextlib.suppress(OSError):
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
