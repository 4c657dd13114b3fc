"""``imuopt``: the command-line interface (every command and option: docs/cli.md).

The parser and :func:`main` are here; the shared options in :mod:`.options`, the commands
around a search in :mod:`.search`, those from a placement to a worn system in :mod:`.deploy`.

imuopt select --k 6 [--strategy forward] [--config run.toml] [--set PATH=VALUE ...] [--out DIR]
imuopt config [same options]            # the resolved run as a commented TOML run file
imuopt stability | benchmark | report | train | export | calibrate | predict | show |
       convert-smpl | strategies
"""

from __future__ import annotations

import argparse
import os
import sys
import traceback

from placement.cli.options import FLAG_FIELDS, _add_run_options, _at_least_two, run_config_from_args
from placement.cli.search import _add_other_commands, _cmd_config, _cmd_select, _cmd_stability
from placement.core.errors import ImuoptError

__all__ = ["FLAG_FIELDS", "build_parser", "main", "run_config_from_args"]


def build_parser() -> argparse.ArgumentParser:
    import placement

    p = argparse.ArgumentParser(prog="imuopt", description="Data-driven IMU sensor placement.")
    p.add_argument("--version", action="version", version=f"imuopt {placement.__version__}")
    p.add_argument(
        "--traceback",
        action="store_true",
        help="on an input error, show the full traceback (also: IMUOPT_TRACEBACK=1)",
    )
    sub = p.add_subparsers(dest="command", required=True)

    s = sub.add_parser(
        "select",
        help="choose k sensor sites",
        description="Choose k sensor sites: train a surrogate pose model on the data, search "
        "the pool with a strategy, and write the selection (JSON), its run file (TOML) and "
        "figures (PNG).",
    )
    _add_run_options(s)
    s.add_argument(
        "--out", default="imuopt-out", help="output folder (JSON, TOML, PNG; default imuopt-out)"
    )
    s.set_defaults(func=_cmd_select)

    c = sub.add_parser(
        "config", help="print the resolved run configuration as a commented TOML run file"
    )
    _add_run_options(c)
    c.set_defaults(func=_cmd_config)

    sb = sub.add_parser(
        "stability",
        help="selection frequency over resampled training subjects",
        description="Repeat the selection on surrogates trained on bootstrap resamples of the "
        "training subjects, and report how often each site is chosen.",
    )
    _add_run_options(sb)
    sb.add_argument(
        "--resamples", type=_at_least_two, default=10, help="resamples (>= 2; default 10)"
    )
    sb.add_argument(
        "--threshold", type=float, default=0.8, help="frequency of a core site (default 0.8)"
    )
    sb.add_argument("--out", default="imuopt-out", help="output folder (default imuopt-out)")
    sb.set_defaults(func=_cmd_stability)
    _add_other_commands(sub)
    for choice in sub._choices_actions:  # each command's page opens with its one line
        command = sub.choices[choice.dest]
        if not command.description:
            command.description = choice.help[0].upper() + choice.help[1:] + "."
        command.epilog = "Every command and option: docs/cli.md; run files: docs/run-files.md."
    return p


#: What counts as the user's mistake: one line and exit 2.  Anything else (a TypeError from
#: a bug, say) keeps its traceback.
USER_ERRORS = (ImuoptError, ValueError, KeyError, FileNotFoundError, ImportError)


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        if hasattr(args, "threads"):
            # one count for the whole command, resolved once: --threads, else $IMUOPT_THREADS,
            # else every usable core (a fixed count: the answer must not follow the load)
            from placement import runtime

            with runtime.command(args.threads):
                return args.func(args)
        return args.func(args)
    except USER_ERRORS as exc:
        if args.traceback or os.environ.get("IMUOPT_TRACEBACK"):
            traceback.print_exc()
        msg = exc.args[0] if isinstance(exc, KeyError) and exc.args else exc
        print(f"imuopt: error: {msg}", file=sys.stderr)
        return 2
