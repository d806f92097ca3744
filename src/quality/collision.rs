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

use std::collections::HashMap;

use nalgebra::{Point3, Vector3};
use parry3d::query;
use parry3d::query::PointQuery;
use parry3d::shape::{Cuboid, TriMesh, TriMeshBuilderError, TriMeshFlags};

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
    /// One connected surface in which every directed edge appears once and its reverse once:
    /// closed and consistently oriented, for which parry's pseudo-normal inside test is exact.
    /// (Several closed parts may overlap, and there the nearest surface can belong to a part
    /// the point is outside of; so those use the winding number.)
    single_closed_surface: bool,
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
        let single_closed_surface = is_closed_oriented(mesh);
        // ORIENTED only adds pseudo-normals (no merging or deleting), so parry keeps the
        // triangles in our order and its triangle ids index ours.
        let flags = if single_closed_surface {
            TriMeshFlags::ORIENTED
        } else {
            TriMeshFlags::empty()
        };
        let trimesh = TriMesh::with_flags(
            mesh.vertices.iter().map(to_parry_point).collect(),
            mesh.triangles.clone(),
            flags,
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
            single_closed_surface,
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

    /// Whether the mesh is one connected, closed, consistently oriented surface (each directed
    /// edge once, its reverse once).
    pub fn is_single_closed_surface(&self) -> bool {
        self.single_closed_surface
    }

    /// Whether `p` lies inside the solid the mesh bounds. On a closed oriented manifold this is
    /// parry's pseudo-normal test (nearest surface point through the tree, then the side of
    /// it); on anything else (a union of overlapping closed parts, say) the generalised winding
    /// number above one half, one pass over the triangles.
    pub fn contains(&self, p: &Point3<f64>) -> bool {
        if (0..3).any(|k| p[k] < self.aabb_min[k] || p[k] > self.aabb_max[k]) {
            return false;
        }
        if self.single_closed_surface {
            self.trimesh.contains_local_point(to_parry_point(p))
        } else {
            self.winding_number(p) > 0.5
        }
    }

    /// Signed distance from `p` to the surface, m: negative inside the solid.
    pub fn signed_distance(&self, p: &Point3<f64>) -> f64 {
        use parry3d::query::PointQuery;
        // parry signs the distance itself on oriented meshes; take the magnitude and sign it
        // by our own inside test, which also covers unions of closed parts.
        let d = (self.trimesh.distance_to_local_point(to_parry_point(p), false) as f64).abs();
        if self.contains(p) {
            -d
        } else {
            d
        }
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
        let identity = parry3d::math::Pose::identity();
        let box_pose = to_parry_pose(pose);
        if box_within_margin(&box_pose, half_extents, &identity, &self.trimesh, margin) {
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

/// Whether the triangles form one connected surface in which each directed edge appears exactly
/// once and its reverse exactly once.
fn is_closed_oriented(mesh: &Mesh) -> bool {
    let mut edges: HashMap<(u32, u32), u32> = HashMap::with_capacity(3 * mesh.triangles.len());
    for t in &mesh.triangles {
        if t[0] == t[1] || t[1] == t[2] || t[0] == t[2] {
            return false;
        }
        for k in 0..3 {
            let e = edges.entry((t[k], t[(k + 1) % 3])).or_default();
            *e += 1;
            if *e > 1 {
                return false;
            }
        }
    }
    if !edges.keys().all(|&(a, b)| edges.contains_key(&(b, a))) {
        return false;
    }
    // One connected component: union-find over the vertices the triangles join.
    let mut parent: Vec<u32> = (0..mesh.vertices.len() as u32).collect();
    fn root(parent: &mut [u32], mut v: u32) -> u32 {
        while parent[v as usize] != v {
            parent[v as usize] = parent[parent[v as usize] as usize];
            v = parent[v as usize];
        }
        v
    }
    for t in &mesh.triangles {
        let r0 = root(&mut parent, t[0]);
        for &v in &t[1..] {
            let r = root(&mut parent, v);
            parent[r as usize] = r0;
        }
    }
    let first = root(&mut parent, mesh.triangles[0][0]);
    mesh.triangles.iter().all(|t| root(&mut parent, t[0]) == first)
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

/// Whether a box (pose, half extents) overlaps `shape` or comes within `margin` of it.
fn box_within_margin(
    box_pose: &parry3d::math::Pose,
    half_extents: &Vector3<f64>,
    pose: &parry3d::math::Pose,
    shape: &dyn parry3d::shape::Shape,
    margin: f64,
) -> bool {
    let supported = "parry answers cuboid-versus-cuboid and cuboid-versus-trimesh queries";
    let margin = margin.max(0.0);
    // The box grown by the margin along its axes contains the box grown by a ball of that
    // radius: no overlap with it settles most queries with one cheap intersection test.
    // (closest_points is not used: with a zero search distance it prunes a triangle mesh's
    // whole tree, and parry 0.31 answers Disjoint for a cuboid near a triangle mesh at any
    // search distance, measured here.)
    let grown = Cuboid::new(to_parry_vector(&half_extents.add_scalar(margin)));
    let overlaps_grown = query::intersection_test(box_pose, &grown, pose, shape)
        .expect(supported)
        .intersecting;
    if !overlaps_grown || margin == 0.0 {
        return overlaps_grown;
    }
    // Near a corner the grown box reaches further than the margin: measure (0 when overlapping).
    let cuboid = Cuboid::new(to_parry_vector(half_extents));
    query::distance(box_pose, &cuboid, pose, shape)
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
