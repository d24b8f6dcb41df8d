"""A sweep's store: every finished chunk written at once, so an interrupted sweep resumes.

A store is a directory with ``manifest.json`` (the experiment, the base config, the grid points and
the seed, and a hash of them) and one file per finished chunk (``p<point>_r<start>-<stop>``), in
Parquet when ``pyarrow`` is installed and as a pandas pickle otherwise. A chunk is written to a
temporary name and renamed, so a killed sweep never leaves half a chunk. Opening a store written by
a different sweep (another experiment, base, grid or seed) raises :class:`StoreMismatchError`
rather than mixing the two.
"""

from __future__ import annotations

import hashlib
import json
import os
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np

from .._docs import fill_doc
from ..errors import ParameterRangeError

__all__ = ["SweepStore", "StoreMismatchError"]


class StoreMismatchError(ParameterRangeError):
    """The store holds the chunks of a different sweep."""


def _jsonable(v: Any) -> Any:
    if isinstance(v, (list, tuple)):
        return [_jsonable(x) for x in v]
    if isinstance(v, dict):
        return {str(k): _jsonable(x) for k, x in v.items()}
    if isinstance(v, np.ndarray):  # e.g. the vehicle experiment's Q and R
        return _jsonable(v.tolist())
    if hasattr(v, "item") and callable(v.item):
        return v.item()
    if isinstance(v, (int, float, str, bool)) or v is None:
        return v
    return repr(v)


class SweepStore:
    """The chunk files of one sweep in ``path`` (module docstring).

    Parameters
    ----------
    path : str or os.PathLike
        The store's directory (created when missing).
    experiment : str
        The experiment's name.
    base : dataclass
        The base config of the sweep.
    points : list of dict
        The grid points.
    seed : int
        Master seed.
    """

    def __init__(
        self, path: str | os.PathLike, experiment: str, base: Any, points: list[dict[str, Any]], seed: int
    ) -> None:
        if not str(path):
            raise ParameterRangeError("store must be a non-empty directory path")
        self.path = Path(path)
        self.key = {
            "experiment": experiment,
            "base": _jsonable(asdict(base)),
            "points": _jsonable(points),
            "seed": int(seed),
        }
        digest = hashlib.sha256(json.dumps(self.key, sort_keys=True).encode()).hexdigest()
        manifest = self.path / "manifest.json"
        if manifest.exists():
            old = json.loads(manifest.read_text())
            if old.get("hash") != digest:
                raise StoreMismatchError(
                    f"the store {self.path} holds a different sweep "
                    f"(experiment {old.get('key', {}).get('experiment')!r}, "
                    f"another base config, grid or seed): use a new store directory"
                )
        else:
            self.path.mkdir(parents=True, exist_ok=True)
            tmp = manifest.with_suffix(".tmp")
            tmp.write_text(json.dumps({"hash": digest, "key": self.key}, indent=2))
            os.replace(tmp, manifest)
        try:
            import pyarrow  # noqa: F401

            self.suffix = ".parquet"
        except ImportError:
            self.suffix = ".pkl"

    def _file(self, point: int, start: int, stop: int) -> Path:
        return self.path / f"p{point:05d}_r{start}-{stop}{self.suffix}"

    @fill_doc
    def has(self, point: int, start: int, stop: int) -> bool:
        """True when the chunk is stored.

        Parameters
        ----------
        {chunk_key}
        """
        return self._file(point, start, stop).exists()

    @fill_doc
    def save(self, point: int, start: int, stop: int, table: Any) -> None:
        """Write one chunk atomically.

        Parameters
        ----------
        {chunk_key}
        table : pandas.DataFrame
            The chunk's per-run rows.
        """
        f = self._file(point, start, stop)
        tmp = f.with_name(f.name + ".tmp")
        if self.suffix == ".parquet":
            table.to_parquet(tmp, index=False)
        else:
            table.to_pickle(tmp)
        os.replace(tmp, f)

    @fill_doc
    def load(self, point: int, start: int, stop: int) -> Any:
        """Read one chunk.

        Parameters
        ----------
        {chunk_key}
        """
        import pandas as pd

        f = self._file(point, start, stop)
        return pd.read_parquet(f) if self.suffix == ".parquet" else pd.read_pickle(f)
