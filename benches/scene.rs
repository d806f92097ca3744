//! The volumetric scene against today's fusion, on the same two full-resolution (848 x 480)
//! simulated D455 captures of the 0.40 x 0.25 x 0.20 m test box from opposite corners of the
//! table (config/extrinsics-opposite.yaml, about 1.43 m away), exact extrinsics.
//!
//! `cargo bench --bench scene` prints the median of the scene build (both captures integrated
//! into the TSDF, then the surface extracted) with projective integration (20 runs) and with
//! ray casting (5 runs: over a second each), of projective integration on one thread (10 runs),
//! of the integration and the extraction alone (and each against fusion), and
//! of `cloud::fusion::fuse` (the shipped config/dagdiff.yaml, ICP included, 20 runs); their
//! ratios; each volume's blocks and memory; and how far each result lies from the true mesh
//! (mean and p95). Then it hands the projective build and fusion to criterion. The machine's
//! load moves every figure; the ratios, from one run, move less.

use std::path::Path;
use std::time::{Duration, Instant};

use criterion::{criterion_group, criterion_main, Criterion};
use dagdiff::calib::{CameraExtrinsics, Extrinsics};
use dagdiff::cloud::fusion::{fuse, FusionSetup};
use dagdiff::config::Config;
use dagdiff::objects::parametric::box_object;
use dagdiff::scene::{
    extract_surface, Integrator, SceneBox, SceneSurface, SurfaceParams, TsdfParams, TsdfVolume,
};
use dagdiff::sim::capture::{capture, CaptureParams, CaptureScene};
use nalgebra::Point3;
use parry3d::math::Vector as GlamVector;
use parry3d::query::PointQuery;
use parry3d::shape::TriMesh;

type Captures<'a> = [(&'a [Point3<f64>], &'a CameraExtrinsics)];

fn integrate(captures: &Captures, params: &TsdfParams) -> TsdfVolume {
    let mut tsdf = TsdfVolume::new(*params).unwrap();
    for (points, camera) in captures {
        tsdf.integrate_capture(&camera.pose(), points);
    }
    tsdf
}

fn build_scene(captures: &Captures, params: &TsdfParams) -> SceneSurface {
    extract_surface(&integrate(captures, params), &SurfaceParams::default()).unwrap()
}

fn ms(d: Duration) -> f64 {
    d.as_secs_f64() * 1e3
}

/// Median times of one integrator's scene build and its stages.
struct Times {
    build: Duration,
    integration: Duration,
    extraction: Duration,
}

/// Prints one integrator's accuracy, volume and median times, and returns the times.
fn report(name: &str, captures: &Captures, params: &TsdfParams, truth: &TriMesh, runs: usize) -> Times {
    let tsdf = integrate(captures, params);
    let surface = extract_surface(&tsdf, &SurfaceParams::default()).unwrap();
    let (mean, p95) = accuracy(truth, &surface.mesh.vertices);
    let integration = median_of(runs, || {
        integrate(captures, params);
    });
    let extraction = median_of(runs, || {
        extract_surface(&tsdf, &SurfaceParams::default()).unwrap();
    });
    let build = median_of(runs, || {
        build_scene(captures, params);
    });
    println!(
        "{name}: {} blocks, {:.1} MB; surface {} vertices, mean {mean:.3} mm p95 {p95:.3} mm; \
         median over {runs}: build {:.1} ms = integration {:.1} ms + extraction {:.1} ms",
        tsdf.block_count(),
        tsdf.memory_bytes() as f64 / 1e6,
        surface.mesh.vertices.len(),
        ms(build),
        ms(integration),
        ms(extraction),
    );
    Times {
        build,
        integration,
        extraction,
    }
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
    let settings = FusionSetup::from_config(&cfg);
    let ext = Extrinsics::load(&root.join("config/extrinsics-opposite.yaml")).unwrap();
    let (cam1, cam2) = (&ext.cameras["camera1"], &ext.cameras["camera2"]);
    let mesh = box_object(0.40, 0.25, 0.20);
    let scene = CaptureScene::new(&mesh).unwrap();
    let shot1 = capture(&scene, &cam1.pose(), &CaptureParams::default(), 1).unwrap();
    let shot2 = capture(&scene, &cam2.pose(), &CaptureParams::default(), 2).unwrap();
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
    let fused = fuse(&captures, &settings).unwrap();
    let (fm, fp) = accuracy(&truth, &fused.cloud.points);
    println!(
        "fused cloud: {} points, mean {fm:.3} mm p95 {fp:.3} mm",
        fused.cloud.len()
    );
    let ray_cast = TsdfParams {
        integrator: Integrator::RayCast,
        ..params
    };
    // `cargo test --all-targets` runs this too: there, once each, to show it still runs.
    let measuring = std::env::args().any(|a| a == "--bench");
    let runs = |n: usize| if measuring { n } else { 1 };
    let projective = report("projective", &captures, &params, &truth, runs(20));
    let projective_time = projective.build;
    let one_thread = TsdfParams { threads: 1, ..params };
    report("projective, one thread", &captures, &one_thread, &truth, runs(10));
    let ray_cast_time = report("ray cast", &captures, &ray_cast, &truth, runs(5)).build;
    let fusion_time = median_of(runs(20), || {
        fuse(&captures, &settings).unwrap();
    });
    println!(
        "median scene build: projective {:.1} ms, ray cast {:.1} ms; fusion {:.1} ms. \
         projective / ray cast {:.3}, projective / fusion {:.2}, ray cast / fusion {:.2}",
        ms(projective_time),
        ms(ray_cast_time),
        ms(fusion_time),
        projective_time.as_secs_f64() / ray_cast_time.as_secs_f64(),
        projective_time.as_secs_f64() / fusion_time.as_secs_f64(),
        ray_cast_time.as_secs_f64() / fusion_time.as_secs_f64(),
    );
    // The load on the machine moves every time; against fusion, from the same run, less.
    println!(
        "projective stages / fusion: integration {:.2}, extraction {:.2}",
        projective.integration.as_secs_f64() / fusion_time.as_secs_f64(),
        projective.extraction.as_secs_f64() / fusion_time.as_secs_f64(),
    );
    c.bench_function("scene build (projective), two 848x480 captures", |b| {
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
