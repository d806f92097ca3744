//! The analytic planner on a 1000-point cloud: plan time with the default budget and what the
//! budget buys (pairs tested, pairs passing), with and without reachability.
//!
//! `cargo bench --bench plan` measures; under `cargo test` (no `--bench` flag) it runs once as a
//! smoke test.

use std::time::Instant;

use dagdiff::cloud::prepare::prepare_object_cloud;
use dagdiff::config::Config;
use dagdiff::objects::{sample_surface, test_objects};
use dagdiff::plan::Planner;

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn main() {
    let measuring = std::env::args().any(|a| a == "--bench");
    let runs = if measuring { 5 } else { 1 };
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let cfg = Config::load(&root.join("config/dagdiff.yaml")).expect("shipped config");
    println!(
        "budget: contact_spacing {} contact_budget {} rolls {} max_grasps {} pair_budget {}",
        cfg.planner.analytic.contact_spacing,
        cfg.planner.analytic.contact_budget,
        cfg.planner.analytic.rolls,
        cfg.planner.analytic.max_grasps,
        cfg.planner.analytic.pair_budget
    );
    for with_reach in [false, true] {
        let planner = Planner::new(cfg.clone(), with_reach).expect("planner");
        for (name, mesh) in test_objects() {
            let sample = sample_surface(&mesh, 1000, 1);
            // No voxel merge: the bench is about a 1000-point cloud as handed to the planner.
            let mut cloud_cfg = cfg.cloud;
            cloud_cfg.voxel = 1e-4;
            let cloud = prepare_object_cloud(
                &sample.points,
                Some(&sample.normals),
                "world",
                &cloud_cfg,
                Some(&cfg.workspace),
            );
            let mut times = Vec::new();
            let mut last = None;
            for _ in 0..runs {
                let t = Instant::now();
                let r = planner.plan(&cloud);
                times.push(t.elapsed().as_secs_f64());
                last = Some(r);
            }
            let r = last.unwrap();
            let per_pair_us = if r.counts.tested > 0 {
                1e6 * median(times.clone()) / r.counts.tested as f64
            } else {
                0.0
            };
            println!(
                "plan {name:<9} reach {:<5} points {:>4}: median {:>7.3} s over {runs} | grasps {:>3}+{:<3} pairs sampled {:>5} tested {:>5} passing {:>5} reachable {:>3} published {:>2} | {:.1} us per tested pair (all stages)",
                with_reach,
                cloud.len(),
                median(times),
                r.single_grasps[0],
                r.single_grasps[1],
                r.candidates,
                r.counts.tested,
                r.counts.passing,
                r.counts.reachable,
                r.pairs.len(),
                per_pair_us,
            );
        }
    }
}
