"""The pose model a placement is deployed with, and its bundle on disk.

A search's surrogate scores placements; it is not the model a product runs.  For the sites a
selection chose, :func:`train_bundle` trains that model on only those sites (longer than a
search surrogate, optionally on a sensor profile's errors), tests it on the held-out subjects,
and returns a :class:`Bundle`: the weights and everything needed to feed them and to trust
them (sites with their mounting, input features, frame rate and window, metric convention,
data fingerprint, test errors with intervals, the run configuration).  ``Bundle.save`` writes
a folder; :func:`load_bundle` reads it back safely (``torch.load(weights_only=True)``, JSON,
``np.load(allow_pickle=False)``) and refuses a bundle of a newer format by name.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch

from placement import runtime
from placement.core.errors import InputError
from placement.core.io import atomic_write, atomic_write_text, content_hash
from placement.core.sites import JOINT_NAMES, SitePool

#: the bundle layout this version writes; a larger one on disk is refused
FORMAT_VERSION = 1
META, WEIGHTS, CHECK = "bundle.json", "weights.pt", "check.npz"
BUNDLE_FILES = (META, WEIGHTS, CHECK)
#: test windows kept in the bundle, to check an export against PyTorch
CHECK_WINDOWS = 8
#: the deployment model's training, unless given: longer than a search surrogate's.  From
#: the measured learning curve (benchmarks.deploy_accuracy, docs/howto/deploy.md): on the
#: main job's six sites the validation loss was lowest at epoch 44, 6 % lower than at 40
DEPLOY_TRAIN = {"epochs": 60, "patience": 10}
METRICS = ("loc_rot_err", "global_rot_err", "sip_err", "ang_err", "pos_err")


def mounting(pool: SitePool, sites: Sequence[str]) -> list[dict[str, Any]]:
    """Where each sensor goes and how it is oriented, per site in feature order."""
    out = []
    for name in sites:
        site = pool[pool.index(name)]
        entry = {
            "site": name,
            "joint": site.joint,
            "segment": JOINT_NAMES[site.joint],
            "vertex": site.vertex,
            "surface": list(site.surface) if site.surface is not None else None,
        }
        # the sensor frame the model was trained with
        entry["frame"] = (
            "tangent to the skin: z out of the skin, x along the bone"
            if site.surface is not None
            else f"aligned with the {JOINT_NAMES[site.joint]} segment's frame (T-pose: SMPL axes)"
        )
        out.append(entry)
    return out


@dataclass
class Bundle:
    """A trained deployment model and what it needs to run and be trusted.

    Parameters
    ----------
    model : PoseSurrogate
        Features (B, T, S*12) to local joint rotations (B, T, 24, 3, 3).
    sites : tuple of str
        The S sensor sites, in feature order.
    mounting : list of dict
        Per site: SMPL joint and segment, mesh vertex or surface point, sensor frame.
    normalization : {"global", "root_relative"}
        Input features (:func:`placement.body.imu.imu_features`).
    fps : float
        Frame rate the model was trained at, Hz.
    window : int
        Training window length, frames.
    convention : str
        Metric convention of ``test`` (:mod:`placement.conventions`).
    test : dict
        Held-out test errors: per metric ``mean``, ``low``, ``high`` (95 % bootstrap over
        sequences), and the number of windows and subjects.
    run : dict
        The resolved run configuration the data and network came from.
    train : dict
        The deployment training's :class:`~surrogates.training.TrainConfig` fields.
    history : list of dict
        Per-epoch training and validation loss.
    data_fingerprint : str
        Hash of the training windows (another dataset gives another fingerprint).
    check : ndarray, shape (N, T, S*12)
        A few test windows' features, to check an export against this model.
    folder : Path, optional
        Where :func:`load_bundle` read it from (not saved): writers refuse its files.
    """

    model: Any
    sites: tuple[str, ...]
    mounting: list[dict[str, Any]]
    normalization: str
    fps: float
    window: int
    convention: str
    test: dict[str, Any]
    run: dict[str, Any]
    train: dict[str, Any]
    history: list[dict[str, float]] = field(default_factory=list)
    data_fingerprint: str = ""
    check: np.ndarray | None = None
    format_version: int = FORMAT_VERSION
    folder: Path | None = None

    def metadata(self) -> dict[str, Any]:
        """Everything but the weights and check windows, as plain JSON values."""
        import placement

        skip = ("model", "check", "folder")
        d = {k: v for k, v in asdict(self).items() if k not in skip}
        d["model"] = self.model.config
        d["imuoptimize"] = placement.__version__
        return json.loads(json.dumps(d, default=str))

    def save(self, folder: str | Path) -> Path:
        """Write ``bundle.json``, ``weights.pt`` and ``check.npz`` into ``folder``."""
        folder = Path(folder)
        folder.mkdir(parents=True, exist_ok=True)
        state = {k: v.cpu() for k, v in self.model.state_dict().items()}
        atomic_write(folder / WEIGHTS, lambda tmp: torch.save(state, tmp))
        if self.check is not None:
            atomic_write(folder / CHECK, lambda tmp: _savez(tmp, x=self.check))
        atomic_write_text(folder / META, json.dumps(self.metadata(), indent=1))
        return folder

    def fingerprint(self) -> str:
        """A hash of the weights and what they are fed (sites, features, rate, window):
        an export carries it, so another bundle's export is refused by name."""
        import hashlib

        h = hashlib.sha1(content_hash([list(self.sites), self.normalization, self.fps,
                                       self.window, self.model.config]).encode())  # fmt: skip
        for name, tensor in sorted(self.model.state_dict().items()):
            h.update(name.encode())
            h.update(tensor.detach().cpu().contiguous().numpy().tobytes())
        return h.hexdigest()[:16]

    def mounting_key(self) -> str:
        """A hash of where and how each sensor sits (the sites and their mounting): what a
        calibration depends on, so a retrained bundle of the same mounting keeps it."""
        return content_hash(self.mounting)

    @property
    def causal(self) -> bool:
        """Whether a frame's pose depends only on it and earlier frames (live use)."""
        return bool(getattr(self.model, "causal", False))

    def predict(self, features: torch.Tensor | np.ndarray) -> torch.Tensor:
        """Local joint rotations (B, T, 24, 3, 3) for features (B, T, S*12)."""
        x = torch.as_tensor(np.asarray(features, dtype=np.float32))
        return self.model.predict(x)


def _savez(path: Path, **arrays: np.ndarray) -> None:
    with open(path, "wb") as f:  # a file object: np.savez would add ".npz" to a name
        np.savez(f, **arrays)


def load_bundle(path: str | Path, device: str = "cpu") -> Bundle:
    """A bundle written by :meth:`Bundle.save`.

    Raises
    ------
    InputError
        For a folder that holds no bundle, a damaged one, or a bundle of a newer format
        than this version of imuoptimize reads.
    """
    from placement.compute import resolve_device
    from placement.core import registry

    folder = Path(path)
    meta_path = folder / META if folder.is_dir() else folder
    folder = meta_path.parent
    if not meta_path.is_file():
        raise InputError(f"no bundle at {str(path)!r}: `imuopt train` writes one (a folder)")
    try:
        meta = json.loads(meta_path.read_text())
    except json.JSONDecodeError as exc:
        raise InputError(f"{meta_path} is damaged: {exc}") from None
    version = meta.get("format_version")
    if not isinstance(version, int) or version > FORMAT_VERSION:
        raise InputError(
            f"{folder} is a bundle of format {version!r}, newer than the {FORMAT_VERSION} this "
            f"imuoptimize reads (it was written by imuoptimize {meta.get('imuoptimize')}): "
            f"upgrade imuoptimize to load it"
        )
    _check_metadata(meta, meta_path)
    config = dict(meta.pop("model"))
    arch = config.pop("arch")
    try:
        model = registry.load("surrogate", arch)(**config)
    except TypeError as exc:
        raise InputError(f"{meta_path}: model does not describe a {arch} network ({exc}); "
                         f"retrain the bundle with `imuopt train`") from None  # fmt: skip
    try:
        state = torch.load(folder / WEIGHTS, weights_only=True, map_location="cpu")
    except Exception as exc:  # a truncated zip, a stray pickle: torch raises several kinds
        raise InputError(
            f"{folder / WEIGHTS} is missing or damaged ({type(exc).__name__}: "
            f"{str(exc).splitlines()[0] if str(exc) else 'unreadable'}); retrain the bundle "
            f"with `imuopt train`"
        ) from None
    try:
        model.load_state_dict(state)
    except (RuntimeError, TypeError, AttributeError):
        raise InputError(
            f"{folder / WEIGHTS} does not fit the network {meta_path.name} describes (weights "
            f"of another bundle?); keep each bundle's files together, or retrain it"
        ) from None
    model.to(resolve_device(device)).eval()
    meta.pop("imuoptimize", None)
    meta["sites"] = tuple(meta["sites"])
    return Bundle(model=model, check=_load_check(folder / CHECK), folder=folder, **meta)


#: bundle.json's fields: their JSON types, and a test of the value where one applies
_FIELDS: dict[str, tuple[type | tuple[type, ...], Any]] = {
    "model": (dict, lambda v: isinstance(v.get("arch"), str)),
    "sites": (list, lambda v: v and all(isinstance(s, str) for s in v)),
    "mounting": (list, None),
    "normalization": (str, lambda v: v in ("global", "root_relative")),
    "fps": ((int, float), lambda v: np.isfinite(v) and v > 0),
    "window": (int, lambda v: v >= 1),
    "convention": (str, None),
    "test": (dict, None),
    "run": (dict, None),
    "train": (dict, None),
}
_OPTIONAL = ("history", "data_fingerprint", "format_version", "imuoptimize")


def _check_metadata(meta: dict[str, Any], path: Path) -> None:
    """Refuse a bundle.json whose fields are missing, of the wrong type or out of range,
    naming the field, before any of them is used."""

    def bad(name: str, problem: str) -> InputError:
        return InputError(
            f"{path}: {name} {problem}; the file is damaged or was edited by hand: retrain "
            f"the bundle with `imuopt train`"
        )

    for name, (kind, valid) in _FIELDS.items():
        if name not in meta:
            raise bad(name, "is missing")
        value = meta[name]
        if isinstance(value, bool) or not isinstance(value, kind):
            raise bad(name, f"must be {_kind_name(kind)}; it is {value!r}")
        if valid is not None and not valid(value):
            raise bad(name, f"has an invalid value {value!r}")
    if len(meta["mounting"]) != len(meta["sites"]):
        raise bad("mounting", f"lists {len(meta['mounting'])} sensors for "
                              f"{len(meta['sites'])} sites")  # fmt: skip
    unknown = sorted(set(meta) - set(_FIELDS) - set(_OPTIONAL))
    if unknown:
        raise bad(f"fields {unknown}", "are not bundle fields")


def _kind_name(kind) -> str:
    names = {dict: "a table", list: "a list", str: "a string", int: "an integer"}
    if isinstance(kind, tuple):
        return "a number"
    return names.get(kind, kind.__name__)


def _load_check(path: Path) -> np.ndarray | None:
    """The bundle's check windows, or ``None`` where it keeps none."""
    if not path.is_file():
        return None
    try:
        with np.load(path, allow_pickle=False) as f:
            check = f["x"]
    except Exception as exc:  # truncated zip, no "x", an object array
        raise InputError(
            f"{path} is damaged ({type(exc).__name__}); delete it to load the bundle without "
            f"export checks, or retrain the bundle"
        ) from None
    if check.ndim != 3 or not np.isfinite(check).all():
        raise InputError(f"{path} holds no (N, T, features) finite windows; delete it or "
                         f"retrain the bundle")  # fmt: skip
    return check


def _test_summary(model, test, subjects) -> dict[str, Any]:
    """Every metric of ``model`` on the held-out windows: mean and interval per sequence."""
    from placement.evaluation.stats import mean_interval
    from placement.metrics import per_window_errors
    from surrogates.evaluation import predict_batched

    per = per_window_errors(predict_batched(model, test.flat), test.y, fps=test.fps)
    summary: dict[str, Any] = {"windows": len(test), "subjects": sorted(subjects)}
    for m in METRICS:
        mean, low, high = mean_interval(per[m].cpu().numpy()[None], test.sequences)
        summary[m] = {"mean": mean, "low": low, "high": high}
    return summary


def train_bundle(
    sites: Sequence[str],
    run: Any = None,
    *,
    train: Mapping[str, Any] | None = None,
    causal: bool = False,
    progress: bool | None = None,
) -> Bundle:
    """Train, test and bundle the deployment model of a placement.

    Parameters
    ----------
    sites : sequence of str
        The placement (a selection's ``sites``).
    run : RunConfig or mapping, optional
        Where the data, features and network come from (a selection's ``config["run"]``;
        another architecture or size: change its ``surrogate`` section); defaults: the
        built-in data and the Transformer.  The bundle records it as it was trained.
    train : mapping, optional
        TrainConfig fields of the deployment training (``epochs``, ``sensors`` to train on a
        profile's errors, ...); unset fields: the run's surrogate training with 60 epochs and
        a patience of 10 (:data:`DEPLOY_TRAIN`).
    causal : bool
        Train the architecture's causal form (a frame's pose from it and earlier frames:
        live use without waiting for future frames; docs/howto/deploy.md measures its cost).
    progress : bool, optional
        Progress bars (default: the setting in force, :mod:`placement.runtime`).

    Raises
    ------
    InputError
        For a site the data does not have, or a bad setting (named).
    """
    from placement.run.api import load_data, split_data
    from placement.run.config import RunConfig
    from surrogates.model import build_surrogate
    from surrogates.training import TrainConfig, fit

    config = run if isinstance(run, RunConfig) else RunConfig.from_dict(dict(run or {}))
    seed, compute, net = config.problem.seed, config.compute, config.surrogate
    tcfg = TrainConfig.from_dict(
        {**config.surrogate.train, **DEPLOY_TRAIN, **(train or {})},
        seed=seed, device=compute.device, precision=compute.precision,
    )  # fmt: skip
    with runtime.settings(progress=progress, cache_dir=compute.cache_dir):
        dataset = load_data(config.data, seed, config.problem.synthesised_pool)
    missing = [s for s in sites if s not in dataset.pool.names]
    if missing or not sites:
        raise InputError(f"sites {missing or list(sites)} are not sites of {dataset.name}")
    train_w, val_w, test_w, subjects = split_data(dataset, config.data, seed)
    if test_w is None or len(test_w) == 0:
        raise InputError("the deployment model is tested on held-out subjects: give data.split "
                         "a test share")  # fmt: skip
    placed = [w.with_sites(sites) for w in (train_w, val_w, test_w)]
    model = build_surrogate(net.architecture, len(sites), seed=seed, size=net.size,
                            causal=causal, **net.network)  # fmt: skip
    info = fit(model, placed[0], placed[1], tcfg, progress=runtime.bars(progress))
    test = placed[2]
    summary = _test_summary(model, test, subjects["test"])
    return Bundle(
        model=model.cpu().eval(),
        sites=tuple(test.pool.names),
        mounting=mounting(dataset.pool, test.pool.names),
        normalization=config.data.normalization,
        fps=float(test.fps),
        window=config.data.window,
        convention="per_window",
        test=summary,
        run=config.to_dict(),
        train={k: v for k, v in asdict(tcfg).items() if k != "threads"},
        history=info["history"],
        data_fingerprint=placed[0].fingerprint(),
        check=test.flat[:CHECK_WINDOWS].cpu().numpy(),
    )
