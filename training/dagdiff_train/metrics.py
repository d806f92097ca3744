"""Held-out metrics: force-closure accuracy/AUC, collision accuracy/AUC, denoising loss by sigma."""

import math

import numpy as np
import torch
import torch.nn.functional as F

from .data import ObjectView
from .geometry import sigma_of_t, so3_exp


def auc(scores, labels):
    """ROC AUC by the rank statistic (ties averaged); NaN with one class only."""
    scores = np.asarray(scores, np.float64)
    labels = np.asarray(labels) > 0.5
    npos, nneg = labels.sum(), (~labels).sum()
    if npos == 0 or nneg == 0:
        return float("nan")
    order = np.argsort(scores, kind="mergesort")
    s = scores[order]
    ranks = np.empty(len(s))
    i = 0
    while i < len(s):
        j = i
        while j + 1 < len(s) and s[j + 1] == s[i]:
            j += 1
        ranks[i: j + 1] = 0.5 * (i + j) + 1
        i = j + 1
    r = np.empty(len(s))
    r[order] = ranks
    return float((r[labels].sum() - npos * (npos + 1) / 2) / (npos * nneg))


SIGMA_BINS = [0.0, 0.05, 0.1, 0.2, 0.4, 0.8]


@torch.no_grad()
def _planes(model, view):
    return model.encode(torch.from_numpy(view.points)[None])


def evaluate(model, ds, cfg, max_pairs=256, max_coll=512, noise_levels=8, seed=0):
    """Metrics on every object of ds (no augmentation; fixed seed)."""
    model.eval()
    scale, npts = cfg["scale"], cfg["points"]
    s, min_t = cfg["sigma"]["s"], cfg["sigma"]["min_t"]
    sig_min = sigma_of_t(min_t, s)
    g = torch.Generator().manual_seed(seed)
    rng = np.random.default_rng(seed)
    fc_logit, fc_y, col_logit, col_y = [], [], [], []
    sdf_err = []
    den = {i: [] for i in range(len(SIGMA_BINS) - 1)}
    den_all = []
    cos_all = {}
    for sh in ds.shards:
        v = ObjectView(sh, scale, npts, rng, 0.0)
        planes = _planes(model, v)
        if len(v.pair_fc):
            j = np.arange(len(v.pair_fc))
            R = torch.from_numpy(v.pair_R)[None]
            t = torch.from_numpy(v.pair_t)[None]
            sig = torch.full((1, len(j)), sig_min)
            with torch.no_grad():
                _, fc, _ = model.pair_heads(planes, R, t, sig, collision=False)
            fc_logit.append(fc[0].numpy()); fc_y.append(v.pair_fc)
            # denoising loss at fixed noise levels t in (min_t, 1]
            sub = j if len(j) <= max_pairs else rng.choice(len(j), max_pairs, replace=False)
            Rs, ts = R[:, sub], t[:, sub]
            # noise levels log-spaced from sigma_min to sigma_max (t uniform would put 7 of 8
            # levels above sigma = 0.25: sigma(t) rises steeply near t = 0)
            smax = sigma_of_t(1.0, s)
            for k in range(noise_levels):
                sg = float(math.exp(math.log(sig_min) + (math.log(smax) - math.log(sig_min)) * k / (noise_levels - 1)))
                eps = torch.randn(1, len(sub), 2, 6, generator=g) * sg
                Rn = so3_exp(eps[..., 3:]) @ Rs
                tn = ts + eps[..., :3]
                delta = torch.zeros_like(eps, requires_grad=True)
                with torch.enable_grad():
                    e_net, _, _ = model.pair_heads(planes, Rn, tn, torch.full((1, len(sub)), sg), delta=delta, collision=False)
                    (gr,) = torch.autograd.grad(e_net.sum(), delta)
                l = (gr - eps / sg).abs().mean(dim=(-1, -2))[0].numpy()
                den_all.append((sg, float(l.mean())))
                cos = F.cosine_similarity(gr.reshape(-1, 12), eps.reshape(-1, 12), dim=1)  # -grad E vs -eps
                cos_all.setdefault(round(sg, 4), []).append(cos.numpy())
                b = int(np.searchsorted(SIGMA_BINS, sg) - 1)
                den[min(max(b, 0), len(SIGMA_BINS) - 2)].append(l)
        if len(v.coll_label):
            j = np.arange(len(v.coll_label))
            if len(j) > max_coll:
                j = rng.choice(len(j), max_coll, replace=False)
            with torch.no_grad():
                lg = model.single_collision(planes, torch.from_numpy(v.coll_R[j])[None], torch.from_numpy(v.coll_t[j])[None],
                                            torch.from_numpy(v.coll_gripper[j])[None])
            col_logit.append(lg[0].numpy()); col_y.append(v.coll_label[j])
        if len(v.sdf):
            with torch.no_grad():
                pred = model.sdf_values(planes, torch.from_numpy(v.sdf_points)[None])[0].numpy()
            sdf_err.append(np.abs(pred - v.sdf))
    out = {}
    if fc_logit:
        lg, y = np.concatenate(fc_logit), np.concatenate(fc_y)
        out["fc_accuracy"] = float(((lg > 0) == (y > 0.5)).mean())
        out["fc_auc"] = auc(lg, y)
        out["fc_positive_rate"] = float(y.mean())
        out["fc_bce"] = float(F.binary_cross_entropy_with_logits(torch.from_numpy(lg), torch.from_numpy(y)).item())
        out["fc_pairs"] = int(len(y))
    if col_logit:
        lg, y = np.concatenate(col_logit), np.concatenate(col_y)
        out["collision_accuracy"] = float(((lg > 0) == (y > 0.5)).mean())
        out["collision_auc"] = auc(lg, y)
        out["collision_positive_rate"] = float(y.mean())
        out["collision_poses"] = int(len(y))
    if sdf_err:
        out["sdf_l1_model_units"] = float(np.concatenate(sdf_err).mean())
    if den_all:
        out["denoise_l1"] = float(np.mean([x[1] for x in den_all]))
        out["denoise_l1_by_sigma"] = {
            f"{SIGMA_BINS[i]:.2f}-{SIGMA_BINS[i + 1]:.2f}": float(np.concatenate(v).mean())
            for i, v in den.items() if v
        }
        levels = {}
        for sg, l in den_all:
            levels.setdefault(round(sg, 4), []).append(l)
        out["denoise_l1_by_level"] = {f"{k:.4f}": float(np.mean(v)) for k, v in sorted(levels.items())}
        out["denoise_cosine_by_level"] = {f"{k:.4f}": float(np.concatenate(v).mean()) for k, v in sorted(cos_all.items())}
    model.train()
    return out
