"""Command line: ``drise-opt reproduce`` (the paper's experiment), ``verify`` (closed forms against
the SDP) and ``demo`` (a linear example).

Bad options exit with code 2 and a one-line message naming the option (and its allowed range);
nothing is created before every option has been checked.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
from collections.abc import Sequence
from pathlib import Path
from typing import NoReturn

__all__ = ["main"]

#: Upper bounds of the options (one place, quoted in the help texts). Values past them are not
#: wrong in principle, but a typo there (an extra digit or ten) would run for days, exhaust memory
#: or end deep inside numpy; refusing them up front keeps the exit code 2 contract.
MAX_DEMO_RUNS = 10_000  #: a demo run of 400 steps takes ~0.1 s: 10 000 runs ~ 20 min
MAX_REPRODUCE_RUNS = 100_000  #: the batched loop runs ~1,000 closed loops of 1,300 steps in minutes
MAX_STEPS = 100_000  #: time steps per run (the paper uses 1300, the demo 400)
MAX_SEED = 2**63 - 1  #: fits a signed 64-bit integer, so it round-trips through numpy and CSV
#: theta2 (and the mean radii): the paper uses 1 - 1.5; the min-max SDP that ``verify`` checks
#: against is accurate to its 1e-6 consistency checks up to theta2^x / theta2^v ~ 100, and past
#: that it stops with a SolverFailure on part of the steps (only min(theta3, theta2) matters)
MAX_THETA = 100.0


class _Parser(argparse.ArgumentParser):
    """An ArgumentParser whose errors are one line (``prog: error: message``) and exit 2."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def _int_range(lo: int, hi: int, what: str):
    """An argparse type: an integer in ``[lo, hi]`` (``what`` names it in the error)."""

    def parse(text: str) -> int:
        try:
            v = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected {what} in [{lo}, {hi}], got {text!r}") from None
        if not lo <= v <= hi:
            raise argparse.ArgumentTypeError(f"expected {what} in [{lo}, {hi}], got {v}")
        return v

    return parse


def _float_range(lo: float, hi: float, what: str = "a number"):
    """An argparse type: a finite number in ``[lo, hi]``."""

    def parse(text: str) -> float:
        try:
            v = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected {what} in [{lo:g}, {hi:g}], got {text!r}") from None
        if not lo <= v <= hi:  # also false for nan
            raise argparse.ArgumentTypeError(f"expected {what} in [{lo:g}, {hi:g}], got {text!r}")
        return v

    return parse


_probability = _float_range(0.0, 1.0)
_seed = _int_range(0, MAX_SEED, "a non-negative integer seed")
_steps = _int_range(1, MAX_STEPS, "a positive integer")


def _out_dir(text: str) -> str:
    """An argparse type: a non-empty directory path (``''`` would mean the working directory)."""
    if not text.strip():
        raise argparse.ArgumentTypeError("expected a directory path, got an empty string")
    return text


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``drise-opt``."""
    from . import __version__

    parser = _Parser(
        prog="drise-opt",
        description="Distributionally robust input and state estimation (DRISE) toolkit.",
        allow_abbrev=False,
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    demo = sub.add_parser(
        "demo",
        help="run KF, ISE, DRE and DRISE on the built-in linear example and print an RMSE table",
        description="Monte Carlo comparison on a planar constant-velocity target with an unknown "
        "square-wave acceleration and measurement outliers (drise_opt.experiments.linear).",
        allow_abbrev=False,
    )
    demo.add_argument(
        "--runs",
        type=_int_range(1, MAX_DEMO_RUNS, "a positive integer"),
        default=20,
        help=f"Monte Carlo runs, at most {MAX_DEMO_RUNS} (~0.1 s each; default 20)",
    )
    demo.add_argument(
        "--steps", type=_steps, default=400, help=f"time steps per run, at most {MAX_STEPS} (default 400)"
    )
    demo.add_argument("--seed", type=_seed, default=0, help="random seed in [0, 2^63 - 1] (default 0)")
    demo.add_argument(
        "--outliers", type=_probability, default=0.03, help="outlier probability per entry (default 0.03)"
    )
    demo.add_argument(
        "--no-progress",
        action="store_true",
        help="accepted for scripts; the demo's runs are one batched call and show no progress bar",
    )

    rep = sub.add_parser(
        "reproduce",
        help="the paper's vehicle experiment: Table 1 and Figs. 2-5 (CSV, Markdown, PNG, PDF)",
        description="Closed-loop vehicle experiment (drise_opt.experiments.vehicle): each estimator "
        "drives its own closed loop on identical noise; prints the table in the paper's layout and "
        "writes table.csv, table.md, runs.csv (one row per run x method), config.json (every "
        "setting, the seed, package versions) and fig2..fig5 as PNG and PDF. All runs and methods "
        "advance in lockstep (drise_opt.sim.batch_loop).",
        allow_abbrev=False,
    )
    rep.add_argument("--out", type=_out_dir, default="drise_out", help="output directory (default ./drise_out)")
    rep.add_argument(
        "--plant",
        choices=["single-track", "kinematic"],
        default="single-track",
        help="plant: commonroad single-track (default) or the estimators' kinematic model",
    )
    rep.add_argument(
        "--runs",
        type=_int_range(1, MAX_REPRODUCE_RUNS, "a positive integer"),
        default=3,
        help=f"Monte Carlo runs, at most {MAX_REPRODUCE_RUNS} (seconds each; default 3)",
    )
    rep.add_argument("--seed", type=_seed, default=0, help="random seed in [0, 2^63 - 1] (default 0)")
    rep.add_argument(
        "--steps",
        type=_int_range(2, MAX_STEPS, "an integer"),
        default=1300,
        help=f"steps per run, 2 to {MAX_STEPS} (default 1300)",
    )
    rep.add_argument(
        "--outliers",
        type=_probability,
        default=0.0,
        help="probability per step of a 10-sigma outlier on every measured component (default 0)",
    )
    rep.add_argument(
        "--paper-input",
        action="store_true",
        help="apply the paper's unknown input amplitude (1 rad, 10 m/s^2) instead of (0.05, 1)",
    )
    rep.add_argument(
        "--d-amplitude",
        type=_float_range(0.0, 100.0, "a non-negative amplitude"),
        nargs=2,
        metavar=("BETA", "A"),
        default=None,
        help="unknown input amplitude: slip angle [rad] and acceleration [m/s^2] (default 0.05 1)",
    )
    rep.add_argument(
        "--with-clipped-input",
        action="store_true",
        help="add a row 'DRISE (clip d)': DRISE with its Step-2 innovation clipped too "
        "(an extension, not in the paper)",
    )
    rep.add_argument(
        "--methods",
        nargs="+",
        metavar="NAME",
        default=None,
        help="the rows, by name (default: DRISE ISE DRE KF 'measurement only'); any estimator of "
        "drise_opt.experiments.estimators: DRISE, ISE, DRE, KF, 'DRISE (clip d)', WKF, KLKF, W-DRISE, "
        "KL-DRISE, SDP, PG-ISE, 'DRISE (cons.)'",
    )
    rep.add_argument(
        "--radius",
        type=_float_range(0.0, MAX_THETA, "a Wasserstein radius"),
        default=0.1,
        help="Wasserstein radius of WKF and W-DRISE, >= 0 (default 0.1)",
    )
    rep.add_argument(
        "--tolerance",
        type=_float_range(0.0, MAX_THETA, "a KL tolerance"),
        default=0.01,
        help="KL tolerance of KLKF and KL-DRISE, >= 0 (default 0.01)",
    )
    rep.add_argument(
        "--theta2x",
        type=_float_range(1.0, MAX_THETA, "theta2^x"),
        default=1.02,
        help="DRE/DRISE state ambiguity theta2^x, >= 1 (default 1.02)",
    )
    rep.add_argument(
        "--theta2v",
        type=_float_range(1.0, MAX_THETA, "theta2^v"),
        default=1.02,
        help="DRE/DRISE noise ambiguity theta2^v, >= 1 (default 1.02)",
    )
    rep.add_argument(
        "--eps",
        type=_float_range(0.0, 0.999, "eps"),
        default=0.05,
        help="DRE/DRISE contamination epsilon in [0, 1) (default 0.05)",
    )
    rep.add_argument(
        "--first-run",
        type=_int_range(0, MAX_REPRODUCE_RUNS, "a non-negative integer"),
        default=0,
        help="index of the first run: runs first-run .. first-run + runs - 1, so that a "
        "Monte Carlo can be split over machines and merged by run index (default 0)",
    )
    rep.add_argument(
        "--workers",
        type=_int_range(1, 1024, "a positive integer"),
        default=None,
        help="worker processes (default: the number of CPUs, at most 2 per 100 runs)",
    )
    rep.add_argument("--no-progress", action="store_true", help="hide the progress bar")

    swp = sub.add_parser(
        "sweep",
        help="a grid of settings x Monte Carlo runs from a TOML file (drise_opt.experiments.sweep)",
        description="Runs an experiment (the linear demo or the vehicle experiment) at every point of a "
        "grid of settings, serially, on local processes or on a Dask cluster, and writes runs.csv (one "
        "row per point x method x run) and summary.csv (means with 95 % confidence intervals). The TOML "
        "format is documented in drise_opt.experiments.config.",
        allow_abbrev=False,
    )
    swp.add_argument("config", help="the sweep configuration (TOML)")
    swp.add_argument("--no-progress", action="store_true", help="hide the progress bar")

    ver = sub.add_parser(
        "verify",
        help="check an estimator's update (DRE/DRISE or a user's) against the min-max SDP along a run",
        description="Runs DRE or DRISE (eps = 0), or a user's update function (--update), on the built-in "
        "linear example and, every M-th step, solves the one-step min-max SDP for the same nominal "
        "quantities and sets (--set; drise_opt.verify); prints the discrepancies, the sub-optimality and "
        "whether the update is the min-max solution, and writes verify.csv and verify.png/.pdf. The "
        "thetas are bounded by "
        f"{MAX_THETA:g}: the paper uses 1 to 1.5, and past theta2^x / theta2^v ~ 100 the SDP no longer "
        "passes its own 1e-6 consistency checks on every step (the run then stops with a "
        "SolverFailure).",
        allow_abbrev=False,
    )
    ver.add_argument("--method", choices=["dre", "drise"], default="drise")
    ver.add_argument("--form", choices=["paper", "consistent"], default="paper", help="DRISE form")
    for name, default, lo, hi, what in (
        ("theta2x", 1.1, 1.0, MAX_THETA, "upper second-moment bound of F_x"),
        ("theta2v", 1.0, 1.0, MAX_THETA, "upper second-moment bound of F_v"),
        ("theta1x", 1.0, 0.0, 1.0, "lower second-moment bound of F_x"),
        ("theta3x", 0.0, 0.0, MAX_THETA, "mean radius of F_x"),
        ("theta3v", 0.0, 0.0, MAX_THETA, "mean radius of F_v"),
    ):
        ver.add_argument(
            f"--{name}",
            type=_float_range(lo, hi),
            default=default,
            help=f"{what}, in [{lo:g}, {hi:g}]; default {default}",
        )
    ver.add_argument(
        "--set",
        dest="set_kind",
        choices=["moment", "wasserstein", "kl"],
        default="moment",
        help="kind of the SDP's sets: moment (the thetas above, on the state and the noise), "
        "wasserstein (a Gelbrich ball of --radius on the joint law of (x, y)) or kl (a "
        "relative-entropy ball of --tolerance on it); default moment",
    )
    ver.add_argument(
        "--radius",
        type=_float_range(0.0, MAX_THETA),
        default=0.1,
        help=f"Wasserstein radius for --set wasserstein, in [0, {MAX_THETA:g}]; default 0.1",
    )
    ver.add_argument(
        "--tolerance",
        type=_float_range(0.0, MAX_THETA),
        default=0.05,
        help=f"KL tolerance (nats, with the Gaussian 1/2) for --set kl, in [0, {MAX_THETA:g}]; default 0.05",
    )
    ver.add_argument(
        "--update",
        type=_update_spec,
        default=None,
        metavar="FILE.py:FUNC",
        help="verify a user's update function update(x_pred, P_pred, y, m) -> StepOutput | (x, P) "
        "(drise_opt.verify) from a Python file instead of --method",
    )
    ver.add_argument(
        "--input",
        dest="unknown_input",
        choices=["yes", "no"],
        default="yes",
        help="with --update: whether the SDP estimates the unknown input ((I - K C) G = 0; default yes)",
    )
    ver.add_argument("--steps", type=_steps, default=200, help=f"time steps, at most {MAX_STEPS} (default 200)")
    ver.add_argument("--every", type=_steps, default=5, help="check every M-th step (default 5)")
    ver.add_argument("--seed", type=_seed, default=0, help="random seed in [0, 2^63 - 1] (default 0)")
    ver.add_argument("--out", type=_out_dir, default="drise_verify", help="output directory (default ./drise_verify)")
    ver.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    return parser


def _update_spec(text: str) -> tuple[Path, str]:
    """An argparse type: ``FILE.py:FUNC`` naming an existing file and a function name."""
    path, sep, func = text.rpartition(":")
    if not sep or not path or not func.isidentifier():
        raise argparse.ArgumentTypeError(f"expected FILE.py:FUNC, got {text!r}")
    if not Path(path).is_file():
        raise argparse.ArgumentTypeError(f"no such file {path!r}")
    return Path(path), func


def _load_update(parser: argparse.ArgumentParser, spec: tuple[Path, str]):
    """The function ``FUNC`` of the file (executed as a module), or a parser error naming --update."""
    import importlib.util

    path, func = spec
    mod_spec = importlib.util.spec_from_file_location(f"drise_user_update_{path.stem}", path)
    if mod_spec is None or mod_spec.loader is None:
        parser.error(f"argument --update: {path} cannot be imported as a Python module")
    module = importlib.util.module_from_spec(mod_spec)
    try:
        mod_spec.loader.exec_module(module)
    except Exception as exc:  # the user's file: any error is reported, as one line
        parser.error(f"argument --update: {path} failed to import ({type(exc).__name__}: {exc})")
    fn = getattr(module, func, None)
    if not callable(fn):
        parser.error(f"argument --update: {path} has no function {func!r}")
    return fn


def _verify(parser: argparse.ArgumentParser, args: argparse.Namespace) -> int:
    import csv

    import numpy as np

    from .ambiguity import MomentSet
    from .errors import IndefiniteInnovationError, NumericalError, ParameterRangeError, SolverFailure
    from .experiments.linear import P0, X0, LinearScenario, linear_target, simulate_linear
    from .verify import verify_run

    # everything is validated before anything is created
    try:
        sx = MomentSet(theta1=args.theta1x, theta2=args.theta2x, theta3=args.theta3x)
        sv = MomentSet(theta2=args.theta2v, theta3=args.theta3v)
    except ParameterRangeError as err:  # pragma: no cover - the argument types check the ranges
        parser.error(str(err))
    sets: dict = dict(state_set=sx, noise_set=sv)
    if args.set_kind != "moment":
        from .ambiguity import KLSet, WassersteinSet

        sets = dict(joint_set=WassersteinSet(args.radius) if args.set_kind == "wasserstein" else KLSet(args.tolerance))
    method = args.method if args.update is None else _load_update(parser, args.update)
    if isinstance(method, str) and args.set_kind != "moment":
        parser.error(
            f"argument --set: --method {args.method} is a moment-set closed form; give --update for another estimator"
        )
    extra = {} if args.update is None else dict(unknown_input=args.unknown_input == "yes")
    out = _check_writable(parser, args.out)
    sc = LinearScenario(steps=args.steps, outlier_prob=0.0)
    system = linear_target(sc)
    _, Y, _ = simulate_linear(sc, np.random.default_rng(args.seed))
    try:
        v = verify_run(
            system,
            X0,
            P0,
            Y,
            method=method,
            form=args.form,
            every=args.every,
            progress=not args.no_progress,
            **sets,
            **extra,
        )
    except (IndefiniteInnovationError, NumericalError, SolverFailure, ParameterRangeError, TypeError) as err:
        print(f"drise-opt verify: {type(err).__name__}: {err}", file=sys.stderr)
        return 1
    print(f"Built-in linear example, {args.steps} steps, seed {args.seed}:")
    print(v.format())
    _make_dir(parser, args.out)
    with open(out / "verify.csv", "w", newline="") as fh:
        names = [
            "k",
            "gain_err",
            "gain_rel_err",
            "cov_rel_err",
            "minimax",
            "maxmin",
            "gap",
            "closed_worst",
            "excess",
            "bound_slack",
            "worst_state_is_theta2",
        ]
        w = csv.writer(fh)
        w.writerow(names)
        for row in zip(*(getattr(v, n) for n in names), strict=True):
            w.writerow([int(row[0])] + [float(x) for x in row[1:-1]] + [bool(row[-1])])
    os.environ.setdefault("MPLBACKEND", "Agg")
    import matplotlib.pyplot as plt

    fig = v.plot()
    for ext in ("png", "pdf"):
        fig.savefig(out / f"verify.{ext}", dpi=130)
    plt.close(fig)
    print(f"wrote {out}/verify.csv, verify.png, verify.pdf")
    return 0


def _check_writable(parser: argparse.ArgumentParser, out: str) -> Path:
    """``Path(out)`` if it is (or can be created as) a writable directory; creates nothing."""
    path = Path(out)
    probe = path
    while not probe.exists():  # the nearest existing ancestor must let us create the rest
        if probe.parent == probe:
            break
        probe = probe.parent
    if probe.exists() and not probe.is_dir():
        parser.error(f"--out {out!r} is not a directory ({probe} is a file)")
    if not os.access(probe, os.W_OK | os.X_OK):
        parser.error(f"--out {out!r} is not a writable directory ({probe} is not writable)")
    return path


def _make_dir(parser: argparse.ArgumentParser, out: str) -> Path:
    path = Path(out)
    try:
        path.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=path, prefix=".write-test-"):
            pass
    except OSError as err:
        parser.error(f"--out {out!r} is not a writable directory ({err.strerror or err})")
    return path


def _reproduce(parser: argparse.ArgumentParser, args: argparse.Namespace) -> int:
    out = _check_writable(parser, args.out)  # the argument types checked the ranges
    from dataclasses import replace

    from .errors import ParameterRangeError
    from .experiments.vehicle import EXTRA_METHODS, METHODS, VehicleExperiment, with_paper_input
    from .experiments.vehicle_report import format_table, write_outputs
    from .experiments.vehicle_run import run_experiment

    methods = tuple(args.methods) if args.methods else METHODS
    if args.with_clipped_input:
        methods += tuple(m for m in EXTRA_METHODS if m not in methods)
    try:
        cfg = VehicleExperiment(
            plant=args.plant,
            steps=args.steps,
            outlier_prob=args.outliers,
            methods=methods,
            theta2x=args.theta2x,
            theta2v=args.theta2v,
            eps=args.eps,
            radius=args.radius,
            tolerance=args.tolerance,
        )
    except ParameterRangeError as err:
        parser.error(f"reproduce: {err}")
    if args.paper_input and args.d_amplitude is not None:
        parser.error("reproduce: give either --paper-input or --d-amplitude, not both")
    if args.paper_input:
        cfg = with_paper_input(cfg)
    if args.d_amplitude is not None:
        if any(a < 0 for a in args.d_amplitude):
            parser.error(f"reproduce: --d-amplitude must be non-negative, got {args.d_amplitude}")
        cfg = replace(cfg, d_amplitude=tuple(args.d_amplitude))
    os.environ.setdefault("MPLBACKEND", "Agg")
    workers = args.workers
    if workers is None:  # a process pays off only for a large batch
        workers = max(1, min(os.cpu_count() or 1, args.runs // 50))
    runs = range(args.first_run, args.first_run + args.runs)
    result = run_experiment(cfg, runs=runs, seed=args.seed, workers=workers, progress=not args.no_progress)
    print(format_table(result))
    for m, msgs in result.failures().items():
        for msg in msgs[:20]:
            print(f"failed: {m}: {msg[:200]}")
        if len(msgs) > 20:
            print(f"failed: {m}: ... {len(msgs) - 20} more (runs.csv lists every failure)")
    _make_dir(parser, args.out)
    paths = write_outputs(result, out)
    print(f"wrote {len(paths)} files to {out}/: " + ", ".join(p.name for p in paths))
    return 0


def _demo(args: argparse.Namespace) -> int:
    from .experiments import LinearScenario, run

    sc = LinearScenario(steps=args.steps, outlier_prob=args.outliers)
    result = run(sc, runs=args.runs, seed=args.seed)
    print(
        f"Linear example: {args.runs} runs x {args.steps} steps, seed {args.seed} (run r seeded by (seed, r)), "
        f"outlier probability {args.outliers:g}; DRISE/DRE: theta2^x = {sc.theta2x:g}, "
        f"theta2^v = {sc.theta2v:g}, eps = {sc.eps:g}; mean ± 95 % CI over the runs"
    )
    print(result.format())
    return 0


def _sweep(parser: argparse.ArgumentParser, args: argparse.Namespace) -> int:
    from .experiments import sweep
    from .experiments.config import SweepConfigError, load_sweep_config

    try:
        cfg = load_sweep_config(args.config)
    except SweepConfigError as err:
        parser.error(f"sweep: {err}")
    out = Path(cfg.out)
    res = sweep(
        cfg.experiment,
        cfg.grid,
        runs=cfg.runs,
        seed=cfg.seed,
        base=cfg.base,
        n_jobs=cfg.n_jobs,
        scheduler=cfg.scheduler,
        store=cfg.store,
        chunk_runs=cfg.chunk_runs,
        progress=not args.no_progress,
    )
    out.mkdir(parents=True, exist_ok=True)
    res.runs.to_csv(out / "runs.csv", index=False)
    summary = res.summary()
    summary.to_csv(out / "summary.csv", index=False)
    print(summary.to_string(index=False, float_format=lambda v: f"{v:.4g}"))
    print(f"wrote {out}/runs.csv ({len(res.runs)} rows) and {out}/summary.csv")
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``drise-opt`` command; returns the exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)  # exits with code 2 on bad options
    if args.command == "demo":
        return _demo(args)
    if args.command == "reproduce":
        return _reproduce(parser, args)
    if args.command == "verify":
        return _verify(parser, args)
    if args.command == "sweep":
        return _sweep(parser, args)
    parser.error(f"unknown command {args.command!r}")  # pragma: no cover
    return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
