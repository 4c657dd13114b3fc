"""The masked scorer: one trained surrogate; a candidate's absent sites are zeroed."""

from __future__ import annotations

import time
from collections.abc import Collection, Sequence
from typing import Any

import numpy as np
import torch

import placement.scorers.pass_sizes as pass_sizes
from placement import runtime
from placement.core.candidates import Candidate
from placement.core.errors import InputError
from placement.core.metric_names import EVERY_ROBUST, METRICS, split_objective
from placement.core.scoring import ModelScorer, PoseModel
from placement.data.windows import Windows
from placement.metrics import needs_kinematics, per_window_errors, truth_kinematics
from placement.runtime import Runtime
from placement.scorers import build, objectives
from placement.scorers.setup import FromSetup
from placement.sections import DataConfig, ScorerConfig, SurrogateConfig
from surrogates.evaluation import inference_copy, predict_batched


class MaskedScorer(FromSetup, ModelScorer):
    """One trained surrogate; a candidate's absent sites are replaced by the zero baseline.

    Candidates are scored together: the masked inputs of several candidates are stacked
    along the batch, predicted in one stream of forward passes and compared with the ground
    truth's kinematics (computed once) in one metrics pass.

    Parameters
    ----------
    model : PoseModel
        A surrogate trained on the full pool (or with random subsets: ``any_subset``).
    windows : Windows
        Validation windows; their pool is the scorer's.
    objective : str
        Metric to minimise.
    batch_size : int
        Windows per forward pass (64 measured fastest for the small models on 2 CPU cores).
    device : str
        ``"auto"`` (CUDA, then MPS, else CPU) or a torch device; the model and the windows are
        moved there once.
    precision : {"fp32", "bf16", "fp16"}
        Precision of the forward passes: bf16 / fp16 run a copy of the network in that dtype
        (weights and activations; :func:`~surrogates.evaluation.inference_copy`): about 2x
        fp32's forward passes on a CPU with AMX, objectives within 0.01 deg of fp32's on the
        main job's data (docs/performance.md).  Metrics are always computed in float64.
    windows_per_pass : int, optional
        Candidates x windows per metrics pass.  Default: chosen on this host by timing the
        first passes of the real work, and kept in the cache (:mod:`placement.scorers.pass_sizes`);
        scores do not depend on it, only the speed does.
    sensors : sensor spec, optional
        Score on real sensors' readings: ``draws`` draws of this error model
        (:meth:`~placement.data.windows.Windows.with_errors`) of the windows.  Default: the
        windows as given (ideal, or draws made already).
    draws : int
        Error-model draws R; metrics average over all of them.
    seed : int
        Seeds the draws.

    The chosen pass sizes are kept in the cache in force where the scorer is made
    (:mod:`placement.runtime`; a cache of ``""``: in this process only).

    Notes
    -----
    Robust objectives (``objective="KIND:metric"``): ``cvar`` is the mean of the worst 10 % of
    windows across every draw; ``drop_mean`` and ``drop_worst`` are the mean and the worst
    over the placement's sensors of the error when that one sensor reads zero (a one-sensor
    placement then has no sensor left: the model's answer to all zeros).  Their per-window
    values (:meth:`per_window`) average to the objective, so paired statistics apply.
    """

    name = "masked"
    #: how many candidates' per-window objectives are kept per placement size (the best
    #: ones): the near-best analysis reads them instead of scoring its placements again
    keep_window_errors = 32
    robust = EVERY_ROBUST  # drives any registered objective (placement.scorers.objectives)
    partial_metrics = True  # the local-rotation metrics need no forward kinematics

    def __init__(
        self,
        model: PoseModel,
        windows: Windows,
        objective: str = "loc_rot_err",
        batch_size: int = 64,
        *,
        device: str | torch.device = "auto",
        precision: str = "fp32",
        windows_per_pass: int | None = None,
        sensors=None,
        draws: int = 1,
        seed: int = 0,
    ):
        super().__init__(windows.pool, objective, required_sites=windows.required_sites)
        if sensors is not None:
            windows = windows.with_errors(sensors, draws, seed)
        self.sensors = sensors
        #: where and at which precision it scores (fp16 on the CPU refused here), and the
        #: cache of its pass sizes: the runtime in force with this device and precision
        self.runtime = Runtime.resolve(device, precision)
        self.model = self.runtime.place(model)  # a copy there, never the caller's moved
        self.windows = windows
        self.batch_size = batch_size
        if windows_per_pass is not None and windows_per_pass < 1:
            raise InputError(f"windows_per_pass must be a positive integer; got {windows_per_pass}")
        self.windows_per_pass = None if windows_per_pass is None else int(windows_per_pass)
        self._x: torch.Tensor | None = None  # the windows' features on the device
        self._truth = None  # ground-truth kinematics on the device, computed on first use
        self._infer: PoseModel | None = None  # the model at the scorer's precision
        #: how the surrogate was obtained (set by :meth:`from_sections`)
        self.training: dict[str, Any] = {}
        # members -> (objective, its (N,) per-window values), the best few evaluated
        self._window_errors: dict[frozenset[str], tuple[float, np.ndarray]] = {}

    @property
    def device(self) -> torch.device:
        """Where the scorer computes."""
        return self.runtime.device

    @property
    def precision(self) -> str:
        """The inference precision (``"fp32"``, ``"bf16"``, ``"fp16"``)."""
        return self.runtime.precision

    def __getstate__(self) -> dict[str, Any]:
        # what derives from the model and the windows is rebuilt where the scorer lands (a
        # job's worker): the truth's float64 kinematics alone are about 3x the windows' size
        return {**self.__dict__, "_x": None, "_truth": None, "_infer": None}

    @classmethod
    def from_sections(
        cls, train: Windows, val: Windows, *, data: DataConfig, surrogate: SurrogateConfig,
        scorer: ScorerConfig, batch_size: int = 64,
    ) -> MaskedScorer:  # fmt: skip
        """Train (or load from the cache) one surrogate on the whole pool and score with it,
        in the runtime in force (:mod:`placement.scorers.build`)."""
        model, info = build.whole_pool_surrogate(surrogate, train, val)
        made = cls.in_runtime(
            model,
            build.scoring_windows(val, data),
            objective=scorer.objective,
            batch_size=batch_size,
        )
        made.sensors = data.sensors
        made.training = info
        if not info.get("cached"):
            made.cost.trainings += 1
        return made

    @classmethod
    def in_runtime(cls, model: PoseModel, windows: Windows, **options: Any) -> MaskedScorer:
        """A scorer on the device and at the precision of the runtime in force
        (:mod:`placement.runtime`); ``options`` as the constructor's."""
        rt = runtime.current()
        return cls(model, windows, device=rt.device, precision=rt.precision, **options)

    @property
    def surrogate_kind(self) -> str:
        """``"any-subset"`` when the surrogate was trained with random site masks, else
        ``"full-pool"`` (masking then puts it out of distribution)."""
        return "any-subset" if getattr(self.model, "any_subset", False) else "full-pool"

    def _features(self) -> torch.Tensor:
        if self._x is None:
            self._x = self.windows.x.to(self.device)
        return self._x

    @property
    def _n_truth(self) -> int:
        """Windows with their own ground truth (error-model draws share it)."""
        return len(self.windows) // self.windows.draws

    def truth(self) -> dict[str, torch.Tensor]:
        """:func:`~placement.metrics.truth_kinematics` of the windows, on the device, once
        (once per distinct window: the error-model draws of a window share it)."""
        if self._truth is None:
            y = self.windows.y[: self._n_truth]
            self._truth = truth_kinematics(y.to(self.device))
        return self._truth

    def masked_inputs(self, candidate: Candidate, x: torch.Tensor | None = None) -> torch.Tensor:
        """(N, W, S*12) features with the candidate's absent sites zeroed."""
        x = self._features() if x is None else x
        keep = torch.as_tensor(candidate.mask, dtype=x.dtype, device=x.device)
        return (x * keep[:, None]).flatten(-2)

    @property
    def inference_model(self) -> PoseModel:
        """The surrogate as the scorer runs it: itself in fp32, a copy in bf16 / fp16
        (:func:`~surrogates.evaluation.inference_copy`), made once."""
        if self._infer is None:
            self._infer = inference_copy(self.model, self.precision)
        return self._infer

    def _predict(self, x: torch.Tensor) -> torch.Tensor:
        return predict_batched(self.inference_model, x, self.batch_size, precision=self.precision)

    def predict(self, candidate: Candidate) -> torch.Tensor:
        """(N, W, 24, 3, 3) predicted local rotations with only the candidate's sites."""
        return self._predict(self.masked_inputs(candidate))

    def per_window(
        self, candidates: Sequence[Candidate], metrics: Collection[str] | None = None
    ) -> list[dict[str, np.ndarray]]:
        """Every metric (or those in ``metrics``; a robust objective when the scorer has one)
        per validation window, per candidate: ``metric -> (N,)`` arrays.

        Candidates are stacked ``windows_per_pass // N`` at a time (at least one), or as
        many as this host scores fastest (:meth:`pass_tuner`).
        """
        kind, metric = split_objective(self.objective)
        candidates = list(candidates)
        if metrics is not None:  # the base metric of a robust objective, and plain metrics
            names = {split_objective(m)[1] for m in metrics} | ({metric} if kind else set())
            metrics = [m for m in METRICS if m in names]
        robust = self._robust_objective(kind)
        if robust is None or not robust.drops:
            rows = self._per_window_masks(np.stack([c.mask for c in candidates]), metrics)
            if robust is not None:
                for row in rows:
                    row[self.objective] = robust.per_window(row[metric], [])
            return rows
        # each candidate with each of its sensors dropped, all in one batched stream
        masks, owners = [c.mask for c in candidates], []
        for i, c in enumerate(candidates):
            for j in np.flatnonzero(c.mask):
                drop = c.mask.copy()
                drop[j] = False
                masks.append(drop)
                owners.append(i)
        rows = self._per_window_masks(np.stack(masks), metrics)
        out, dropped = rows[: len(candidates)], rows[len(candidates) :]
        owners = np.array(owners)
        for i, row in enumerate(out):
            subs = [dropped[k][metric] for k in np.flatnonzero(owners == i)]
            row[self.objective] = robust.per_window(row[metric], subs)
        return out

    def _robust_objective(self, kind: str | None) -> objectives.Objective | None:
        """The registered objective ``kind`` (``None`` for a plain metric), looked up once:
        a search asks for it on every pass."""
        if kind is None:
            return None
        cached = self.__dict__.get("_robust")
        if cached is None or cached.name != kind:
            cached = self.__dict__["_robust"] = objectives.load(kind)
        return cached

    def _per_window_masks(
        self, site_masks: np.ndarray, metrics: Sequence[str] | None = None
    ) -> list[dict[str, np.ndarray]]:
        x = self._features()
        n, base = x.shape[0], self._n_truth
        truth = self.truth()
        fixed = self.windows_per_pass
        tuner = self.pass_tuner(metrics) if fixed is None else None
        out: list[dict[str, np.ndarray]] = []
        start = 0
        while start < len(site_masks):
            size = tuner.next_size() if tuner is not None else max(1, fixed // max(n, 1))
            chunk = site_masks[start : start + size]
            start, clock = start + len(chunk), time.perf_counter()
            masks = torch.as_tensor(chunk, dtype=x.dtype, device=x.device)
            stacked = (x[None] * masks[:, None, None, :, None]).flatten(-2).flatten(0, 1)
            pred = self._predict(stacked)
            # draws of one window share its truth: they are extra leading candidate rows
            errors = per_window_errors(
                pred.unflatten(0, (len(chunk) * (n // base), base)),
                None,
                truth=truth,
                fps=self.windows.fps,
                metrics=metrics,
            )
            host = {k: v.reshape(len(chunk), n).cpu().numpy() for k, v in errors.items()}
            if tuner is not None:  # the copy to the host waited for the device's work
                tuner.record(size, len(chunk), time.perf_counter() - clock)
            out.extend({k: v[i] for k, v in host.items()} for i in range(len(chunk)))
        return out

    def pass_tuner(self, metrics: Collection[str] | None = None) -> pass_sizes.PassSizeTuner:
        """This process's tuner of candidates per pass for the scorer's network, windows and
        kind of metrics (those needing forward kinematics, or not): its ``chosen_`` is the
        size in use once chosen."""
        x = self._features()
        workload = {
            "network": type(self.model).__name__,
            "parameters": sum(p.numel() for p in self.model.parameters()),
            "precision": self.precision,
            "batch_size": self.batch_size,
            "windows": tuple(x.shape[:3]),
            "kinematics": needs_kinematics(metrics),
        }
        return pass_sizes.tuner(workload, x.shape[0], self.runtime)

    def _evaluate(self, candidates):
        return self._evaluate_some(candidates, None)

    def _evaluate_some(self, candidates, metrics):
        candidates = list(candidates)
        rows = self.per_window(candidates, metrics)
        out = [{k: float(v.mean(dtype=np.float64)) for k, v in errors.items()} for errors in rows]
        for c, errors, means in zip(candidates, rows, out):
            if self.objective in errors:
                self._keep_window_errors(c.members, means[self.objective], errors[self.objective])
        return out

    def _keep_window_errors(self, members: frozenset[str], mean: float, errors: np.ndarray):
        kept = self._window_errors
        kept[members] = (mean, np.asarray(errors, dtype=np.float64))
        same = [m for m in kept if len(m) == len(members)]
        if len(same) > self.keep_window_errors:
            del kept[max(same, key=lambda m: kept[m][0])]

    def window_errors(self, candidates: Sequence[Candidate]) -> list[np.ndarray]:
        """The objective per validation window (and draw), ``(N,)`` per candidate: the kept
        values of the best candidates evaluated so far, the others scored now (their time
        joins :attr:`cost`'s seconds; no evaluation is counted, as their means are known)."""
        candidates = list(candidates)
        missing = [c for c in candidates if c.members not in self._window_errors]
        if missing:
            start = time.perf_counter()
            rows = self.per_window(missing, [self.objective])
            self.cost.seconds += time.perf_counter() - start
            self.window_rescores += len(missing)
            fresh = {c.members: r[self.objective] for c, r in zip(missing, rows)}
        else:
            fresh = {}
        return [
            fresh[c.members] if c.members in fresh else self._window_errors[c.members][1]
            for c in candidates
        ]

    def clear_cache(self) -> None:
        super().clear_cache()
        self._window_errors.clear()

    @property
    def window_sequences(self) -> np.ndarray:
        return self.windows.sequences

    def subset(self, n_windows: int, seed: int = 0) -> MaskedScorer:
        """The same surrogate scored on a fixed, seeded subset of ``n_windows`` validation
        windows (sharing the model and device): a cheap screening stage for wide searches.

        The subset's standard error is what :meth:`per_window` gives divided by
        ``sqrt(n_windows)``; searches report it (``screening`` in their result).
        """
        n = self._n_truth
        if isinstance(n_windows, bool) or not isinstance(n_windows, int) or n_windows < 2:
            raise InputError(f"a screening subset needs at least 2 windows; got {n_windows!r}")
        if n_windows >= n:
            return self
        rng = np.random.default_rng(seed)
        index = np.sort(rng.choice(n, size=n_windows, replace=False))
        draws = self.windows.draws
        sub = MaskedScorer(
            self.model,
            self.windows.select(np.concatenate([index + r * n for r in range(draws)]), draws=draws),
            self.objective,
            self.batch_size,
            device=self.device,
            precision=self.precision,
            windows_per_pass=self.windows_per_pass,
        )
        sub.runtime = self.runtime  # its cache too, whatever is in force now
        sub.training, sub.sensors, sub._infer = self.training, self.sensors, self.inference_model
        return sub

    def describe(self) -> dict:
        return {
            **super().describe(),
            "surrogate": self.surrogate_kind,
            "windows": len(self.windows),
            "device": str(self.device),
            "precision": self.precision,
            "sensors": self.sensors,
            "draws": self.windows.draws,
        }
