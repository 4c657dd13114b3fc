import json
import shlex
import sys
from pathlib import Path

import pytest

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

from placement.cli import main

TINY = [
    "--set",
    "data.params="
    + json.dumps({"n_subjects": 4, "trials": 1, "duration": 2.0, "activities": ["walk", "squat"]}),
    "--set",
    "surrogate.train=" + json.dumps({"epochs": 1, "batch_size": 16}),
    "--set",
    "surrogate.network=" + json.dumps({"d_model": 16, "layers": 1, "heads": 2, "ff": 32}),
    "--quiet",
]


def test_select_end_to_end(tmp_path, capsys):
    argv = ["select", "--k", "4", "--strategy", "ablation", "--seed", "3", "--out", str(tmp_path),
            "--cache-dir", str(tmp_path / "cache"), "--threads", "1", *TINY]  # fmt: skip
    rc = main([*argv, "--device", "cpu"])
    assert rc == 0
    out = capsys.readouterr().out
    assert "chosen sites:" in out and "dip6" in out and "all24" in out
    assert "metric convention 'per_window'" in out  # the output says how it averaged
    files = sorted(p.name for p in tmp_path.iterdir())
    stem = "selection-ablation-transformer-k4-seed3"
    assert f"{stem}.json" in files and f"{stem}-importance.png" in files
    saved = json.loads((tmp_path / f"{stem}.json").read_text())
    assert len(saved["sites"]) == 4 and saved["seed"] == 3
    run, resolved = saved["config"]["run"], saved["config"]["resolved"]
    assert run["data"]["params"]["n_subjects"] == 4 and resolved["device"] == "cpu"
    assert run["problem"]["seed"] == 3 and "seed" not in resolved["surrogate"]["train"]  # once
    assert saved["config"]["surrogate_training"]["threads"] == 1  # --threads reached training
    assert resolved["host"]["threads_setting"] == 1 and resolved["host"]["cpu"]
    # one-shot ablation scores no other placement of k sites: said, not hidden
    assert "near-best: the search scored no other placement of 4 sites" in out
    assert saved["near_best"]["placements"] == [saved["sites"]]
    assert f"{stem}-near-best.png" in files
    png = (tmp_path / f"{stem}-importance.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 5000
    # a second run loads the trained surrogate from the cache, though its windows are
    # frame-backed files now (the same contents, so the same cache key and the same answer;
    # the same --threads too: the thread count is part of the key, a CPU training's bits
    # depend on it)
    main([*argv, "--set", "data.window_store=" + str(tmp_path / "frames")])
    assert "loaded from cache" in capsys.readouterr().out
    assert (tmp_path / "frames" / "train" / "x.npy").exists()
    again = json.loads((tmp_path / f"{stem}.json").read_text())
    assert again["sites"] == saved["sites"]


def test_select_rejects_bad_k_with_a_clear_message(tmp_path, capsys):
    rc = main(["select", "--k", "40", "--out", str(tmp_path), "--cache-dir", "", *TINY])
    assert rc == 2
    assert "1 <= k <= 24" in capsys.readouterr().err


def test_show_draws_a_strip(tmp_path):
    out = tmp_path / "walk.png"
    assert main(["show", "walk", "--out", str(out), "--frames", "4"]) == 0
    assert out.read_bytes()[:4] == b"\x89PNG"


def test_strategies_lists_registered(capsys):
    assert main(["strategies"]) == 0
    out = capsys.readouterr().out
    assert "ablation" in out and "fixed" in out and "cost:" in out


def test_unknown_activity_is_a_clear_error(capsys):
    assert main(["show", "moonwalk"]) == 2
    assert "unknown activity 'moonwalk'" in capsys.readouterr().err


STRATEGY_PARAMS = {
    "optuna": {"n_trials": 8},
    "shapley": {"n_samples": 2},
    "random": {"n_candidates": 5},
    "fixed": {"sites": ["pelvis", "head"]},
}


@pytest.mark.parametrize(
    "strategy",
    ["ablation", "backward", "forward", "shapley", "optuna", "exhaustive", "random", "fixed"],
)
def test_every_strategy_from_the_command_line(strategy, tmp_path, capsys):
    """Every strategy runs from the command line, each ending with the swap refinement."""
    params = json.dumps({**STRATEGY_PARAMS.get(strategy, {}), "refine": "swap"})
    rc = main(
        [
            "select",
            "--k",
            "2",
            "--strategy",
            strategy,
            "--set",
            "strategy.params=" + params,
            "--out",
            str(tmp_path),
            "--cache-dir",
            str(tmp_path.parent / "cli-cache"),
            *TINY,
        ]
    )
    assert rc == 0
    out = capsys.readouterr().out
    assert "chosen sites:" in out
    saved = json.loads(next(tmp_path.glob("selection-*.json")).read_text())
    assert saved["strategy"] == strategy and len(saved["sites"]) == 2
    assert saved["config"]["resolved"]["search"]["params"]["refine"] == "swap"
    assert saved["extra"]["refine"]["start"]  # the refinement ran and reported


def test_constraints_from_the_command_line(tmp_path, capsys):
    rc = main(
        [
            "select",
            "--k",
            "3",
            "--strategy",
            "forward",
            "--required",
            "head",
            "--forbidden",
            "pelvis",
            "--budget",
            "60",
            "--out",
            str(tmp_path),
            "--cache-dir",
            str(tmp_path / "cache"),
            *TINY,
        ]
    )
    assert rc == 0
    saved = json.loads(next(tmp_path.glob("selection-*.json")).read_text())
    assert "head" in saved["sites"] and "pelvis" not in saved["sites"]
    assert saved["cost"]["evaluations"] <= 60


def _garbage(path, data=b"this is not the format you are looking for\n" * 4):
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(data)
    return path


#: (name, extra argv as a shell splits it, a fragment of the one-line error, files to create)
BAD_INPUT = [
    (c["name"], c["argv"], c["error"], c.get("files", {}))
    for c in tomllib.loads((Path(__file__).parent / "cli_bad_input.toml").read_text())["case"]
]


@pytest.mark.parametrize("name, argv, fragment, files", BAD_INPUT, ids=[c[0] for c in BAD_INPUT])
def test_bad_input_is_one_clear_line_before_any_work(name, argv, fragment, files, tmp_path, capsys):
    argv = shlex.split(argv)
    for rel, data in files.items():
        _garbage(tmp_path / rel, *([data.encode()] if data else []))
    cache = tmp_path / "cache"
    cache.mkdir()
    (cache / "keep.txt").write_text("an earlier result")
    argv = [a.replace("{tmp}", str(tmp_path)) for a in argv]
    base = ["select", "--out", str(tmp_path / "out"), "--cache-dir", str(cache), *TINY]
    rc = main(base + argv)  # later options win over the defaults in base
    err = capsys.readouterr().err
    assert rc == 2, err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("imuopt: error: "), err
    assert fragment in lines[0], lines[0]
    assert "Traceback" not in err
    # nothing was trained, and nothing already cached was touched
    assert sorted(p.name for p in cache.rglob("*")) == ["keep.txt"]


GRID = """name = "bad"
architectures = ["transformer"]
strategies = ["ablation"]
k = [2]
references = ["all"]
validation_seeds = [0]
[base]
surrogate = { train = { epochs = 1, batch_size = 16 } }
[surrogate_params]
transformer = { d_model = 16, layers = 1, heads = 2, ff = 32 }
[[datasets]]
name = "synthetic"
source = "synthetic"
params = { n_subjects = 4, trials = 1, duration = 2.0, activities = ["walk", "squat"] }
"""

#: (name, argv, fragment, files): the other commands' bad input, each refused in one line
OTHER_BAD_INPUT = [
    ("sheet of a calibration", ["sheet", "{tmp}/calibration.json", "--out", "{tmp}/s.html"],
     "is not a selection (it lacks config)",
     {"calibration.json": b'{"sites": ["pelvis"], "global_to_model": []}'}),
    ("show no frames", ["show", "walk", "--frames", "0", "--out", "{tmp}/w.png"],
     "--frames must be at least 1", {}),
    ("show a negative duration", ["show", "walk", "--duration", "-1", "--out", "{tmp}/w.png"],
     "--duration must be a positive number", {}),
    ("grid k of 0", ["benchmark", "{tmp}/grid.toml", "--out", "{tmp}/res"], "k: must hold "
     "integers >= 1", {"grid.toml": GRID.replace("k = [2]", "k = [0]").encode()}),
    ("grid reference unknown", ["benchmark", "{tmp}/grid.toml", "--out", "{tmp}/res"],
     "unknown reference 'nosuch_preset'",
     {"grid.toml": GRID.replace('["all"]', '["nosuch_preset"]').encode()}),
    ("grid site cost of an unknown site", ["benchmark", "{tmp}/grid.toml", "--out",
     "{tmp}/res"], "site_cost.nosuch_site: is not a site of datasets[0]",
     {"grid.toml": (GRID.replace("[surrogate_params]",
                                 "problem = { constraints = { site_cost = { nosuch_site = 1.0 } } }"
                                 "\n[surrogate_params]")).encode()}),
]  # fmt: skip


@pytest.mark.parametrize(
    "name, argv, fragment, files", OTHER_BAD_INPUT, ids=[c[0] for c in OTHER_BAD_INPUT]
)
def test_the_other_commands_refuse_bad_input_in_one_line(name, argv, fragment, files, tmp_path,
                                                         capsys):  # fmt: skip
    for rel, data in files.items():
        _garbage(tmp_path / rel, data)
    argv = [a.replace("{tmp}", str(tmp_path)) for a in argv]
    rc = main(argv)
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert rc == 2 and len(lines) == 1 and lines[0].startswith("imuopt: error: "), err
    assert fragment in lines[0], lines[0]
    # nothing trained or written but, for a grid, the record of what it was asked
    made = sorted(str(p.relative_to(tmp_path)) for p in tmp_path.rglob("*") if p.is_file())
    assert made in (sorted(files), sorted([*files, "res/config.json"])), made


def test_imuopt_cache_env_pointing_at_a_file(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("IMUOPT_CACHE", str(_garbage(tmp_path / "cache")))
    assert main(["select", "--out", str(tmp_path / "out"), *TINY]) == 2
    err = capsys.readouterr().err
    assert "IMUOPT_CACHE path" in err and "is a file" in err


@pytest.mark.parametrize(
    "argv, field",
    [
        (["--budget", "0"], "problem.budget"),
        (["--budget", "-1"], "problem.budget"),
        (["--seed", "-1"], "problem.seed"),
        (["--k", "four"], "argument --k"),
    ],
)
def test_argument_ranges_name_the_field(argv, field, tmp_path, capsys):
    try:
        rc = main(["select", "--out", str(tmp_path), *argv, *TINY])
    except SystemExit as exit_:  # argparse: not an integer at all
        rc = exit_.code
    assert rc == 2
    err = capsys.readouterr().err
    assert field in err and "must be" in err


def test_a_bug_keeps_its_traceback(monkeypatch):
    """Only input errors become one line; a TypeError from a programming mistake propagates."""
    import placement.cli.search as commands

    def broken(args):
        raise TypeError("unsupported operand type(s) for +: 'int' and 'str'")

    monkeypatch.setattr(commands, "_cmd_strategies", broken)
    with pytest.raises(TypeError, match="unsupported operand"):
        main(["strategies"])


def test_select_reports_cost_params_and_summary_honestly(tmp_path, capsys):
    rc = main(
        [
            "select",
            "--k",
            "2",
            "--strategy",
            "forward",
            "--out",
            str(tmp_path),
            "--cache-dir",
            str(tmp_path / "cache"),
            *TINY,
        ]
    )
    assert rc == 0
    out = capsys.readouterr().out
    assert "no importance chart" not in out  # forward has importances: the chart is written
    saved = json.loads(next(tmp_path.glob("selection-*.json")).read_text())
    assert saved["cost"]["trainings"] == 1  # this run trained the surrogate
    assert saved["config"]["resolved"]["search"]["progress"] is False  # --quiet: no bars shown
    for metric in ("loc_rot_err", "global_rot_err", "sip_err", "ang_err", "pos_err"):
        assert metric in out
    rc = main(
        [
            "select",
            "--k",
            "2",
            "--strategy",
            "random",
            "--set",
            "strategy.params=" + '{"n_candidates": 3}',
            "--out",
            str(tmp_path),
            "--cache-dir",
            str(tmp_path / "cache"),
            *TINY,
        ]
    )
    out = capsys.readouterr().out
    assert rc == 0 and "no importance chart: the random strategy gives no per-site" in out
    saved = json.loads((tmp_path / "selection-random-transformer-k2-seed0.json").read_text())
    assert saved["cost"]["trainings"] == 0  # loaded from the cache


def test_select_on_root_relative_features_keeps_the_pelvis(tmp_path, capsys):
    argv = ["select", "--k", "3", "--strategy", "forward", "--out", str(tmp_path)]
    argv += [
        "--set",
        "data.normalization=" + "root_relative",
        "--cache-dir",
        str(tmp_path / "cache"),
        *TINY,
    ]
    forbid = ["--set", "problem.constraints=" + json.dumps({"forbidden": ["pelvis"]})]
    assert main([*argv, *forbid]) == 2  # refused before training, naming the reason
    assert "['pelvis'] are forbidden" in capsys.readouterr().err
    assert not (tmp_path / "cache").exists() or not any((tmp_path / "cache").rglob("*.pt"))
    assert main(argv) == 0
    saved = json.loads(next(tmp_path.glob("selection-forward-*.json")).read_text())
    assert "pelvis" in saved["sites"]


def test_the_help_starts_no_torch():
    """Listing the commands and their options imports no model code (torch alone took 2 s
    of a 4.4 s `imuopt --help`): a fresh interpreter, since this one has torch already."""
    import subprocess
    import sys
    from pathlib import Path

    code = (
        "import sys\nfrom placement.cli import main\n"
        "for argv in (['--help'], ['select', '--help'], ['show', '--help']):\n"
        "    try:\n        main(argv)\n    except SystemExit:\n        pass\n"
        "print('torch' in sys.modules, file=sys.stderr)\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          cwd=Path(__file__).resolve().parents[2])  # fmt: skip
    assert done.returncode == 0, done.stderr[-2000:]
    assert done.stderr.strip().splitlines()[-1] == "False"
    assert "select" in done.stdout and "--strategy" in done.stdout


def test_every_option_of_every_command_has_help_and_states_its_default():
    import argparse

    from placement.cli import build_parser

    parser = build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    missing = []
    for name, command in sub.choices.items():
        if not command.description:
            missing.append(f"{name}: no description")
        for action in command._actions:
            if isinstance(action, (argparse._HelpAction, argparse._VersionAction)):
                continue
            text = action.help or ""
            if not text:
                missing.append(f"{name} {action.option_strings or action.dest}: no help")
            elif (
                action.option_strings
                and action.default not in (None, False)
                and ("default" not in text.lower())
            ):
                missing.append(f"{name} {action.option_strings}: default {action.default!r}")
    assert not missing, missing


def test_a_grid_in_the_older_flat_form_gets_a_note_on_how_to_write_it(tmp_path, capsys):
    """The shared fields at the top still read; the command says where they go now.  A
    device this machine lacks stops it right after, before any data is made."""
    flat = GRID.replace("[base]\nsurrogate = { train = { epochs = 1, batch_size = 16 } }\n",
                        "train = { epochs = 1, batch_size = 16 }\n")  # fmt: skip
    assert flat != GRID
    (tmp_path / "grid.toml").write_text(flat)
    import torch

    missing = f"cuda:{torch.cuda.device_count() + 7}"  # no machine has this one
    argv = ["benchmark", str(tmp_path / "grid.toml"), "--out", str(tmp_path / "res"),
            "--device", missing]  # fmt: skip
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err[0] == (
        "imuopt: note: benchmark grid 'bad': train at the top is a field of the base run now; "
        "write them under [base] (train as base.surrogate.train)"
    )
    assert err[1].startswith("imuopt: error: ") and len(err) == 2
