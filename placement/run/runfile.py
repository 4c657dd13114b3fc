"""Run files: a :class:`~placement.run.config.RunConfig` read from TOML or JSON, changed by dotted
overrides (``--set data.params.n_subjects=4``) and written back as commented TOML.

A run file has one table per section (``[data]``, ``[surrogate]``, ``[scorer]``,
``[problem]``, ``[strategy]``, ``[verify]``, ``[compute]``) and ``nested`` at the top.  A
selection JSON that ``imuopt select`` wrote is a run file too: its ``config.run`` reruns it.
"""

from __future__ import annotations

import json
import re
import sys
import textwrap
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import tomlkit

from placement.core.errors import ConfigError, InputError
from placement.run.config import SECTIONS, RunConfig, defaults_of, field_docs

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib


def read_run_file(path: str | Path) -> dict[str, Any]:
    """The sections of a run file: TOML, a run JSON, or a selection JSON (its ``config.run``).

    Raises
    ------
    InputError
        For a missing or unreadable file, or a JSON that records no run.
    """
    p = Path(path)
    if not p.is_file():
        raise ConfigError(
            "--config", f"no run file at {str(p)!r}; `imuopt config > run.toml` starts one"
        )
    text = p.read_text()
    try:
        if p.suffix == ".json":
            raw = json.loads(text)
        else:
            raw = tomllib.loads(text)
    except (json.JSONDecodeError, tomllib.TOMLDecodeError) as exc:
        raise ConfigError("--config", f"{p} cannot be read: {exc}") from None
    if isinstance(raw, Mapping) and "sites" in raw and "config" in raw:  # a selection
        config = raw["config"]
        run = config.get("run") if isinstance(config, Mapping) else None
        if run is None and isinstance(config, Mapping):
            raise ConfigError(
                "--config", f"{p} is a selection from before run files; it records no run"
            )
        if not isinstance(run, Mapping):
            raise ConfigError(
                "--config",
                f"{p} is not a selection imuoptimize wrote: its config (and config.run) must "
                f"be tables of the run's sections; rerun from the selection's *-run.toml",
            )
        return _drop_none(run)
    if not isinstance(raw, Mapping):
        raise ConfigError("--config", f"{p} must hold a table of sections")
    return _drop_none(raw)


def _drop_none(d: Any) -> Any:
    """A recorded run without its ``None`` fields (they are the defaults, as in TOML)."""
    if isinstance(d, Mapping):
        return {k: _drop_none(v) for k, v in d.items() if v is not None}
    return d


def parse_value(text: str) -> Any:
    """A ``--set`` value: a TOML value (``4``, ``0.5``, ``true``, ``["walk", "jog"]``,
    ``{epochs = 2}``) or JSON (``{"epochs": 2}``), else the text itself as a string
    (``birnn``, a path)."""
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        pass
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        if text[:1] in "[{":
            raise ConfigError(
                "--set",
                f"{text!r} is neither a TOML nor a JSON value ({exc.msg}); e.g. "
                f"'{{epochs = 2}}', '[\"walk\", \"jog\"]'",
            ) from None
        return text


def apply_override(run: dict[str, Any], assignment: str) -> None:
    """Set ``SECTION.FIELD[.KEY...]=VALUE`` in ``run`` (a mapping of sections), in place."""
    path, sep, text = assignment.partition("=")
    if not sep or not all(k.strip() for k in path.split(".")):
        raise ConfigError(
            "--set", f"{assignment!r} is not PATH=VALUE; e.g. --set data.params.n_subjects=4"
        )
    set_field(run, path.strip(), parse_value(text.strip()))


def set_field(run: dict[str, Any], dotted: str, value: Any) -> None:
    """Set one field (``problem.k``, ``data.params.n_subjects``) of a mapping of sections, in
    place, making the tables on the way."""
    keys = [k.strip() for k in dotted.split(".")]
    if keys[0] == "verify" and len(keys) > 1 and not isinstance(run.get("verify"), Mapping):
        run["verify"] = {} if run.get("verify") is None else {"n": run["verify"]}  # verify = 8
    node = run
    for key in keys[:-1]:
        child = node.get(key)
        if child is None:
            child = node[key] = {}
        if not isinstance(child, dict):
            raise ConfigError(dotted, f"{key} is a value, not a table; set {'.'.join(keys[:-1])}")
        node = child
    node[keys[-1]] = value


def resolved_toml(config: RunConfig) -> str:
    """``config`` as a commented TOML run file: every field, each with its description;
    ``None`` fields commented out (TOML has no null: left out, they keep their default)."""
    doc = tomlkit.document()
    doc.add(tomlkit.comment("imuoptimize run file: imuopt select --config THIS_FILE"))
    doc.add(tomlkit.comment("Every field is shown with its value; see docs/run-files.md."))
    values = config.to_dict()
    doc.add(tomlkit.nl())
    doc.add(tomlkit.comment("also build the upgrade path 1..k (each step adds one sensor)"))
    doc.add("nested", values["nested"])
    doc.add(tomlkit.comment("surrogates the search is repeated on (seeds after the run's)"))
    doc.add("surrogates", values["surrogates"])
    order = ["data", "surrogate", "scorer", "problem", "strategy", "verify", "compute"]
    for name in order:
        doc.add(tomlkit.nl())
        if name == "verify":
            _verify_table(doc, values["verify"])
            continue
        cls = SECTIONS[name]
        table = tomlkit.table()
        table.comment(_first_line(cls))
        _fill(table, values[name], field_docs(cls))
        doc.add(name, table)
    return tomlkit.dumps(doc)


def _verify_table(doc, verify: Mapping[str, Any] | None) -> None:
    from placement.evaluation.verify import VerifyConfig

    docs = field_docs(VerifyConfig)
    if verify is None:
        doc.add(tomlkit.comment("[verify]  verification by retraining; off. To turn it on:"))
        for key, value in defaults_of(VerifyConfig).items():
            if value is not None and key != "references":
                note = _plain_text(docs.get(key, ""))
                doc.add(tomlkit.comment(f"{key} = {_inline(value)}  # {note}"))
        return
    table = tomlkit.table()
    table.comment(_first_line(VerifyConfig))
    _fill(table, verify, docs)
    doc.add("verify", table)


def _plain_text(rst: str) -> str:
    """A docstring line without its reST markup (``x`` and :class:`~a.B` read as x and B)."""
    rst = re.sub(r":\w+:`~?([\w.]+)`", lambda m: m.group(1).rsplit(".", 1)[-1], rst)
    return rst.replace("``", "")


def _fill(table, values: Mapping[str, Any], docs: Mapping[str, str]) -> None:
    for key, value in values.items():
        for line in textwrap.wrap(_plain_text(docs.get(key, "")), 96):
            table.add(tomlkit.comment(line))
        if value is None:
            table.add(tomlkit.comment(f"{key} =   (not set)"))
        else:
            table.add(key, _item(value))


def _item(value: Any):
    """Dicts as inline tables, so every field of a section stays on one line."""
    if isinstance(value, Mapping):
        inline = tomlkit.inline_table()
        for k, v in value.items():
            if v is not None:
                inline[k] = _item(v)
        return inline
    if isinstance(value, (list, tuple)):
        arr = tomlkit.array()
        arr.extend(_item(v) for v in value)
        return arr
    return value


def _inline(value: Any) -> str:
    return tomlkit.dumps({"v": _item(value)}).partition("=")[2].strip()


def _first_line(cls: type) -> str:
    return (cls.__doc__ or "").strip().splitlines()[0]


def load_run(path: str | Path | None, overrides=(), fields: Mapping[str, Any] | None = None):
    """A validated :class:`RunConfig`: the run file at ``path`` (or the defaults), then each
    ``--set`` assignment, then ``fields`` (dotted paths, the CLI's own flags)."""
    run = read_run_file(path) if path else {}
    for assignment in overrides:
        apply_override(run, assignment)
    for dotted, value in (fields or {}).items():
        set_field(run, dotted, value)
    try:
        return RunConfig.from_dict(run)
    except ConfigError:
        raise
    except (InputError, TypeError) as exc:  # a field given the wrong kind of value
        raise InputError(f"run configuration: {exc}") from None
