"""Files the library writes and reads back.

Writing: so that a crash never leaves a half-written file, write a temporary file in the
same directory, flush it to disk, then rename it over the target (atomic on POSIX).
Recordings, models and learned recoveries all go through here.

Reading: a JSON file that must hold an object, with one set of errors for every file
kind (missing, unreadable or corrupt, not an object), each naming the file.
"""
from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path


def atomic_write(path: str | os.PathLike[str], data: str | bytes) -> Path:
    """Replace ``path`` with ``data`` in one step; the directory is created if needed."""
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    payload = data.encode("utf-8") if isinstance(data, str) else data
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent)
    try:
        with os.fdopen(fd, "wb") as handle:
            handle.write(payload)
            handle.flush()
            os.fsync(handle.fileno())
        os.chmod(tmp, 0o644)  # mkstemp makes it 0600; keep the usual permissions
        os.replace(tmp, target)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise
    return target


def read_json_object(path: str | os.PathLike[str], what: str,
                     error: type[Exception] = ValueError) -> dict:
    """The JSON object in ``path`` (a ``what`` file, e.g. "scaler"); ``error`` saying
    that there is no such file, that it is not readable (corrupt, truncated, not UTF-8)
    or that it holds no object."""
    target = Path(path)
    try:
        data = json.loads(target.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise error(f"{target}: no such {what} file") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as reason:
        raise error(f"{target}: not a readable {what} file ({reason})") from None
    if not isinstance(data, dict):
        raise error(f"{target}: expected a JSON object in the {what} file")
    return data
