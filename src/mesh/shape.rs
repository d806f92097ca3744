//! A closed triangle mesh as a solid for collision queries: parry3d's triangle mesh with a
//! winding-number inside test, so a part wholly inside the mesh still collides.
//!
//! parry3d (0.31, the f32 build) does the queries; our maths is f64 nalgebra, and the helpers
//! below convert at this boundary. At cell scale (about a metre from the origin) f32 rounds
//! positions to well under a micrometre, far below any margin used.

use std::collections::HashMap;

use nalgebra::{Point3, Vector3};
use parry3d::query::{self, PointQuery};
use parry3d::shape::{Cuboid, TriMesh, TriMeshBuilderError, TriMeshFlags};

use super::Mesh;
use crate::geometry::Pose;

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

/// Whether a box (pose, half extents) overlaps `shape` or comes within `margin` of it.
pub fn box_within_margin(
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
