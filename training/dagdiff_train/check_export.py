"""Compare the exported ONNX files with PyTorch, and the exported gradients with finite differences.

    python -m dagdiff_train.check_export --checkpoint runs/small/final.pt --model models/dagdiff-small

- encoder.onnx vs model.encode on a box cloud;
- step.onnx vs the export's step function in PyTorch, and vs plain autograd of the training
  forward (the gradients of E = E_net / sigma, log sigmoid(fc), sum log sigmoid(-coll) with
  respect to a zero left perturbation), on random pairs and noise levels;
- step.onnx's gradients vs central finite differences of step.onnx's own outputs (the numpy
  routine of tests/check_models.py);
- step latency in onnxruntime, one thread, B = 32, 64, 128.
"""

import argparse
import importlib.util
import json
import os
import time

import numpy as np
import onnxruntime as ort
import torch
import torch.nn.functional as F

from .geometry import so3_exp

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def _check_models():
    spec = importlib.util.spec_from_file_location("check_models", os.path.join(ROOT, "tests", "check_models.py"))
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def session(path, threads=1):
    so = ort.SessionOptions()
    so.intra_op_num_threads = threads
    so.inter_op_num_threads = 1
    so.log_severity_level = 3
    return ort.InferenceSession(path, so, providers=["CPUExecutionProvider"])


def rel_err(a, b):
    a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
    return float(np.abs(a - b).max() / max(1e-6, np.abs(b).max()))


def check_all(model, enc_path, step_path, cfg, tol=1e-3, seed=0):
    from .export import STEP_OUTPUTS, make_step_fn

    cm = _check_models()
    rng = np.random.default_rng(seed)
    model.eval()
    res = {}
    cloud, lo, hi = cm.box_cloud(cfg["points"], cfg["scale"], rng)
    enc = session(enc_path)
    planes_onnx = enc.run(None, {"points": cloud[None]})[0]
    with torch.no_grad():
        planes_t = model.encode(torch.from_numpy(cloud)[None]).numpy()
    res["encoder_vs_torch"] = rel_err(planes_onnx, planes_t)
    step = session(step_path)
    b = 64
    pairs = np.concatenate([cm.make_pairs(b // 2, lo, hi, rng),
                            (rng.normal(0, 0.6, (b // 2, 12))).astype(np.float32)])  # near the box, and anywhere
    smin = float(np.sqrt((cfg["sigma"]["s"] ** (2 * cfg["sigma"]["min_t"]) - 1) / (2 * np.log(cfg["sigma"]["s"]))))
    sigma = np.exp(rng.uniform(np.log(smin), np.log(0.74), b)).astype(np.float32)
    outs = step.run(None, {"planes": planes_t.astype(np.float32), "pairs": pairs, "sigma": sigma})
    P, X, S = torch.from_numpy(planes_t), torch.from_numpy(pairs), torch.from_numpy(sigma)
    with torch.no_grad():
        ref_fn = make_step_fn(model)(P, X, S)
    v = X.reshape(1, b, 2, 6)
    delta = torch.zeros(1, b, 2, 6, requires_grad=True)
    e_net, fc, coll = model.pair_heads(P, so3_exp(v[..., 3:]), v[..., :3], S[None], delta=delta)
    e = e_net / S[None]
    ge, = torch.autograd.grad(e.sum(), delta, retain_graph=True)
    gf, = torch.autograd.grad(F.logsigmoid(fc).sum(), delta, retain_graph=True)
    gc, = torch.autograd.grad(F.logsigmoid(-coll).sum(), delta)
    ref_ad = [e[0], fc[0], coll[0], ge.reshape(b, 12), gf.reshape(b, 12), gc.reshape(b, 12)]
    for n, o, r1, r2 in zip(STEP_OUTPUTS, outs, ref_fn, ref_ad):
        res[f"{n}_vs_torch"] = rel_err(o, r1.detach().numpy())
        res[f"{n}_vs_autograd"] = rel_err(o, r2.detach().numpy())
    # finite differences of the ONNX outputs
    rep = cm.Report("export")
    fd_pairs = cm.make_pairs(16, lo, hi, rng)
    fd_sigma = np.exp(rng.uniform(np.log(0.1), np.log(0.74), 16)).astype(np.float32)
    print("finite differences of step.onnx:")
    fd_ok = cm.finite_difference_check(rep, step, planes_t.astype(np.float32), fd_pairs, fd_sigma)
    res["finite_differences"] = "pass" if fd_ok else "fail"
    num_ok = all(v_ < tol for k, v_ in res.items() if k.endswith("_vs_torch") or k.endswith("_vs_autograd"))
    res["tolerance"] = tol
    res["pass"] = bool(num_ok and fd_ok)
    for k, v_ in res.items():
        print(f"  {k}: {v_}")
    return res


def latency(step_path, channels, res, batches=(32, 64, 128), runs=300, seed=0):
    """Wall time of one step.onnx call, onnxruntime, one intra-op thread: median, p10, min (ms)."""
    s = session(step_path, 1)
    rng = np.random.default_rng(seed)
    planes = rng.normal(0, 1, (1, 3, channels, res, res)).astype(np.float32)
    out = {}
    for b in batches:
        pairs = rng.normal(0, 0.5, (b, 12)).astype(np.float32)
        sigma = np.full(b, 0.3, np.float32)
        feed = {"planes": planes, "pairs": pairs, "sigma": sigma}
        for _ in range(30):
            s.run(None, feed)
        ts = []
        for _ in range(runs):
            t0 = time.perf_counter()
            s.run(None, feed)
            ts.append(time.perf_counter() - t0)
        ts = np.array(ts) * 1e3
        out[f"B{b}"] = {"median": round(float(np.median(ts)), 3), "p10": round(float(np.percentile(ts, 10)), 3),
                        "min": round(float(ts.min()), 3)}
    try:
        out["load_average_1min"] = round(os.getloadavg()[0], 2)
    except OSError:
        pass
    out["threads"] = 1
    out["cpu_count"] = os.cpu_count()
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--checkpoint", required=True)
    ap.add_argument("--model", required=True, help="model directory with encoder.onnx and step.onnx")
    ap.add_argument("--latency", action="store_true")
    args = ap.parse_args(argv)
    torch.set_num_threads(2)
    from .export import load_checkpoint

    model, ck = load_checkpoint(args.checkpoint)
    cfg = ck["meta"]["config"]
    r = check_all(model, os.path.join(args.model, "encoder.onnx"), os.path.join(args.model, "step.onnx"), cfg)
    if args.latency:
        r["latency_ms"] = latency(os.path.join(args.model, "step.onnx"), model.channels, model.res)
    print(json.dumps(r, indent=1))
    raise SystemExit(0 if r["pass"] else 1)


if __name__ == "__main__":
    main()
