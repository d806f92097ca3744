//! Fusion of two full-resolution (848 x 480) simulated D455 captures, by stage.
//!
//! `cargo bench --bench fusion` prints the median and 90th percentile of each stage over
//! 30 runs on the same two captures of a stool (once with the true extrinsics, once with a
//! 1.5 cm / 1.5 deg error on camera2), then hands the whole `fuse` call to criterion. Each
//! runs twice, ICP anchored on the table's edge faces (the shipped setting) and against
//! camera1's points alone (`fusion.table_top.anchor: false`), the baseline the anchor's cost
//! is read against; the median total's ratio is printed. The cameras stand where
//! config/extrinsics.yaml puts them, or where the file named by `DAGDIFF_BENCH_EXTRINSICS`
//! does (e.g. config/extrinsics-near.yaml, 1 m from the object); the fusion settings come from
//! config/dagdiff.yaml, or from the file named by `DAGDIFF_BENCH_CONFIG`.

use std::path::Path;
use std::time::Duration;

use criterion::{criterion_group, criterion_main, Criterion};
use dagdiff::calib::Extrinsics;
use dagdiff::cloud::fusion::{fuse, FusionSetup, StageTimings};
use dagdiff::config::Config;
use dagdiff::objects::Mesh;
use dagdiff::sim::capture::{capture, perturb_extrinsics, CaptureParams, CaptureScene, ExtrinsicsError};
use nalgebra::{Point3, Vector3};

fn stool() -> Mesh {
    let mut mesh = Mesh::cuboid(Point3::new(0.0, 0.0, 0.315), Vector3::new(0.18, 0.18, 0.015));
    for (x, y) in [(-0.15, -0.15), (-0.15, 0.15), (0.15, -0.15), (0.15, 0.15)] {
        mesh.append(&Mesh::cuboid(
            Point3::new(x, y, 0.15),
            Vector3::new(0.015, 0.015, 0.15),
        ));
    }
    mesh
}

/// Reads one stage's time out of a run's timings.
type StageOf = fn(&StageTimings) -> Duration;

fn percentile(values: &mut [Duration], q: f64) -> Duration {
    values.sort();
    values[((values.len() - 1) as f64 * q).round() as usize]
}

fn bench(c: &mut Criterion) {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let config = std::env::var("DAGDIFF_BENCH_CONFIG").unwrap_or_else(|_| "config/dagdiff.yaml".into());
    let settings = FusionSetup::from_config(&Config::load(&root.join(&config)).unwrap());
    let layout =
        std::env::var("DAGDIFF_BENCH_EXTRINSICS").unwrap_or_else(|_| "config/extrinsics.yaml".into());
    let ext = Extrinsics::load(&root.join(&layout)).unwrap();
    println!("cameras: {layout}, settings: {config}");
    let (cam1, cam2) = (&ext.cameras["camera1"], &ext.cameras["camera2"]);
    let wrong = perturb_extrinsics(
        cam2,
        &ExtrinsicsError {
            translation: 0.015,
            rotation: 1.5f64.to_radians(),
        },
        1,
    );
    let scene = CaptureScene::new(&stool()).unwrap();
    let cfg = CaptureParams::default();
    let shot1 = capture(&scene, &cam1.pose(), &cfg, 1).unwrap();
    let shot2 = capture(&scene, &cam2.pose(), &cfg, 2).unwrap();
    println!(
        "captures: {} and {} points (848 x 480, no decimation)",
        shot1.points.len(),
        shot2.points.len()
    );
    let mut unanchored = settings.clone();
    unanchored.fusion.table_top.anchor = false;
    let variants = [("anchored", &settings), ("camera1 only", &unanchored)];
    for (error, cam2_ext) in [("exact extrinsics", cam2), ("1.5 cm / 1.5 deg error", &wrong)] {
        let captures = [
            (shot1.points.as_slice(), cam1),
            (shot2.points.as_slice(), cam2_ext),
        ];
        let mut medians = Vec::new();
        for (variant, settings) in variants {
            let label = format!("{error}, {variant}");
            medians.push(stage_report(&label, &captures, settings));
            c.bench_function(&format!("fuse two 848x480 captures ({label})"), |b| {
                b.iter(|| fuse(&captures, settings).unwrap())
            });
        }
        println!(
            "{error}: anchored / camera1 only, median total {:.2}",
            medians[0].as_secs_f64() / medians[1].as_secs_f64()
        );
    }
}

/// Prints each stage's median and p90 over 30 fusions, and returns the total's median.
fn stage_report(
    label: &str,
    captures: &[(&[Point3<f64>], &dagdiff::calib::CameraExtrinsics)],
    settings: &FusionSetup,
) -> Duration {
    let runs: Vec<StageTimings> = (0..30)
        .map(|_| fuse(captures, settings).unwrap().timings)
        .collect();
    let last = fuse(captures, settings).unwrap();
    match last.icp.first() {
        Some(icp) => println!(
            "{label}: {} object points, ICP applied {} ({:?})",
            last.cloud.len(),
            icp.applied,
            icp.rejection().map(ToString::to_string)
        ),
        None => println!("{label}: {} object points, ICP off", last.cloud.len()),
    }
    let stages: [(&str, StageOf); 9] = [
        ("to_world_crop", |t| t.to_world_crop),
        ("downsample", |t| t.downsample),
        ("icp", |t| t.icp),
        ("table", |t| t.table),
        ("merge", |t| t.merge),
        ("cluster", |t| t.cluster),
        ("normals", |t| t.normals),
        ("views", |t| t.views),
        ("total", |t| t.total),
    ];
    for (name, get) in stages {
        let mut values: Vec<Duration> = runs.iter().map(get).collect();
        println!(
            "  {name:14} median {:7.2} ms  p90 {:7.2} ms",
            percentile(&mut values, 0.5).as_secs_f64() * 1e3,
            percentile(&mut values, 0.9).as_secs_f64() * 1e3
        );
    }
    let mut totals: Vec<Duration> = runs.iter().map(|t| t.total).collect();
    percentile(&mut totals, 0.5)
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(20).measurement_time(Duration::from_secs(5));
    targets = bench
}
criterion_main!(benches);
