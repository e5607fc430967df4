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


class AtomicTarget:
    """A temporary file beside ``path`` (``.tmp``) that ``commit()`` renames into place and
    ``discard()`` removes; as a context manager, it commits when the block succeeds. For writers
    that fill a file over many calls (streaming); ``atomic_write`` is the one-call form."""

    def __init__(self, path: str | os.PathLike, mode: int = 0o644):
        self.path, self.mode = Path(path), mode
        self.path.parent.mkdir(parents=True, exist_ok=True)
        fd, name = tempfile.mkstemp(
            dir=self.path.parent, prefix=f".{self.path.name}.", suffix=".tmp" + self.path.suffix
        )
        os.close(fd)
        self.tmp = Path(name)

    def commit(self) -> Path:
        os.chmod(self.tmp, self.mode)  # temporary files are private; results are meant to be shared
        os.replace(self.tmp, self.path)
        return self.path

    def discard(self) -> None:
        self.tmp.unlink(missing_ok=True)

    def __enter__(self) -> Path:
        return self.tmp

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            self.commit()
        else:
            self.discard()


def atomic_write(path: str | os.PathLike, content: Content, mode: int = 0o644) -> Path:
    """Write ``content`` to ``path`` through a temporary file in the same folder, renamed into
    place. ``content``: bytes, text (UTF-8), or a function that writes the file at the path it is
    given (``df.to_parquet``, ``fig.savefig`` ...). ``mode``: the file's permissions."""
    target = AtomicTarget(path, mode)
    with target as tmp:
        if callable(content):
            content(tmp)
        else:
            with open(tmp, "wb") as fh:
                fh.write(content.encode() if isinstance(content, str) else content)
                fh.flush()
                os.fsync(fh.fileno())
    return target.path


def atomic_json(doc: Any, path: str | os.PathLike, sort_keys: bool = False, default=str) -> Path:
    """``doc`` as indented JSON, atomically (values JSON does not know go through ``default``)."""
    return atomic_write(path, json.dumps(doc, indent=2, sort_keys=sort_keys, default=default) + "\n")


def atomic_parquet(df, path: str | os.PathLike) -> Path:
    """A pandas DataFrame as Parquet (no index), atomically."""
    return atomic_write(path, lambda tmp: df.to_parquet(tmp, index=False))
