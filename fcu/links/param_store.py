"""The parameter file on disk, for MAV_CMD_PREFLIGHT_STORAGE (the ground link's I/O).

The ground link's parameter protocol is sans I/O: it gets a store with ``read() -> str``
and ``write(text)``, both raising OSError, and this is the one that touches the disk.
"""

from __future__ import annotations

import os


class FileParamStore:
    """A QGroundControl-format parameter file at ``path``."""

    def __init__(self, path: str | os.PathLike) -> None:
        self.path = os.fspath(path)

    def __repr__(self) -> str:
        return f"FileParamStore({self.path!r})"

    def __str__(self) -> str:
        return self.path

    def read(self) -> str:
        with open(self.path) as f:
            return f.read()

    def write(self, text: str) -> None:
        """Atomically: a temporary file beside it, then os.replace (never a half-written file)."""
        tmp = f"{self.path}.tmp"
        try:
            with open(tmp, "w") as f:
                f.write(text)
            os.replace(tmp, self.path)
        except OSError:
            try:
                os.unlink(tmp)
            except OSError:
                pass  # nothing was created: the original error is the one to report
            raise
