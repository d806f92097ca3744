//! Triangle meshes in metres: the objects' true surfaces, the reconstructed scene's surface, and
//! their solids for collision queries (`shape`).

pub mod shape;

pub use shape::MeshShape;

use nalgebra::{Point3, Vector3};

/// A triangle mesh: vertices and counter-clockwise (outward-facing) triangles.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Mesh {
    /// Vertex positions, m.
    pub vertices: Vec<Point3<f64>>,
    /// Triangles as indices into `vertices`, counter-clockwise seen from outside.
    pub triangles: Vec<[u32; 3]>,
}

impl Mesh {
    /// An axis-aligned box centred at `centre` with the given half extents.
    pub fn cuboid(centre: Point3<f64>, half: Vector3<f64>) -> Mesh {
        let mut vertices = Vec::with_capacity(8);
        for i in 0..8u32 {
            let s = |bit: u32| if i & bit != 0 { 1.0 } else { -1.0 };
            vertices.push(centre + Vector3::new(s(1) * half.x, s(2) * half.y, s(4) * half.z));
        }
        // Vertex index bits: 1 = +x, 2 = +y, 4 = +z. Each face as two CCW triangles seen from outside.
        let quads: [[u32; 4]; 6] = [
            [0, 2, 3, 1], // -z
            [4, 5, 7, 6], // +z
            [0, 1, 5, 4], // -y
            [2, 6, 7, 3], // +y
            [0, 4, 6, 2], // -x
            [1, 3, 7, 5], // +x
        ];
        let mut triangles = Vec::with_capacity(12);
        for q in quads {
            triangles.push([q[0], q[1], q[2]]);
            triangles.push([q[0], q[2], q[3]]);
        }
        Mesh { vertices, triangles }
    }

    /// Appends another mesh's triangles (union of parts; overlaps are allowed).
    pub fn append(&mut self, other: &Mesh) {
        let off = self.vertices.len() as u32;
        self.vertices.extend_from_slice(&other.vertices);
        self.triangles.extend(
            other
                .triangles
                .iter()
                .map(|t| [t[0] + off, t[1] + off, t[2] + off]),
        );
    }

    /// Signed volume by the divergence theorem: positive for a closed, outward-facing mesh.
    pub fn signed_volume(&self) -> f64 {
        self.triangles
            .iter()
            .map(|t| {
                let [a, b, c] = t.map(|k| self.vertices[k as usize].coords);
                a.dot(&b.cross(&c)) / 6.0
            })
            .sum()
    }

    /// Outward unit normal and area of triangle `i`.
    pub fn triangle_normal_area(&self, i: usize) -> (Vector3<f64>, f64) {
        let [a, b, c] = self.triangles[i].map(|k| self.vertices[k as usize]);
        let n = (b - a).cross(&(c - a));
        let len = n.norm();
        (if len > 0.0 { n / len } else { Vector3::zeros() }, 0.5 * len)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cuboid_normals_point_outward() {
        let m = Mesh::cuboid(Point3::new(1.0, 0.0, 0.0), Vector3::new(0.1, 0.2, 0.3));
        let mut area = 0.0;
        for i in 0..m.triangles.len() {
            let (n, a) = m.triangle_normal_area(i);
            let [p, _, _] = m.triangles[i].map(|k| m.vertices[k as usize]);
            assert!(
                n.dot(&(p - Point3::new(1.0, 0.0, 0.0))) > 0.0,
                "triangle {i} faces inward"
            );
            area += a;
        }
        let expected = 2.0 * (0.2 * 0.4 + 0.2 * 0.6 + 0.4 * 0.6);
        assert!((area - expected).abs() < 1e-12);
    }
}
