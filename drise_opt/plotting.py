"""Plotting functions: each takes data (and optionally an Axes) and returns a matplotlib Figure.

Nothing is shown or saved here; call ``fig.savefig(...)`` on the result.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

__all__ = [
    "plot_state_errors",
    "plot_input_errors",
    "plot_covariance_traces",
    "plot_trajectories",
    "plot_error_envelopes",
]


def _axes_grid(n: int, axes=None, sharex=True, width=7.0, height=1.8):
    import matplotlib.pyplot as plt

    if axes is None:
        fig, axes = plt.subplots(n, 1, sharex=sharex, figsize=(width, height * n + 0.6), squeeze=False)
        axes = axes[:, 0]
    else:
        axes = np.atleast_1d(axes)
        fig = axes[0].figure
    return fig, axes


def plot_state_errors(
    t: np.ndarray,
    errors: Mapping[str, np.ndarray],
    labels: Sequence[str] | None = None,
    axes=None,
    title: str = "State estimation errors",
    xlabel: str = "time [s]",
):
    """One panel per state component, one line per method.

    Parameters
    ----------
    t : ndarray, shape (N,)
    errors : mapping name -> ndarray, shape (N, n)
        Estimation errors ``x - x_hat`` (angles already wrapped by the caller).
    labels : sequence of str, optional
        Component labels (with units).
    """
    n = next(iter(errors.values())).shape[1]
    fig, axes = _axes_grid(n, axes)
    for name, e in errors.items():
        for i in range(n):
            axes[i].plot(t, e[:, i], lw=0.9, label=name)
    for i in range(n):
        axes[i].set_ylabel(labels[i] if labels else f"x[{i}]")
        axes[i].grid(alpha=0.3)
    axes[-1].set_xlabel(xlabel)
    axes[0].legend(ncol=len(errors), fontsize="small", loc="upper right")
    axes[0].set_title(title)
    fig.tight_layout()
    return fig


def plot_input_errors(
    t: np.ndarray,
    errors: Mapping[str, np.ndarray],
    labels: Sequence[str] | None = None,
    axes=None,
    title: str = "Unknown-input estimation errors",
    xlabel: str = "time [s]",
):
    """Unknown-input errors ``d - d_hat`` per component (like the paper's Fig. 4)."""
    return plot_state_errors(t, errors, labels, axes, title, xlabel)


def _trace(a: np.ndarray) -> np.ndarray:
    a = np.asarray(a, dtype=float)
    return np.trace(a, axis1=1, axis2=2) if a.ndim == 3 else a


def plot_covariance_traces(
    t: np.ndarray,
    P: Mapping[str, np.ndarray],
    Pd: Mapping[str, np.ndarray] | None = None,
    axes=None,
    logy: bool = True,
    t_d: np.ndarray | None = None,
    xlabel: str = "time [s]",
):
    """Traces of state covariances (and, if given, input covariances), like the paper's Fig. 5.

    Parameters
    ----------
    t : ndarray, shape (N,)
    P : mapping name -> ndarray, shape (N, n, n) (covariances) or (N,) (traces)
    Pd : mapping name -> ndarray, shape (M, p, p) or (M,), optional
    t_d : ndarray, shape (M,), optional
        Times of ``Pd`` (default ``t``).
    """
    panels = 1 + (Pd is not None and len(Pd) > 0)
    fig, axes = _axes_grid(panels, axes, height=2.4)
    for name, Pk in P.items():
        axes[0].plot(t, _trace(Pk), lw=1.0, label=name)
    axes[0].set_ylabel(r"$\mathrm{tr}\,P^x_k$")
    if Pd is not None and panels == 2:
        td = t if t_d is None else t_d
        for name, Pk in Pd.items():
            axes[1].plot(td, _trace(Pk), lw=1.0, label=name)
        axes[1].set_ylabel(r"$\mathrm{tr}\,P^d_k$")
        axes[1].legend(fontsize="small")
    for ax in axes:
        ax.grid(alpha=0.3)
        if logy:
            ax.set_yscale("log")
    axes[0].legend(fontsize="small")
    axes[0].set_title("Covariance traces")
    axes[-1].set_xlabel(xlabel)
    fig.tight_layout()
    return fig


def plot_trajectories(
    reference_xy: np.ndarray,
    trajectories: Mapping[str, np.ndarray],
    ax=None,
    title: str = "Trajectory tracking in the X-Y plane",
):
    """X-Y paths driven by each method's closed loop against the reference (the paper's Fig. 3).

    Parameters
    ----------
    reference_xy : ndarray, shape (M, 2)
    trajectories : mapping name -> ndarray, shape (N, 2)
    """
    import matplotlib.pyplot as plt

    if ax is None:
        fig, ax = plt.subplots(figsize=(6.5, 5.5))
    else:
        fig = ax.figure
    ax.plot(reference_xy[:, 0], reference_xy[:, 1], "k--", lw=1.2, label="reference")
    for name, xy in trajectories.items():
        ax.plot(xy[:, 0], xy[:, 1], lw=1.0, label=name)
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("X [m]")
    ax.set_ylabel("Y [m]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize="small")
    ax.set_title(title)
    fig.tight_layout()
    return fig


#: Line styles that keep methods apart where their curves coincide (e.g. DRISE and ISE).
_STYLES = (
    {"ls": "-", "lw": 1.6},
    {"ls": "--", "lw": 1.3},
    {"ls": ":", "lw": 1.8},
    {"ls": "-.", "lw": 1.2},
    {"ls": (0, (5, 1, 1, 1, 1, 1)), "lw": 1.0},
)


def plot_error_envelopes(
    t: np.ndarray,
    norms: Mapping[str, np.ndarray],
    *,
    reference: str | None = None,
    ylabel: str = r"$\|x_k - \hat x_k\|$",
    band: tuple[float, float] = (10.0, 90.0),
    title: str = "Estimation error over runs",
    xlabel: str = "time [s]",
    logy: bool = True,
    window: int = 1,
):
    """Median and percentile band over runs of an error norm per method, and paired differences.

    Parameters
    ----------
    t : ndarray, shape (N,)
    norms : mapping name -> ndarray, shape (R, N)
        Per run and step an error norm (NaN where a run failed; those values are left out).
    reference : str, optional
        A method of ``norms``: a second panel shows, per method, the median over runs of the
        PAIRED difference ``norm_method - norm_reference`` (same noise in each run) with its band.
    band : (float, float)
        Percentiles of the shaded band.
    window : int
        If > 1, each run's norm is first replaced by its moving RMS over ``window`` steps (centred),
        so that the curves show the error level rather than the step-to-step noise.
    """
    import warnings

    if window > 1:
        ker = np.ones(int(window)) / int(window)
        norms = {
            m: np.sqrt(np.apply_along_axis(lambda r: np.convolve(r * r, ker, mode="same"), 1, np.asarray(a)))
            for m, a in norms.items()
        }

    panels = 1 + (reference is not None)
    fig, axes = _axes_grid(panels, height=2.8, width=7.5)
    lo, hi = band
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN columns (every run failed)
        for i, (name, a) in enumerate(norms.items()):
            st = _STYLES[i % len(_STYLES)]
            color = f"C{i % 10}"
            med = np.nanmedian(a, axis=0)
            axes[0].plot(t, med, label=f"{name} (median)", color=color, **st)
            axes[0].fill_between(
                t, np.nanpercentile(a, lo, axis=0), np.nanpercentile(a, hi, axis=0), color=color, alpha=0.12, lw=0
            )
            if reference is not None and name != reference:
                diff = a - norms[reference]
                axes[1].plot(t, np.nanmedian(diff, axis=0), label=f"{name} - {reference}", color=color, **st)
                axes[1].fill_between(
                    t,
                    np.nanpercentile(diff, lo, axis=0),
                    np.nanpercentile(diff, hi, axis=0),
                    color=color,
                    alpha=0.12,
                    lw=0,
                )
    axes[0].set_ylabel(ylabel)
    if logy:
        axes[0].set_yscale("log")
    axes[0].legend(fontsize="small", ncol=2)
    axes[0].set_title(f"{title} (median, {lo:g}-{hi:g} % band over runs)")
    if reference is not None:
        axes[1].axhline(0.0, color="k", lw=0.8)
        axes[1].set_ylabel(f"paired difference\nto {reference}")
        axes[1].legend(fontsize="small", ncol=2)
    for ax in axes:
        ax.grid(alpha=0.3)
    axes[-1].set_xlabel(xlabel)
    fig.tight_layout()
    return fig
