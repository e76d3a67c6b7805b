"""Files of a results folder appear whole or not at all."""

import os

__all__ = ["write_atomic"]


def write_atomic(path, data):
    """Write bytes or text to ``path`` (a :class:`pathlib.Path`) through a temporary file and a rename."""
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    with open(tmp, "wb") as fh:
        fh.write(data.encode("utf-8") if isinstance(data, str) else data)
    os.replace(tmp, path)
