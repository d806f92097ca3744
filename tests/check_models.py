#!/usr/bin/env python3
"""Check every shipped model (models/*/manifest.yaml) against docs/model-contract.md.

Needs only numpy, pyyaml and onnxruntime (no torch). For each model:
  1. the manifest has the contract's fields;
  2. encoder.onnx and step.onnx open, and their input/output names, dtypes and shapes match the
     manifest (B = the dynamic batch);
  3. both run on a real-looking input (points sampled on a box, in model units; pairs of grasps
     facing the box) and give finite outputs of the declared shapes, at B = 1, 7 and 64;
  4. the exported gradients (grad_energy, grad_log_fc, grad_log_free) match central finite
     differences of the exported outputs (energy, log sigmoid(fc_logit), sum of
     log sigmoid(-collision_logit)) under the chart's left perturbation: t <- t + dt,
     R <- Exp(dw) R, back to the chart with Log.
Prints PASS/FAIL per check; exits non-zero if anything failed.

    python tests/check_models.py [MODEL_DIR ...]
"""

import glob
import os
import sys

import numpy as np
import onnxruntime as ort
import yaml

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
REQUIRED = ["scale", "points", "plane_extent", "grippers", "sigma", "encoder", "step", "training", "metrics"]
STEP_OUT = ["energy", "fc_logit", "collision_logit", "grad_energy", "grad_log_fc", "grad_log_free"]
DTYPES = {"tensor(float)": "float32", "tensor(double)": "float64", "tensor(int64)": "int64"}


# ------------------------------------------------------------------ SO(3) in numpy (float64)
def skew(w):
    x, y, z = w
    return np.array([[0, -z, y], [z, 0, -x], [-y, x, 0]])


def so3_exp(w):
    w = np.asarray(w, np.float64)
    th = np.linalg.norm(w)
    K = skew(w)
    if th < 1e-8:
        return np.eye(3) + K + 0.5 * K @ K
    return np.eye(3) + np.sin(th) / th * K + (1 - np.cos(th)) / th ** 2 * K @ K


def so3_log(R):
    c = np.clip((np.trace(R) - 1) / 2, -1.0, 1.0)
    th = np.arccos(c)
    v = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    if th < 1e-7:
        return 0.5 * v
    if np.pi - th < 1e-4:
        B = (R + np.eye(3)) / 2
        k = int(np.argmax(np.diag(B)))
        a = B[:, k] / np.linalg.norm(B[:, k])
        if a @ v < 0:
            a = -a
        return a * th
    return v * th / (2 * np.sin(th))


def perturb(pair, k, h):
    """pair (12,) chart; left-perturb coordinate k (0..11) by h; back to the chart."""
    p = pair.astype(np.float64).copy()
    g, j = divmod(k, 6)
    if j < 3:
        p[6 * g + j] += h
    else:
        d = np.zeros(3)
        d[j - 3] = h
        p[6 * g + 3: 6 * g + 6] = so3_log(so3_exp(d) @ so3_exp(p[6 * g + 3: 6 * g + 6]))
    return p


# ------------------------------------------------------------------ inputs
def box_cloud(n, scale, rng):
    """n points on the surface of a 0.6 x 0.4 x 0.3 m box standing on z = 0, in model units."""
    d = np.array([0.6, 0.4, 0.3])
    areas = np.array([d[1] * d[2], d[1] * d[2], d[0] * d[2], d[0] * d[2], d[0] * d[1], d[0] * d[1]])
    face = rng.choice(6, n, p=areas / areas.sum())
    lo, hi = np.array([-0.3, -0.2, 0.0]), np.array([0.3, 0.2, 0.3])
    p = rng.uniform(lo, hi, (n, 3))
    for f in range(6):
        ax = f // 2
        p[face == f, ax] = (lo if f % 2 == 0 else hi)[ax]
    c = p.mean(0)
    return ((p - c) * scale).astype(np.float32), (lo - c) * scale, (hi - c) * scale


def facing_pose(lo, hi, rng):
    """A TCP pose on the box: approach (z) into a random side face, closing axis along the face."""
    ax = rng.choice([0, 1])
    side = rng.choice([-1, 1])
    t = rng.uniform(lo, hi)
    t[ax] = (hi if side > 0 else lo)[ax]
    z = np.zeros(3)
    z[ax] = -side
    y = np.cross(z, [0, 0, 1.0])
    y /= np.linalg.norm(y)
    x = np.cross(y, z)
    R = np.stack([x, y, z], 1) @ so3_exp(rng.normal(0, 0.3, 3))
    return np.concatenate([t - 0.05 * R[:, 2], so3_log(R)])


def make_pairs(n, lo, hi, rng):
    return np.stack([np.concatenate([facing_pose(lo, hi, rng), facing_pose(lo, hi, rng)]) for _ in range(n)]).astype(np.float32)


# ------------------------------------------------------------------ checks
class Report:
    def __init__(self, name):
        self.name = name
        self.failed = 0

    def check(self, ok, what, detail=""):
        print(f"  {'PASS' if ok else 'FAIL'} {what}" + (f": {detail}" if detail else ""))
        if not ok:
            self.failed += 1
        return ok


def shape_ok(decl, got, batch=None):
    if len(decl) != len(got):
        return False
    for d, g in zip(decl, got):
        if isinstance(d, str):
            if batch is not None and isinstance(g, int) and g != batch:
                return False
            continue
        if isinstance(g, int) and g != d:
            return False
        if isinstance(g, str):  # dynamic in the file but static in the manifest
            return False
    return True


def session(path):
    so = ort.SessionOptions()
    so.intra_op_num_threads = 1
    so.inter_op_num_threads = 1
    so.log_severity_level = 3
    return ort.InferenceSession(path, so, providers=["CPUExecutionProvider"])


def check_io(rep, sess, spec, label):
    for kind, got in (("inputs", sess.get_inputs()), ("outputs", sess.get_outputs())):
        want = spec[kind]
        names = [x.name for x in got]
        if not rep.check(names == [w["name"] for w in want], f"{label} {kind} names", f"{names}"):
            continue
        for g, w in zip(got, want):
            rep.check(DTYPES.get(g.type) == w["dtype"] and shape_ok(w["shape"], g.shape),
                      f"{label} {w['name']} {w['dtype']} {w['shape']}", f"file: {g.type} {g.shape}")


def scalar_outputs(sess, planes, pairs, sigma):
    e, fc, coll = sess.run(["energy", "fc_logit", "collision_logit"], {"planes": planes, "pairs": pairs, "sigma": sigma})
    logsig = lambda x: -np.logaddexp(0.0, -x.astype(np.float64))
    return np.stack([e.astype(np.float64), logsig(fc), logsig(-coll).sum(-1)], 1)  # (B, 3)


def finite_difference_check(rep, sess, planes, pairs, sigma, h=2e-4, tol=0.02, worst=0.25):
    """Central differences of the three scalars against the exported gradients, per pair.

    Lookups are bilinear, so the outputs are piecewise smooth; a difference straddling a cell edge
    differs from the one-sided derivative (measured: the error falls with h, 2e-2 at h = 1e-3 and
    1e-3 at h = 2e-4, as kinks predict). The test takes the relative error of each pair's whole
    12-vector and asks that its median over pairs be < tol and the worst pair's < worst; a wrong
    chart convention (sign, order, right instead of left perturbation) gives errors of order 1."""
    out = sess.run(None, {"planes": planes, "pairs": pairs, "sigma": sigma})
    names = [o.name for o in sess.get_outputs()]
    grads = {n: out[names.index(n)].astype(np.float64) for n in ("grad_energy", "grad_log_fc", "grad_log_free")}
    b = pairs.shape[0]
    fd = np.zeros((3, b, 12))
    for k in range(12):
        plus = np.stack([perturb(p, k, h) for p in pairs]).astype(np.float32)
        minus = np.stack([perturb(p, k, -h) for p in pairs]).astype(np.float32)
        d = (scalar_outputs(sess, planes, plus, sigma) - scalar_outputs(sess, planes, minus, sigma)) / (2 * h)
        fd[:, :, k] = d.T
    ok_all = True
    for i, n in enumerate(("grad_energy", "grad_log_fc", "grad_log_free")):
        g = grads[n]
        num = np.linalg.norm(fd[i] - g, axis=1)
        den = np.maximum(np.linalg.norm(g, axis=1), np.linalg.norm(fd[i], axis=1))
        floor = 1e-3 * max(1.0, float(np.median(den)))
        rel = num / np.maximum(den, floor)
        ok = float(np.median(rel)) < tol and float(rel.max()) < worst
        ok_all &= rep.check(ok, f"{n} vs finite differences", f"relative error median {np.median(rel):.2e}, max {rel.max():.2e}, |grad| median {np.median(den):.3g}")
    return ok_all


def check_model(d):
    rep = Report(d)
    print(f"model {os.path.relpath(d, ROOT)}")
    mpath = os.path.join(d, "manifest.yaml")
    with open(mpath) as f:
        man = yaml.safe_load(f)
    missing = [k for k in REQUIRED if k not in man]
    rep.check(not missing, "manifest fields", f"missing {missing}" if missing else "")
    if missing:
        return rep
    g = man["grippers"]
    rep.check(len(g) == 2 and all(np.asarray(x["query_points"]).ndim == 2 and np.asarray(x["query_points"]).shape[1] == 3 for x in g),
              "two grippers with (Q, 3) query points")
    sg = man["sigma"]
    formula_ok = all(k in sg for k in ("s", "min_t", "formula"))
    if formula_ok and "sigma_min" in sg:
        s, t = sg["s"], sg["min_t"]
        formula_ok = abs(np.sqrt((s ** (2 * t) - 1) / (2 * np.log(s))) - sg["sigma_min"]) < 1e-5
    rep.check(formula_ok, "sigma schedule", str({k: sg.get(k) for k in ("s", "min_t", "sigma_min", "sigma_max")}))
    files = {}
    for part in ("encoder", "step"):
        p = os.path.join(d, man[part].get("file", f"{part}.onnx"))
        if not rep.check(os.path.exists(p), f"{part} file", os.path.basename(p)):
            return rep
        files[part] = p
    enc, step = session(files["encoder"]), session(files["step"])
    check_io(rep, enc, man["encoder"], "encoder")
    check_io(rep, step, man["step"], "step")
    if rep.failed:
        return rep
    rng = np.random.default_rng(0)
    n = int(man["points"])
    cloud, lo, hi = box_cloud(n, float(man["scale"]), rng)
    planes = enc.run(None, {"points": cloud[None]})[0]
    rep.check(list(planes.shape) == man["encoder"]["outputs"][0]["shape"] and np.isfinite(planes).all(),
              "encoder runs on a box cloud", f"planes {list(planes.shape)}, |planes| max {np.abs(planes).max():.3g}")
    smin, smax = float(sg.get("sigma_min", 0.03)), float(sg.get("sigma_max", 0.74))
    for b in (1, 7, 64):
        pairs = make_pairs(b, lo, hi, rng)
        sigma = np.exp(rng.uniform(np.log(smin), np.log(smax), b)).astype(np.float32)
        outs = step.run(None, {"planes": planes, "pairs": pairs, "sigma": sigma})
        shapes_ok = all(list(o.shape) == [b if isinstance(x, str) else x for x in w["shape"]]
                        for o, w in zip(outs, man["step"]["outputs"]))
        finite = all(np.isfinite(o).all() for o in outs)
        rep.check(shapes_ok and finite, f"step runs at B = {b}", "" if shapes_ok and finite else f"{[o.shape for o in outs]}")
    # finite differences at moderate noise levels (energy = E_net / sigma grows as sigma shrinks)
    pairs = make_pairs(16, lo, hi, rng)
    sigma = np.exp(rng.uniform(np.log(max(smin, 0.1)), np.log(smax), 16)).astype(np.float32)
    finite_difference_check(rep, step, planes, pairs, sigma)
    # the batch is independent: pair 0 alone gives what it gives in a batch
    one = step.run(None, {"planes": planes, "pairs": pairs[:1], "sigma": sigma[:1]})
    many = step.run(None, {"planes": planes, "pairs": pairs, "sigma": sigma})
    dev = max(float(np.abs(a[0] - b_[0]).max()) for a, b_ in zip(one, many))
    rep.check(dev < 1e-4 * (1 + max(float(np.abs(b_[0]).max()) for b_ in many)), "pairs are independent of the batch", f"max diff {dev:.2e}")
    return rep


def main(argv):
    dirs = argv or sorted(os.path.dirname(p) for p in glob.glob(os.path.join(ROOT, "models", "*", "manifest.yaml")))
    if not dirs:
        print("check_models: no models/*/manifest.yaml found")
        return 1
    failed = 0
    for d in dirs:
        rep = check_model(os.path.abspath(d))
        print(f"{'PASS' if rep.failed == 0 else 'FAIL'} {os.path.relpath(d, ROOT)} ({rep.failed} failed)")
        failed += rep.failed > 0
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
