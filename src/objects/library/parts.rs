//! Building blocks the handle, rack and turned families share: tubes, hexahedra, mirrored and
//! turned parts, whole-shape turns about z, and the open grippers' reach their features keep
//! clear of the rest of the object.

use nalgebra::{Point3, Rotation3, UnitQuaternion, Vector3};

use crate::geometry::Pose;
use crate::objects::Mesh;

use super::{Shape, ROUND_SEGMENTS};

/// How far either side of the TCP the open xArm Gripper's fingers reach along the closing axis,
/// m: half its 85 mm opening plus its 12 mm finger (the Lite 6's reach 30 mm). A part that an
/// open jaw straddles keeps the rest of the object beyond this, or behind the fingertips.
pub(super) const OPEN_REACH: f64 = 0.0545;
/// Clearance kept between an open finger and the rest of the object, m.
pub(super) const CLEARANCE: f64 = 0.003;

/// A closed round tube (an annular prism) about the z axis from `z0` to `z1`: outer wall,
/// top annulus, bore, bottom annulus, each circle drawn with [`ROUND_SEGMENTS`] sides starting
/// at +x. A sweep's profile cannot close on itself, so the tube has its own rings.
pub(super) fn tube(outer: f64, inner: f64, z0: f64, z1: f64) -> Mesh {
    // Going round the cross-section with the material on the left, as the sweeps do: up the
    // outside, in over the top, down the bore, out under the bottom.
    let profile = [(outer, z0), (outer, z1), (inner, z1), (inner, z0)];
    let n = ROUND_SEGMENTS as u32;
    let mut mesh = Mesh::default();
    for &(r, z) in &profile {
        for i in 0..n {
            let a = std::f64::consts::TAU * i as f64 / n as f64;
            mesh.vertices.push(Point3::new(r * a.cos(), r * a.sin(), z));
        }
    }
    let rings = profile.len() as u32;
    for j in 0..rings {
        let j1 = (j + 1) % rings;
        for i in 0..n {
            let i1 = (i + 1) % n;
            let (a, b) = (j * n + i, j * n + i1);
            let (c, d) = (j1 * n + i1, j1 * n + i);
            mesh.triangles.push([a, b, c]);
            mesh.triangles.push([a, c, d]);
        }
    }
    mesh
}

/// A convex hexahedron (a sheared box, a leaning leg) from its eight corners, indexed as
/// [`Mesh::cuboid`]'s: bit 1 the +x side, bit 2 the +y side, bit 4 the top. Corners that keep
/// each face planar and the box's handedness give a closed, outward mesh.
pub(super) fn hexahedron(corners: [Point3<f64>; 8]) -> Mesh {
    let mut mesh = Mesh::cuboid(Point3::origin(), Vector3::repeat(1.0));
    mesh.vertices = corners.to_vec();
    mesh
}

/// `mesh` turned by `rotation` about the origin, then moved by `offset` (a proper rotation keeps
/// the winding outward).
pub(super) fn turned(mut mesh: Mesh, rotation: &Rotation3<f64>, offset: Vector3<f64>) -> Mesh {
    for v in &mut mesh.vertices {
        *v = rotation * *v + offset;
    }
    mesh
}

/// `mesh` mirrored through the plane where coordinate `axis` (0, 1, 2 for x, y, z) is zero, its
/// triangles reversed so they still face outward.
pub(super) fn mirrored(mut mesh: Mesh, axis: usize) -> Mesh {
    for v in &mut mesh.vertices {
        v[axis] = -v[axis];
    }
    for t in &mut mesh.triangles {
        t.swap(1, 2);
    }
    mesh
}

impl Shape {
    /// Turns the whole shape, parts and features, by `angle` about the z axis through the
    /// origin: the pose an object was put down in (it is centred again afterwards).
    pub(super) fn yaw(&mut self, angle: f64) {
        let rotation = Rotation3::from_axis_angle(&Vector3::z_axis(), angle);
        for v in &mut self.mesh.vertices {
            *v = rotation * *v;
        }
        let turn = Pose::from_parts(
            nalgebra::Translation3::identity(),
            UnitQuaternion::from_rotation_matrix(&rotation),
        );
        for f in &mut self.features {
            f.tcp = turn * f.tcp;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Directed edges not matched by their reverse.
    fn open_edges(m: &Mesh) -> usize {
        let mut count = std::collections::HashMap::<(u32, u32), i32>::new();
        for t in &m.triangles {
            for k in 0..3 {
                *count.entry((t[k], t[(k + 1) % 3])).or_default() += 1;
                *count.entry((t[(k + 1) % 3], t[k])).or_default() -= 1;
            }
        }
        count.values().filter(|&&c| c != 0).count()
    }

    #[test]
    fn tube_is_closed_outward_and_hollow() {
        let m = tube(0.1, 0.09, -0.2, 0.3);
        assert_eq!(open_edges(&m), 0);
        // The polygons' areas: n/2 r^2 sin(2 pi / n).
        let n = ROUND_SEGMENTS as f64;
        let ring = 0.5 * n * (std::f64::consts::TAU / n).sin() * (0.1f64.powi(2) - 0.09f64.powi(2));
        assert!(
            (m.signed_volume() / (ring * 0.5) - 1.0).abs() < 1e-9,
            "{}",
            m.signed_volume()
        );
        let shape = crate::quality::collision::MeshShape::new(&m).unwrap();
        assert!(shape.contains(&Point3::new(0.095, 0.0, 0.0)));
        assert!(!shape.contains(&Point3::new(0.0, 0.0, 0.0)), "the bore is empty");
    }

    #[test]
    fn mirrored_and_turned_parts_stay_outward_and_hexahedra_close() {
        let block = Mesh::cuboid(Point3::new(0.3, 0.2, 0.1), Vector3::new(0.1, 0.05, 0.02));
        let v = block.signed_volume();
        for axis in 0..3 {
            let m = mirrored(block.clone(), axis);
            assert!((m.signed_volume() - v).abs() < 1e-12);
            assert!(m.vertices.iter().all(|p| p[axis] < 0.0));
        }
        let turn = Rotation3::from_euler_angles(0.3, -1.1, 2.0);
        assert!((turned(block.clone(), &turn, Vector3::x()).signed_volume() - v).abs() < 1e-12);
        // A leg leaning 0.3 m over its 1 m height: a sheared box of the same volume.
        let leg = hexahedron(std::array::from_fn(|i| {
            let s = |bit: usize| if i & bit != 0 { 0.05 } else { -0.05 };
            let z = if i & 4 != 0 { 1.0 } else { 0.0 };
            Point3::new(s(1), s(2) + 0.3 * z, z)
        }));
        assert_eq!(open_edges(&leg), 0);
        assert!((leg.signed_volume() - 0.01).abs() < 1e-12);
    }

    #[test]
    fn yaw_turns_parts_and_features_together() {
        let mut s = Shape::default();
        s.part(Mesh::cuboid(Point3::new(0.2, 0.0, 0.0), Vector3::repeat(0.01)));
        let down = Vector3::new(0.0, 0.0, -1.0);
        s.feature("edge", [0.2, 0.0, 0.0], down, Vector3::x(), 0.02, 0.0);
        s.yaw(std::f64::consts::FRAC_PI_2);
        let f = &s.features[0];
        assert!((f.tcp.translation.vector - Vector3::new(0.0, 0.2, 0.0)).norm() < 1e-12);
        assert!((f.tcp.rotation * Vector3::y() - Vector3::y()).norm() < 1e-12);
        assert!((f.tcp.rotation * Vector3::z() - down).norm() < 1e-12);
        let centre = s.mesh.vertices.iter().fold(Vector3::zeros(), |a, p| a + p.coords) / 8.0;
        assert!((centre - Vector3::new(0.0, 0.2, 0.0)).norm() < 1e-12);
    }
}
