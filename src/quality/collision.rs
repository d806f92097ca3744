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
use parry3d::query;
use parry3d::shape::{Cuboid, TriMesh, TriMeshBuilderError};

use crate::geometry::Pose;
use crate::gripper::{Gripper, GripperPart};
use crate::objects::Mesh;

/// Converts a vector to parry's (f32 glam) vector.
pub fn to_parry_vector(v: &Vector3<f64>) -> parry3d::math::Vector {
    parry3d::math::Vector::new(v.x as f32, v.y as f32, v.z as f32)
}

/// Converts a point to parry's vector (parry uses vectors for points).
pub fn to_parry_point(p: &Point3<f64>) -> parry3d::math::Vector {
    to_parry_vector(&p.coords)
}

/// Converts parry's vector back to f64.
pub fn from_parry_vector(v: parry3d::math::Vector) -> Vector3<f64> {
    Vector3::new(v.x as f64, v.y as f64, v.z as f64)
}

/// Converts a pose to parry's (f32 glam) pose.
pub fn to_parry_pose(pose: &Pose) -> parry3d::math::Pose {
    let q = pose.rotation.quaternion();
    let rotation = parry3d::math::Rotation::from_xyzw(q.i as f32, q.j as f32, q.k as f32, q.w as f32)
        // Renormalise after rounding to f32 so parry sees a unit quaternion.
        .normalize();
    parry3d::math::Pose::from_parts(to_parry_vector(&pose.translation.vector), rotation)
}

/// Why a mesh cannot be used for collision queries.
#[derive(Debug, thiserror::Error)]
pub enum MeshShapeError {
    /// No triangles at all.
    #[error("mesh has no triangles: expected a closed triangle mesh")]
    Empty,
    /// A triangle names a vertex the mesh does not have.
    #[error("mesh triangle {triangle} refers to vertex {index}, but the mesh has {vertices} vertices")]
    IndexOutOfRange {
        /// Index of the triangle.
        triangle: usize,
        /// The vertex index it holds.
        index: u32,
        /// Number of vertices in the mesh.
        vertices: usize,
    },
    /// A vertex coordinate is NaN or infinite.
    #[error("mesh vertex {vertex} is not finite: {point:?}")]
    NonFinite {
        /// Index of the vertex.
        vertex: usize,
        /// Its coordinates.
        point: Point3<f64>,
    },
    /// parry could not build its mesh.
    #[error("parry rejected the triangle mesh: {0}")]
    Parry(#[from] TriMeshBuilderError),
}

/// An object mesh prepared for collision and contact queries: the parry triangle mesh (with its
/// bounding-volume tree) beside the f64 mesh it was built from, whose triangle `i` is parry's
/// triangle `i`.
#[derive(Clone)]
pub struct MeshShape {
    mesh: Mesh,
    trimesh: TriMesh,
    aabb_min: Point3<f64>,
    aabb_max: Point3<f64>,
}

impl std::fmt::Debug for MeshShape {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("MeshShape")
            .field("vertices", &self.mesh.vertices.len())
            .field("triangles", &self.mesh.triangles.len())
            .field("aabb_min", &self.aabb_min)
            .field("aabb_max", &self.aabb_max)
            .finish()
    }
}

impl MeshShape {
    /// Builds the parry mesh. The mesh should be closed with outward triangles for the inside
    /// test to mean "inside the solid"; overlapping closed parts (a union) are fine.
    pub fn new(mesh: &Mesh) -> Result<MeshShape, MeshShapeError> {
        if mesh.triangles.is_empty() {
            return Err(MeshShapeError::Empty);
        }
        for (vertex, p) in mesh.vertices.iter().enumerate() {
            if !p.coords.iter().all(|c| c.is_finite()) {
                return Err(MeshShapeError::NonFinite { vertex, point: *p });
            }
        }
        for (triangle, t) in mesh.triangles.iter().enumerate() {
            if let Some(&index) = t.iter().find(|&&i| i as usize >= mesh.vertices.len()) {
                return Err(MeshShapeError::IndexOutOfRange {
                    triangle,
                    index,
                    vertices: mesh.vertices.len(),
                });
            }
        }
        // No flags: parry then keeps the triangles in our order, so its triangle ids index ours.
        let trimesh = TriMesh::new(
            mesh.vertices.iter().map(to_parry_point).collect(),
            mesh.triangles.clone(),
        )?;
        let mut aabb_min = Point3::from([f64::INFINITY; 3]);
        let mut aabb_max = Point3::from([f64::NEG_INFINITY; 3]);
        for p in &mesh.vertices {
            aabb_min = aabb_min.inf(p);
            aabb_max = aabb_max.sup(p);
        }
        Ok(MeshShape {
            mesh: mesh.clone(),
            trimesh,
            aabb_min,
            aabb_max,
        })
    }

    /// The f64 mesh this shape was built from.
    pub fn mesh(&self) -> &Mesh {
        &self.mesh
    }

    /// The parry triangle mesh, in the mesh's own frame.
    pub fn trimesh(&self) -> &TriMesh {
        &self.trimesh
    }

    /// Axis-aligned bounds of the vertices: (min, max).
    pub fn bounds(&self) -> (Point3<f64>, Point3<f64>) {
        (self.aabb_min, self.aabb_max)
    }

    /// Outward unit normal of triangle `i`.
    pub fn face_normal(&self, i: usize) -> Vector3<f64> {
        self.mesh.triangle_normal_area(i).0
    }

    /// Whether `p` lies inside the solid the mesh bounds: its generalised winding number is
    /// above one half (robust to a union of overlapping closed parts, where ray parity is not).
    /// Costs one pass over the triangles after a bounding-box reject.
    pub fn contains(&self, p: &Point3<f64>) -> bool {
        if (0..3).any(|k| p[k] < self.aabb_min[k] || p[k] > self.aabb_max[k]) {
            return false;
        }
        self.winding_number(p) > 0.5
    }

    /// Generalised winding number at `p`: the triangles' signed solid angles over 4 pi
    /// (Van Oosterom and Strackee's formula): 1 inside a closed outward mesh, 0 outside.
    pub fn winding_number(&self, p: &Point3<f64>) -> f64 {
        let mut total = 0.0;
        for t in &self.mesh.triangles {
            let [a, b, c] = t.map(|k| self.mesh.vertices[k as usize] - p);
            let (la, lb, lc) = (a.norm(), b.norm(), c.norm());
            let det = a.dot(&b.cross(&c));
            let den = la * lb * lc + a.dot(&b) * lc + a.dot(&c) * lb + b.dot(&c) * la;
            total += 2.0 * det.atan2(den);
        }
        total / (4.0 * std::f64::consts::PI)
    }

    /// Whether the oriented box (centre pose, half extents) comes within `margin` of the solid.
    pub fn box_hits(&self, pose: &Pose, half_extents: &Vector3<f64>, margin: f64) -> bool {
        // Cheap reject: the box's bounding sphere against the mesh bounds.
        let radius = half_extents.norm() + margin;
        let c = Point3::from(pose.translation.vector);
        let gap = (0..3)
            .map(|k| (self.aabb_min[k] - c[k]).max(c[k] - self.aabb_max[k]).max(0.0))
            .fold(0.0, |s: f64, d| s + d * d)
            .sqrt();
        if gap > radius {
            return false;
        }
        let cuboid = Cuboid::new(to_parry_vector(half_extents));
        let box_pose = to_parry_pose(pose);
        let identity = parry3d::math::Pose::identity();
        if within_margin(&box_pose, &cuboid, &identity, &self.trimesh, margin) {
            return true;
        }
        // No surface near the box: it is entirely inside the solid, or the whole mesh is
        // inside the box, or they are apart. One point of each decides.
        if self.contains(&c) {
            return true;
        }
        let v = pose.inverse_transform_point(&self.mesh.vertices[0]);
        (0..3).all(|k| v[k].abs() <= half_extents[k])
    }
}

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
    // The parts are axis-aligned boxes in the TCP frame: move each point into it once, then the
    // test is a clamp per part.
    let parts = gripper.parts(&Pose::identity(), opening);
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
            within_margin(
                &to_parry_pose(&pa.pose),
                &Cuboid::new(to_parry_vector(&pa.half_extents)),
                &to_parry_pose(&pb.pose),
                &Cuboid::new(to_parry_vector(&pb.half_extents)),
                margin,
            )
        })
    })
}

/// Whether two parry shapes overlap or come within `margin` of each other.
fn within_margin(
    pose1: &parry3d::math::Pose,
    shape1: &dyn parry3d::shape::Shape,
    pose2: &parry3d::math::Pose,
    shape2: &dyn parry3d::shape::Shape,
    margin: f64,
) -> bool {
    let supported = "parry answers cuboid-versus-cuboid and cuboid-versus-trimesh queries";
    if margin <= 0.0 {
        // closest_points with a zero search distance prunes a triangle mesh's whole tree (its
        // bounding-box test is strict), so overlap alone needs the intersection test.
        return query::intersection_test(pose1, shape1, pose2, shape2)
            .expect(supported)
            .intersecting;
    }
    // parry 0.31's closest_points answers Disjoint for a cuboid near a triangle mesh at any
    // search distance (measured); the distance query is exact (0 when they overlap).
    query::distance(pose1, shape1, pose2, shape2)
        .expect(supported)
        .distance
        <= margin as f32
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
