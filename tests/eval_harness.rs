//! The evaluation harness: baselines publish by the pipeline's rules, reruns are identical, the
//! command writes its report.

use std::path::PathBuf;
use std::process::Command;

use dagdiff::cloud::index::PointIndex;
use dagdiff::cloud::prepare::prepare_object_cloud;
use dagdiff::config::Config;
use dagdiff::eval::report::{write_report, Stamp};
use dagdiff::eval::{evaluate, EvalParams, EvalReport, Method};
use dagdiff::objects::library::build;
use dagdiff::objects::{sample_surface, Split};
use dagdiff::plan::Planner;
use dagdiff::verify::CloudScene;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// The default configuration with a smaller analytic budget, so a test plans in seconds.
fn small_config() -> Config {
    let mut cfg = Config::load(&root().join("config/dagdiff.yaml")).unwrap();
    cfg.planner.analytic.contact_budget = 150;
    cfg.planner.analytic.max_grasps = 60;
    cfg.planner.analytic.pair_budget = 1500;
    cfg
}

#[test]
fn publishing_the_analytic_samplers_candidates_is_what_plan_publishes() {
    let cfg = small_config();
    let planner = Planner::new(cfg.clone(), true).unwrap();
    let object = build("tray", 3).unwrap();
    let s = sample_surface(&object.mesh, 20_000, 1);
    let cloud = prepare_object_cloud(
        &s.points,
        Some(&s.normals),
        "world",
        &cfg.cloud,
        Some(&cfg.workspace),
    );
    let planned = planner.plan(&cloud);
    let index = PointIndex::new(&cloud.points);
    let scene = CloudScene::new(&cloud, &index, Some(0.0));
    let cands = planner.sample_analytic(&scene);
    let published = planner.publish(&scene, &cands);
    assert_eq!(published.counts.tested, planned.counts.tested);
    assert_eq!(published.counts.passing, planned.counts.passing);
    assert_eq!(published.counts.refused, planned.counts.refused);
    assert_eq!(published.counts.fragile, planned.counts.fragile);
    assert_eq!(published.pairs, planned.pairs);
}

fn options(seed: u64) -> EvalParams {
    EvalParams {
        methods: vec![Method::Analytic, Method::Random, Method::Farthest],
        split: Split::Test,
        objects_per_family: 1,
        families: vec!["tray".into()],
        mesh_dir: None,
        raw_pairs: 6,
        capture: false,
        object: dagdiff::eval::CaptureObject::Points,
        seed,
        load: dagdiff::eval::Load::Dg16m,
        progress: false,
    }
}

/// The report without its wall-clock timings, which no seed fixes.
fn untimed(mut r: EvalReport) -> EvalReport {
    for o in &mut r.results {
        o.sample_time = 0.0;
        o.plan_time = 0.0;
    }
    for row in r.table.iter_mut().chain(r.per_family.iter_mut()) {
        row.latency_median = 0.0;
        row.latency_p95 = 0.0;
    }
    r
}

#[test]
fn same_seed_same_numbers() {
    let cfg = small_config();
    let a = untimed(evaluate(&cfg, &options(5)).unwrap());
    let b = untimed(evaluate(&cfg, &options(5)).unwrap());
    assert_eq!(a, b);
    // The comparison is not of empty reports: the analytic and random samplers judged pairs (the
    // farthest-region one finds no grasp in the tray's two corner regions).
    assert_eq!(a.table.len(), 6);
    for o in a.results.iter().filter(|o| o.method != Method::Farthest) {
        assert!(
            o.candidates > 0 && !o.raw.is_empty(),
            "{} {:?}: nothing sampled",
            o.family,
            o.method
        );
    }
    let c = untimed(evaluate(&cfg, &options(6)).unwrap());
    assert_ne!(a.results, c.results, "another seed should change the sample");
}

#[test]
fn eval_command_writes_markdown_and_json() {
    let dir = tempfile::tempdir().unwrap();
    let cfg_file = dir.path().join("cfg.yaml");
    // The small budget, written next to the original's files so its relative paths still resolve.
    let text = std::fs::read_to_string(root().join("config/dagdiff.yaml"))
        .unwrap()
        .replace("contact_budget: 800", "contact_budget: 100")
        .replace("max_grasps: 200", "max_grasps: 40")
        .replace("pair_budget: 20000", "pair_budget: 800")
        .replace(
            "extrinsics: extrinsics.yaml",
            &format!("extrinsics: {}", root().join("config/extrinsics.yaml").display()),
        )
        .replace("../urdf/", &format!("{}/", root().join("urdf").display()));
    std::fs::write(&cfg_file, text).unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_dagdiff"))
        .args([
            "eval",
            "--planner",
            "farthest",
            "--family",
            "bucket",
            "--pairs",
            "4",
        ])
        .arg("--config")
        .arg(&cfg_file)
        .arg("--out")
        .arg(dir.path().join("report"))
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let md = std::fs::read_to_string(dir.path().join("report/results.md")).unwrap();
    assert!(
        md.contains("| farthest | raw |") && md.contains("| farthest | published |"),
        "{md}"
    );
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("report/results.json")).unwrap())
            .unwrap();
    assert_eq!(v["split"], "test");
    assert_eq!(v["results"][0]["family"], "bucket");
    assert_eq!(String::from_utf8_lossy(&out.stdout), md);
}

#[test]
fn the_report_writer_links_stamped_png_figures() {
    let dir = tempfile::tempdir().unwrap();
    let mut opts = options(0);
    opts.methods = vec![Method::Analytic, Method::Farthest];
    opts.raw_pairs = 2;
    let report = evaluate(&small_config(), &opts).unwrap();
    let stamp = Stamp::now(&root().join("config/dagdiff.yaml"));
    let written = write_report(&report, &stamp, Some(dir.path())).unwrap();
    let md = std::fs::read_to_string(dir.path().join("results.md")).unwrap();
    assert_eq!(md, written.markdown);
    assert!(md.contains(&format!("| date (UTC) | {} |", stamp.date)), "{md}");
    assert!(md.contains(&format!("| commit | {} |", stamp.commit)), "{md}");
    assert!(md.contains("| tray | analytic | published |"), "{md}");
    let files: Vec<&str> = written.figures.iter().map(|f| f.file).collect();
    assert_eq!(
        files,
        ["results-coverage.png", "results-fce.png", "results-latency.png"]
    );
    for figure in &written.figures {
        assert!(
            md.contains(&format!("]({})", figure.file)),
            "{} is not linked: {md}",
            figure.file
        );
        let bytes = std::fs::read(dir.path().join(figure.file)).unwrap();
        let decoder = png::Decoder::new(std::io::Cursor::new(bytes));
        let info = decoder.read_info().unwrap().info().clone();
        assert_eq!((info.width, info.height), figure.size, "{}", figure.file);
        assert!(
            info.width >= 640 && info.height >= 150,
            "{}: {:?}",
            figure.file,
            figure.size
        );
    }
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("results.json")).unwrap()).unwrap();
    assert_eq!(v["stamp"]["date"], stamp.date.as_str());
    assert_eq!(v["split"], "test");
}

#[test]
fn a_folder_of_meshes_is_evaluated_by_file_name() {
    let dir = tempfile::tempdir().unwrap();
    for (name, mesh) in dagdiff::objects::test_objects() {
        if name == "tray" || name == "plank" {
            dagdiff::objects::write_obj(&mesh, &dir.path().join(format!("{name}.obj"))).unwrap();
        }
    }
    // Not a mesh format the folder is read for: ignored.
    std::fs::write(dir.path().join("notes.txt"), "not a mesh").unwrap();
    let mut opts = options(0);
    opts.methods = vec![Method::Analytic];
    opts.families.clear();
    opts.mesh_dir = Some(dir.path().to_path_buf());
    let report = evaluate(&small_config(), &opts).unwrap();
    assert_eq!(report.objects, 2);
    let md = report.to_markdown();
    assert!(
        md.contains("| plank | analytic |") && md.contains("| tray | analytic |"),
        "{md}"
    );

    opts.mesh_dir = Some(dir.path().join("missing"));
    let err = evaluate(&small_config(), &opts).unwrap_err().to_string();
    assert!(err.contains("missing") && err.contains("cannot list"), "{err}");
}

/// On a complete cloud gravity acts at the surface sample's centroid, which is what the judge
/// takes from the mesh: on the held-out frying pans the voxel grid's points alone put it
/// 7.4-7.9 mm off (their mean weighs the thin pan at about half its area), enough to turn a
/// pinch pair holding 1.34 times the weight into one holding 0.14. Sensor data (no normals)
/// keeps the points' mean.
#[test]
fn a_complete_clouds_gravity_acts_at_its_surface_centroid() {
    let cfg = small_config();
    for seed in 0..3 {
        let mesh = build("frying_pan", seed).unwrap().mesh;
        let truth = dagdiff::eval::metrics::surface_centroid(&mesh);
        let cloud = dagdiff::eval::complete_cloud(&mesh, &cfg, seed);
        let across = |p: nalgebra::Point3<f64>| (p - truth).xy().norm();
        assert!(
            across(cloud.centroid()) > 0.005,
            "#{seed}: {:?}",
            cloud.centroid()
        );
        assert!(
            across(cloud.centre_of_gravity()) < 0.0015,
            "#{seed}: {:?}",
            cloud.centre_of_gravity()
        );
        let index = PointIndex::new(&cloud.points);
        assert_eq!(
            CloudScene::new(&cloud, &index, Some(0.0)).centre,
            cloud.centre_of_gravity()
        );
        // The same points without normals are sensor data.
        let s = sample_surface(&mesh, 20_000, seed);
        let raw = prepare_object_cloud(&s.points, None, "world", &cfg.cloud, Some(&cfg.workspace));
        assert_eq!(raw.surface_centroid, None);
        assert_eq!(raw.centre_of_gravity(), raw.centroid());
    }
}

/// Captures planned on their volume's surface: the planners see the surface's vertices, not
/// the fused points, and sample grasps on them.
#[test]
fn captures_are_planned_on_their_volumes_surface_when_asked() {
    let mut cfg = small_config();
    cfg.extrinsics = root().join("config/extrinsics-opposite.yaml");
    let opts = |object| EvalParams {
        methods: vec![Method::Analytic],
        capture: true,
        object,
        ..options(0)
    };
    let points = evaluate(&cfg, &opts(dagdiff::eval::CaptureObject::Points)).unwrap();
    let surface = evaluate(&cfg, &opts(dagdiff::eval::CaptureObject::Surface)).unwrap();
    assert_eq!(
        (points.cloud.as_str(), surface.cloud.as_str()),
        ("capture", "capture surface")
    );
    let (p, s) = (&points.results[0], &surface.results[0]);
    assert!(
        s.cloud_points > 1000 && s.candidates > 0,
        "{} points, {} candidates",
        s.cloud_points,
        s.candidates
    );
    assert_ne!(p.cloud_points, s.cloud_points, "the same cloud both ways");
}
