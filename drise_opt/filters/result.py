"""What a filter step returns, and the stacked, immutable result of a run (single or batched)."""

from __future__ import annotations

import contextlib
import html
import json
import zipfile
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np

from ..errors import DimensionError, ParameterRangeError, ResultFileError

if TYPE_CHECKING:  # pragma: no cover
    import pandas
    import xarray

__all__ = ["StepOutput", "EstimationResult", "RESULT_FIELDS", "estimator_config"]


class StepOutput(NamedTuple):
    """What one measurement update returns; build it by keyword.

    In the kernels every array has a leading batch axis: ``x`` (B, n), ``d`` (B, p), ``innovation``
    and ``normalized_innovation`` (B, l), ``n_clipped`` (B,); the covariance-side fields ``P``
    (Bp, n, n), ``Pd`` (Bp, p, p), ``S_rank`` and ``S_min_eig`` (Bp,) have ``Bp = 1`` when the
    covariance is shared by every trial of the batch. :meth:`~drise_opt.filters.Estimator.step`
    of an unbatched estimator returns them without the batch axis.

    ``normalized_innovation`` is the whitened innovation; when it has fewer than l entries (``S_k``
    singular or rows missing) it is NaN-padded at the end. Missing rows are NaN in
    ``innovation``. ``d`` and ``Pd`` have ``p = 0`` for filters without unknown input and are NaN
    when the update was skipped (missing rows broke the rank condition).

    Attributes
    ----------
    x, P : ndarray
        The new estimate ``x_hat_k`` and its covariance ``P_k``.
    innovation, normalized_innovation : ndarray
        ``s_k`` and the whitened innovation.
    d, Pd : ndarray or None
        ``d_hat_{k-1}`` and ``P^d_{k-1}``.
    n_clipped, S_rank, S_min_eig : ndarray or number
        The diagnostics of the step.
    """

    x: np.ndarray
    P: np.ndarray
    innovation: np.ndarray
    normalized_innovation: np.ndarray
    d: np.ndarray | None = None
    Pd: np.ndarray | None = None
    n_clipped: np.ndarray | int = 0  #: entries of the normalised innovation that psi clipped
    S_rank: np.ndarray | int = 0  #: numerical rank of the innovation matrix S_k used (0: no update)
    S_min_eig: np.ndarray | float = np.nan  #: smallest eigenvalue of S_k before truncation (NaN: not computed)


#: Fields of a result that ``keep=`` can select (in this order).
RESULT_FIELDS = ("x", "P", "d", "Pd", "innovation", "normalized_innovation", "n_clipped", "S_rank", "S_min_eig")
_INT_FIELDS = ("n_clipped", "S_rank")
#: Descriptive fields of a result (not arrays): kept by save/load, left out of ``to_dict``.
_META_FIELDS = ("config", "version")
#: Keys under which save() writes the descriptive fields into the ``.npz`` file.
_CONFIG_KEY, _VERSION_KEY = "config_json", "drise_opt_version"
#: Vector fields and the name of their component axis (xarray dimension, dataframe column prefix).
_VECTOR_AXES = {"x": "state", "d": "input", "innovation": "output", "normalized_innovation": "output"}
_MATRIX_AXES = {"P": "state", "Pd": "input"}
_STEP_FIELDS = ("n_clipped", "S_rank", "S_min_eig")


def _jsonable(value: Any) -> Any:
    """``value`` as plain JSON types (arrays as nested lists, unknown objects as their ``repr``)."""
    if isinstance(value, Mapping):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return _jsonable(value.tolist())
    if isinstance(value, np.generic):
        return value.item()
    if value is None or isinstance(value, (bool, int, float, str)):
        return value
    return repr(value)


def estimator_config(estimator: Any) -> dict[str, Any]:
    """A JSON-ready description of an estimator: what :meth:`EstimationResult.save` records.

    Parameters
    ----------
    estimator : Estimator
        Any estimator object (:class:`~drise_opt.filters.Estimator` or an extended filter). What it
        exposes is read, nothing is required: its class, ``method``, the options its kernel runs with
        (the floats or per-trial arrays of ``theta2x``, ``theta2v``, ``K``, ``i_min``, ``whitening``,
        ``form``, ...), the ``repr`` of its ambiguity sets and the system's dimensions.

    Returns
    -------
    dict
        Keys ``estimator``, ``method``, ``parameters`` and, where available, ``sets``, ``system``
        (``n``, ``l``, ``m``, ``p``) and ``batch_size``.
    """
    cfg: dict[str, Any] = {
        "estimator": type(estimator).__name__,
        "method": str(getattr(estimator, "method", type(estimator).__name__)),
        "parameters": _jsonable(dict(getattr(estimator, "_params", None) or {})),
    }
    sets = {
        name: repr(getattr(estimator, name))
        for name in ("state_set", "noise_set", "contamination")
        if getattr(estimator, name, None) is not None
    }
    if sets:
        cfg["sets"] = sets
    system = getattr(estimator, "system", None)
    if system is not None and all(hasattr(system, a) for a in ("n", "l", "m", "p")):
        cfg["system"] = {a: int(getattr(system, a)) for a in ("n", "l", "m", "p")}
    with contextlib.suppress(DimensionError):  # inconsistent batch sizes: the estimator itself refuses to run
        cfg["batch_size"] = getattr(estimator, "batch_size", None)
    return cfg


def _package_version() -> str:
    from .. import __version__

    return str(__version__)


@dataclass(frozen=True)
class EstimationResult:
    """Stacked outputs of ``run`` (arrays are read-only).

    Time convention: row ``i`` (along the time axis) holds ``x_hat_{i+1}``, ``P_{i+1}`` (after the
    update with ``y_{i+1}``, which is row ``i`` of ``Y``) and ``d_hat_i``, ``P^d_i`` (the unknown
    input that acted between times ``i`` and ``i + 1``).

    A batched run has a leading trial axis on every array: ``x`` (B, N, n) and so on; an unbatched
    run has none. Fields not kept (``run(..., keep=...)``) are ``None``. A covariance that is
    shared by every trial (same system and parameters, no per-trial missing rows) is stored once
    and exposed as a read-only broadcast view.

    Attributes
    ----------
    method : str
        Name of the estimator ("KF", "ISE", "DRE", "DRISE", ...).
    x : ndarray, shape ([B,] N, n)
    P : ndarray, shape ([B,] N, n, n)
    d : ndarray, shape ([B,] N, p)
    Pd : ndarray, shape ([B,] N, p, p)
    innovation : ndarray, shape ([B,] N, l)
    normalized_innovation : ndarray, shape ([B,] N, l)
    n_clipped : ndarray of int, shape ([B,] N)
    S_rank : ndarray of int, shape ([B,] N)
    S_min_eig : ndarray, shape ([B,] N)
    failed_step : ndarray of int, shape ([B])
        Time step ``k`` at which a trial failed numerically (its rows from there on are NaN), or
        ``-1``. Failures are recorded only with ``run(..., on_failure="record")``.
    failure : ndarray of str, shape ([B])
        The error of a failed trial (type and message), ``""`` otherwise.
    config : dict or None
        What produced the result, as :func:`estimator_config` describes it (``None`` when unknown,
        for example a file saved before configurations were recorded). Set it with
        :meth:`with_config` or ``save(path, estimator=...)``.
    version : str or None
        The drise_opt version that saved the result (``None`` until saved, or for an old file).

    Notes
    -----
    ``repr`` is one line of shapes and failures, whatever the length of the run; in a notebook
    the result shows as a small HTML table (``_repr_html_``). :meth:`to_dataframe` and
    :meth:`to_xarray` give the arrays with named axes.
    """

    method: str
    x: np.ndarray | None
    P: np.ndarray | None
    d: np.ndarray | None
    Pd: np.ndarray | None
    innovation: np.ndarray | None
    normalized_innovation: np.ndarray | None
    n_clipped: np.ndarray | None
    S_rank: np.ndarray | None
    S_min_eig: np.ndarray | None
    failed_step: np.ndarray
    failure: np.ndarray
    config: dict[str, Any] | None = field(default=None, compare=False)
    version: str | None = field(default=None, compare=False)

    def __post_init__(self) -> None:
        if self.config is not None and not isinstance(self.config, Mapping):
            raise ParameterRangeError(f"config must be a mapping or None, got {type(self.config).__name__}")
        if self.version is not None and not isinstance(self.version, str):
            raise ParameterRangeError(f"version must be a str or None, got {type(self.version).__name__}")
        for name in RESULT_FIELDS + ("failed_step", "failure"):
            value = getattr(self, name)
            if value is None:
                continue
            arr = np.asarray(value)
            if arr is value and not arr.flags.writeable:
                continue  # already read-only (e.g. a broadcast view of a shared covariance)
            arr = np.array(arr)
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)
        fs = np.asarray(self.failed_step)
        if np.asarray(self.failure).shape != fs.shape:
            raise DimensionError(
                f"failure must have the shape of failed_step {fs.shape}, got {np.asarray(self.failure).shape}"
            )
        lead = fs.shape
        for name in RESULT_FIELDS:
            arr = getattr(self, name)
            if arr is not None and arr.shape[: len(lead)] != lead:
                raise DimensionError(f"{name} must start with the batch shape {lead}, got shape {arr.shape}")
        steps = {getattr(self, n).shape[len(lead)] for n in RESULT_FIELDS if getattr(self, n) is not None}
        if len(steps) > 1:
            raise DimensionError(f"the fields of a result must have the same number of steps, got {sorted(steps)}")
        self._check_sizes(len(lead))

    def _check_sizes(self, lead: int) -> None:
        """``P`` is (.., n, n) for ``x`` (.., n), ``Pd`` (.., p, p) for ``d``, the diagnostics per step."""
        want = {
            "x": 1,
            "P": 2,
            "d": 1,
            "Pd": 2,
            "innovation": 1,
            "normalized_innovation": 1,
            "n_clipped": 0,
            "S_rank": 0,
            "S_min_eig": 0,
        }
        for name, extra in want.items():
            arr = getattr(self, name)
            if arr is not None and arr.ndim != lead + 1 + extra:
                raise DimensionError(f"{name} must have {lead + 1 + extra} dimensions, got shape {arr.shape}")
        for vec, mat in (("x", "P"), ("d", "Pd")):
            v, M = getattr(self, vec), getattr(self, mat)
            if v is not None and M is not None and M.shape[-2:] != (v.shape[-1],) * 2:
                raise DimensionError(
                    f"{mat} must be ({v.shape[-1]}, {v.shape[-1]}) per step for {vec} of "
                    f"size {v.shape[-1]}, got {M.shape[-2:]}"
                )
        if (
            self.innovation is not None
            and self.normalized_innovation is not None
            and self.innovation.shape != self.normalized_innovation.shape
        ):
            raise DimensionError(
                "innovation and normalized_innovation must have the same shape, got "
                f"{self.innovation.shape} and {self.normalized_innovation.shape}"
            )

    @property
    def batch_size(self) -> int | None:
        """Number of trials B of a batched run, ``None`` for a single trajectory."""
        return None if self.failed_step.ndim == 0 else int(self.failed_step.shape[0])

    @property
    def n_steps(self) -> int:
        """Number of filter steps N."""
        lead = self.failed_step.ndim
        for name in RESULT_FIELDS:
            arr = getattr(self, name)
            if arr is not None:
                return int(arr.shape[lead])
        return 0

    @property
    def failed(self) -> np.ndarray:
        """True for the trials that failed (shape ``([B])``)."""
        return self.failed_step >= 0

    def trial(self, b: int) -> EstimationResult:
        """The unbatched result of trial ``b`` of a batched run.

        Parameters
        ----------
        b : int
            Index of the trial, ``0 <= b < B``.
        """
        if self.batch_size is None:
            raise DimensionError("trial() needs a batched result; this one is a single trajectory")
        kw: dict[str, Any] = {n: (None if getattr(self, n) is None else getattr(self, n)[b]) for n in RESULT_FIELDS}
        return EstimationResult(
            self.method,
            failed_step=self.failed_step[b],
            failure=self.failure[b],
            config=self.config,
            version=self.version,
            **kw,
        )

    def with_config(self, config: Mapping[str, Any] | Any) -> EstimationResult:
        """The same result carrying a configuration.

        Parameters
        ----------
        config : Mapping or Estimator
            A mapping of JSON-ready values (arrays become lists), or the estimator that produced
            the result (described by :func:`estimator_config`).

        Returns
        -------
        EstimationResult
            A new result; the arrays are shared, not copied.
        """
        cfg = _jsonable(dict(config)) if isinstance(config, Mapping) else estimator_config(config)
        kw = {f.name: getattr(self, f.name) for f in fields(self)}
        kw["config"] = cfg
        return EstimationResult(**kw)

    def to_dict(self) -> dict[str, object]:
        """Plain dict of ``method``, the arrays and the failures (arrays are writable copies; fields
        not kept are ``None``). ``config`` and ``version`` are not included (see the attributes)."""
        return {
            f.name: (
                np.array(getattr(self, f.name))
                if f.name != "method" and getattr(self, f.name) is not None
                else getattr(self, f.name)
            )
            for f in fields(self)
            if f.name not in _META_FIELDS
        }

    # -- notebook views ------------------------------------------------------------------------
    def _failure_summary(self) -> str:
        failed = np.atleast_1d(self.failed)
        if not failed.any():
            return "none"
        first = int(np.flatnonzero(failed)[0])
        step = int(np.atleast_1d(self.failed_step)[first])
        text = str(np.atleast_1d(self.failure)[first]).splitlines()[0] if np.atleast_1d(self.failure)[first] else ""
        if len(text) > 60:
            text = text[:57] + "..."
        if self.batch_size is None:
            return f"at step {step}: {text}" if text else f"at step {step}"
        where = f"{int(failed.sum())}/{failed.size} (first: trial {first} at step {step}"
        return f"{where}: {text})" if text else f"{where})"

    def __repr__(self) -> str:
        shapes = ", ".join(f"{n}={getattr(self, n).shape}" for n in RESULT_FIELDS if getattr(self, n) is not None)
        batch = "" if self.batch_size is None else f"B={self.batch_size}, "
        return (
            f"EstimationResult(method={self.method!r}, {batch}N={self.n_steps}, {shapes}, "
            f"failures={self._failure_summary()})"
        )

    def _repr_html_(self) -> str:
        esc = html.escape
        head = [
            ("method", self.method),
            ("steps N", str(self.n_steps)),
            ("trials B", "single trajectory" if self.batch_size is None else str(self.batch_size)),
            ("failures", self._failure_summary()),
        ]
        if self.config is not None:
            prm = self.config.get("parameters", {})
            text = ", ".join(f"{k}={v}" for k, v in prm.items()) if isinstance(prm, Mapping) else str(prm)
            head.append(("configuration", f"{self.config.get('estimator', '?')}({text[:200]})"))
        if self.version is not None:
            head.append(("drise_opt version", self.version))
        rows = "".join(
            f"<tr><th style='text-align:left'>{esc(k)}</th><td colspan='3'>{esc(v)}</td></tr>" for k, v in head
        )
        rows += "<tr><th style='text-align:left'>field</th><th>shape</th><th>dtype</th><th>finite</th></tr>"
        for n in RESULT_FIELDS:
            a = getattr(self, n)
            if a is None:
                continue
            finite = f"{np.isfinite(a).mean():.0%}" if a.size else "-"
            rows += (
                f"<tr><td>{esc(n)}</td><td>{esc(str(a.shape))}</td><td>{esc(str(a.dtype))}</td><td>{finite}</td></tr>"
            )
        return f"<table><caption>EstimationResult</caption>{rows}</table>"

    def to_dataframe(self, fields: Sequence[str] | None = None) -> pandas.DataFrame:
        """The result as a tidy table: one row per trial and step, one column per component.

        Parameters
        ----------
        fields : sequence of str, optional
            Which of :data:`RESULT_FIELDS` to include (default: every field kept). A vector field
            gives one column per component (``x_0``, ``x_1``, ...; ``d_j``; ``innovation_j``), a
            covariance its diagonal (``P_00``, ``P_11``, ...; ``Pd_00``), a diagnostic one column.

        Returns
        -------
        pandas.DataFrame
            Columns ``trial`` (0 for a single trajectory), ``step`` (the filter step ``k = i + 1``
            of row ``i``: ``x_hat_k``, ``P_k``, ``d_hat_{k-1}``), ``failed`` (the trial has failed
            at or before this step), then the requested components.
        """
        import pandas as pd

        names = self._select(fields)
        B, N = self.batch_size, self.n_steps
        nb = 1 if B is None else B
        cols: dict[str, np.ndarray] = {
            "trial": np.repeat(np.arange(nb), N),
            "step": np.tile(np.arange(1, N + 1), nb),
        }
        fs = np.atleast_1d(self.failed_step)
        cols["failed"] = ((fs[:, None] >= 0) & (cols["step"].reshape(nb, N) >= fs[:, None])).reshape(-1)
        for n in names:
            a = getattr(self, n)
            a = a[None] if B is None else a
            if n in _VECTOR_AXES:
                for j in range(a.shape[-1]):
                    cols[f"{n}_{j}"] = a[..., j].reshape(-1)
            elif n in _MATRIX_AXES:
                for j in range(a.shape[-1]):
                    cols[f"{n}_{j}{j}"] = a[..., j, j].reshape(-1)
            else:
                cols[n] = a.reshape(-1)
        return pd.DataFrame(cols)

    def to_xarray(self, fields: Sequence[str] | None = None) -> xarray.Dataset:
        """The result as an :class:`xarray.Dataset` with named dimensions (needs xarray).

        Parameters
        ----------
        fields : sequence of str, optional
            Which of :data:`RESULT_FIELDS` to include (default: every field kept).

        Returns
        -------
        xarray.Dataset
            Dimensions ``trial`` (batched runs only), ``step`` (coordinate ``k = i + 1``), ``state``
            (and ``state_col`` for ``P``), ``input`` (``input_col``), ``output``; the attributes hold
            ``method``, the JSON of ``config`` and ``version`` where known, and the variables
            ``failed_step`` and ``failure`` per trial.

        Raises
        ------
        ImportError
            xarray is not installed (``pip install "drise-opt[dask]"`` brings it).
        """
        try:
            import xarray as xr
        except ImportError as err:  # pragma: no cover - depends on the environment
            raise ImportError("to_xarray() needs xarray (pip install 'drise-opt[dask]')") from err
        names = self._select(fields)
        lead = () if self.batch_size is None else ("trial",)
        data: dict[str, Any] = {}
        for n in names:
            a = getattr(self, n)
            if n in _VECTOR_AXES:
                dims = lead + ("step", _VECTOR_AXES[n])
            elif n in _MATRIX_AXES:
                dims = lead + ("step", _MATRIX_AXES[n], _MATRIX_AXES[n] + "_col")
            else:
                dims = lead + ("step",)
            data[n] = (dims, np.asarray(a))
        data["failed_step"] = (lead, np.asarray(self.failed_step))
        data["failure"] = (lead, np.asarray(self.failure, dtype=str))
        coords: dict[str, Any] = {"step": np.arange(1, self.n_steps + 1)}
        if lead:
            coords["trial"] = np.arange(self.batch_size or 0)
        attrs: dict[str, Any] = {"method": self.method}
        if self.config is not None:
            attrs["config"] = json.dumps(self.config)
        if self.version is not None:
            attrs["drise_opt_version"] = self.version
        return xr.Dataset(data, coords=coords, attrs=attrs)

    def _select(self, names: Sequence[str] | None) -> list[str]:
        kept = [n for n in RESULT_FIELDS if getattr(self, n) is not None]
        if names is None:
            return kept
        if isinstance(names, str):
            names = [names]
        bad = [n for n in names if n not in kept]
        if bad:
            raise ParameterRangeError(f"fields must name fields this result kept {kept}, got {bad}")
        return list(names)

    # -- files -----------------------------------------------------------------------------
    def save(self, path: str | Path, *, estimator: Any = None) -> None:
        """Write the result to a ``.npz`` file (fields not kept are not written).

        Parameters
        ----------
        path : str or Path
            The file (numpy adds ``.npz`` when it is missing).
        estimator : Estimator, optional
            The estimator that produced the result; its configuration (:func:`estimator_config`)
            is written instead of the result's own ``config``.

        Notes
        -----
        Besides the arrays the file holds ``config_json`` (the configuration as JSON, when known)
        and ``drise_opt_version`` (the version that wrote it), all readable with
        ``numpy.load(path, allow_pickle=False)``.
        """
        d: dict[str, Any] = {k: v for k, v in self.to_dict().items() if v is not None}
        d["method"] = np.asarray(self.method, dtype=str)
        d["failure"] = np.asarray(self.failure, dtype=str)
        config = estimator_config(estimator) if estimator is not None else self.config
        if config is not None:
            d[_CONFIG_KEY] = np.asarray(json.dumps(_jsonable(dict(config))), dtype=str)
        d[_VERSION_KEY] = np.asarray(_package_version(), dtype=str)
        np.savez(path, **d)

    @classmethod
    def load(cls, path: str | Path) -> EstimationResult:
        """Read a result written by :meth:`save`.

        Parameters
        ----------
        path : str or Path
            A file written by :meth:`save`. Files written before the configuration and the version
            were recorded load with ``config`` and ``version`` ``None``.

        Returns
        -------
        EstimationResult
            The saved result, with its ``config`` and ``version``.

        Raises
        ------
        ResultFileError
            The file is not a saved result (not an ``.npz`` file, truncated, no ``method`` or no
            field, or fields whose shapes do not fit together). ``FileNotFoundError`` if absent.
        """
        try:
            with np.load(path, allow_pickle=False) as z:
                if not hasattr(z, "files"):
                    raise ResultFileError(f"{path} is a single .npy array, not a saved EstimationResult (.npz)")
                kw: dict[str, Any] = {
                    f.name: (z[f.name] if f.name in z.files else None)
                    for f in fields(cls)
                    if f.name not in _META_FIELDS
                }
                if _CONFIG_KEY in z.files:
                    kw["config"] = json.loads(str(z[_CONFIG_KEY]))
                if _VERSION_KEY in z.files:
                    kw["version"] = str(z[_VERSION_KEY])
        except FileNotFoundError:
            raise
        except (OSError, EOFError, zipfile.BadZipFile, ValueError) as err:  # JSONDecodeError is a ValueError
            if isinstance(err, ResultFileError):
                raise
            raise ResultFileError(
                f"{path} is not a readable saved EstimationResult ({type(err).__name__}: {err})"
            ) from None
        if kw["method"] is None or all(kw[n] is None for n in RESULT_FIELDS):
            raise ResultFileError(f"{path} is not a saved EstimationResult: it has no 'method' or no result field")
        kw["method"] = str(kw["method"])
        if kw["failed_step"] is None:  # written before per-trial status existed
            lead = kw["x"].ndim - 2 if kw["x"] is not None else 0
            failed = np.full(kw["x"].shape[:lead], -1) if lead else np.asarray(-1)
            kw["failed_step"], kw["failure"] = failed, np.full(failed.shape, "")
        try:
            return cls(**kw)
        except DimensionError as err:
            raise ResultFileError(f"{path} holds an inconsistent result: {err}") from None
