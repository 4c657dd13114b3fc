"""The options the commands share and what they become: the run configuration of a
``select``/``config``/``stability`` command line (:func:`run_config_from_args`), the argument
types, and the option groups."""

from __future__ import annotations

import argparse
import os
from pathlib import Path

from placement.core.errors import InputError


def _writable_folder(path: str, option: str = "--out") -> Path:
    """Create ``path`` if needed and prove it takes files, before any work is done."""
    out = Path(path)
    if out.exists() and not out.is_dir():
        raise InputError(f"{option} {path!r} is a file, not a folder; choose a folder")
    try:
        out.mkdir(parents=True, exist_ok=True)
        probe = out / f".imuopt-write-test-{os.getpid()}"
        probe.write_text("")
        probe.unlink()
    except OSError as exc:
        raise InputError(
            f"{option} {path!r} cannot be written ({exc.strerror}); choose a folder you can "
            f"write to"
        ) from None
    return out


#: The common flags of ``select`` and ``config``: each sets one run-file field.
FLAG_FIELDS = {
    "k": "problem.k",
    "strategy": "strategy.name",
    "dataset": "data.source",
    "body": "data.body",
    "surrogate": "surrogate.architecture",
    "scorer": "scorer.kind",
    "objective": "scorer.objective",
    "zones": "problem.zones",
    "budget": "problem.budget.evaluations",
    "sensors": "data.sensors",
    "seed": "problem.seed",
    "device": "compute.device",
    "precision": "compute.precision",
    "threads": "compute.threads",
    "cache_dir": "compute.cache_dir",
    "executor": "compute.executor",
    "storage": "strategy.params.storage",
    "verify": "verify.n",
}


def run_config_from_args(args: argparse.Namespace):
    """The :class:`~placement.run.config.RunConfig` of a ``select``/``config`` command line:
    ``--config``, then each ``--set``, then the flags given."""
    from placement.run.runfile import load_run

    fields = {path: getattr(args, flag) for flag, path in FLAG_FIELDS.items()}
    fields = {path: value for path, value in fields.items() if value is not None}
    if args.pool:
        fields["problem.pool"] = args.pool
    if args.nested:
        fields["nested"] = True
    if args.surrogates is not None:
        fields["surrogates"] = args.surrogates
    if args.quiet:
        fields["compute.progress"] = False
    config = load_run(args.config, args.set or (), fields)
    if args.required or args.forbidden:
        from dataclasses import replace

        c = dict(config.problem.constraints)
        for key in ("required", "forbidden"):
            c[key] = sorted(set(c.get(key, ())) | set(getattr(args, key) or ()))
        config = replace(config, problem=replace(config.problem, constraints=c))
    return config


def _int_at_least(low: int, meaning: str):
    """An argparse type: an integer of at least ``low``, refused as not ``meaning``."""

    def parse(text: str) -> int:
        value = _int(text)
        if value < low:
            raise argparse.ArgumentTypeError(f"must be {meaning}; got {text}")
        return value

    return parse


_positive_int = _int_at_least(1, "a positive integer")


_at_least_two = _int_at_least(2, "at least 2 (a winner and a runner-up)")


_non_negative_int = _int_at_least(0, "a non-negative integer")


def _int(text: str) -> int:
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be an integer; got {text!r}") from None


def _add_executor_option(p: argparse.ArgumentParser) -> None:
    from placement.executors import executor_forms

    p.add_argument(
        "--executor",
        help=f"where the retrain scorer's, a verification's and a benchmark grid's trainings "
        f"run: {executor_forms()} (default local; docs/howto/cluster.md)",
    )


def _add_compute_options(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--device",
        default=None,
        help="auto (CUDA, then MPS, else CPU; default), cpu, cuda, cuda:N or mps",
    )
    p.add_argument(
        "--threads",
        default=None,
        type=lambda text: int(text) if text.isdigit() else text,
        help="torch CPU threads: a number; auto (default: $IMUOPT_THREADS, else every usable "
        "core, so a run's answer does not depend on the machine's load); or free (the cores "
        "free now: faster on a busy machine, but the surrogate then depends on the load)",
    )


def _add_follow_up_options(p: argparse.ArgumentParser) -> None:
    """What a run does after its search: verify, the nested path, other surrogates."""
    p.add_argument(
        "--verify",
        type=_int,
        metavar="N",
        help="verify by retraining: successive halving over the search's N best placements, "
        "then the winner against dip6 (where the pool holds its sites) and all sites on "
        "held-out subjects, with statistics (default: no verification)",
    )
    p.add_argument(
        "--nested",
        action="store_true",
        help="also build the upgrade path 1..k, each size's best placement holding the one "
        "before it (the error-against-k figure: how many sensors are worth it)",
    )
    p.add_argument(
        "--surrogates",
        type=_int,
        metavar="N",
        help="repeat the search on N surrogates trained with different seeds and report how "
        "often each site is chosen or near-best (default 1: the run's own)",
    )


def _add_search_options(search) -> None:
    """How a run searches: strategy, surrogate, scorer, objective, budget, Optuna storage."""
    search.add_argument(
        "--strategy",
        help="see `imuopt strategies` (default forward; ablation is the paper's method)",
    )
    search.add_argument("--surrogate", help="transformer (default) or birnn")
    search.add_argument(
        "--scorer",
        help="how a placement is scored: masked (default: the surrogate with the other sites' "
        "inputs zeroed, one pass), finetune (the surrogate briefly tuned per placement) or "
        "retrain (a model trained per placement: slowest, no surrogate bias)",
    )
    search.add_argument(
        "--objective",
        help="metric to minimise (default loc_rot_err), or a robust form: cvar:METRIC (worst "
        "10%% of windows), drop_mean:METRIC / drop_worst:METRIC (one sensor dropped)",
    )
    search.add_argument(
        "--budget", type=_int, help="maximum scorer evaluations (>= 1; default: no limit)"
    )
    search.add_argument(
        "--storage",
        metavar="URL",
        help="the Optuna strategy's shared study: postgresql://USER@HOST/DB (workers on many "
        "machines; a dead worker's trial is retried) or journal:PATH (one filesystem)",
    )


def _add_run_options(p: argparse.ArgumentParser) -> None:
    """The options that make a run configuration: a run file, overrides, the common flags,
    in groups (what to solve, how to search, what follows, where it computes).  Every
    default is ``None``: a flag left out keeps the run file's value (or its default)."""
    src = p.add_argument_group("run file and overrides")
    src.add_argument(
        "--config",
        metavar="FILE",
        help="a run file (TOML; `imuopt config` prints one) or a selection JSON to rerun "
        "(default: none, the built-in defaults)",
    )
    src.add_argument(
        "--set",
        action="append",
        metavar="PATH=VALUE",
        help="override one field, e.g. --set data.params.n_subjects=4 --set "
        "surrogate.train.epochs=2 (repeatable; see `imuopt config` for every field)",
    )
    problem = p.add_argument_group("the problem: data, sites, constraints")
    problem.add_argument("--k", type=_int, help="number of sensors (default 6)")
    problem.add_argument(
        "--dataset",
        help="synthetic (default), bvh:PATH or mvnx:PATH (your motion capture), "
        "arrays:FILE.npz, amass:PATH, dip:PATH, totalcapture:PATH, deepmimic",
    )
    problem.add_argument("--body", help="skeleton (default) or smpl:PATH (for AMASS)")
    problem.add_argument(
        "--pool",
        nargs="+",
        help="candidate sites (default: all), or a pool to synthesise: surface:N (N of the "
        "built-in body's 480 surface sites), surface, vertices:N (SMPL mesh vertices, AMASS "
        "with --body smpl:PATH), joints",
    )
    problem.add_argument(
        "--zones",
        help="wearability zones, e.g. wrist,pocket,head,shoe (also upper_arm, chest, belt, "
        "shin; left_/right_ for one side): only these, at most one sensor per sided zone",
    )
    problem.add_argument("--required", nargs="+", help="sites every placement must hold")
    problem.add_argument("--forbidden", nargs="+", help="sites no placement may hold")
    problem.add_argument(
        "--sensors",
        metavar="SPEC",
        help="score on real sensors: a profile (xsens, watch, phone_pocket, earbud) or "
        "'xsens,left_wrist=watch,...' per site (default: ideal signals)",
    )
    problem.add_argument("--seed", type=_int, help="seed of the whole run (default 0)")
    _add_search_options(p.add_argument_group("the search: strategy, surrogate, scorer"))
    _add_follow_up_options(p.add_argument_group("after the search"))
    compute = p.add_argument_group("where it computes")
    compute.add_argument(
        "--precision", choices=["fp32", "bf16", "fp16"], help="fp32 (default); fp16 needs a GPU"
    )
    compute.add_argument(
        "--cache-dir",
        help="the cache of trained models and generated data (default: $IMUOPT_CACHE, else "
        "~/.cache/imuoptimize; '' disables)",
    )
    compute.add_argument("--quiet", action="store_true", help="no progress bars")
    _add_compute_options(compute)
    _add_executor_option(compute)
