//! Simulated object clouds: area-weighted surface samples with exact face normals.

use nalgebra::Point3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::Mesh;
use crate::cloud::ObjectCloud;

/// Frame id given to clouds sampled from a mesh: the test objects are built in the world frame
/// (on the table plane z = 0).
pub const SAMPLED_FRAME: &str = "world";

/// `n` points drawn uniformly over the mesh's surface (each triangle chosen with probability
/// proportional to its area, then a uniform point inside it), each with its triangle's outward
/// unit normal. The same `seed` gives the same cloud. A mesh without area gives an empty cloud.
pub fn sample_surface(mesh: &Mesh, n: usize, seed: u64) -> ObjectCloud {
    let mut cumulative = Vec::with_capacity(mesh.triangles.len());
    let mut normals = Vec::with_capacity(mesh.triangles.len());
    let mut total = 0.0;
    for i in 0..mesh.triangles.len() {
        let (normal, area) = mesh.triangle_normal_area(i);
        total += area;
        cumulative.push(total);
        normals.push(normal);
    }
    let mut cloud = ObjectCloud {
        frame_id: SAMPLED_FRAME.to_owned(),
        points: Vec::with_capacity(n),
        normals: Vec::with_capacity(n),
        // The samples are the surface sample itself: their mean is its centroid.
        surface_centroid: None,
    };
    if !total.is_finite() || total <= 0.0 {
        return cloud;
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    for _ in 0..n {
        let target = rng.random::<f64>() * total;
        // First triangle whose running area exceeds the target; zero-area triangles are never
        // picked because their running total equals the previous one.
        let t = cumulative
            .partition_point(|&c| c <= target)
            .min(cumulative.len() - 1);
        let [a, b, c] = mesh.triangles[t].map(|k| mesh.vertices[k as usize]);
        // Uniform in the triangle: the square root keeps the density flat towards vertex a.
        let r1 = rng.random::<f64>().sqrt();
        let r2 = rng.random::<f64>();
        let p = a.coords * (1.0 - r1) + b.coords * (r1 * (1.0 - r2)) + c.coords * (r1 * r2);
        cloud.points.push(Point3::from(p));
        cloud.normals.push(normals[t]);
    }
    cloud
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector3;

    #[test]
    fn samples_lie_on_the_cuboid_with_its_face_normals() {
        let m = Mesh::cuboid(Point3::origin(), Vector3::new(0.2, 0.1, 0.05));
        let c = sample_surface(&m, 2000, 7);
        assert_eq!(c.len(), 2000);
        let mut per_axis = [0usize; 3];
        for (p, n) in c.points.iter().zip(&c.normals) {
            let axis = (0..3).find(|&k| n[k].abs() > 0.999).expect("axis-aligned normal");
            per_axis[axis] += 1;
            let half = [0.2, 0.1, 0.05][axis];
            assert!((p[axis] - half * n[axis].signum()).abs() < 1e-12);
            for k in 0..3 {
                assert!(p[k].abs() <= [0.2, 0.1, 0.05][k] + 1e-12);
            }
        }
        // Face areas are proportional to 0.02, 0.04 and 0.08 (x, y and z faces): counts follow.
        let share = |k: usize| per_axis[k] as f64 / 2000.0;
        assert!((share(0) - 2.0 / 14.0).abs() < 0.03, "{per_axis:?}");
        assert!((share(2) - 8.0 / 14.0).abs() < 0.03, "{per_axis:?}");
    }

    #[test]
    fn same_seed_same_cloud_other_seed_other_cloud() {
        let m = Mesh::cuboid(Point3::origin(), Vector3::new(0.2, 0.1, 0.05));
        assert_eq!(sample_surface(&m, 50, 1), sample_surface(&m, 50, 1));
        assert_ne!(sample_surface(&m, 50, 1), sample_surface(&m, 50, 2));
        assert!(sample_surface(&Mesh::default(), 50, 1).is_empty());
    }
}
