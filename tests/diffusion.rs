//! The diffusion planner end to end with the shipped model through ONNX Runtime: it runs, says
//! so, is reproducible, publishes only verified pairs, and bad model folders give clear errors.

use std::path::{Path, PathBuf};
use std::process::Command;

use dagdiff::config::Config;
use dagdiff::eval::metrics::MeshJudge;
use dagdiff::eval::physics::TrialParams;
use dagdiff::model::GraspModel;
use dagdiff::objects::library;
use dagdiff::plan::{PlanError, Planner, PlannerKind, Sampler};
use dagdiff::sampling::diffusion::{self, Guidance};

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

/// The shipped configuration with the shipped model configured.
fn shipped() -> Config {
    let mut cfg = Config::load(&root().join("config/dagdiff.yaml")).unwrap();
    cfg.planner.diffusion.model = Some(root().join("models/dagdiff-small"));
    cfg
}

fn cloud_of(family: &str, seed: u64, cfg: &Config) -> (library::Object, dagdiff::cloud::ObjectCloud) {
    let object = library::build(family, seed).unwrap();
    let cloud = dagdiff::eval::complete_cloud(&object.mesh, cfg, seed);
    (object, cloud)
}

#[test]
fn shipped_model_loads_and_a_step_returns_finite_values_for_every_pair() {
    let cfg = shipped();
    let dir = cfg.resolve(cfg.planner.diffusion.model.as_ref().unwrap());
    let mut model = GraspModel::load(&dir, 1, 1).unwrap();
    let (_, cloud) = cloud_of("bucket", 1, &cfg);
    let mut rng = <rand_chacha::ChaCha8Rng as rand::SeedableRng>::seed_from_u64(0);
    let points = diffusion::model_points(&cloud, model.manifest.points, model.manifest.scale, &mut rng);
    let planes = model.encode(&points).unwrap();
    assert!(planes.data.iter().all(|v| v.is_finite()));
    for b in [1, 7, 64] {
        let pairs: Vec<[f32; 12]> = (0..b).map(|k| [0.01 * k as f32; 12]).collect();
        let out = model.steppers()[0].step(&planes, &pairs, &vec![0.3; b]).unwrap();
        assert_eq!(out.energy.len(), b);
        assert_eq!(out.grad_log_free.len(), b);
        assert!(out.grad_energy.iter().flatten().all(|v| v.is_finite()));
    }
}

#[test]
fn samples_do_not_depend_on_how_many_threads_step_the_batch() {
    let cfg = shipped();
    let dir = cfg.resolve(cfg.planner.diffusion.model.as_ref().unwrap());
    let (_, cloud) = cloud_of("tray", 0, &cfg);
    let mut d = cfg.planner.diffusion.clone();
    // An odd batch: the last thread's share is smaller.
    (d.batch, d.steps, d.fit_steps) = (13, 6, 2);
    let runs: Vec<_> = [1, 2, 3]
        .into_iter()
        .map(|threads| {
            let mut model = GraspModel::load(&dir, 1, threads).unwrap();
            assert_eq!(model.steppers().len(), threads);
            diffusion::sample(&mut model, &cloud, &d, Guidance::FULL, 5).unwrap()
        })
        .collect();
    // Float rounding in the model's kernels differs with the batch size (nanometres here); a
    // different random stream would move grasps by centimetres.
    for run in &runs[1..] {
        assert_eq!(run.pairs.len(), 13);
        for (a, b) in runs[0].pairs.iter().zip(&run.pairs) {
            for k in 0..2 {
                let moved = (a.tcps[k].translation.vector - b.tcps[k].translation.vector).norm();
                assert!(moved < 1e-6, "a grasp moved {moved} m");
                assert!(a.tcps[k].rotation.angle_to(&b.tcps[k].rotation) < 1e-6);
            }
            assert!((a.energy - b.energy).abs() < 1e-4 * a.energy.abs().max(1.0));
        }
    }
    // Different seeds walk differently.
    let mut model = GraspModel::load(&dir, 1, 2).unwrap();
    let other = diffusion::sample(&mut model, &cloud, &d, Guidance::FULL, 6).unwrap();
    let first = |s: &diffusion::DiffusionSample| s.pairs[0].tcps[0].translation.vector;
    assert!((first(&other) - first(&runs[0])).norm() > 1e-6);
}

#[test]
fn diffusion_plans_are_reproducible_and_published_pairs_hold_on_the_mesh() {
    let mut cfg = shipped();
    cfg.planner.diffusion.fallback_analytic = false;
    let planner = Planner::from_config(cfg.clone(), true).unwrap();
    let mut own = cfg.clone();
    own.planner.diffusion.cross_pairs = 0;
    let sampled_only = Planner::from_config(own, true).unwrap();
    assert_eq!(planner.default_sampler(), Sampler::Diffusion(Guidance::FULL));
    let judge_trial = TrialParams::dg16m();
    let grippers = [&planner.grippers[0], &planner.grippers[1]];
    let (mut published, mut sampled) = (0, 0);
    // Test-split objects on which the evaluation's sampled pairs verify.
    for (family, seed) in [("bucket", 13), ("drone_frame", 0), ("table", 8)] {
        let (object, cloud) = cloud_of(family, seed, &cfg);
        let judge = MeshJudge::new(&object.mesh, judge_trial).unwrap();
        let holds = |r: &dagdiff::plan::PlanReport| {
            for p in &r.pairs {
                // The model's scores come with the pairs it sampled; cross pairs have none.
                assert!(p.force_closure && p.energy.is_some() == p.fc_probability.is_some());
                let j = judge
                    .judge(
                        grippers,
                        [p.arms[0].tcp, p.arms[1].tcp],
                        Some([p.arms[0].width, p.arms[1].width]),
                        &dagdiff::quality::wrench::WrenchTest::DG16M,
                        &planner.wrench,
                    )
                    .unwrap();
                assert!(
                    j.contact && !j.collision,
                    "{family}: a published pair fails on the mesh: {j:?}"
                );
            }
        };
        let a = planner.plan(&cloud);
        let b = planner.plan(&cloud);
        assert_eq!(a.planner, PlannerKind::Diffusion);
        assert_eq!(a.candidates, cfg.planner.diffusion.batch);
        let tcps = |r: &dagdiff::plan::PlanReport| {
            r.pairs
                .iter()
                .map(|p| [p.arms[0].tcp, p.arms[1].tcp])
                .collect::<Vec<_>>()
        };
        assert_eq!(tcps(&a), tcps(&b), "{family}: same seed, same pairs");
        holds(&a);
        let own = sampled_only.plan(&cloud);
        holds(&own);
        assert!(own.pairs.iter().all(|p| p.energy.is_some()));
        published += a.pairs.len();
        sampled += own.pairs.len();
        eprintln!(
            "{family} #{seed}: {} published in {:.3} s, {} without cross pairs",
            a.pairs.len(),
            a.planning_time,
            own.pairs.len()
        );
    }
    // The model's own pairs verify, and pairing its grasps across samples adds more;
    // reproducibly, and nothing that misses or hits the mesh.
    eprintln!("published {published} pairs on three objects, {sampled} without cross pairs");
    assert!(
        sampled > 0,
        "no pair the shipped model sampled was published on three objects"
    );
    assert!(
        published > sampled,
        "the cross pairs added nothing on three objects"
    );
}

#[test]
fn a_configured_model_that_is_missing_stops_start_up_with_the_path() {
    let mut cfg = shipped();
    cfg.planner.diffusion.model = Some(PathBuf::from("no/such/model"));
    let err = Planner::from_config(cfg, false).err().expect("an error");
    assert!(matches!(err, PlanError::ModelMissing(_)));
    let text = err.to_string();
    assert!(
        text.contains("planner.diffusion.model") && text.contains("no/such/model"),
        "{text}"
    );
}

#[test]
fn a_corrupt_onnx_file_is_named_in_the_error() {
    let cfg = shipped();
    let src = cfg.resolve(cfg.planner.diffusion.model.as_ref().unwrap());
    let dir = tempfile::tempdir().unwrap();
    for f in ["manifest.yaml", "encoder.onnx"] {
        std::fs::copy(src.join(f), dir.path().join(f)).unwrap();
    }
    std::fs::write(dir.path().join("step.onnx"), b"not a model").unwrap();
    let err = GraspModel::load(dir.path(), 1, 1)
        .err()
        .expect("an error")
        .to_string();
    assert!(err.contains("step.onnx"), "{err}");
}

#[test]
fn plan_command_says_which_planner_ran() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = shipped();
    let (_, cloud) = cloud_of("bucket", 1, &cfg);
    let ply = dir.path().join("bucket.ply");
    dagdiff::cloud::io::write_ply(&ply, &cloud.points, Some(&cloud.normals), true).unwrap();
    let run = |planner: &str| {
        let out = Command::new(env!("CARGO_BIN_EXE_dagdiff"))
            .current_dir(root())
            .args([
                "plan",
                "--planner",
                planner,
                "--model",
                "models/dagdiff-small",
                "--top-k",
                "3",
                "--cloud",
            ])
            .arg(&ply)
            .output()
            .unwrap();
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        (
            String::from_utf8_lossy(&out.stdout).into_owned(),
            String::from_utf8_lossy(&out.stderr).into_owned(),
        )
    };
    // auto runs the model; when none of its pairs verifies, the analytic fallback plans and
    // the output says so.
    let (auto, log) = run("auto");
    assert!(
        auto.starts_with("planner diffusion")
            || (auto.starts_with("planner analytic")
                && log.contains("no diffusion pair passed verification")),
        "{auto}\n{log}"
    );
    assert!(run("analytic").0.starts_with("planner analytic"));
}

#[test]
fn a_missing_runtime_library_says_how_to_install_it() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = shipped();
    let (_, cloud) = cloud_of("bucket", 1, &cfg);
    let ply = dir.path().join("bucket.ply");
    dagdiff::cloud::io::write_ply(&ply, &cloud.points, Some(&cloud.normals), true).unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_dagdiff"))
        .current_dir(root())
        .env("ORT_DYLIB_PATH", "/nonexistent/libonnxruntime.so")
        .args([
            "plan",
            "--planner",
            "diffusion",
            "--model",
            "models/dagdiff-small",
            "--cloud",
        ])
        .arg(&ply)
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("ORT_DYLIB_PATH=/nonexistent/libonnxruntime.so")
            && err.contains("pip install onnxruntime"),
        "{err}"
    );
}
