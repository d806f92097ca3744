"""Train the DAGDiff model on datagen shards.

Stage 1: encoder, energy (denoising score matching, L1), force-closure head (BCE) and SDF head
(L1, auxiliary). Stage 2: the two collision heads (BCE), everything else frozen.

    python -m dagdiff_train.train --config training/configs/small.yaml \
        --data /work/data/train --val /work/data/val --out runs/small [--resume]
"""

import argparse
import json
import math
import os
import time

import numpy as np
import torch
import torch.nn.functional as F
import yaml
from torch.utils.tensorboard import SummaryWriter
from tqdm import tqdm

from .data import Dataset, Sampler
from .geometry import sigma_of_t, so3_exp
from .metrics import evaluate
from .model import DAGDiff


def load_config(path):
    with open(path) as f:
        return yaml.safe_load(f)


def build_model(cfg, query_points):
    return DAGDiff(cfg["model"], query_points, cfg["scale"])


def noise_pairs(R, t, sigma, gen=None):
    """Left perturbation of clean pairs: t + eps_t, Exp(eps_w) R; eps ~ N(0, sigma^2) per pair."""
    eps = torch.randn(*R.shape[:3], 6, generator=gen) * sigma[..., None, None]
    return so3_exp(eps[..., 3:]) @ R, t + eps[..., :3], eps


def log_uniform_sigma(shape, s, min_t, gen):
    """Noise levels drawn log-uniformly between sigma(min_t) and sigma(1) (one uniform draw each)."""
    smin, smax = sigma_of_t(min_t, s), sigma_of_t(1.0, s)
    return torch.exp(math.log(smin) + (math.log(smax) - math.log(smin)) * torch.rand(*shape, generator=gen))


def stage1_loss(model, b, cfg, gen):
    tc, sc = cfg["train"], cfg["sigma"]
    s, min_t = sc["s"], sc["min_t"]
    planes = model.encode(b["points"])
    # denoising score matching: grad_delta E_net ~ eps / sigma (E = E_net / sigma)
    R, t = b["pair_R"], b["pair_t"]
    bo, p = R.shape[:2]
    tt = min_t + (1 - min_t) * torch.rand(bo, p, generator=gen)
    sig = sigma_of_t(tt, s)
    if tc.get("noise_sampling", "uniform_t") == "mixed":
        # Half the pairs at log-uniform sigma: uniform t puts ~94 % of the noise above 12.5 cm,
        # and the sampler ends at sigma_min, where the energy was weakest (model card).
        log_sig = log_uniform_sigma((bo, p), s, min_t, gen)
        low = torch.rand(bo, p, generator=gen) < 0.5
        sig = torch.where(low, log_sig, sig)
    Rn, tn, eps = noise_pairs(R, t, sig, gen)
    delta = torch.zeros(bo, p, 2, 6, requires_grad=True)
    e_net, _, _ = model.pair_heads(planes, Rn, tn, sig, delta=delta, collision=False)
    (grad,) = torch.autograd.grad(e_net.sum(), delta, create_graph=True)
    l_score = (grad - eps / sig[..., None, None]).abs().mean()
    # force closure: half at sigma_min on the clean pair, half noised at log-uniform sigma
    R, t, y = b["fc_R"], b["fc_t"], b["fc_y"]
    bo, p = R.shape[:2]
    smin = sigma_of_t(min_t, s)
    sig = log_uniform_sigma((bo, p), s, min_t, gen)
    clean = torch.rand(bo, p, generator=gen) < 0.5
    sig = torch.where(clean, torch.full_like(sig, smin), sig)
    Rn, tn, _ = noise_pairs(R, t, torch.where(clean, torch.zeros_like(sig), sig), gen)
    _, fc, _ = model.pair_heads(planes, Rn, tn, sig, collision=False)
    l_fc = F.binary_cross_entropy_with_logits(fc, y)
    # SDF
    l_sdf = (model.sdf_values(planes, b["sdf_p"]) - b["sdf_y"]).abs().mean()
    total = tc["w_score"] * l_score + tc["w_fc"] * l_fc + tc["w_sdf"] * l_sdf
    with torch.no_grad():
        acc = ((fc > 0) == (y > 0.5)).float()
        acc_clean = acc[clean].mean() if clean.any() else torch.tensor(float("nan"))
    return total, {"score_l1": l_score.item(), "fc_bce": l_fc.item(), "sdf_l1": l_sdf.item(),
                   "fc_acc_clean": acc_clean.item(), "total": total.item()}


def stage2_loss(model, b, cfg):
    with torch.no_grad():
        planes = model.encode(b["points"])
    lg = model.single_collision(planes, b["coll_R"], b["coll_t"], b["coll_g"])
    l = F.binary_cross_entropy_with_logits(lg, b["coll_y"])
    acc = ((lg > 0) == (b["coll_y"] > 0.5)).float().mean()
    return cfg["train"]["w_coll"] * l, {"coll_bce": l.item(), "coll_acc": acc.item()}


def lr_at(step, steps, lr0, lr1, warmup=100):
    if step < warmup:
        return lr0 * (step + 1) / warmup
    x = min(1.0, (step - warmup) / max(1, steps - warmup))
    return lr1 + 0.5 * (lr0 - lr1) * (1 + math.cos(math.pi * x))


def save(path, model, opt, state):
    tmp = path + ".tmp"
    torch.save({"model": model.state_dict(), "opt": opt.state_dict(), **state}, tmp)
    os.replace(tmp, path)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--config", required=True)
    ap.add_argument("--data", required=True, help="datagen train split directory (manifest.json)")
    ap.add_argument("--val", help="datagen validation split directory")
    ap.add_argument("--out", required=True, help="run directory: checkpoints and TensorBoard logs")
    ap.add_argument("--resume", action="store_true", help="continue from OUT/last.pt")
    ap.add_argument("--steps", type=int, help="stage-1 steps (overrides the config)")
    ap.add_argument("--coll-steps", type=int, help="stage-2 steps (overrides the config)")
    ap.add_argument("--threads", type=int)
    ap.add_argument("--val-every", type=int, help="validation interval in steps (overrides the config)")
    ap.add_argument("--init", help="start from this checkpoint's weights (fresh optimizer and schedule)")
    ap.add_argument("--lr", type=float, help="peak learning rate (overrides the config)")
    ap.add_argument("--lr-final", type=float, help="final learning rate (overrides the config)")
    ap.add_argument("--ckpt-every", type=int, help="checkpoint interval in steps (overrides the config)")
    args = ap.parse_args(argv)

    cfg = load_config(args.config)
    tc = cfg["train"]
    if args.steps is not None:
        tc["steps"] = args.steps
    if args.coll_steps is not None:
        tc["coll_steps"] = args.coll_steps
    if args.val_every is not None:
        tc["val_every"] = args.val_every
    for k in ("lr", "lr_final", "ckpt_every"):
        if getattr(args, k) is not None:
            tc[k] = getattr(args, k)
    torch.set_num_threads(args.threads or tc.get("threads", 2))
    torch.manual_seed(tc["seed"])
    os.makedirs(args.out, exist_ok=True)

    ds = Dataset(args.data)
    val = Dataset(args.val) if args.val else None
    if val is not None and val.content_hash == ds.content_hash:
        raise SystemExit("validation data is the training data")
    model = build_model(cfg, ds.query_points)
    rest, coll = model.param_groups()
    n_params = sum(x.numel() for x in model.parameters())
    print(f"model: {n_params} parameters; train {ds.counts()}")
    if val is not None:
        print(f"val {val.counts()}")

    repo = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    from .export import git_revision

    meta = {"config": cfg, "query_points": [q.tolist() for q in ds.query_points],
            "grippers": [{"arm": g["arm"], "model": g.get("model")} for g in ds.manifest["grippers"]],
            "data_hash": ds.content_hash, "data_path": os.path.abspath(args.data), "train_counts": ds.counts(),
            "generator": ds.manifest.get("generator"),
            "val_hash": val.content_hash if val else None, "val_path": os.path.abspath(args.val) if val else None,
            "val_counts": val.counts() if val else None, "code_revision": git_revision(repo), "init": args.init}
    state = {"step": 0, "stage": 1, "best": None, "wall": 0.0, "history": [], "meta": meta}
    opt = torch.optim.Adam(rest, lr=tc["lr"], weight_decay=tc["weight_decay"])
    if args.init and not (args.resume and os.path.exists(os.path.join(args.out, "last.pt"))):
        ck = torch.load(args.init, map_location="cpu", weights_only=False)
        model.load_state_dict(ck["model"])
        state["wall_init"] = ck.get("wall", 0.0) + ck.get("wall_init", 0.0)
        state["init_stage1_steps"] = ck.get("stage1_steps", ck["step"] if ck.get("stage") == 1 else 0)
        state["last_logs1"] = ck.get("last_logs1")
        print(f"initialised from {args.init}")
    last = os.path.join(args.out, "last.pt")
    if args.resume and os.path.exists(last):
        ck = torch.load(last, map_location="cpu", weights_only=False)
        model.load_state_dict(ck["model"])
        state = {k: ck[k] for k in ("step", "stage", "best", "wall", "history", "meta") if k in ck}
        state.update({k: ck[k] for k in ck if k.startswith(("best", "last_logs")) or k in ("wall_init", "stage1_steps", "init_stage1_steps")})
        if state["stage"] == 2:
            opt = torch.optim.Adam(coll, lr=tc["lr"])
        opt.load_state_dict(ck["opt"])
        print(f"resumed at stage {state['stage']} step {state['step']}")
    with open(os.path.join(args.out, "run.json"), "w") as f:
        json.dump({"config": cfg, "data": args.data, "val": args.val, "data_hash": ds.content_hash,
                   "val_hash": val.content_hash if val else None, "train_counts": ds.counts(),
                   "val_counts": val.counts() if val else None}, f, indent=1)

    writer = SummaryWriter(os.path.join(args.out, "tb"))
    denoise_on = tc.get("denoise_pairs", "all")
    if denoise_on not in ("all", "force_closure"):
        raise SystemExit(f"{args.config}: train.denoise_pairs: expected all or force_closure, got {denoise_on!r}")
    sampler = Sampler(ds, cfg["scale"], cfg["points"], seed=tc["seed"] + 1000 * state["step"] + state["stage"],
                      denoise_force_closure_only=denoise_on == "force_closure")
    gen = torch.Generator().manual_seed(tc["seed"] + 7 + state["step"])

    def validate(tag_step):
        if val is None:
            return None
        t0 = time.time()
        m = evaluate(model, val, cfg, max_pairs=tc.get("val_pairs", 64), max_coll=tc.get("val_coll", 256))
        for k, v in m.items():
            if isinstance(v, (int, float)):
                writer.add_scalar(f"val/{k}", v, tag_step)
            elif isinstance(v, dict):
                for kk, vv in v.items():
                    writer.add_scalar(f"val/{k}/{kk}", vv, tag_step)
        m["eval_s"] = round(time.time() - t0, 1)
        return m

    total_steps = tc["steps"] + tc["coll_steps"]
    bar = tqdm(total=total_steps, initial=state["step"] + (tc["steps"] if state["stage"] == 2 else 0),
               dynamic_ncols=True, mininterval=5)
    model.train()
    while True:
        stage = state["stage"]
        limit = tc["steps"] if stage == 1 else tc["coll_steps"]
        if state["step"] >= limit:
            if stage == 1:
                # stage 1 done: keep the model, freeze all but the collision heads
                state["stage1_steps"] = state["step"] + state.get("init_stage1_steps", 0)
                save(os.path.join(args.out, "stage1.pt"), model, opt, state)
                state["stage"], state["step"] = 2, 0
                for x in rest:
                    x.requires_grad_(False)
                opt = torch.optim.Adam(coll, lr=tc["lr"])
                continue
            break
        if stage == 2:
            for x in rest:
                x.requires_grad_(False)
        t0 = time.time()
        step = state["step"]
        lr = lr_at(step, limit, tc["lr"], tc["lr_final"])
        for gparam in opt.param_groups:
            gparam["lr"] = lr
        if stage == 1:
            b = sampler.batch(tc["objects_per_batch"], tc["pairs_per_object"], tc["fc_pairs_per_object"], 0,
                              tc["sdf_per_object"], stage=1)
            loss, logs = stage1_loss(model, b, cfg, gen)
        else:
            b = sampler.batch(tc["objects_per_batch"], 0, 0, tc["coll_per_object"], 0, stage=2)
            loss, logs = stage2_loss(model, b, cfg)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        params = rest if stage == 1 else coll
        gn = torch.nn.utils.clip_grad_norm_(params, tc["grad_clip"])
        opt.step()
        state["step"] += 1
        state["wall"] += time.time() - t0
        gstep = state["step"] + (tc["steps"] if stage == 2 else 0)
        state[f"last_logs{stage}"] = logs
        if stage == 1:
            state["stage1_steps"] = state["step"] + state.get("init_stage1_steps", 0)
        for k, v in logs.items():
            writer.add_scalar(f"train{stage}/{k}", v, gstep)
        writer.add_scalar(f"train{stage}/lr", lr, gstep)
        writer.add_scalar(f"train{stage}/grad_norm", float(gn), gstep)
        bar.update(1)
        bar.set_postfix({k: f"{v:.3f}" for k, v in logs.items()}, refresh=False)
        done = state["step"] >= limit
        if state["step"] % tc["val_every"] == 0 or done:
            m = validate(gstep)
            if m is not None:
                key = "fc_bce" if stage == 1 else "collision_accuracy"
                score = m.get("denoise_l1", 0) + m.get("fc_bce", 0) if stage == 1 else -m.get(key, 0)
                entry = {"stage": stage, "step": state["step"], "wall_s": round(state["wall"], 1), "train": logs, "val": m}
                state["history"].append(entry)
                tqdm.write(json.dumps({"stage": stage, "step": state["step"], **{k: v for k, v in m.items() if not isinstance(v, dict)}}))
                best_key = f"best{stage}"
                if state.get(best_key) is None or score < state[best_key]:
                    state[best_key] = score
                    save(os.path.join(args.out, f"best{stage}.pt"), model, opt, state)
        if state["step"] % tc["ckpt_every"] == 0 or done:
            save(last, model, opt, state)
    save(last, model, opt, state)
    save(os.path.join(args.out, "final.pt"), model, opt, state)
    bar.close()
    writer.close()
    print(f"done: {state['wall']:.0f} s of training")


if __name__ == "__main__":
    main()
