//! Collision between the grippers, the object mesh and the observed cloud.
//!
//! parry3d (0.31, the f32 build: the `parry3d` crate has no f64 switch, that is the separate
//! `parry3d-f64` crate) does the box-versus-triangle-mesh and box-versus-box queries. Our maths
//! is f64 nalgebra; the helpers below convert at this boundary. At cell scale (about a metre
//! from the origin) f32 rounds positions to well under a micrometre, far below any margin used.
//!
//! "Inflated by a margin" means the Minkowski sum with a ball: a part collides when something is
//! within `margin` of it. A triangle mesh is hollow to parry's queries, so [`MeshShape`] adds a
//! solid-inside test (winding number) and a gripper part lying entirely inside a closed mesh, or
//! a mesh lying entirely inside a part, still counts as collision.

use nalgebra::{Point3, Vector3};
use parry3d::shape::Cuboid;

use crate::geometry::Pose;
use crate::gripper::{Gripper, GripperPart};
pub use crate::mesh::shape::{
    box_within_margin, from_parry_vector, to_parry_point, to_parry_pose, to_parry_vector, MeshShape,
    MeshShapeError,
};

/// Whether any part of the gripper at `tcp` with the jaws at `opening` comes within `margin`
/// of the mesh's solid.
pub fn gripper_hits_mesh(gripper: &Gripper, tcp: &Pose, opening: f64, mesh: &MeshShape, margin: f64) -> bool {
    gripper
        .parts(tcp, opening)
        .iter()
        .any(|part| mesh.box_hits(&part.pose, &part.half_extents, margin))
}

/// Whether any point lies within `margin` of a part of the gripper at `tcp` with the jaws at
/// `opening`. A cloud samples the surface only: a gripper wholly inside an object hits none of
/// its points, so use [`gripper_hits_mesh`] where the solid matters.
pub fn gripper_hits_cloud(
    gripper: &Gripper,
    tcp: &Pose,
    opening: f64,
    points: &[Point3<f64>],
    margin: f64,
) -> bool {
    swept_gripper_hits_cloud(gripper, tcp, opening, 0.0, points, margin)
}

/// Whether any point lies within `margin` of the gripper anywhere on its straight approach:
/// from `backoff` back along the approach (-z of `tcp`) to `tcp`. The parts are boxes moving
/// along their own z, so the space they sweep is each box grown by `backoff` towards -z: one
/// exact test instead of a pose every few millimetres.
pub fn swept_gripper_hits_cloud(
    gripper: &Gripper,
    tcp: &Pose,
    opening: f64,
    backoff: f64,
    points: &[Point3<f64>],
    margin: f64,
) -> bool {
    // The parts are axis-aligned boxes in the TCP frame: move each point into it once, then the
    // test is a clamp per part.
    let mut parts = gripper.parts(&Pose::identity(), opening);
    let backoff = backoff.max(0.0);
    for part in &mut parts {
        part.half_extents.z += 0.5 * backoff;
        part.pose.translation.vector.z -= 0.5 * backoff;
    }
    let margin = margin.max(0.0);
    let (lo, hi) = local_bounds(&parts, margin);
    let inv = tcp.inverse();
    points.iter().any(|p| {
        let q = inv * p;
        if (0..3).any(|k| q[k] < lo[k] || q[k] > hi[k]) {
            return false;
        }
        parts.iter().any(|part| {
            let d = (q - Point3::from(part.pose.translation.vector)).abs() - part.half_extents;
            d.sup(&Vector3::zeros()).norm_squared() <= margin * margin
        })
    })
}

/// Whether two grippers come within `margin` of each other (any part of one against any part of
/// the other).
pub fn grippers_collide(
    g1: &Gripper,
    tcp1: &Pose,
    opening1: f64,
    g2: &Gripper,
    tcp2: &Pose,
    opening2: f64,
    margin: f64,
) -> bool {
    let a = g1.parts(tcp1, opening1);
    let b = g2.parts(tcp2, opening2);
    let margin = margin.max(0.0);
    a.iter().any(|pa| {
        b.iter().any(|pb| {
            let reach = pa.half_extents.norm() + pb.half_extents.norm() + margin;
            if (pa.pose.translation.vector - pb.pose.translation.vector).norm() > reach {
                return false;
            }
            box_within_margin(
                &to_parry_pose(&pa.pose),
                &pa.half_extents,
                &to_parry_pose(&pb.pose),
                &Cuboid::new(to_parry_vector(&pb.half_extents)),
                margin,
            )
        })
    })
}

/// Bounds, in the TCP frame, of all parts grown by `margin`.
fn local_bounds(parts: &[GripperPart], margin: f64) -> (Vector3<f64>, Vector3<f64>) {
    let mut lo = Vector3::repeat(f64::INFINITY);
    let mut hi = Vector3::repeat(f64::NEG_INFINITY);
    for p in parts {
        let c = p.pose.translation.vector;
        lo = lo.inf(&(c - p.half_extents));
        hi = hi.sup(&(c + p.half_extents));
    }
    (lo.add_scalar(-margin), hi.add_scalar(margin))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::Mesh;
    use crate::objects::parametric::{bucket, tray};

    #[test]
    fn winding_number_is_one_inside_zero_outside() {
        let cube = Mesh::cuboid(Point3::origin(), Vector3::repeat(0.1));
        let s = MeshShape::new(&cube).unwrap();
        assert!((s.winding_number(&Point3::new(0.05, -0.02, 0.09)) - 1.0).abs() < 1e-9);
        assert!(s.winding_number(&Point3::new(0.3, 0.0, 0.0)).abs() < 1e-9);
        assert!(!s.contains(&Point3::new(0.0, 0.0, 0.2)));
        // A union of overlapping closed parts is still inside where they overlap.
        let mut union = cube.clone();
        union.append(&Mesh::cuboid(Point3::new(0.1, 0.0, 0.0), Vector3::repeat(0.1)));
        let u = MeshShape::new(&union).unwrap();
        assert!(u.contains(&Point3::new(0.05, 0.0, 0.0)));
        assert!(u.contains(&Point3::new(0.15, 0.0, 0.0)));
    }

    #[test]
    fn shells_are_solid_only_in_their_walls() {
        let b = MeshShape::new(&bucket(0.13, 0.25, 0.005, 0.006, 0.007)).unwrap();
        assert!(!b.contains(&Point3::new(0.0, 0.0, 0.1)), "the cavity is empty");
        assert!(b.contains(&Point3::new(0.0, 0.0, 0.003)), "the floor is solid");
        assert!(b.contains(&Point3::new(0.1275, 0.0, 0.1)), "the wall is solid");
        let t = MeshShape::new(&tray(0.45, 0.30, 0.06, 0.008, 0.006)).unwrap();
        assert!(t.contains(&Point3::new(0.221, 0.0, 0.03)));
        assert!(!t.contains(&Point3::new(0.0, 0.0, 0.03)));
    }

    #[test]
    fn pseudo_normal_and_winding_inside_tests_agree() {
        use rand::{Rng, SeedableRng};
        let b = MeshShape::new(&bucket(0.13, 0.25, 0.005, 0.006, 0.007)).unwrap();
        assert!(b.is_single_closed_surface());
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(4);
        let mut inside = 0;
        for _ in 0..3000 {
            // Points near the wall and rim, where the two tests could disagree.
            let a = rng.random::<f64>() * std::f64::consts::TAU;
            let r = 0.12 + 0.025 * rng.random::<f64>();
            let p = Point3::new(r * a.cos(), r * a.sin(), 0.26 * rng.random::<f64>());
            let by_winding = b.winding_number(&p) > 0.5;
            assert_eq!(b.contains(&p), by_winding, "at {p}");
            inside += by_winding as usize;
        }
        assert!(inside > 100, "{inside} of 3000 inside");
        let mut union = Mesh::cuboid(Point3::origin(), Vector3::repeat(0.1));
        union.append(&Mesh::cuboid(Point3::new(0.1, 0.0, 0.0), Vector3::repeat(0.1)));
        let union = MeshShape::new(&union).unwrap();
        assert!(!union.is_single_closed_surface());
        // Inside the first box, just outside the second one's face: the nearest surface says
        // outside, the winding number says inside.
        assert!(union.contains(&Point3::new(-0.02, 0.0, 0.0)));
        let mut open = Mesh::cuboid(Point3::origin(), Vector3::repeat(0.1));
        open.triangles.pop();
        assert!(!MeshShape::new(&open).unwrap().is_single_closed_surface());
    }

    #[test]
    fn box_hits_respects_the_margin() {
        let cube = MeshShape::new(&Mesh::cuboid(Point3::origin(), Vector3::repeat(0.1))).unwrap();
        let half = Vector3::repeat(0.01);
        let at = |x: f64| Pose::translation(x, 0.0, 0.0);
        assert!(cube.box_hits(&at(0.105), &half, 0.0), "crossing the face");
        assert!(!cube.box_hits(&at(0.115), &half, 0.0), "5 mm clear");
        assert!(cube.box_hits(&at(0.115), &half, 0.006), "within a 6 mm margin");
        assert!(cube.box_hits(&at(0.0), &half, 0.0), "wholly inside the solid");
        // The mesh wholly inside a big box.
        assert!(cube.box_hits(&at(0.0), &Vector3::repeat(0.5), 0.0));
    }

    #[test]
    fn mesh_shape_rejects_bad_meshes() {
        assert!(matches!(
            MeshShape::new(&Mesh::default()),
            Err(MeshShapeError::Empty)
        ));
        let mut m = Mesh::cuboid(Point3::origin(), Vector3::repeat(0.1));
        m.triangles[3][1] = 99;
        let e = MeshShape::new(&m).unwrap_err();
        assert!(e.to_string().contains("vertex 99"), "{e}");
    }
}
