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
