//! The volumetric scene against today's fusion, on the same two full-resolution (848 x 480)
//! simulated D455 captures of the 0.40 x 0.25 x 0.20 m test box from opposite corners of the
//! table (config/extrinsics-opposite.yaml, about 1.43 m away), exact extrinsics.
//!
//! `cargo bench --bench scene` prints, over 20 runs each, the median of the scene build (both
//! captures integrated into the TSDF, then the surface extracted) and of `cloud::fusion::fuse`
//! (the shipped config/dagdiff.yaml, ICP included), their ratio, and how far each result lies
//! from the true mesh (mean and p95); then hands both to criterion.

use std::path::Path;
use std::time::{Duration, Instant};

use criterion::{criterion_group, criterion_main, Criterion};
use dagdiff::calib::{CameraExtrinsics, Extrinsics};
use dagdiff::cloud::fusion::{fuse, FusionSettings};
use dagdiff::config::Config;
use dagdiff::objects::capture::{capture, CaptureConfig, CaptureScene};
use dagdiff::objects::parametric::box_object;
use dagdiff::scene::{extract_surface, SceneBox, SceneSurface, SurfaceParams, TsdfParams, TsdfVolume};
use nalgebra::Point3;
use parry3d::math::Vector as GlamVector;
use parry3d::query::PointQuery;
use parry3d::shape::TriMesh;

fn build_scene(captures: &[(&[Point3<f64>], &CameraExtrinsics)], params: &TsdfParams) -> SceneSurface {
    let mut tsdf = TsdfVolume::new(*params).unwrap();
    for (points, camera) in captures {
        tsdf.integrate_capture(&camera.pose(), points);
    }
    extract_surface(&tsdf, &SurfaceParams::default()).unwrap()
}

fn median_of(runs: usize, mut f: impl FnMut()) -> Duration {
    let mut times: Vec<Duration> = (0..runs)
        .map(|_| {
            let start = Instant::now();
            f();
            start.elapsed()
        })
        .collect();
    times.sort();
    times[runs / 2]
}

/// Mean and p95 distance of `points` to the true mesh, mm.
fn accuracy(truth: &TriMesh, points: &[Point3<f64>]) -> (f64, f64) {
    let mut d: Vec<f64> = points
        .iter()
        .map(|p| {
            truth.distance_to_local_point(GlamVector::new(p.x as f32, p.y as f32, p.z as f32), false) as f64
        })
        .collect();
    d.sort_by(f64::total_cmp);
    let mean = d.iter().sum::<f64>() / d.len() as f64;
    (
        mean * 1e3,
        d[((d.len() - 1) as f64 * 0.95).round() as usize] * 1e3,
    )
}

fn bench(c: &mut Criterion) {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let cfg = Config::load(&root.join("config/dagdiff.yaml")).unwrap();
    let settings = FusionSettings::from_config(&cfg);
    let ext = Extrinsics::load(&root.join("config/extrinsics-opposite.yaml")).unwrap();
    let (cam1, cam2) = (&ext.cameras["camera1"], &ext.cameras["camera2"]);
    let mesh = box_object(0.40, 0.25, 0.20);
    let scene = CaptureScene::new(&mesh).unwrap();
    let shot1 = capture(&scene, &cam1.pose(), &CaptureConfig::default(), 1).unwrap();
    let shot2 = capture(&scene, &cam2.pose(), &CaptureConfig::default(), 2).unwrap();
    let captures = [(shot1.points.as_slice(), cam1), (shot2.points.as_slice(), cam2)];
    let params = TsdfParams {
        bounds: Some(SceneBox {
            min: cfg.workspace.min_point(),
            max: cfg.workspace.max_point(),
        }),
        ..TsdfParams::default()
    };
    println!(
        "captures: {} and {} points",
        shot1.points.len(),
        shot2.points.len()
    );

    let vertices = mesh
        .vertices
        .iter()
        .map(|p| GlamVector::new(p.x as f32, p.y as f32, p.z as f32))
        .collect();
    let truth = TriMesh::new(vertices, mesh.triangles.clone()).unwrap();
    let surface = build_scene(&captures, &params);
    let fused = fuse(&captures, &settings).unwrap();
    let (sm, sp) = accuracy(&truth, &surface.mesh.vertices);
    let (fm, fp) = accuracy(&truth, &fused.cloud.points);
    println!(
        "scene surface: {} vertices, mean {sm:.3} mm p95 {sp:.3} mm; fused cloud: {} points, mean {fm:.3} mm p95 {fp:.3} mm",
        surface.mesh.vertices.len(),
        fused.cloud.len()
    );

    let mut tsdf = TsdfVolume::new(params).unwrap();
    for (points, camera) in &captures {
        tsdf.integrate_capture(&camera.pose(), points);
    }
    let extract_time = median_of(10, || {
        extract_surface(&tsdf, &SurfaceParams::default()).unwrap();
    });
    println!(
        "extract only {:.1} ms, {} blocks",
        extract_time.as_secs_f64() * 1e3,
        tsdf.block_count()
    );
    let scene_time = median_of(20, || {
        build_scene(&captures, &params);
    });
    let fusion_time = median_of(20, || {
        fuse(&captures, &settings).unwrap();
    });
    println!(
        "median scene build {:.1} ms, fusion {:.1} ms: scene / fusion {:.2}",
        scene_time.as_secs_f64() * 1e3,
        fusion_time.as_secs_f64() * 1e3,
        scene_time.as_secs_f64() / fusion_time.as_secs_f64()
    );
    c.bench_function("scene build, two 848x480 captures", |b| {
        b.iter(|| build_scene(&captures, &params))
    });
    c.bench_function("fuse, two 848x480 captures", |b| {
        b.iter(|| fuse(&captures, &settings).unwrap())
    });
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(10).measurement_time(Duration::from_secs(5));
    targets = bench
}
criterion_main!(benches);
