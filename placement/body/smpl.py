"""SMPL bodies through smplx: safe model loading and subset skinning of mounting vertices.

Model files are the user's (SMPL is distributed after registration).  Both the original
``.pkl`` (whose arrays are chumpy objects: read with :mod:`placement.core.safe_pickle`, no chumpy or
code execution needed) and plain ``.npz`` files load; smplx reads them through its
``data_struct`` argument (its own ``.npz`` path fails, docs/internals.md).

:class:`SMPLBody` skins only the vertices that carry sensors, with the same maths as the full
mesh (shape and pose blend shapes, linear blend skinning), so synthesis costs a few vertices per
frame instead of 6,890.
"""

from __future__ import annotations

import hashlib
import os
import zipfile
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from placement.body.base import BodyModel
from placement.body.kinematics import apply_cm, chain, from_component_major, to_component_major
from placement.body.surface import SEGMENT_OF_JOINT, farthest_point_indices
from placement.core.errors import CorruptFileError, InputError
from placement.core.safe_pickle import safe_load
from placement.core.sites import N_JOINTS, Site, SitePool

REQUIRED_KEYS = (
    "v_template",
    "shapedirs",
    "posedirs",
    "J_regressor",
    "weights",
    "kintree_table",
    "f",
)

#: Hand-picked mounting vertices of the anchors' six sensors, by SMPL joint (docs/reference.md §2).
VERTEX_SETS: dict[str, dict[int, int]] = {
    "transpose": {18: 1961, 19: 5424, 4: 1176, 5: 4662, 15: 411, 0: 3021},
    "dip": {18: 1962, 19: 5431, 4: 1096, 5: 4583, 15: 412, 0: 3021},
    "imuposer": {18: 1961, 19: 5424, 1: 876, 2: 4362, 15: 411, 0: 3021},
}

SMPL_HELP = (
    "SMPL model files are distributed by the Max Planck Institute after free registration at "
    "https://smpl.is.tue.mpg.de ('SMPL for Python'). Put SMPL_NEUTRAL.pkl (or SMPL_MALE.pkl / "
    "SMPL_FEMALE.pkl, or an .npz made by `imuopt convert-smpl`) in {where} or pass its path, "
    "e.g. --body smpl:/path/to/SMPL_NEUTRAL.pkl."
)


def default_model_dir() -> Path:
    """``$IMUOPT_SMPL_DIR`` or ``~/.cache/imuoptimize/smpl``."""
    return Path(os.environ.get("IMUOPT_SMPL_DIR", Path.home() / ".cache/imuoptimize/smpl"))


def find_model_file(path: str | Path | None = None, gender: str = "neutral") -> Path:
    """Resolve a model file from a file, a folder, or the default folder.

    Raises
    ------
    FileNotFoundError
        Saying where SMPL is obtained and where to put it.
    """
    where = Path(path) if path is not None else default_model_dir()
    if where.is_file():
        return where
    if where.is_dir():
        stem = f"SMPL_{gender.upper()}"
        names = [
            f"{stem}.npz",
            f"{stem}.pkl",
            f"basicmodel_{gender[0]}_lbs_10_207_0_v1.0.0.pkl",
            f"basicModel_{gender[0]}_lbs_10_207_0_v1.0.0.pkl",
            "basicmodel_neutral_lbs_10_207_0_v1.1.0.pkl",
        ]
        for name in names:
            if (where / name).is_file():
                return where / name
    raise FileNotFoundError(
        f"no SMPL model file found at {where}. " + SMPL_HELP.format(where=where)
    )


def smpl_body(path: str | None = None) -> Path:
    """The ``smpl`` body plug-in: ``--body smpl:PATH`` gives datasets the SMPL model file found
    at PATH (a file or a folder; the default model folder when empty)."""
    return find_model_file(path)


def load_smpl_model(
    path: str | Path | None = None, gender: str = "neutral"
) -> dict[str, np.ndarray]:
    """Load SMPL model arrays from ``.npz`` or ``.pkl`` (chumpy or plain), safely.

    Returns
    -------
    dict
        ``v_template`` (V, 3), ``shapedirs`` (V, 3, B), ``posedirs`` (V, 3, 207),
        ``J_regressor`` (24, V) dense, ``weights`` (V, 24), ``kintree_table`` (2, 24),
        ``f`` (F, 3).
    """
    file = find_model_file(path, gender)
    if file.suffix == ".npz":
        try:
            with np.load(file, allow_pickle=False) as z:
                data = {k: z[k] for k in z.files}
        except (ValueError, OSError, EOFError, zipfile.BadZipFile, AttributeError) as exc:
            raise CorruptFileError(
                f"{file}: not a readable SMPL .npz ({type(exc).__name__}: {exc}); convert the "
                f"original model with `imuopt convert-smpl SMPL.pkl SMPL.npz`"
            ) from None
    elif file.suffix == ".pkl":
        data = safe_load(file)
    else:
        raise ValueError(f"{file}: SMPL model files are .pkl or .npz")
    missing = [k for k in REQUIRED_KEYS if k not in data]
    if missing:
        raise InputError(
            f"{file} is not an SMPL model: missing {missing}; use the SMPL model file from "
            f"https://smpl.is.tue.mpg.de (e.g. SMPL_NEUTRAL.pkl)"
        )
    out = {k: np.asarray(data[k]) for k in REQUIRED_KEYS}
    out["J_regressor"] = np.asarray(out["J_regressor"], dtype=np.float64)
    out["kintree_table"] = out["kintree_table"].astype(np.int64)
    out["f"] = out["f"].astype(np.int64)
    v = out["v_template"].shape[0]
    expect = {
        "v_template": (v, 3),
        "J_regressor": (N_JOINTS, v),
        "weights": (v, N_JOINTS),
        "kintree_table": (2, N_JOINTS),
    }
    for key, shape in expect.items():
        if out[key].shape != shape:
            raise ValueError(f"{file}: {key} has shape {out[key].shape}, expected {shape}")
    if out["shapedirs"].shape[:2] != (v, 3) or out["posedirs"].shape != (v, 3, 207):
        raise ValueError(f"{file}: shapedirs must be (V, 3, B) and posedirs (V, 3, 207)")
    return out


def convert_smpl(src: str | Path, dst: str | Path) -> Path:
    """Write a clean ``.npz`` (plain numpy, no pickle) from any SMPL model file."""
    arrays = load_smpl_model(src)
    dst = Path(dst)
    np.savez(dst, **arrays)
    return dst if dst.suffix == ".npz" else dst.with_suffix(dst.suffix + ".npz")


def smplx_model(
    arrays: Mapping[str, np.ndarray],
    gender: str = "neutral",
    num_betas: int = 10,
    dtype=torch.float64,
):
    """An ``smplx.SMPL`` built from loaded arrays (through ``data_struct``)."""
    import smplx
    from smplx.utils import Struct

    return smplx.SMPL(
        model_path="", data_struct=Struct(**arrays), gender=gender, num_betas=num_betas, dtype=dtype
    )


_MODELS: dict[int, tuple[Mapping[str, np.ndarray], Any]] = {}


def _shared_smplx_model(arrays: Mapping[str, np.ndarray]):
    """One smplx model per loaded arrays object (building one measured ~15 ms, as long as
    skinning a 1,000-frame sequence): the bodies of a dataset, one per sequence's betas,
    share it.  The arrays are kept alive with it, so their ``id`` cannot be reused."""
    hit = _MODELS.get(id(arrays))
    if hit is not None and hit[0] is arrays:
        return hit[1]
    if len(_MODELS) >= 4:
        _MODELS.pop(next(iter(_MODELS)))
    model = smplx_model(arrays)
    _MODELS[id(arrays)] = (arrays, model)
    return model


@dataclass(eq=False)
class SMPLBody(BodyModel):
    """An SMPL body of given shape, skinning only its sensors' mounting vertices.

    Parameters
    ----------
    arrays : mapping
        From :func:`load_smpl_model`.
    betas : sequence of float
        Shape coefficients (the first 10 are used).
    vertices : str or mapping of int to int
        Mounting vertex per SMPL joint: ``"max_weight"`` (the IMUOptimize paper: per joint the
        vertex with the largest skinning weight), a name of :data:`VERTEX_SETS` (its joints use
        the named vertex, the others the largest weight), or your own joint -> vertex mapping.
        A site's own ``vertex`` always wins.
    """

    arrays: Mapping[str, np.ndarray]
    betas: Sequence[float] = ()
    vertices: str | Mapping[int, int] = "max_weight"

    def __post_init__(self) -> None:
        self._model = _shared_smplx_model(self.arrays)
        self._mount_cache: dict = {}  # (vertex ids, device) -> _mount_arrays
        betas = np.zeros(10)
        given = np.asarray(self.betas, dtype=np.float64).ravel()[:10]
        betas[: len(given)] = given
        self._betas = torch.from_numpy(betas)[None]
        m = self._model
        from smplx.lbs import blend_shapes, vertices2joints

        with torch.no_grad():
            self._v_shaped = (
                m.v_template + blend_shapes(self._betas.to(m.v_template.dtype), m.shapedirs)
            )[0]
            self._joints_rest = vertices2joints(m.J_regressor, self._v_shaped[None])[0]
        self._parents_tuple = tuple(int(p) for p in m.parents.tolist())
        # each joint's rest offset from its parent: the chain's bones for this shape
        self._bone_offsets = self._joints_rest - self._joints_rest[list(self._parents_tuple)]
        weights = m.lbs_weights
        self._default_vertex = {j: int(torch.argmax(weights[:, j])) for j in range(N_JOINTS)}
        if isinstance(self.vertices, str) and self.vertices != "max_weight":
            if self.vertices not in VERTEX_SETS:
                raise KeyError(
                    f"unknown vertex set {self.vertices!r}; known: max_weight, "
                    f"{', '.join(VERTEX_SETS)}"
                )
            self._default_vertex.update(VERTEX_SETS[self.vertices])
        elif isinstance(self.vertices, Mapping):
            self._default_vertex.update({int(j): int(v) for j, v in self.vertices.items()})
        n_vertices = self._v_shaped.shape[0]
        bad = [v for v in self._default_vertex.values() if not 0 <= v < n_vertices]
        if bad:
            raise ValueError(f"vertex ids {bad} are outside the model's {n_vertices} vertices")

    @property
    def fingerprint(self) -> str:
        h = hashlib.sha1()
        for k in ("v_template", "shapedirs", "weights"):
            h.update(np.ascontiguousarray(self.arrays[k], dtype=np.float32).tobytes())
        h.update(self._betas.numpy().tobytes())
        h.update(repr(sorted(self._default_vertex.items())).encode())
        return "smpl-" + h.hexdigest()[:10]

    def surface_pool(self, n: int) -> SitePool:
        """``n`` mesh-vertex sites spread over the body by farthest-point sampling of the
        rest mesh (this body's shape), each on the joint with its largest skinning weight and
        named ``region:vVERTEX`` by that joint's segment (``left_forearm:v1234``); in joint
        order.  The named vertex sets (:data:`VERTEX_SETS`) remain the presets."""
        points = self._v_shaped.numpy()
        if isinstance(n, bool) or not isinstance(n, int) or not 1 <= n <= len(points):
            raise InputError(f"a vertex pool needs 1..{len(points)} sites; got {n!r}")
        chosen = farthest_point_indices(points, n)
        owner = torch.argmax(self._model.lbs_weights, dim=1).numpy()
        sites = [
            Site(f"{SEGMENT_OF_JOINT[int(owner[v])].name}:v{v}", int(owner[v]), vertex=int(v))
            for v in chosen
        ]
        return SitePool(sorted(sites, key=lambda s: (s.joint, s.vertex)))

    def mount_vertex(self, site) -> int:
        return site.vertex if site.vertex is not None else self._default_vertex[site.joint]

    def _mount_arrays(self, idx: tuple[int, ...]):
        """For mounting vertices ``idx``: pose blend shapes as an ``(n*3, 207)`` matrix, rest
        positions ``(n*3, 1)`` and skinning weights ``(n, 24)``, on the CPU."""
        m, sel = self._model, torch.tensor(idx)
        posedirs = m.posedirs.view(-1, m.v_template.shape[0], 3)[:, sel]  # (207, n, 3)
        return (
            posedirs.reshape(posedirs.shape[0], -1).T.contiguous(),
            self._v_shaped[sel].reshape(-1, 1),
            m.lbs_weights[sel].contiguous(),
        )

    def forward_kinematics_cm(self, local, root):
        rest_root = self._joints_rest[0].to(device=local.device, dtype=local.dtype)
        return chain(local, self._bone_offsets, self._parents_tuple, rest_root[:, None] + root)

    def kinematics(self, rotations, translation, sites: SitePool | None):
        rotations = torch.as_tensor(rotations)
        lead = rotations.shape[:-3]
        rot = rotations.reshape(-1, N_JOINTS, 3, 3).to(self._v_shaped.dtype)
        dt, dev = rot.dtype, rot.device
        rest = self._joints_rest.to(dev)
        trans = torch.as_tensor(translation, dtype=dt, device=dev).reshape(-1, 3).T  # (3, N)
        local = to_component_major(rot)
        glob, posed = self.forward_kinematics_cm(local, torch.zeros_like(trans))
        mounts = None
        if sites is not None:
            idx = tuple(self.mount_vertex(s) for s in sites)
            # gathered once per set and device: from the 6,890-vertex arrays it measured 8 % of
            # every call
            key = (idx, str(dev))
            if key not in self._mount_cache:
                self._mount_cache[key] = tuple(a.to(dev) for a in self._mount_arrays(idx))
            posedirs, v_rest, w = self._mount_cache[key]
            n, frames = len(idx), local.shape[-1]
            eye = torch.eye(3, dtype=dt, device=dev)[..., None]
            pose_feature = (local[1:] - eye).reshape(-1, frames)  # (207, N)
            v_posed = (v_rest + (posedirs @ pose_feature)).view(n, 3, frames)  # (n, 3, N)
            # linear blend skinning of the mounting vertices only: each joint's rigid transform
            # is x -> G x + (p - G J_rest), blended by the vertex's skinning weights; the
            # blends are plain matrix products over the joints, frames innermost
            shift = posed - apply_cm(glob, rest[..., None])  # (24, 3, N)
            g_blend = (w @ glob.reshape(N_JOINTS, -1)).view(n, 3, 3, frames)
            blend_shift = (w @ shift.reshape(N_JOINTS, -1)).view(n, 3, frames)
            v = apply_cm(g_blend, v_posed) + blend_shift + trans
            mounts = from_component_major(v).reshape(*lead, n, 3)
        joints = from_component_major(posed + trans).reshape(*lead, N_JOINTS, 3)
        return from_component_major(glob).reshape(*lead, N_JOINTS, 3, 3), joints, mounts
