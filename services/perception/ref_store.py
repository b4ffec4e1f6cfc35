"""On-disk cache of SIFT reference descriptors (the perception node's ``RefStore``).

Building a class's references takes SIFT of six face textures, about a fifth of a second of
CPU per face here, in every perception process that verifies that class: every mission, every
replay. The descriptors depend only on the face's pixels and OpenCV's version
(``services.perception.core.verification.ref_key``), so they are computed once per machine
and kept as ``<key>.npz`` under ``$EIS_CACHE_DIR/sift-refs`` (default
``~/.cache/eis-testbed``). ``EIS_CACHE_DIR=`` (empty) turns the cache off.

A cache never changes a result and never stops the service: an entry that does not load or
has the wrong shape is logged, counted and recomputed (then rewritten); a directory that
cannot be written is logged once and the descriptors are simply not kept.
"""

from __future__ import annotations

import logging
import os
import tempfile
from collections import Counter
from pathlib import Path

import numpy as np

log = logging.getLogger("perception")

ENV = "EIS_CACHE_DIR"
SUBDIR = "sift-refs"


def default_dir() -> Path | None:
    """``$EIS_CACHE_DIR/sift-refs`` (None if the variable is set empty), else the user's
    cache directory."""
    root = os.environ.get(ENV)
    if root is not None:
        return Path(root) / SUBDIR if root else None
    return Path.home() / ".cache" / "eis-testbed" / SUBDIR


class DiskRefStore:
    """``RefStore`` backed by one ``.npz`` file per reference face."""

    def __init__(self, directory: Path) -> None:
        self.directory = Path(directory)
        self.counts: Counter = Counter()
        self._write_failed = False

    def _path(self, key: str) -> Path:
        return self.directory / f"{key}.npz"

    def get(self, key: str) -> tuple[np.ndarray, np.ndarray] | None:
        """The stored (points (N, 2), descriptors (N, 128)) float32, or None."""
        path = self._path(key)
        if not path.is_file():
            self.counts["miss"] += 1
            return None
        try:
            with np.load(path, allow_pickle=False) as data:
                pts, desc = data["pts"], data["desc"]
        except (OSError, ValueError, KeyError, EOFError) as exc:
            return self._bad(path, f"does not load ({exc})")
        if not (pts.dtype == np.float32 and desc.dtype == np.float32 and pts.ndim == 2
                and desc.ndim == 2 and pts.shape[1] == 2 and desc.shape[1] == 128
                and pts.shape[0] == desc.shape[0]):
            return self._bad(path, f"has shapes {pts.shape} {pts.dtype}, {desc.shape} "
                                   f"{desc.dtype}")
        self.counts["hit"] += 1
        return pts, desc

    def _bad(self, path: Path, why: str) -> None:
        self.counts["bad"] += 1
        log.error("SIFT reference cache entry %s %s: computing it again", path, why)
        return None

    def put(self, key: str, pts: np.ndarray, desc: np.ndarray) -> None:
        """Keep one face's descriptors (written to a temporary file, then renamed, so a
        concurrent reader sees the whole entry or none)."""
        tmp = None
        try:
            self.directory.mkdir(parents=True, exist_ok=True)
            fd, tmp = tempfile.mkstemp(dir=self.directory, suffix=".tmp")
            with os.fdopen(fd, "wb") as f:
                np.savez(f, pts=np.asarray(pts, np.float32), desc=np.asarray(desc, np.float32))
            os.replace(tmp, self._path(key))
            self.counts["stored"] += 1
        except OSError as exc:
            if tmp is not None:
                Path(tmp).unlink(missing_ok=True)
            self.counts["write_error"] += 1
            if not self._write_failed:
                self._write_failed = True
                log.warning("SIFT reference cache %s not writable (%s): references are "
                            "computed in every process", self.directory, exc)


def default_store() -> DiskRefStore | None:
    """The node's store (None when the cache is turned off)."""
    directory = default_dir()
    return DiskRefStore(directory) if directory is not None else None
