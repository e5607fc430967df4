"""The one atomic file writer of the project: a crash or a ``kill -9`` leaves either the old file
or the new one, never half of one, and a failed write removes its temporary file.

>>> from pathlib import Path
>>> import tempfile
>>> p = Path(tempfile.mkdtemp()) / "out.txt"
>>> atomic_write(p, "hello\\n").read_text()
'hello\\n'
>>> atomic_write(p, lambda tmp: tmp.write_text("by a writer\\n")).read_text()
'by a writer\\n'
"""
from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path
from typing import Any, Callable, Union

Content = Union[bytes, str, Callable[[Path], Any]]


def atomic_write(path: str | os.PathLike, content: Content, mode: int = 0o644) -> Path:
    """Write ``content`` to ``path`` through a temporary file in the same folder, renamed into
    place. ``content``: bytes, text (UTF-8), or a function that writes the file at the path it is
    given (``df.to_parquet``, ``fig.savefig`` ...). ``mode``: the file's permissions (temporary
    files are private; results are meant to be shared)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, name = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp" + path.suffix)
    tmp = Path(name)
    try:
        if callable(content):
            os.close(fd)
            content(tmp)
        else:
            data = content.encode() if isinstance(content, str) else content
            with os.fdopen(fd, "wb") as fh:
                fh.write(data)
                fh.flush()
                os.fsync(fh.fileno())
        os.chmod(tmp, mode)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return path


def atomic_json(doc: Any, path: str | os.PathLike, sort_keys: bool = False, default=str) -> Path:
    """``doc`` as indented JSON, atomically (values JSON does not know go through ``default``)."""
    return atomic_write(path, json.dumps(doc, indent=2, sort_keys=sort_keys, default=default) + "\n")


def atomic_parquet(df, path: str | os.PathLike) -> Path:
    """A pandas DataFrame as Parquet (no index), atomically."""
    return atomic_write(path, lambda tmp: df.to_parquet(tmp, index=False))
