"""Render models/NAME/MODEL_CARD.md from the model's manifest.yaml (every number comes from it).

    python -m dagdiff_train.card --model models/dagdiff-small --commands training/README.md
"""

import argparse
import os

import yaml


def fmt(x, nd=3):
    if x is None:
        return "n/a"
    if isinstance(x, float):
        return f"{x:.{nd}f}"
    return str(x)


def verdict(m):
    """Which metrics beat chance, in words (majority class for accuracy, 0.5 for AUC, 0.798 for
    the denoising L1 of a zero prediction)."""
    out = []
    for name, acc, rate, auc_ in (("force-closure", m.get("fc_accuracy"), m.get("fc_positive_rate"), m.get("fc_auc")),
                                  ("collision", m.get("collision_accuracy"), m.get("collision_positive_rate"), m.get("collision_auc"))):
        if acc is None:
            continue
        base = max(rate, 1 - rate)
        a = (f"the {name} head's accuracy ({acc:.3f}) is " +
             ("NOT better than always predicting the majority class" if acc <= base + 0.005 else f"above the majority class ({base:.3f})"))
        b = f"its AUC ({auc_:.3f}) is " + ("at chance" if auc_ < 0.52 else "above chance (0.5)" + (", but weak" if auc_ < 0.7 else ""))
        out.append(a + "; " + b)
    d = m.get("denoise_l1")
    if d is not None:
        out.append(f"the denoising L1 ({d:.3f}) is {'below' if d < 0.78 else 'NOT below'} the zero-prediction 0.798")
    return "; ".join(out) + "."


def render(man, notes=""):
    tr = man["training"]
    d = tr["data"]
    m = man.get("metrics") or {}
    lat = man.get("latency_ms") or {}
    cfg = tr["config"]
    mc = cfg["model"]
    L = []
    L.append(f"# Model card: {man['name']}")
    L.append("")
    L.append("DAGDiff-style grasp-pair diffusion model for dagdiff (docs/model-contract.md), CPU-sized. "
             "`encoder.onnx` maps the object cloud (model units) to tri-plane features once per plan; "
             "`step.onnx` returns, for a batch of grasp pairs and noise levels, the energy, the "
             "force-closure logit, the two per-gripper collision logits and their gradients in the pair chart.")
    L.append("")
    L.append("## Architecture")
    L.append(f"- {tr['parameters']:,} parameters; encoder input {man['points']} points; scale {man['scale']} "
             f"model units per metre; planes {man['plane_channels']} x {man['plane_res']} x {man['plane_res']} "
             f"(xy, xz, yz), half-width {man['plane_extent']} model units.")
    L.append(f"- Encoder: Vector-Neuron edge layer over {mc['knn']}-NN edges (x_j - x_i, x_i, x_j x x_i; "
             f"{mc.get('vn_edge') or mc['vn_hidden']} channels, mean over neighbours), {mc['vn_blocks']} VN ResNet blocks "
             f"({mc['vn_hidden']} vector channels, with the cloud mean as context), {mc['vn_out']} vector channels "
             f"= {3 * mc['vn_out']} scalars per point, mean-scattered onto the three planes, one 2-D UNet shared by "
             f"the planes (filters {mc['unet_filters']}), {man['plane_channels']} channels out.")
    nq = len(man["grippers"][0]["query_points"])
    L.append(f"- Step: {nq} query points per gripper (farthest-point subset of the data manifest's "
             f"{man['grippers'][0].get('data_query_points')}; listed in manifest.yaml, TCP frame, metres), posed by the "
             f"pair, bilinear lookups summed over the planes; per point phi(lookup, position) -> {mc['point_dim']}; "
             f"the pair's {2 * nq} x {mc['point_dim']} features plus a Gaussian Fourier embedding of log sigma "
             f"({2 * mc['time_features']} features) -> trunk {mc['trunk']} -> energy head {mc['energy_head']} and force-closure "
             f"head {mc['fc_head']}; per gripper phi_col(lookup, position) -> {mc['coll_point_dim']} per point -> collision "
             f"head {mc['coll_head']}; an SDF head {mc['sdf_head']} (training only). SiLU throughout.")
    L.append("- Energy convention: `energy = E_net / sigma`, so `-grad_energy` approximates the score of the "
             "noised pair distribution (-eps / sigma^2 for chart noise eps). Gradients are with respect to the "
             "left perturbation t <- t + dt, R <- Exp(dw) R, translations per model unit.")
    sg = man["sigma"]
    L.append(f"- Noise: sigma(t) = {sg['formula']}, s = {sg['s']}, t in [{sg['min_t']}, 1]: sigma from "
             f"{sg['sigma_min']} to {sg['sigma_max']} model units (rad for rotations).")
    L.append("")
    L.append("## Training data")
    for split in ("train", "val"):
        x = d[split]
        L.append(f"- {split}: content hash `{x.get('content_hash')}`; {x.get('objects')} objects "
                 f"({len(x.get('families', []))} families: {', '.join(x.get('families', []))}), "
                 f"{x.get('pairs')} pairs ({x.get('pairs_passing')} force-closure), {x.get('collision')} collision "
                 f"poses ({x.get('collision_positive')} colliding), {x.get('sdf')} SDF samples.")
    L.append(f"- Generator: {d['train'].get('generator')}.")
    L.append("")
    L.append("## Training")
    st = tr["steps"]
    L.append(f"- Stage 1 (encoder, energy, force closure, SDF): {st['stage1']} steps; stage 2 (collision heads, the rest "
             f"frozen): {st['stage2']} steps; batch {cfg['train']['objects_per_batch']} objects x "
             f"({cfg['train']['pairs_per_object']} denoising pairs + {cfg['train']['fc_pairs_per_object']} force-closure "
             f"pairs + {cfg['train']['sdf_per_object']} SDF points | {cfg['train']['coll_per_object']} collision poses); "
             f"Adam, lr {cfg['train']['lr']} -> {cfg['train']['lr_final']} (cosine); random z-rotation about the centroid.")
    L.append(f"- Wall time: {fmt(tr['wall_time_s'], 0)} s of optimisation on the 2-core dev machine (shared with Rust builds; "
             f"validation passes not included).")
    fl = tr.get("final_train_losses") or {}
    if fl.get("stage1"):
        s1 = fl["stage1"]
        L.append(f"- Last logged training batch, stage 1: score L1 {fmt(s1.get('score_l1'))}, FC BCE {fmt(s1.get('fc_bce'))}, "
                 f"SDF L1 {fmt(s1.get('sdf_l1'), 4)} (model units); stage 2: collision BCE {fmt((fl.get('stage2') or {}).get('coll_bce'))}.")
    L.append(f"- Code revision: training `{tr.get('code_revision')}`, export `{tr.get('export_revision')}`.")
    L.append("")
    L.append("## Held-out metrics (validation split, every object; no augmentation)")
    if m:
        L.append(f"- Force-closure head at sigma_min on the clean pairs ({m.get('fc_pairs')} pairs, {fmt(m.get('fc_positive_rate'))} "
                 f"positive): accuracy {fmt(m.get('fc_accuracy'))} (majority-class baseline "
                 f"{fmt(max(m.get('fc_positive_rate', 0), 1 - m.get('fc_positive_rate', 0)))}), AUC {fmt(m.get('fc_auc'))} "
                 f"(chance 0.5), BCE {fmt(m.get('fc_bce'))}.")
        L.append(f"- Collision head ({m.get('collision_poses')} poses, {fmt(m.get('collision_positive_rate'))} colliding): "
                 f"accuracy {fmt(m.get('collision_accuracy'))} (majority-class baseline "
                 f"{fmt(max(m.get('collision_positive_rate', 0), 1 - m.get('collision_positive_rate', 0)))}), AUC {fmt(m.get('collision_auc'))}.")
        L.append(f"- SDF L1: {fmt(m.get('sdf_l1_model_units'), 4)} model units ({fmt(m.get('sdf_l1_model_units', 0) / man['scale'] * 100, 2)} cm).")
        L.append(f"- Denoising loss L1(sigma * grad_energy, eps / sigma), mean over the 12 chart coordinates "
                 f"(predicting zero gives E|N(0,1)| = 0.798): overall {fmt(m.get('denoise_l1'))}.")
        L.append("")
        L.append("Plainly: " + verdict(m))
        L.append("")
        L.append("| sigma bin (model units) | denoising L1 |")
        L.append("|---|---|")
        for k, v in (m.get("denoise_l1_by_sigma") or {}).items():
            L.append(f"| {k} | {fmt(v)} |")
        L.append("")
        L.append("By noise level (8 levels, log-spaced from sigma_min to sigma_max; every validation object, "
                 f"{m.get('val_pairs_per_object_denoising', 'up to 256')} pairs per object, one noise draw per pair and level):")
        L.append("")
        cosl = m.get("denoise_cosine_by_level") or {}
        L.append("| sigma | denoising L1 | cosine(-grad_energy, -eps) |")
        L.append("|---|---|---|")
        for k, v in (m.get("denoise_l1_by_level") or {}).items():
            L.append(f"| {k} | {fmt(v)} | {fmt(cosl.get(k))} |")
        L.append("")
        L.append("The cosine is the mean over pairs of cos(angle) between the model's denoising direction and "
                 "the true one (0 for an uninformed model, 1 for a perfect one).")
    else:
        L.append("- none recorded")
    L.append("")
    L.append("## Step latency (onnxruntime 1.32 CPU, one intra-op thread)")
    L.append("")
    L.append("| B | median ms | p10 ms | min ms |")
    L.append("|---|---|---|---|")
    for k in ("B32", "B64", "B128"):
        if k in lat:
            L.append(f"| {k[1:]} | {lat[k]['median']} | {lat[k]['p10']} | {lat[k]['min']} |")
    L.append("")
    L.append(f"Measured during export on the shared 2-core dev machine (1-minute load average {lat.get('load_average_1min')}, "
             "other engineers compiling): the median includes that contention; the minimum is the least-disturbed of 300 runs. "
             "The target was about 2 ms at B = 64: this model misses it by about a third on this machine.")
    ch = man.get("export_checks") or {}
    L.append("")
    L.append("## Export checks")
    L.append(f"- ONNX vs PyTorch, largest relative error over outputs and gradients: "
             f"{fmt(max((v for k, v in ch.items() if k.endswith('_vs_torch') or k.endswith('_vs_autograd')), default=None), 7)} "
             f"(encoder {fmt(ch.get('encoder_vs_torch'), 7)}); finite differences of step.onnx: {ch.get('finite_differences')}; "
             f"overall {'pass' if ch.get('pass') else 'FAIL'}. `tests/check_models.py` repeats the checks without torch.")
    if notes:
        L.append("")
        L.append(notes.strip())
    L.append("")
    return "\n".join(L)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--model", required=True)
    ap.add_argument("--notes", help="Markdown file appended to the card (limitations, commands)")
    args = ap.parse_args(argv)
    with open(os.path.join(args.model, "manifest.yaml")) as f:
        man = yaml.safe_load(f)
    notes = open(args.notes).read() if args.notes else ""
    with open(os.path.join(args.model, "MODEL_CARD.md"), "w") as f:
        f.write(render(man, notes))


if __name__ == "__main__":
    main()
