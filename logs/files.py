"""Writing a file so that a crash never leaves half of it: a temporary file in the same folder,
flushed to disk, then renamed over the target (``os.replace`` is atomic on one file system).

    atomic_write(path, b"...")                                  # bytes
    atomic_write(path, lambda f: np.savez_compressed(f, a=a))   # or a writer of a binary file

The file gets ``mode`` (default 0o644, readable by all like any file the project ships; the
temporary file alone would be private). On any error the temporary file is removed and the
target is left as it was.
"""
from __future__ import annotations

import os
import tempfile
from pathlib import Path
from typing import BinaryIO, Callable


def atomic_write(path: str | Path, data: bytes | Callable[[BinaryIO], object], mode: int = 0o644) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            if callable(data):
                data(f)
            else:
                f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.chmod(tmp, mode)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path
