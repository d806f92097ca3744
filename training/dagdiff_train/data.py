"""Datagen shards (docs/model-contract.md): manifest.json + one .npz per object.

Everything is held in memory (a shard is a few hundred kB). Batches are built in numpy: per
object a random z-rotation about the cloud centroid (cloud, poses and SDF points together), the
model-unit map (p - c) * scale, then random subsets of pairs, collision poses and SDF points.
"""

import hashlib
import json
import os
from dataclasses import dataclass

import numpy as np
import torch


@dataclass
class Shard:
    name: str
    family: str
    points: np.ndarray  # (N, 3) m, world
    pair_R: np.ndarray  # (P, 2, 3, 3)
    pair_t: np.ndarray  # (P, 2, 3) m, world
    pair_fc: np.ndarray  # (P,) float 0/1
    coll_R: np.ndarray  # (G, 3, 3)
    coll_t: np.ndarray  # (G, 3)
    coll_gripper: np.ndarray  # (G,) int64
    coll_label: np.ndarray  # (G,) float 0/1
    sdf_points: np.ndarray  # (S, 3)
    sdf: np.ndarray  # (S,)


class Dataset:
    def __init__(self, root: str, verify: bool = True):
        self.root = root
        with open(os.path.join(root, "manifest.json")) as f:
            self.manifest = json.load(f)
        m = self.manifest
        if m.get("format") != 1:
            raise ValueError(f"{root}: unsupported data format {m.get('format')!r}")
        self.points = int(m["points"])
        self.query_points = [np.asarray(g["query_points"], np.float32) for g in m["grippers"]]
        self.grippers = [g["arm"] for g in m["grippers"]]
        self.content_hash = m["content_hash"]
        self.shards = []
        digests = []
        for o in m["objects"]:
            path = os.path.join(root, o["file"])
            raw = open(path, "rb").read()
            if verify:
                d = hashlib.sha256(raw).hexdigest()
                if d != o["sha256"]:
                    raise ValueError(f"{path}: sha256 {d} != manifest {o['sha256']}")
            digests.append(o["sha256"])
            z = np.load(path)
            pt = z["pair_tcp"].astype(np.float32).reshape(-1, 2, 4, 4)
            ct = z["coll_tcp"].astype(np.float32).reshape(-1, 4, 4)
            self.shards.append(
                Shard(
                    name=os.path.splitext(o["file"])[0],
                    family=o.get("family", "?"),
                    points=z["points"].astype(np.float32),
                    pair_R=pt[:, :, :3, :3].copy(),
                    pair_t=pt[:, :, :3, 3].copy(),
                    pair_fc=z["pair_fc"].astype(np.float32).reshape(-1),
                    coll_R=ct[:, :3, :3].copy(),
                    coll_t=ct[:, :3, 3].copy(),
                    coll_gripper=z["coll_gripper"].astype(np.int64).reshape(-1),
                    coll_label=z["coll_label"].astype(np.float32).reshape(-1),
                    sdf_points=z["sdf_points"].astype(np.float32).reshape(-1, 3),
                    sdf=z["sdf"].astype(np.float32).reshape(-1),
                )
            )
        # The contract: content_hash = sha256 over the shards' sha256 in order. Check what we can.
        self.hash_checked = None
        for joiner in ("", "\n"):
            if hashlib.sha256(joiner.join(digests).encode()).hexdigest() == self.content_hash:
                self.hash_checked = True
        if self.hash_checked is None:
            self.hash_checked = False

    def counts(self):
        s = self.shards
        return {
            "objects": len(s),
            "pairs": int(sum(len(x.pair_fc) for x in s)),
            "pairs_passing": int(sum(x.pair_fc.sum() for x in s)),
            "collision": int(sum(len(x.coll_label) for x in s)),
            "collision_positive": int(sum(x.coll_label.sum() for x in s)),
            "sdf": int(sum(len(x.sdf) for x in s)),
            "families": sorted({x.family for x in s}),
        }


def rot_z(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]], np.float32)


def _take(rng, n_have, n_want):
    if n_have == 0:
        return np.zeros(0, np.int64)
    return rng.choice(n_have, n_want, replace=n_have < n_want)


class ObjectView:
    """One shard mapped to model units, optionally rotated about z through the centroid."""

    def __init__(self, shard: Shard, scale: float, npoints: int, rng, angle: float = 0.0):
        c = shard.points.mean(0)
        Rz = rot_z(angle)
        self.Rz = Rz
        pts = shard.points
        if len(pts) != npoints:
            idx = _take(rng, len(pts), npoints) if rng is not None else np.arange(npoints) % len(pts)
            pts = pts[idx]
        self.points = ((pts - c) @ Rz.T) * scale
        self.pair_R = np.einsum("ij,pgjk->pgik", Rz, shard.pair_R)
        self.pair_t = ((shard.pair_t - c) @ Rz.T) * scale
        self.pair_fc = shard.pair_fc
        self.coll_R = np.einsum("ij,gjk->gik", Rz, shard.coll_R)
        self.coll_t = ((shard.coll_t - c) @ Rz.T) * scale
        self.coll_gripper = shard.coll_gripper
        self.coll_label = shard.coll_label
        self.sdf_points = ((shard.sdf_points - c) @ Rz.T) * scale
        self.sdf = shard.sdf * scale


class Sampler:
    """Random training batches: `objects` shards, each with its own subsets."""

    def __init__(self, ds: Dataset, scale: float, npoints: int, seed: int, augment: bool = True,
                 denoise_force_closure_only: bool = False):
        """denoise_force_closure_only: draw the denoising pairs from the force-closure pairs only
        (the force-closure head still sees both classes), so the energy models the pairs worth
        sampling rather than every antipodal pair the generator tried."""
        self.ds = ds
        self.fc_only = denoise_force_closure_only
        self.scale = scale
        self.npoints = npoints
        self.rng = np.random.default_rng(seed)
        self.augment = augment
        self.with_pairs = [i for i, s in enumerate(ds.shards)
                           if (s.pair_fc.sum() if denoise_force_closure_only else len(s.pair_fc)) > 0]
        self.with_coll = [i for i, s in enumerate(ds.shards) if len(s.coll_label) > 0]

    def batch(self, objects: int, pairs: int, fc_pairs: int, coll: int, sdf: int, stage: int = 1):
        pool = self.with_pairs if stage == 1 else self.with_coll
        ids = self.rng.choice(pool, objects, replace=len(pool) < objects)
        out = {k: [] for k in ("points", "pair_R", "pair_t", "fc_R", "fc_t", "fc_y", "coll_R", "coll_t",
                               "coll_g", "coll_y", "sdf_p", "sdf_y")}
        for i in ids:
            sh = self.ds.shards[i]
            a = self.rng.uniform(-np.pi, np.pi) if self.augment else 0.0
            v = ObjectView(sh, self.scale, self.npoints, self.rng, a)
            out["points"].append(v.points)
            if stage == 1:
                if self.fc_only:
                    positive = np.flatnonzero(v.pair_fc > 0.5)
                    j = positive[_take(self.rng, len(positive), pairs)]
                else:
                    j = _take(self.rng, len(v.pair_fc), pairs)
                out["pair_R"].append(v.pair_R[j]); out["pair_t"].append(v.pair_t[j])
                j = _take(self.rng, len(v.pair_fc), fc_pairs)
                out["fc_R"].append(v.pair_R[j]); out["fc_t"].append(v.pair_t[j]); out["fc_y"].append(v.pair_fc[j])
                j = _take(self.rng, len(v.sdf), sdf)
                out["sdf_p"].append(v.sdf_points[j]); out["sdf_y"].append(v.sdf[j])
            else:
                j = _take(self.rng, len(v.coll_label), coll)
                out["coll_R"].append(v.coll_R[j]); out["coll_t"].append(v.coll_t[j])
                out["coll_g"].append(v.coll_gripper[j]); out["coll_y"].append(v.coll_label[j])
        return {k: torch.from_numpy(np.stack(x)) for k, x in out.items() if x}
