import json

import pytest

from placement.cli import main

TINY = [
    "--dataset-params",
    json.dumps({"n_subjects": 4, "trials": 1, "duration": 2.0, "activities": ["walk", "squat"]}),
    "--train",
    json.dumps({"epochs": 1, "batch_size": 16}),
    "--surrogate-params",
    json.dumps({"d_model": 16, "layers": 1, "heads": 2, "ff": 32}),
    "--quiet",
]


def test_select_end_to_end(tmp_path, capsys):
    rc = main(
        [
            "select",
            "--k",
            "4",
            "--strategy",
            "ablation",
            "--seed",
            "3",
            "--out",
            str(tmp_path),
            "--cache-dir",
            str(tmp_path / "cache"),
            *TINY,
        ]
    )
    assert rc == 0
    out = capsys.readouterr().out
    assert "chosen sites:" in out and "dip6" in out and "all24" in out
    files = sorted(p.name for p in tmp_path.iterdir())
    stem = "selection-ablation-transformer-k4-seed3"
    assert f"{stem}.json" in files and f"{stem}-importance.png" in files
    saved = json.loads((tmp_path / f"{stem}.json").read_text())
    assert len(saved["sites"]) == 4 and saved["seed"] == 3
    assert saved["config"]["main"]["dataset_params"]["n_subjects"] == 4
    png = (tmp_path / f"{stem}-importance.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 5000
    # a second run loads the trained surrogate from the cache
    main(
        [
            "select",
            "--k",
            "4",
            "--seed",
            "3",
            "--out",
            str(tmp_path),
            "--cache-dir",
            str(tmp_path / "cache"),
            *TINY,
        ]
    )
    assert "loaded from cache" in capsys.readouterr().out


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
    params = json.dumps(STRATEGY_PARAMS.get(strategy, {}))
    rc = main(
        [
            "select",
            "--k",
            "2",
            "--strategy",
            strategy,
            "--strategy-params",
            params,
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
