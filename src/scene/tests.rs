//! The scene on real geometry: simulated D455 captures of known objects from two opposite
//! cameras, integrated and meshed, checked against the true mesh; and exact clouds of spheres,
//! whose surface, orientation and components are known in closed form.

use nalgebra::{Point3, Vector3};
use parry3d::math::Vector as GlamVector;
use parry3d::query::{PointQuery, PointQueryWithLocation};
use parry3d::shape::{TriMesh, TrianglePointLocation};

use super::*;
use crate::mesh::Mesh;
use crate::objects::parametric::{box_object, lying_cylinder};
use crate::quality::collision::MeshShape;
use crate::sim::capture::{capture, look_at_optical_pose, CaptureParams, CaptureScene, DepthCapture};

/// Points where rays from `camera` through a 0.6 x 0.6 grid of directions about its view of
/// `centre` meet the sphere of `radius` there: an exact, noise-free capture.
fn sphere_view(camera: Point3<f64>, centre: Point3<f64>, radius: f64) -> Vec<Point3<f64>> {
    let forward = (centre - camera).normalize();
    let side = forward.cross(&Vector3::new(0.3, 0.5, 0.8)).normalize();
    let up = forward.cross(&side);
    let mut points = Vec::new();
    for i in -150..=150 {
        for j in -150..=150 {
            let d = (forward + side * (i as f64 * 0.002) + up * (j as f64 * 0.002)).normalize();
            // |camera + s d - centre| = radius, nearest root.
            let oc = camera - centre;
            let b = oc.dot(&d);
            let disc = b * b - (oc.norm_squared() - radius * radius);
            if disc > 0.0 {
                points.push(camera + d * (-b - disc.sqrt()));
            }
        }
    }
    points
}

const BOTH: [Integrator; 2] = [Integrator::Projective, Integrator::RayCast];

fn params_for(integrator: Integrator) -> TsdfParams {
    TsdfParams {
        integrator,
        ..TsdfParams::default()
    }
}

/// A volume of the sphere seen from the six axis directions, 0.5 m away.
fn sphere_volume(centre: Point3<f64>, radius: f64, tsdf: &mut TsdfVolume) {
    for axis in 0..3 {
        for sign in [-1.0, 1.0] {
            let mut camera = centre;
            camera[axis] += sign * 0.5;
            tsdf.integrate(&camera, &sphere_view(camera, centre, radius));
        }
    }
}

#[test]
fn a_sphere_seen_all_round_gives_a_closed_outward_surface_on_it() {
    for integrator in BOTH {
        sphere_surface(integrator);
    }
}

fn sphere_surface(integrator: Integrator) {
    let centre = Point3::new(0.01, -0.02, 0.2);
    let mut tsdf = TsdfVolume::new(params_for(integrator)).unwrap();
    sphere_volume(centre, 0.05, &mut tsdf);
    let surface = extract_surface(&tsdf, &SurfaceParams::default()).unwrap();
    let mesh = &surface.mesh;
    assert!(mesh.triangles.len() > 2000, "{} triangles", mesh.triangles.len());
    let worst = mesh
        .vertices
        .iter()
        .map(|p| ((p - centre).norm() - 0.05).abs())
        .fold(0.0, f64::max);
    // Ray casting measured 0.28 mm: the plane through the neighbourhood's mean sits a little
    // inside a 5 cm sphere. Projective integration measured 0.67 mm (mean 0.22 mm): each
    // pixel's point is the mean over 3 x 3 pixels, which at grazing incidence spans 30 mm of
    // the sphere and sits up to that much inside it (without the smoothing: 0.60 / 0.09 mm).
    let bound = match integrator {
        Integrator::Projective => 8e-4,
        Integrator::RayCast => 4e-4,
    };
    println!("sphere, {integrator:?}: worst vertex {:.3} mm off", worst * 1e3);
    assert!(worst < bound, "{integrator:?}: a vertex {worst} m off the sphere");
    let mut angles: Vec<f64> = mesh
        .vertices
        .iter()
        .zip(&surface.normals)
        .map(|(p, n)| {
            n.dot(&(p - centre).normalize())
                .clamp(-1.0, 1.0)
                .acos()
                .to_degrees()
        })
        .collect();
    angles.sort_by(f64::total_cmp);
    // Ray casting measured: median 0.52 deg, p95 1.36 deg.
    let p95 = angles[angles.len() * 95 / 100];
    println!(
        "sphere, {integrator:?}: normals median {:.2} deg p95 {p95:.2} deg",
        angles[angles.len() / 2]
    );
    // Projective integration measured 1.12 / 2.29 deg: the smoothed points' curvature bias
    // above tilts the normals where the views meet.
    let (median_bound, p95_bound) = match integrator {
        Integrator::Projective => (1.5, 3.0),
        Integrator::RayCast => (1.0, 2.0),
    };
    assert!(
        angles[angles.len() / 2] < median_bound && p95 < p95_bound,
        "{integrator:?}: normals off by {p95} deg (p95)"
    );
    for i in 0..mesh.triangles.len() {
        let (n, _) = mesh.triangle_normal_area(i);
        let p = mesh.vertices[mesh.triangles[i][0] as usize];
        assert!(n.dot(&(p - centre)) > 0.0, "triangle {i} faces inward");
    }
    // Closed: every directed edge once, and its reverse once.
    let mut edges = std::collections::HashMap::new();
    for t in &mesh.triangles {
        for k in 0..3 {
            *edges.entry((t[k], t[(k + 1) % 3])).or_insert(0) += 1;
        }
    }
    assert!(edges
        .iter()
        .all(|(&(a, b), &n)| n == 1 && edges.get(&(b, a)) == Some(&1)));
    assert_eq!(surface.components, 1);
}

#[test]
fn the_table_cut_and_the_largest_component_keep_the_object() {
    for integrator in BOTH {
        table_cut_and_components(integrator);
    }
}

fn table_cut_and_components(integrator: Integrator) {
    let mut tsdf = TsdfVolume::new(params_for(integrator)).unwrap();
    let big = Point3::new(0.0, 0.0, 0.2);
    let small = Point3::new(0.3, 0.0, 0.2);
    // A sphere sunk into the table: its cap below z = 0.006 is cut, the rest kept.
    let sunk = Point3::new(-0.3, 0.0, 0.0);
    sphere_volume(big, 0.06, &mut tsdf);
    sphere_volume(small, 0.03, &mut tsdf);
    sphere_volume(sunk, 0.04, &mut tsdf);
    let all = extract_surface(
        &tsdf,
        &SurfaceParams {
            largest_component: false,
            ..SurfaceParams::default()
        },
    )
    .unwrap();
    assert_eq!(all.components, 3);
    assert!(all.mesh.vertices.iter().all(|p| p.z > 0.006));
    assert!(all.mesh.vertices.iter().any(|p| (p - sunk).norm() < 0.05));
    let kept = extract_surface(&tsdf, &SurfaceParams::default()).unwrap();
    assert_eq!(kept.components, 3);
    assert!(kept.mesh.vertices.iter().all(|p| (p - big).norm() < 0.062));
    // The sunk sphere's cells below the cut are never meshed; what the cut keeps is the same.
    for params in [
        SurfaceParams::default(),
        SurfaceParams {
            largest_component: false,
            ..SurfaceParams::default()
        },
    ] {
        let full = surface::extract(&tsdf, &params, false).unwrap();
        let early = extract_surface(&tsdf, &params).unwrap();
        assert_same_surface(&early, &full, &format!("spheres, {integrator:?}"));
        assert!(early.extracted_triangles < full.extracted_triangles);
    }
    let everything_cut = SurfaceParams {
        table_height: 0.5,
        ..SurfaceParams::default()
    };
    assert!(matches!(
        extract_surface(&tsdf, &everything_cut),
        Err(SceneError::NoSurface { .. })
    ));
}

/// Asserts `a` and `b` are the same surface: vertices and normals within 1e-9, the same
/// triangles and components.
fn assert_same_surface(a: &SceneSurface, b: &SceneSurface, what: &str) {
    assert_eq!(a.mesh.vertices.len(), b.mesh.vertices.len(), "{what}: vertices");
    assert_eq!(a.mesh.triangles, b.mesh.triangles, "{what}: triangles");
    assert_eq!(a.components, b.components, "{what}: components");
    for (i, (p, q)) in a.mesh.vertices.iter().zip(&b.mesh.vertices).enumerate() {
        assert!((p - q).norm() < 1e-9, "{what}: vertex {i} at {p} and {q}");
    }
    for (i, (n, m)) in a.normals.iter().zip(&b.normals).enumerate() {
        assert!((n - m).norm() < 1e-9, "{what}: normal {i}: {n} and {m}");
    }
}

#[test]
fn the_early_table_cut_keeps_everything_above_the_cut() {
    // One capture of the box, cut at the default height, at none, at heights off the voxel
    // grid and through the box's sides: meshing only the layers that can reach above the cut
    // must give the mesh that meshing everything and cutting gives.
    let mesh = box_object(0.40, 0.25, 0.20);
    let [cam1, _] = opposite_cameras();
    let scene = CaptureScene::new(&mesh).unwrap();
    let shot = capture(&scene, &cam1, &CaptureParams::default(), 3).unwrap();
    let mut tsdf = TsdfVolume::new(workspace(Integrator::Projective)).unwrap();
    tsdf.integrate_capture(&cam1, &shot.points);
    let cuts = [
        (0.0, 0.006),
        (0.0, 0.0),
        (0.0013, 0.0041),
        (-0.004, 0.002),
        (0.05, 0.0),
        (0.1031, 0.0),
    ];
    for (table_height, table_margin) in cuts {
        for (largest_component, project_vertices) in [(true, true), (false, true), (true, false)] {
            let params = SurfaceParams {
                table_height,
                table_margin,
                largest_component,
                project_vertices,
            };
            let what = format!("{params:?}");
            let early = extract_surface(&tsdf, &params).unwrap();
            let full = surface::extract(&tsdf, &params, false).unwrap();
            assert_same_surface(&early, &full, &what);
            // `extracted_triangles` counts what was meshed: never the layers wholly below the
            // cut (the table's solid side, at the default cut), so fewer than meshing
            // everything once the cut is some voxels above the table and crosses the box.
            assert!(early.extracted_triangles <= full.extracted_triangles, "{what}");
            assert!(early.extracted_triangles >= early.mesh.triangles.len(), "{what}");
            if table_height + table_margin >= 0.05 {
                assert!(early.extracted_triangles < full.extracted_triangles, "{what}");
            }
        }
    }
}

/// The two cameras of config/extrinsics-opposite.yaml (opposite corners of the table, about
/// 1.43 m from the object), aimed at (0, 0, 0.1) as there.
fn opposite_cameras() -> [crate::geometry::Pose; 2] {
    let target = Point3::new(0.0, 0.0, 0.1);
    [
        look_at_optical_pose(Point3::new(0.9775, 0.6325, 0.8475), target).unwrap(),
        look_at_optical_pose(Point3::new(-0.95, -0.8, 0.8), target).unwrap(),
    ]
}

fn shoot(mesh: &Mesh, seed: u64) -> Vec<(crate::geometry::Pose, DepthCapture)> {
    let scene = CaptureScene::new(mesh).unwrap();
    opposite_cameras()
        .into_iter()
        .enumerate()
        .map(|(i, pose)| {
            (
                pose,
                capture(&scene, &pose, &CaptureParams::default(), seed + i as u64).unwrap(),
            )
        })
        .collect()
}

/// The shipped configuration's workspace (config/dagdiff.yaml, `workspace`).
fn workspace(integrator: Integrator) -> TsdfParams {
    TsdfParams {
        bounds: Some(SceneBox {
            min: Point3::new(-0.6, -0.6, -0.05),
            max: Point3::new(0.6, 0.6, 1.0),
        }),
        ..params_for(integrator)
    }
}

fn volume_of(shots: &[(crate::geometry::Pose, DepthCapture)], integrator: Integrator) -> TsdfVolume {
    let mut tsdf = TsdfVolume::new(workspace(integrator)).unwrap();
    for (pose, shot) in shots {
        tsdf.integrate_capture(pose, &shot.points);
    }
    tsdf
}

fn trimesh(mesh: &Mesh) -> TriMesh {
    let vertices = mesh.vertices.iter().map(glam).collect();
    TriMesh::new(vertices, mesh.triangles.clone()).unwrap()
}

fn glam(p: &Point3<f64>) -> GlamVector {
    GlamVector::new(p.x as f32, p.y as f32, p.z as f32)
}

/// Mean and 95th percentile of the points' distances to the mesh surface, m.
fn mean_p95(truth: &TriMesh, points: &[Point3<f64>]) -> (f64, f64) {
    let mut d: Vec<f64> = points
        .iter()
        .map(|p| truth.distance_to_local_point(glam(p), false) as f64)
        .collect();
    d.sort_by(f64::total_cmp);
    let mean = d.iter().sum::<f64>() / d.len() as f64;
    (mean, d[((d.len() - 1) as f64 * 0.95).round() as usize])
}

/// The captures' points on the object (world frame): within 1 cm of its bounding box and above
/// the table cut, where the raw noise is what the surface is compared against.
fn raw_object_points(mesh: &Mesh, shots: &[(crate::geometry::Pose, DepthCapture)]) -> Vec<Point3<f64>> {
    let shape = MeshShape::new(mesh).unwrap();
    let (lo, hi) = shape.bounds();
    shots
        .iter()
        .flat_map(|(pose, shot)| shot.points.iter().map(move |p| pose * p))
        .filter(|p| p.z > 0.006 && (0..3).all(|k| p[k] > lo[k] - 0.01 && p[k] < hi[k] + 0.01))
        .collect()
}

/// Median angle (deg) between the surface's normals and the true mesh's face normals, over
/// the vertices whose nearest true point is inside a face (edges have no one normal).
fn median_normal_error(truth: &Mesh, surface: &SceneSurface) -> (f64, usize) {
    let tm = trimesh(truth);
    let mut angles: Vec<f64> = surface
        .mesh
        .vertices
        .iter()
        .zip(&surface.normals)
        .filter_map(|(p, n)| {
            let (_, (triangle, location)) = tm.project_local_point_and_get_location(glam(p), false);
            matches!(location, TrianglePointLocation::OnFace(..)).then(|| {
                let true_normal = truth.triangle_normal_area(triangle as usize).0;
                n.dot(&true_normal).clamp(-1.0, 1.0).acos().to_degrees()
            })
        })
        .collect();
    angles.sort_by(f64::total_cmp);
    (angles[angles.len() / 2], angles.len())
}

/// What a surface must reach: mean and p95 distance to the true mesh (m), median normal error
/// (deg).
struct Bounds {
    mean: f64,
    p95: f64,
    normal_deg: f64,
}

/// Asserts the extracted surface of `mesh`'s two captures lies on the true mesh well within
/// the raw points' noise, and its normals agree with the mesh's. Returns the volume.
fn surface_beats_raw_points(
    name: &str,
    mesh: &Mesh,
    shots: &[(crate::geometry::Pose, DepthCapture)],
    integrator: Integrator,
    bounds: &Bounds,
) -> TsdfVolume {
    let tsdf = volume_of(shots, integrator);
    let surface = extract_surface(&tsdf, &SurfaceParams::default()).unwrap();
    let truth = trimesh(mesh);
    let (mean, p95) = mean_p95(&truth, &surface.mesh.vertices);
    let raw = raw_object_points(mesh, shots);
    let (raw_mean, raw_p95) = mean_p95(&truth, &raw);
    let (normal_error, normals) = median_normal_error(mesh, &surface);
    println!(
        "{name}, {integrator:?}: surface {} vertices {} triangles ({} components, {} blocks, {:.1} MB): mean {:.3} mm p95 {:.3} mm, \
         normals median {normal_error:.2} deg over {normals}; raw points {}: mean {:.3} mm p95 {:.3} mm",
        surface.mesh.vertices.len(),
        surface.mesh.triangles.len(),
        surface.components,
        tsdf.block_count(),
        tsdf.memory_bytes() as f64 / 1e6,
        mean * 1e3,
        p95 * 1e3,
        raw.len(),
        raw_mean * 1e3,
        raw_p95 * 1e3,
    );
    assert!(
        mean < bounds.mean && p95 < bounds.p95,
        "{name}, {integrator:?}: mean {mean} p95 {p95}"
    );
    assert!(
        mean < 0.5 * raw_mean && p95 < 0.5 * raw_p95,
        "{name}, {integrator:?}: raw mean {raw_mean} p95 {raw_p95}"
    );
    assert!(
        normal_error < bounds.normal_deg,
        "{name}, {integrator:?}: median normal error {normal_error} deg"
    );
    tsdf
}

/// At most `max_free` of the points well inside the solid (more than two voxels deep) are in
/// voxels observed free; at least one is occupied.
fn inside_is_not_free(name: &str, mesh: &Mesh, tsdf: &TsdfVolume, max_free: usize) {
    let shape = MeshShape::new(mesh).unwrap();
    let (lo, hi) = shape.bounds();
    let (mut inside, mut occupied, mut free) = (0, 0, 0);
    let step = 0.003;
    let n = [0, 1, 2].map(|k| ((hi[k] - lo[k]) / step) as usize);
    for i in 0..=n[0] {
        for j in 0..=n[1] {
            for k in 0..=n[2] {
                let p = lo + Vector3::new(i as f64, j as f64, k as f64) * step;
                if shape.signed_distance(&p) > -2.0 * tsdf.voxel_size() {
                    continue;
                }
                inside += 1;
                let state = tsdf.state(&p);
                free += (state == VoxelState::Free) as usize;
                occupied += (state == VoxelState::Occupied) as usize;
            }
        }
    }
    // Voxels, not sample points: those whose centre is more than a voxel inside and read Free.
    let free_voxels = tsdf
        .voxels()
        .filter(|(g, v)| {
            v.weight >= tsdf.params().min_weight
                && v.distance > 0.0
                && shape.signed_distance(&tsdf.voxel_centre(*g)) < -tsdf.voxel_size()
        })
        .count();
    println!(
        "{name}: {inside} points inside, {occupied} occupied, {free} free, the rest unknown; \
         {free_voxels} voxels more than a voxel inside read free"
    );
    assert!(
        inside > 100 && occupied > 0,
        "{name}: {inside} inside, {occupied} occupied"
    );
    assert!(
        free <= max_free,
        "{name}: {free} points inside the object are free"
    );
}

#[test]
fn a_box_from_two_opposite_captures() {
    let mesh = box_object(0.40, 0.25, 0.20);
    let shots = shoot(&mesh, 0);
    // Ray casting measured (seed 0): mean 0.44 mm, p95 1.18 mm, normals 4.1 deg; raw points
    // 1.29 / 3.19 mm.
    let bounds = Bounds {
        mean: 0.0007,
        p95: 0.0018,
        normal_deg: 6.0,
    };
    let [cam1, _] = opposite_cameras();
    let scene = CaptureScene::new(&mesh).unwrap();
    let single = capture(&scene, &cam1, &CaptureParams::default(), 7).unwrap();
    for integrator in BOTH {
        let tsdf = surface_beats_raw_points("box", &mesh, &shots, integrator, &bounds);
        inside_is_not_free("box", &mesh, &tsdf, 0);
        // 3 cm in front of the +x face, towards camera1, which sees it.
        let face = Point3::new(0.2, 0.0, 0.1);
        let towards = (Point3::from(cam1.translation.vector) - face).normalize();
        assert_eq!(tsdf.state(&(face + towards * 0.03)), VoxelState::Free);
        // 3 cm beyond the -x face: hidden from camera1 by the box, in camera2's view.
        let behind = Point3::new(-0.23, 0.0, 0.1);
        assert_eq!(tsdf.state(&behind), VoxelState::Free);
        let mut one = TsdfVolume::new(workspace(integrator)).unwrap();
        one.integrate_capture(&cam1, &single.points);
        assert_eq!(one.state(&behind), VoxelState::Unknown);
        assert_eq!(one.state(&(face + towards * 0.03)), VoxelState::Free);
    }
}

#[test]
fn a_lying_cylinder_from_two_opposite_captures() {
    let mesh = lying_cylinder(0.02, 0.50);
    let shots = shoot(&mesh, 10);
    // Ray casting measured (seed 10): mean 0.71 mm, p95 1.83 mm, normals 9.1 deg against the
    // 32 facets' (themselves up to 5.6 deg off the round rod's); raw points 1.89 / 4.85 mm.
    let bounds = Bounds {
        mean: 0.001,
        p95: 0.0026,
        normal_deg: 12.0,
    };
    for integrator in BOTH {
        let tsdf = surface_beats_raw_points("cylinder", &mesh, &shots, integrator, &bounds);
        // Ray casting: one voxel 11 mm inside the rod (4 of the 8,100 points) is free, seen by
        // one grazing ray (weight 0.5) and nothing else. Verification must not read a lone
        // light voxel as free. Projective integration measured none.
        let max_free = match integrator {
            Integrator::Projective => 0,
            Integrator::RayCast => 4,
        };
        inside_is_not_free("cylinder", &mesh, &tsdf, max_free);
        // 3 cm from the rod's top towards each camera, which both see it.
        let top = Point3::new(0.0, 0.0, 0.04);
        for camera in opposite_cameras() {
            let towards = (Point3::from(camera.translation.vector) - top).normalize();
            assert_eq!(tsdf.state(&(top + towards * 0.03)), VoxelState::Free);
        }
        // Straight above it no ray passes within the 10 cm carve of a surface: unknown.
        assert_eq!(tsdf.state(&Point3::new(0.0, 0.0, 0.09)), VoxelState::Unknown);
    }
}
