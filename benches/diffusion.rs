//! The diffusion planner against the analytic one: encoder time, one sampler step (ONNX call and
//! update, the batch split across the step sessions as in a plan) at B = 32, 64, 128, 256, and
//! whole plans on the same test-split objects with their
//! published pairs judged on the mesh (top-k FCE), plus the process's peak memory.
//!
//! `cargo bench --bench diffusion` measures; under `cargo test` it runs once on one object as a
//! smoke test. Ratios are against the analytic planner measured in the same process.
//!
//! Each plan is also run stage by stage: diffusion as encoder, sampler steps, the sampled
//! grasps' checks and snap, then the pair tests and ranking the analytic planner shares; analytic
//! as its sampler, then the same pair tests and ranking. So the bench also prints the speed-up a
//! sampler costing nothing would reach: the analytic plan over the diffusion plan's shared
//! stages alone.

use std::time::Instant;

use dagdiff::cloud::index::PointIndex;
use dagdiff::config::Config;
use dagdiff::eval::metrics::MeshJudge;
use dagdiff::eval::physics::TrialParams;
use dagdiff::objects::library::{self, objects_in};
use dagdiff::objects::Split;
use dagdiff::plan::{Planner, Sampler};
use dagdiff::sampling::diffusion::{self, Guidance};

/// The median, NaN of nothing.
fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v.get(v.len() / 2).copied().unwrap_or(f64::NAN)
}

/// Peak resident memory of this process so far, MB (VmHWM).
fn peak_rss_mb() -> f64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("VmHWM:"))
                .and_then(|l| l.split_whitespace().nth(1)?.parse::<f64>().ok())
        })
        .map_or(f64::NAN, |kb| kb / 1024.0)
}

fn main() {
    let measuring = std::env::args().any(|a| a == "--bench");
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let mut cfg = Config::load(&root.join("config/dagdiff.yaml")).expect("shipped config");
    // The comparison is of the samplers: no analytic fallback inside the diffusion plans.
    cfg.planner.diffusion.fallback_analytic = false;
    cfg.planner.diffusion.model = Some(root.join("models/dagdiff-small"));
    let planner = Planner::from_config(cfg.clone(), true).expect("planner with the shipped model");
    let d = &cfg.planner.diffusion;
    println!(
        "model {} | T {} t_c {} fit {} B {} | ONNX threads per session {}, step sessions {}",
        planner
            .model
            .as_ref()
            .map(|m| m.lock().unwrap().manifest.name.clone())
            .unwrap_or_default(),
        d.steps,
        d.collision_steps,
        d.fit_steps,
        d.batch,
        d.threads,
        planner
            .model
            .as_ref()
            .map_or(0, |m| m.lock().unwrap().steppers().len())
    );

    let objects = objects_in(Split::Test, 1);
    let objects = if measuring { objects } else { objects[..1].to_vec() };
    let clouds: Vec<_> = objects
        .iter()
        .map(|&(family, seed)| {
            let object = library::build(family, seed).unwrap();
            let cloud = dagdiff::eval::complete_cloud(&object.mesh, &cfg, seed);
            (family, seed, object, cloud)
        })
        .collect();

    // Encoder and step costs on the first object.
    let (_, _, _, cloud) = &clouds[0];
    {
        let mut model = planner.model.as_ref().unwrap().lock().unwrap();
        let mut rng = <rand_chacha::ChaCha8Rng as rand::SeedableRng>::seed_from_u64(0);
        let points = diffusion::model_points(cloud, model.manifest.points, model.manifest.scale, &mut rng);
        let runs = if measuring { 20 } else { 2 };
        let enc: Vec<f64> = (0..runs)
            .map(|_| {
                let t = Instant::now();
                model.encode(&points).unwrap();
                t.elapsed().as_secs_f64()
            })
            .collect();
        println!("encoder: median {:.2} ms over {runs}", 1e3 * median(enc));
    }
    for b in [32, 64, 128, 256] {
        let mut c = d.clone();
        c.batch = b;
        c.steps = if measuring { 40 } else { 2 };
        c.collision_steps = c.steps.min(c.collision_steps);
        c.fit_steps = 0;
        let mut model = planner.model.as_ref().unwrap().lock().unwrap();
        let s = diffusion::sample(&mut model, cloud, &c, Guidance::FULL, 1).unwrap();
        println!(
            "step B {b:>3}: {:.3} ms ONNX + {:.3} ms update = {:.3} ms per step (mean of {})",
            1e3 * s.step_time / s.steps as f64,
            1e3 * s.update_time / s.steps as f64,
            1e3 * (s.step_time + s.update_time) / s.steps as f64,
            s.steps
        );
    }

    // Whole plans, judged on the mesh.
    let trial = TrialParams::dg16m();
    let grippers = [&planner.grippers[0], &planner.grippers[1]];
    let runs = if measuring { 3 } else { 1 };
    let mut totals = [(Vec::new(), 0usize, 0usize), (Vec::new(), 0, 0)];
    let mut stages: Vec<ObjectStages> = Vec::new();
    for (family, seed, object, cloud) in &clouds {
        let judge = MeshJudge::new(&object.mesh, trial).unwrap();
        let staged: Vec<[f64; 4]> = (0..runs).map(|_| staged_plan(&planner, cloud)).collect();
        let staged_analytic: Vec<[f64; 2]> =
            (0..runs).map(|_| staged_analytic_plan(&planner, cloud)).collect();
        let row = ObjectStages {
            diffusion: std::array::from_fn(|k| median(staged.iter().map(|s| s[k]).collect())),
            analytic: std::array::from_fn(|k| median(staged_analytic.iter().map(|s| s[k]).collect())),
            analytic_plan: f64::NAN,
            diffusion_pairs: 0,
        };
        let [encoder, steps, snap, ranking] = row.diffusion.map(|t| 1e3 * t);
        let [sampler, analytic_ranking] = row.analytic.map(|t| 1e3 * t);
        println!(
            "stages {family:<14} #{seed:<3} diffusion: encoder {encoder:5.1} ms, steps {steps:5.1} ms, grasp checks and snap {snap:5.1} ms, pair tests and ranking {ranking:5.1} ms | analytic: sampler {sampler:6.1} ms, pair tests and ranking {analytic_ranking:5.1} ms",
        );
        stages.push(row);
        for (k, sampler) in [Sampler::Diffusion(Guidance::FULL), Sampler::Analytic]
            .into_iter()
            .enumerate()
        {
            let mut times = Vec::new();
            let mut last = None;
            for _ in 0..runs {
                let t = Instant::now();
                let r = planner.plan_with(cloud, sampler);
                times.push(t.elapsed().as_secs_f64());
                last = Some(r);
            }
            let r = last.unwrap();
            let fce = r
                .pairs
                .iter()
                .filter(|p| {
                    judge
                        .judge(
                            grippers,
                            [p.arms[0].tcp, p.arms[1].tcp],
                            Some([p.arms[0].width, p.arms[1].width]),
                            &dagdiff::quality::wrench::WrenchTest::DG16M,
                            &planner.wrench,
                        )
                        .map(|j| j.force_closure)
                        .unwrap_or(false)
                })
                .count();
            let t = median(times);
            println!(
                "plan {family:<14} #{seed:<3} {:<9}: median {:>7.3} s | candidates {:>5} published {:>2} FCE on mesh {}/{}",
                r.planner.name(),
                t,
                r.candidates,
                r.pairs.len(),
                fce,
                r.pairs.len()
            );
            let row = stages.last_mut().unwrap();
            match sampler {
                Sampler::Analytic => row.analytic_plan = t,
                Sampler::Diffusion(_) => row.diffusion_pairs = r.pairs.len(),
            }
            totals[k].0.push(t);
            totals[k].1 += fce;
            totals[k].2 += r.pairs.len();
        }
    }
    let (dt, at) = (median(totals[0].0.clone()), median(totals[1].0.clone()));
    println!(
        "diffusion: median plan {:.3} s, published {} pairs, FCE {:.1} % | analytic: median {:.3} s, published {}, FCE {:.1} % | speed-up {:.1}x",
        dt,
        totals[0].2,
        100.0 * totals[0].1 as f64 / totals[0].2.max(1) as f64,
        at,
        totals[1].2,
        100.0 * totals[1].1 as f64 / totals[1].2.max(1) as f64,
        at / dt
    );
    let over_objects = |ms: fn(&ObjectStages) -> f64| 1e3 * median(stages.iter().map(ms).collect());
    println!(
        "diffusion stages, medians over the objects: encoder {:.1} ms, sampler steps {:.1} ms, \
         sampled grasps checked and snapped {:.1} ms, pair tests and ranking {:.1} ms | analytic: \
         sampler {:.1} ms, pair tests and ranking {:.1} ms",
        over_objects(|s| s.diffusion[0]),
        over_objects(|s| s.diffusion[1]),
        over_objects(|s| s.diffusion[2]),
        over_objects(|s| s.diffusion[3]),
        over_objects(|s| s.analytic[0]),
        over_objects(|s| s.analytic[1])
    );
    // The pair tests and ranking are the analytic planner's own: a sampler that cost nothing
    // (no encoder, no steps, no snap) would still pay them.
    let bound = |rows: Vec<&ObjectStages>| {
        let n = rows.len();
        (
            median(
                rows.into_iter()
                    .map(|s| s.analytic_plan / s.diffusion[3].max(1e-9))
                    .collect(),
            ),
            n,
        )
    };
    let (all, n_all) = bound(stages.iter().collect());
    let (publishing, n_pub) = bound(stages.iter().filter(|s| s.diffusion_pairs > 0).collect());
    println!(
        "speed-up over analytic with a free sampler (analytic plan / the diffusion plan's pair \
         tests and ranking), median: {all:.1}x over the {n_all} objects, {publishing:.1}x over the \
         {n_pub} where diffusion published"
    );
    println!("peak resident memory of the process: {:.0} MB", peak_rss_mb());
}

/// One object's plans by stage, medians over the runs, s.
struct ObjectStages {
    /// Diffusion: encoder, sampler steps, the sampled grasps' checks and snap, pair tests and
    /// ranking.
    diffusion: [f64; 4],
    /// Analytic: sampler, pair tests and ranking.
    analytic: [f64; 2],
    /// The whole analytic plan, as `plan_with` runs it.
    analytic_plan: f64,
    /// Pairs the diffusion plan published.
    diffusion_pairs: usize,
}

/// One analytic plan on a complete cloud, stage by stage, as `Planner::plan_with` runs it:
/// seconds in the sampler (single grasps and candidate pairs), and the pair tests and ranking.
fn staged_analytic_plan(planner: &Planner, cloud: &dagdiff::cloud::ObjectCloud) -> [f64; 2] {
    let index = PointIndex::new(&cloud.points);
    let scene = planner.scene(cloud, &index, false, None);
    let t = Instant::now();
    let cands = planner.sample_analytic(&scene);
    let sampled = t.elapsed().as_secs_f64();
    let t = Instant::now();
    planner.publish(&scene, &cands);
    [sampled, t.elapsed().as_secs_f64()]
}

/// One diffusion plan on a complete cloud, stage by stage, as `Planner::plan_with` runs it:
/// seconds in the encoder, the sampler steps (ONNX calls and updates), the sampled grasps' checks
/// and snap (with the cross pairs), and the pair tests and ranking.
fn staged_plan(planner: &Planner, cloud: &dagdiff::cloud::ObjectCloud) -> [f64; 4] {
    let index = PointIndex::new(&cloud.points);
    let scene = planner.scene(cloud, &index, false, None);
    let sample = planner
        .sample_diffusion(cloud, Guidance::FULL, planner.cfg.planner.seed)
        .unwrap();
    let t = Instant::now();
    let (cands, scores) = planner.diffusion_candidates(&scene, &sample);
    let checked = t.elapsed().as_secs_f64();
    let t = Instant::now();
    planner.publish_scored(&scene, &cands, scores.as_deref());
    [
        sample.encoder_time,
        sample.step_time + sample.update_time,
        checked,
        t.elapsed().as_secs_f64(),
    ]
}
