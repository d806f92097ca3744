//! The dual-arm object library (families, split, grasp features on the shipped grippers) and
//! external mesh loading, checked against files written by an independent library (trimesh, in
//! the project venv: create it with `make venv`).

use std::collections::{HashMap, HashSet};
use std::path::{Path, PathBuf};
use std::process::Command;

use dagdiff::geometry::{pose_from_xyz_rpy, Pose};
use dagdiff::gripper::close_on_mesh;
use dagdiff::objects::library::{
    build, families, objects_in, split_of, write_object, Split, HELD_OUT_FAMILIES,
};
use dagdiff::objects::{load_mesh, read_obj, write_obj, ExternalMeshError, Mesh};
use dagdiff::quality::collision::{gripper_hits_mesh, MeshShape};
use nalgebra::{Point3, Vector3};

/// Seeds every per-object check runs over.
const SEEDS: std::ops::Range<u64> = 0..6;

mod common;
use common::shipped_grippers as grippers;

/// Every directed edge is matched by its reverse as often as it occurs: the union of closed,
/// consistently oriented parts (parts may overlap, so an edge may occur more than once).
fn unmatched_edges(mesh: &Mesh) -> usize {
    let mut count: HashMap<(u32, u32), i64> = HashMap::new();
    for t in &mesh.triangles {
        for k in 0..3 {
            let (a, b) = (t[k], t[(k + 1) % 3]);
            *count.entry((a, b)).or_default() += 1;
            *count.entry((b, a)).or_default() -= 1;
        }
    }
    count.values().filter(|&&c| c != 0).count()
}

fn signed_volume(mesh: &Mesh) -> f64 {
    mesh.triangles
        .iter()
        .map(|t| {
            let [a, b, c] = t.map(|k| mesh.vertices[k as usize].coords);
            a.dot(&b.cross(&c)) / 6.0
        })
        .sum()
}

fn area(mesh: &Mesh) -> f64 {
    (0..mesh.triangles.len())
        .map(|i| mesh.triangle_normal_area(i).1)
        .sum()
}

fn bounds(mesh: &Mesh) -> (Point3<f64>, Point3<f64>) {
    let mut lo = Point3::from([f64::INFINITY; 3]);
    let mut hi = Point3::from([f64::NEG_INFINITY; 3]);
    for p in &mesh.vertices {
        lo = lo.inf(p);
        hi = hi.sup(p);
    }
    (lo, hi)
}

#[test]
fn at_least_twenty_four_families_of_which_four_are_held_out() {
    assert!(families().len() >= 24, "{} families", families().len());
    let names: HashSet<_> = families().iter().map(|f| f.name).collect();
    assert_eq!(names.len(), families().len(), "family names repeat");
    assert!(HELD_OUT_FAMILIES.len() >= 4, "{HELD_OUT_FAMILIES:?}");
    assert!(HELD_OUT_FAMILIES.iter().all(|h| names.contains(h)));
    // The two held out from the start stay held out: results on them stay comparable.
    assert!(HELD_OUT_FAMILIES.contains(&"frying_pan") && HELD_OUT_FAMILIES.contains(&"chair"));
    let e = build("teapot", 0).unwrap_err().to_string();
    assert!(e.contains("teapot") && e.contains("bucket"), "{e}");
}

/// Every kind of part people hold objects by is offered as a feature by some family, by some
/// training family, and the held-out families offer kinds the training families show.
#[test]
fn features_cover_the_parts_people_hold_objects_by() {
    let kinds = [
        "handle", "rim", "lip", "flange", "skirt", "knob", "rod", "rung", "end_wall", "rail", "leg", "edge",
        "bar", "panel",
    ];
    let mut trained: HashSet<&str> = HashSet::new();
    let mut held: HashSet<&str> = HashSet::new();
    for f in families() {
        let o = f.build(0);
        let set = if HELD_OUT_FAMILIES.contains(&f.name) {
            &mut held
        } else {
            &mut trained
        };
        for g in &o.features {
            for k in kinds.iter().filter(|k| g.name.contains(*k)) {
                set.insert(k);
            }
        }
    }
    for k in kinds {
        assert!(trained.contains(k) || held.contains(k), "no family offers a {k}");
    }
    for k in ["handle", "rim", "lip", "flange", "rod", "end_wall", "leg", "bar"] {
        assert!(trained.contains(k), "no training family offers a {k}");
    }
}

#[test]
fn every_object_is_closed_outward_standing_centred_and_dual_arm_sized() {
    for f in families() {
        for seed in SEEDS {
            let o = f.build(seed);
            let what = format!("{} seed {seed}", f.name);
            assert!(!o.mesh.triangles.is_empty(), "{what}: no triangles");
            assert_eq!(unmatched_edges(&o.mesh), 0, "{what}: not closed");
            // Every part closed and outward: the volume is positive (overlaps count twice).
            assert!(signed_volume(&o.mesh) > 0.0, "{what}: inward");
            let (lo, hi) = bounds(&o.mesh);
            assert!(lo.z.abs() < 1e-12, "{what}: bottom at z = {}", lo.z);
            assert!(
                (lo.x + hi.x).abs() < 1e-12 && (lo.y + hi.y).abs() < 1e-12,
                "{what}: off centre"
            );
            let extent = o.largest_extent();
            assert!((0.25..=1.0).contains(&extent), "{what}: largest extent {extent}");
            // Every feature's TCP lies in the material of the part it closes across, so the
            // inside test (winding number over the union of parts) must say so.
            let shape = MeshShape::new(&o.mesh).unwrap_or_else(|e| panic!("{what}: {e}"));
            assert!(!o.features.is_empty(), "{what}: no grasp feature");
            for g in &o.features {
                // Reachable from above the table: the approach (the TCP's z) never points up.
                let approach = g.tcp.rotation * Vector3::z();
                assert!(
                    approach.z < 1e-9,
                    "{what}: feature {} approaches from below ({approach:?})",
                    g.name
                );
                let c = Point3::from(g.tcp.translation.vector);
                assert!(
                    shape.contains(&c),
                    "{what}: feature {} is not in the material",
                    g.name
                );
                assert!(
                    !shape.contains(&(c + Vector3::new(0.0, 0.0, 2.0))),
                    "{what}: far point inside"
                );
            }
        }
    }
}

#[test]
fn seeds_draw_different_objects_and_repeat_exactly() {
    for f in families() {
        let a = f.build(0);
        let again = f.build(0);
        assert_eq!(a.mesh, again.mesh, "{}: seed 0 not repeatable", f.name);
        assert_eq!(a.parameters, again.parameters);
        for seed in 1..SEEDS.end {
            let b = f.build(seed);
            assert_ne!(a.parameters, b.parameters, "{} seeds 0 and {seed}", f.name);
            assert_ne!(a.mesh, b.mesh, "{} seeds 0 and {seed}", f.name);
        }
        assert!(a.parameters.iter().all(|(_, v)| v.is_finite()));
    }
}

#[test]
fn split_is_deterministic_balanced_and_holds_whole_families_out() {
    let mut counts: HashMap<Split, usize> = HashMap::new();
    for f in families() {
        for seed in 0..1000 {
            let s = split_of(f.name, seed);
            assert_eq!(s, split_of(f.name, seed));
            assert_eq!(s == Split::HeldOut, HELD_OUT_FAMILIES.contains(&f.name));
            assert_eq!(f.build(seed % 3).split(), split_of(f.name, seed % 3));
            *counts.entry(s).or_default() += 1;
        }
    }
    let trained = (families().len() - HELD_OUT_FAMILIES.len()) * 1000;
    let share = |s| counts.get(&s).copied().unwrap_or(0) as f64 / trained as f64;
    assert!((share(Split::Train) - 0.8).abs() < 0.02, "{counts:?}");
    assert!((share(Split::Val) - 0.1).abs() < 0.015, "{counts:?}");
    assert!((share(Split::Test) - 0.1).abs() < 0.015, "{counts:?}");
    assert_eq!(counts[&Split::HeldOut], HELD_OUT_FAMILIES.len() * 1000);

    for split in [Split::Train, Split::Val, Split::Test, Split::HeldOut] {
        let objects = objects_in(split, 3);
        assert!(!objects.is_empty(), "{split} is empty");
        assert_eq!(objects, objects_in(split, 3), "{split} not deterministic");
        let families_in = if split == Split::HeldOut {
            HELD_OUT_FAMILIES.len()
        } else {
            families().len() - HELD_OUT_FAMILIES.len()
        };
        assert_eq!(objects.len(), 3 * families_in, "{split}");
        for &(family, seed) in &objects {
            assert_eq!(split_of(family, seed), split);
        }
    }
    // No object is in two splits.
    let train: HashSet<_> = objects_in(Split::Train, 50).into_iter().collect();
    assert!(objects_in(Split::Test, 50).iter().all(|o| !train.contains(o)));
}

#[test]
fn every_family_has_features_each_gripper_closes_on() {
    let (xarm, lite) = grippers();
    for f in families() {
        for seed in SEEDS {
            let o = f.build(seed);
            let shape = MeshShape::new(&o.mesh).unwrap();
            let (mut lite_ok, mut xarm_ok) = (0, 0);
            for feature in &o.features {
                let what = format!("{} seed {seed} feature {}", f.name, feature.name);
                for g in [&xarm, &lite] {
                    let widest = feature.width + feature.spread;
                    if widest > g.max_opening() - 0.001 {
                        continue;
                    }
                    let jaw = close_on_mesh(g, &feature.tcp, &shape)
                        .unwrap_or_else(|e| panic!("{what}, {}: {e}", g.model()));
                    assert!(
                        jaw.width > feature.width - 0.0015 && jaw.width < widest + 0.001,
                        "{what}, {}: jaws at {:.4} m, expected {:.4} (+{:.4})",
                        g.model(),
                        jaw.width,
                        feature.width,
                        feature.spread
                    );
                    // Open, the gripper fits round the part without touching the object.
                    assert!(
                        !gripper_hits_mesh(g, &feature.tcp, g.max_opening(), &shape, 0.0),
                        "{what}, {}: the open gripper collides",
                        g.model()
                    );
                    if std::ptr::eq(g, &lite) {
                        lite_ok += 1;
                    } else {
                        xarm_ok += 1;
                    }
                }
            }
            assert!(
                lite_ok > 0,
                "{} seed {seed}: nothing for the Lite 6 gripper",
                f.name
            );
            assert!(
                xarm_ok > 0,
                "{} seed {seed}: nothing for the xArm Gripper",
                f.name
            );
        }
    }
}

#[test]
fn write_object_writes_mesh_cloud_and_parameters() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("objects");
    let written = write_object("bucket", 7, 500, &out).unwrap();
    assert_eq!(written.mesh, out.join("bucket_7.obj"));
    assert_eq!(read_obj(&written.mesh).unwrap(), build("bucket", 7).unwrap().mesh);
    let cloud = dagdiff::cloud::io::read_cloud(&written.cloud).unwrap();
    assert_eq!(cloud.points.len(), 500);
    assert_eq!(cloud.normals.as_ref().map(Vec::len), Some(500));
    let yaml: serde_yaml::Value =
        serde_yaml::from_str(&std::fs::read_to_string(&written.parameters).unwrap()).unwrap();
    assert_eq!(yaml["family"].as_str(), Some("bucket"));
    assert_eq!(yaml["seed"].as_u64(), Some(7));
    assert_eq!(yaml["split"].as_str(), Some(written.split.name()));
    let radius = yaml["parameters"]["radius"].as_f64().unwrap();
    assert_eq!(Some(radius), build("bucket", 7).unwrap().parameter("radius"));
    assert!(yaml["features"].as_sequence().is_some_and(|f| !f.is_empty()));
    assert!(matches!(
        write_object("teapot", 0, 10, &out),
        Err(dagdiff::objects::library::LibraryError::UnknownFamily { .. })
    ));
}

// ---------------------------------------------------------------------------------------------
// External meshes

fn venv_python() -> PathBuf {
    let python = Path::new(env!("CARGO_MANIFEST_DIR")).join(".venv/bin/python");
    assert!(
        python.exists(),
        "{} is missing: run `make venv` to create the Python environment that writes the mesh fixtures",
        python.display()
    );
    python
}

fn run_fixtures(args: &[&std::ffi::OsStr]) -> String {
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/mesh_fixtures.py");
    let output = Command::new(venv_python())
        .arg(script)
        .args(args)
        .output()
        .expect("the venv's python runs");
    assert!(
        output.status.success(),
        "mesh_fixtures.py failed: {}",
        String::from_utf8_lossy(&output.stderr)
    );
    String::from_utf8(output.stdout).unwrap()
}

#[derive(serde::Deserialize)]
struct Expected {
    file: String,
    vertices: usize,
    triangles: usize,
    area: f64,
    volume: f64,
    bounds_min: [f64; 3],
    bounds_max: [f64; 3],
}

#[test]
fn trimesh_files_load_in_every_format_with_scale_and_pose() {
    let dir = tempfile::tempdir().unwrap();
    run_fixtures(&["write".as_ref(), dir.path().as_os_str()]);
    let expected: Vec<Expected> =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("expected.json")).unwrap()).unwrap();
    assert_eq!(expected.len(), 10);
    let pose = pose_from_xyz_rpy([0.3, -0.2, 0.1], [0.4, -0.3, 1.2]);
    for e in &expected {
        let path = dir.path().join(&e.file);
        let scale = if e.file.starts_with("box_mm") { 0.001 } else { 0.25 };
        let plain = load_mesh(&path, 1.0, &Pose::identity()).unwrap_or_else(|err| panic!("{err}"));
        // STL stores corners per triangle: merging must give back trimesh's shared vertices.
        assert_eq!(plain.vertices.len(), e.vertices, "{}", e.file);
        assert_eq!(plain.triangles.len(), e.triangles, "{}", e.file);
        assert_eq!(unmatched_edges(&plain), 0, "{}: not closed", e.file);
        let rel = |a: f64, b: f64| (a - b).abs() / b.abs().max(1e-12);
        assert!(rel(area(&plain), e.area) < 1e-6, "{}", e.file);
        assert!(rel(signed_volume(&plain), e.volume) < 1e-6, "{}", e.file);
        let (lo, hi) = bounds(&plain);
        for k in 0..3 {
            assert!((lo[k] - e.bounds_min[k]).abs() < 1e-5 * (1.0 + e.bounds_min[k].abs()));
            assert!((hi[k] - e.bounds_max[k]).abs() < 1e-5 * (1.0 + e.bounds_max[k].abs()));
        }
        let placed = load_mesh(&path, scale, &pose).unwrap();
        assert!(
            rel(signed_volume(&placed), e.volume * scale.powi(3)) < 1e-6,
            "{}",
            e.file
        );
        for (a, b) in plain.vertices.iter().zip(&placed.vertices) {
            let want = pose * Point3::from(a.coords * scale);
            assert!((want - b).norm() < 1e-12, "{}", e.file);
        }
    }
}

#[test]
fn library_objects_round_trip_through_trimesh_stl_and_ply() {
    let dir = tempfile::tempdir().unwrap();
    for (family, seed) in [("bucket", 3), ("stool", 1), ("tote_box", 2)] {
        let mesh = build(family, seed).unwrap().mesh;
        let obj = dir.path().join(format!("{family}.obj"));
        write_obj(&mesh, &obj).unwrap();
        let out = dir.path().join(family);
        let info: serde_json::Value = serde_json::from_str(&run_fixtures(&[
            "convert".as_ref(),
            obj.as_os_str(),
            out.as_os_str(),
        ]))
        .unwrap();
        assert_eq!(info["triangles"].as_u64(), Some(mesh.triangles.len() as u64));
        for file in ["mesh.stl", "mesh_ascii.stl", "mesh.ply", "mesh_ascii.ply"] {
            let back = load_mesh(&out.join(file), 1.0, &Pose::identity()).unwrap();
            let what = format!("{family} {file}");
            assert_eq!(back.triangles.len(), mesh.triangles.len(), "{what}");
            // Both libraries keep the triangle order; the files hold f32 coordinates.
            for (t, u) in mesh.triangles.iter().zip(&back.triangles) {
                for k in 0..3 {
                    let a = mesh.vertices[t[k] as usize];
                    let b = back.vertices[u[k] as usize];
                    assert!((a - b).norm() < 1e-6, "{what}: {a} vs {b}");
                }
            }
            assert_eq!(unmatched_edges(&back), 0, "{what}: not closed");
            assert!(
                (signed_volume(&back) / signed_volume(&mesh) - 1.0).abs() < 1e-4,
                "{what}"
            );
        }
    }
}

#[test]
fn external_mesh_errors_name_the_file_and_what_was_expected() {
    let dir = tempfile::tempdir().unwrap();
    let write = |name: &str, data: &[u8]| {
        let p = dir.path().join(name);
        std::fs::write(&p, data).unwrap();
        p
    };
    let id = Pose::identity();
    let e = load_mesh(&write("m.off", b"OFF\n"), 1.0, &id).unwrap_err();
    assert!(matches!(e, ExternalMeshError::UnknownExtension { .. }), "{e}");
    assert!(e.to_string().contains("m.off") && e.to_string().contains(".stl"));
    let cloud = write(
        "cloud.ply",
        b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nproperty float z\nend_header\n0 0 0\n",
    );
    let e = load_mesh(&cloud, 1.0, &id).unwrap_err().to_string();
    assert!(e.contains("cloud.ply") && e.contains("no face element"), "{e}");
    let bad_index = write(
        "bad.ply",
        b"ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\n\
          element face 1\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n1 0 0\n0 1 0\n3 0 1 7\n",
    );
    let e = load_mesh(&bad_index, 1.0, &id).unwrap_err().to_string();
    assert!(
        e.contains("bad.ply") && e.contains("vertex 7") && e.contains("3 vertices"),
        "{e}"
    );
    let truncated = write(
        "short.ply",
        b"ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty float x\nproperty float y\n\
          property float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n\0\0\0\0",
    );
    let e = load_mesh(&truncated, 1.0, &id).unwrap_err().to_string();
    assert!(e.contains("short.ply") && e.contains("ends"), "{e}");
    let nan = write(
        "nan.ply",
        b"ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\n\
          element face 1\nproperty list uchar int vertex_indices\nend_header\nnan 0 0\n1 0 0\n0 1 0\n3 0 1 2\n",
    );
    let e = load_mesh(&nan, 1.0, &id).unwrap_err().to_string();
    assert!(
        e.contains("nan.ply") && e.contains("vertex 0") && e.contains("not finite"),
        "{e}"
    );
    let tri = write("t.obj", b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n");
    for scale in [0.0, -1.0, f64::NAN] {
        let e = load_mesh(&tri, scale, &id).unwrap_err().to_string();
        assert!(e.contains("t.obj") && e.contains("> 0"), "{e}");
    }
    let e = load_mesh(&dir.path().join("missing.stl"), 1.0, &id)
        .unwrap_err()
        .to_string();
    assert!(e.contains("missing.stl") && e.contains("cannot read"), "{e}");
    // A binary STL whose 80-byte header starts with "solid" is still read as binary.
    let mut stl = b"solid but binary".to_vec();
    stl.resize(80, b' ');
    stl.extend_from_slice(&1u32.to_le_bytes());
    for v in [
        [0f32, 0.0, 1.0],
        [0.0, 0.0, 0.0],
        [1.0, 0.0, 0.0],
        [0.0, 1.0, 0.0],
    ] {
        for c in v {
            stl.extend_from_slice(&c.to_le_bytes());
        }
    }
    stl.extend_from_slice(&[0, 0]);
    let m = load_mesh(&write("solid.stl", &stl), 2.0, &id).unwrap();
    assert_eq!(m.triangles, vec![[0, 1, 2]]);
    assert_eq!(m.vertices[2], Point3::new(0.0, 2.0, 0.0));
}
