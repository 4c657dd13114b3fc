"""A bundle's model as ONNX or TorchScript (or a registered exporter's format), checked
against PyTorch on real windows.

ONNX goes through torch's dynamo exporter (``torch.onnx.export(..., dynamo=True)``, which needs
``onnxscript``) with dynamic batch and time axes, opset 18, and the bundle's metadata in the
model's ``metadata_props``; ONNX Runtime then runs the bundle's check windows (test windows
kept in it) and the largest difference from PyTorch's rotations is reported and bounded.
TorchScript is traced (the same check, with TorchScript's own runtime).
"""

from __future__ import annotations

import contextlib
import io
import json
import logging
import warnings
from pathlib import Path
from typing import Any

import numpy as np
import torch

from placement.core.errors import InputError
from placement.core.io import atomic_write
from placement.core.optional import require
from placement.deploy.bundle import BUNDLE_FILES, Bundle

OPSET = 18
#: the largest difference from PyTorch's rotation matrices an export may show
TOLERANCE = 1e-4
INPUT, OUTPUT = "imu_features", "joint_rotations"


class Exporter:
    """Writes a bundle's model in one format: the contract of an exporter plug-in.

    Registered under its ``name`` in the ``imuoptimize.exporters`` entry-point group, it is
    then a choice of ``imuopt export --format``; :func:`export` checks what it writes against
    PyTorch on the bundle's check windows and writes it atomically, so an exporter only
    writes and runs its file.  :func:`placement.testing.check_exporter_plugin` checks the
    contract.

    Attributes
    ----------
    name : str
    suffix : str
        The file name's ending (``".onnx"``): the default output is ``model{suffix}`` in the
        bundle.
    """

    name: str = ""
    suffix: str = ""

    def write(
        self, bundle: Bundle, model: torch.nn.Module, x: torch.Tensor, out: Path
    ) -> np.ndarray:
        """Write ``model`` (on the CPU, in eval mode) to ``out`` and return what the written
        file computes for ``x`` (B, T, S*12): rotations (B, T, 24, 3, 3)."""
        raise NotImplementedError


class OnnxExporter(Exporter):
    """ONNX through torch's dynamo exporter, run back by ONNX Runtime."""

    name, suffix = "onnx", ".onnx"

    def write(self, bundle, model, x, out):
        return _onnx(bundle, model, x, out)


class TorchScriptExporter(Exporter):
    """A traced TorchScript archive (LibTorch loads it), run back by TorchScript."""

    name, suffix = "torchscript", ".pt"

    def write(self, bundle, model, x, out):
        return _torchscript(model, x, out)


def formats() -> list[str]:
    """The registered export formats."""
    from placement.core import registry

    return registry.names("exporter")


def exporter_for(fmt: str) -> Exporter:
    """The registered exporter of ``fmt``; an :class:`InputError` lists the formats."""
    from placement.core import registry

    if fmt not in formats():
        raise InputError(f"unknown export format {fmt!r}; use one of {', '.join(formats())}")
    return registry.load("exporter", fmt)()


def export(bundle: Bundle, fmt: str, out: str | Path | None = None) -> dict[str, Any]:
    """Write the bundle's model in ``fmt`` to ``out`` (default: ``model{suffix}`` in the
    bundle's folder) and check it.

    Returns
    -------
    dict
        ``path``, ``format``, ``max_abs_diff`` (against PyTorch on the check windows) and
        ``windows`` (how many were compared).

    Raises
    ------
    InputError
        For an unknown format, a missing exporter package (named, with its install command),
        a bundle without check windows, or an export that differs from PyTorch by more than
        :data:`TOLERANCE`.
    """
    exporter = exporter_for(fmt)
    if bundle.check is None or len(bundle.check) == 0:
        raise InputError("this bundle keeps no check windows; retrain it with `imuopt train`")
    if out is None:
        if bundle.folder is None:
            raise InputError(
                "name the file to write (out=): this bundle was not loaded from a folder"
            )
        out = Path(bundle.folder) / f"model{exporter.suffix}"
    out = check_target(bundle, out)
    model = bundle.model.cpu().eval()
    x = torch.as_tensor(bundle.check)
    with torch.no_grad():
        reference = model(x).numpy()
    found: dict[str, float] = {}

    def write_and_check(tmp: Path) -> None:
        # written beside `out` and renamed over it only once it matches PyTorch: a failed
        # export leaves whatever was at `out` as it was
        got = exporter.write(bundle, model, x, tmp)
        found["diff"] = diff = float(np.abs(got - reference).max())
        if not diff <= TOLERANCE:
            raise InputError(
                f"the {fmt} export differs from PyTorch by {diff:.2g} (> {TOLERANCE:g}) on the "
                f"bundle's check windows; nothing was written to {out}"
            )

    atomic_write(out, write_and_check)
    return {"path": str(out), "format": fmt, "max_abs_diff": found["diff"], "windows": len(x)}


def check_target(bundle: Bundle, out: str | Path) -> Path:
    """``out`` as a path an export may write: not a folder, not under a file, and never one
    of the bundle's own files (an export must not replace its input)."""
    out = Path(out)
    if out.is_dir():
        raise InputError(f"--out {str(out)!r} is a folder; name the exported file in it")
    parent = next((p for p in out.parents if p.exists()), None)
    if parent is not None and not parent.is_dir():
        raise InputError(f"--out {str(out)!r} lies under {str(parent)!r}, which is a file; "
                         f"choose a path in a folder")  # fmt: skip
    folder = bundle.folder
    if folder is not None:
        own = {(Path(folder) / name).resolve() for name in BUNDLE_FILES}
        if out.resolve() in own:
            raise InputError(
                f"--out {str(out)!r} is one of the bundle's own files; an export never "
                f"replaces its input: choose another name (default: model.onnx or model.pt in "
                f"the bundle)"
            )
    return out


def _require(module: str):
    return require(module, "deploy", "ONNX export")


def _onnx(bundle: Bundle, model, x: torch.Tensor, out: Path) -> np.ndarray:
    props = {
        "imuoptimize.bundle": json.dumps(bundle.metadata()),
        "imuoptimize.sites": ",".join(bundle.sites),
        "imuoptimize.fingerprint": bundle.fingerprint(),
        "imuoptimize.fps": str(bundle.fps),
        "imuoptimize.normalization": bundle.normalization,
        "imuoptimize.format_version": str(bundle.format_version),
    }
    write_onnx(model, x, out, props)
    return onnx_session(out).run(None, {INPUT: x.numpy()})[0]


def write_onnx(model, x: torch.Tensor, out: str | Path, props: dict[str, str] | None = None):
    """``model`` as ONNX (dynamic batch and time axes, opset :data:`OPSET`) at ``out``, with
    ``props`` in its ``metadata_props``; ``x`` is an example input (B, T, S*12)."""
    onnx = _require("onnx")
    _require("onnxscript")
    dims = {0: torch.export.Dim("batch"), 1: torch.export.Dim("time", min=2, max=1 << 16)}
    if x.shape[0] < 2:  # an axis of size 1 would be exported as a constant
        x = x.repeat(2, 1, 1)
    chatter = logging.getLogger("torch.onnx")
    level = chatter.level
    chatter.setLevel(logging.ERROR)
    try:  # the exporter's progress lines and warnings are not the user's business
        with warnings.catch_warnings(), contextlib.redirect_stdout(io.StringIO()):
            warnings.simplefilter("ignore")
            program = torch.onnx.export(
                model.eval(), (x,), dynamo=True, opset_version=OPSET, input_names=[INPUT],
                output_names=[OUTPUT], dynamic_shapes={"x": dims}, verbose=False,
            )  # fmt: skip
    finally:
        chatter.setLevel(level)
    proto = program.model_proto
    for key, value in (props or {}).items():
        entry = proto.metadata_props.add()
        entry.key, entry.value = key, value
    onnx.checker.check_model(proto)
    onnx.save(proto, str(out))


def onnx_session(path: str | Path, threads: int | None = None):
    """An ONNX Runtime CPU session of an exported model (``threads``: intra-op threads)."""
    ort = _require("onnxruntime")
    options = ort.SessionOptions()
    if threads is not None:
        options.intra_op_num_threads = threads
        options.inter_op_num_threads = 1
    return ort.InferenceSession(str(path), options, providers=["CPUExecutionProvider"])


def _torchscript(model, x: torch.Tensor, out: Path) -> np.ndarray:
    # the tracer warns of the shape checks it records as constants; the check below decides
    # (torch deprecates TorchScript in favour of torch.export; LibTorch still loads it)
    with warnings.catch_warnings(), torch.no_grad():
        warnings.simplefilter("ignore", torch.jit.TracerWarning)
        warnings.simplefilter("ignore", DeprecationWarning)
        traced = torch.jit.trace(model, x)
        traced.save(str(out))
        loaded = torch.jit.load(str(out))
        return loaded(x).numpy()


def check_onnx(path: str | Path, bundle: Bundle) -> Path:
    """Refuse an ``--onnx`` file that is missing, is not an ONNX model, or was exported from
    another bundle (other weights, sites or training data than ``bundle``'s)."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"--onnx {str(path)!r}: no such file; `imuopt export BUNDLE --format "
                         f"onnx` writes one")  # fmt: skip
    try:
        props = onnx_metadata(path)
    except InputError:
        raise
    except Exception:  # protobuf's DecodeError and kin: not a model
        raise InputError(
            f"--onnx {str(path)!r} is not an ONNX model (it does not parse); "
            f"export one with `imuopt export BUNDLE --format onnx`"
        ) from None
    sites = props.get("imuoptimize.sites", "").split(",")
    if "imuoptimize.fingerprint" in props:  # the weights' own hash: any other bundle differs
        theirs, ours = props["imuoptimize.fingerprint"], bundle.fingerprint()
        what = "model"
    else:  # an export without one: its sites and training data name its bundle
        try:
            meta = json.loads(props.get("imuoptimize.bundle", "{}"))
        except json.JSONDecodeError:
            meta = {}
        theirs, ours = meta.get("data_fingerprint"), bundle.data_fingerprint
        what = "data"
    if sites != list(bundle.sites) or theirs != ours:
        raise InputError(
            f"--onnx {str(path)!r} was exported from another bundle (sites "
            f"{','.join(sites) or 'not recorded'}, {what} {theirs or 'not recorded'}) than "
            f"{bundle.folder or 'this bundle'} (sites {','.join(bundle.sites)}, {what} "
            f"{ours}); export this bundle with `imuopt export`"
        )
    return path


def onnx_metadata(path: str | Path) -> dict[str, str]:
    """The ``metadata_props`` of an exported model."""
    onnx = _require("onnx")
    return {p.key: p.value for p in onnx.load(str(path), load_external_data=False).metadata_props}
