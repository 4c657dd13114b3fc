"""Frames per second of IMU mounting-point synthesis: subset skinning against smplx's full mesh.

    python -m experiments.smpl_synthesis_speed [--model PATH] [--batches 1 64 1024]

Both paths run the same maths (shape and pose blend shapes, linear blend skinning) on the same
poses in this process; the ratio is what subset skinning saves.  Without ``--model`` a
generated model of SMPL's size (6,890 vertices) is used, so no licensed file is needed; the
cost depends on sizes, not on the values.
"""

from __future__ import annotations

import argparse
from functools import partial

import numpy as np
import torch
from scipy.spatial.transform import Rotation

from benchmarks.setups import full_mesh, generated_model, rate
from placement.body.smpl import SMPLBody, load_smpl_model, smplx_model
from placement.core.sites import SMPL_SITES


@torch.no_grad()
def subset(body, rot, trans):
    return body.mount_points(rot, trans, SMPL_SITES)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--model", help="an SMPL model file (default: a generated one)")
    p.add_argument("--batches", type=int, nargs="+", default=[1, 64, 1024])
    p.add_argument("--threads", type=int, default=2)
    args = p.parse_args(argv)
    torch.set_num_threads(args.threads)
    arrays = load_smpl_model(args.model) if args.model else generated_model()
    body = SMPLBody(arrays, np.zeros(10))
    full = smplx_model(arrays)  # float64, as SMPLBody: the same arithmetic on both sides
    idx = [body.mount_vertex(s) for s in SMPL_SITES]
    print(
        f"model: {'file ' + args.model if args.model else 'generated, 6890 vertices'}; "
        f"{len(idx)} mounting vertices; float64; torch {torch.__version__}, "
        f"{args.threads} threads"
    )
    print(
        "| batch (frames) | full mesh (smplx) frames/s | subset skinning frames/s "
        "| ratio | max abs diff (m) |"
    )
    print("|---|---|---|---|---|")
    for b in args.batches:
        rot = torch.tensor(Rotation.random(b * 24, random_state=0).as_matrix()).reshape(b, 24, 3, 3)
        trans = torch.zeros(b, 3, dtype=torch.float64)
        run_full = partial(full_mesh, full, rot, trans, idx)
        run_subset = partial(subset, body, rot, trans)
        err = float((run_full() - run_subset()).abs().max())
        f_full, f_sub = rate(run_full, b), rate(run_subset, b)
        print(
            f"| {b} | {f_full:,.0f} | {f_sub:,.0f} | {f_sub / f_full:.1f}x | {err:.1e} |",
            flush=True,
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
