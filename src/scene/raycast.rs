//! The ray-casting integrator, as Voxblox's "merged" one (Oleynikova et al., IROS 2017): the
//! points that land in one voxel are bundled into one ray from the camera's optical centre to
//! their mean, weighted by how many they are; along it, every voxel within the truncation of
//! the surface point takes its distance to the plane fitted through the neighbouring bundles,
//! and the voxels in front up to `max_carve_distance` are carved free. Kept beside projective
//! integration (`TsdfParams::integrator`) to compare against; it also takes clouds all round
//! their origin.

use nalgebra::{Point3, Vector3};
use tracing::debug;

use super::tsdf::{GridMap, IntegrationStats, TsdfVolume, VoxelIndex};

/// Points bundled by the voxel they land in: the sum of their positions and their count.
fn bundle(
    points: impl Iterator<Item = Point3<f64>>,
    voxel_size: f64,
) -> GridMap<VoxelIndex, (Vector3<f64>, u32)> {
    let mut bundles: GridMap<VoxelIndex, (Vector3<f64>, u32)> = GridMap::default();
    for p in points {
        let g = [0, 1, 2].map(|k| (p[k] / voxel_size).floor() as i32);
        let entry = bundles.entry(g).or_insert((Vector3::zeros(), 0));
        entry.0 += p.coords;
        entry.1 += 1;
    }
    bundles
}

impl TsdfVolume {
    /// Ray-cast integration of a cloud in the world frame seen from `origin`.
    pub(super) fn integrate_rays(
        &mut self,
        origin: &Point3<f64>,
        points: &[Point3<f64>],
    ) -> IntegrationStats {
        let bounds = self.params.bounds;
        let inside = points
            .iter()
            .copied()
            .filter(|p| bounds.is_none_or(|b| b.contains(p)) && p.iter().all(|c| c.is_finite()));
        let mut count = 0;
        let bundles = bundle(inside.inspect(|_| count += 1), self.params.voxel_size);
        let mut stats = IntegrationStats {
            points: count,
            rays: bundles.len(),
            ..IntegrationStats::default()
        };
        let means: GridMap<VoxelIndex, Point3<f64>> = bundles
            .iter()
            .map(|(g, (sum, n))| (*g, Point3::from(sum / *n as f64)))
            .collect();
        for (g, (_, n)) in &bundles {
            let plane = if self.params.point_to_plane {
                surface_plane(&means, *g, self.params.normal_radius_voxels, origin)
            } else {
                None
            };
            let (point, normal) = match plane {
                Some((p, n)) => (p, Some(n)),
                None => (means[g], None),
            };
            stats.voxel_updates += self.integrate_ray(origin, &point, normal, *n as f32);
        }
        stats.blocks = self.block_count();
        debug!(
            points = stats.points,
            rays = stats.rays,
            updates = stats.voxel_updates,
            blocks = stats.blocks,
            "tsdf: integrated one camera along its rays"
        );
        stats
    }

    /// Fuses the observation of surface point `point` seen from `origin`, with `weight`, into
    /// every voxel the ray crosses from the start of its carve to the truncation behind the
    /// point. Returns the number of voxels updated.
    fn integrate_ray(
        &mut self,
        origin: &Point3<f64>,
        point: &Point3<f64>,
        normal: Option<Vector3<f64>>,
        weight: f32,
    ) -> usize {
        let to_point = point - origin;
        let range = to_point.norm();
        if range <= f64::EPSILON {
            return 0;
        }
        let dir = to_point / range;
        // Without a plane, the distance is along the ray: the plane facing the camera.
        let facing = normal.unwrap_or(-dir);
        let weight = weight * (facing.dot(&-dir).max(0.05) as f32);
        let trunc = self.params.truncation();
        let front = (trunc + self.params.max_carve_distance).min(range);
        let start = point - dir * front;
        let end = point + dir * trunc;
        let mut updates = 0;
        for g in VoxelRay::new(&start, &end, self.params.voxel_size) {
            let centre = self.voxel_centre(g);
            if self.params.bounds.is_some_and(|b| !b.contains(&centre)) {
                continue;
            }
            // How far the voxel's centre lies in front of the surface point's plane.
            let sdf = (centre - point).dot(&facing);
            if sdf < -trunc {
                continue;
            }
            let w = weight * self.drop_off(sdf);
            if w <= 0.0 {
                continue;
            }
            self.update(g, sdf.min(trunc) as f32, w);
            updates += 1;
        }
        updates
    }
}

/// The surface plane at bundle `g`: a point on it, the mean of the bundle means within one
/// voxel (the noise averaged over up to 27 bundles, where the bundle alone holds two or three
/// points), and its unit normal, the smallest principal axis of the scatter of the means within
/// `radius` voxels, turned towards `origin`; `None` with fewer than six means or a degenerate
/// scatter.
fn surface_plane(
    means: &GridMap<VoxelIndex, Point3<f64>>,
    g: VoxelIndex,
    radius: i32,
    origin: &Point3<f64>,
) -> Option<(Point3<f64>, Vector3<f64>)> {
    let mut near = Vec::with_capacity(((2 * radius + 1) as usize).pow(3));
    let (mut close, mut close_count) = (Vector3::zeros(), 0);
    for dz in -radius..=radius {
        for dy in -radius..=radius {
            for dx in -radius..=radius {
                if let Some(p) = means.get(&[g[0] + dx, g[1] + dy, g[2] + dz]) {
                    near.push(p.coords);
                    if dx.abs() <= 1 && dy.abs() <= 1 && dz.abs() <= 1 {
                        close += p.coords;
                        close_count += 1;
                    }
                }
            }
        }
    }
    if near.len() < 6 {
        return None;
    }
    let centroid = near.iter().sum::<Vector3<f64>>() / near.len() as f64;
    let scatter = near
        .iter()
        .map(|p| (p - centroid) * (p - centroid).transpose())
        .sum::<nalgebra::Matrix3<f64>>();
    let eigen = scatter.symmetric_eigen();
    let (k, _) = eigen
        .eigenvalues
        .iter()
        .enumerate()
        .min_by(|a, b| a.1.total_cmp(b.1))?;
    let n = eigen.eigenvectors.column(k).into_owned().try_normalize(1e-12)?;
    let towards = means[&g] - origin;
    let n = if n.dot(&towards) > 0.0 { -n } else { n };
    // The ray's own bundle stays the point along the plane; the neighbours fix its offset.
    let on_plane = means[&g] - n * n.dot(&(means[&g].coords - close / close_count as f64));
    Some((on_plane, n))
}

/// The voxels a segment crosses, in order from its start (Amanatides and Woo's traversal).
struct VoxelRay {
    current: VoxelIndex,
    last: VoxelIndex,
    step: [i32; 3],
    t_max: [f64; 3],
    t_delta: [f64; 3],
    remaining: usize,
}

impl VoxelRay {
    fn new(start: &Point3<f64>, end: &Point3<f64>, voxel_size: f64) -> VoxelRay {
        let s = start.coords / voxel_size;
        let e = end.coords / voxel_size;
        let d = e - s;
        let current = [0, 1, 2].map(|k| s[k].floor() as i32);
        let last = [0, 1, 2].map(|k| e[k].floor() as i32);
        let mut step = [0; 3];
        let mut t_max = [f64::INFINITY; 3];
        let mut t_delta = [f64::INFINITY; 3];
        for k in 0..3 {
            if d[k] > 0.0 {
                step[k] = 1;
                t_max[k] = ((current[k] + 1) as f64 - s[k]) / d[k];
                t_delta[k] = 1.0 / d[k];
            } else if d[k] < 0.0 {
                step[k] = -1;
                t_max[k] = (current[k] as f64 - s[k]) / d[k];
                t_delta[k] = -1.0 / d[k];
            }
        }
        // Every step moves one axis one voxel towards `last`: this many steps reach it.
        let remaining = (0..3)
            .map(|k| (last[k] - current[k]).unsigned_abs() as usize)
            .sum::<usize>()
            + 1;
        VoxelRay {
            current,
            last,
            step,
            t_max,
            t_delta,
            remaining,
        }
    }
}

impl Iterator for VoxelRay {
    type Item = VoxelIndex;

    fn next(&mut self) -> Option<VoxelIndex> {
        if self.remaining == 0 {
            return None;
        }
        self.remaining -= 1;
        let here = self.current;
        if here == self.last {
            self.remaining = 0;
            return Some(here);
        }
        let k = (0..3)
            .min_by(|&a, &b| self.t_max[a].total_cmp(&self.t_max[b]))
            .unwrap_or(0);
        self.current[k] += self.step[k];
        self.t_max[k] += self.t_delta[k];
        Some(here)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_ray_crosses_face_adjacent_voxels_from_start_to_end() {
        let (start, end) = (
            Point3::new(0.0013, -0.0071, 0.0202),
            Point3::new(0.093, 0.041, -0.030),
        );
        let voxels: Vec<VoxelIndex> = VoxelRay::new(&start, &end, 0.004).collect();
        assert_eq!(voxels[0], [0, -2, 5]);
        assert_eq!(*voxels.last().unwrap(), [23, 10, -8]);
        for w in voxels.windows(2) {
            let steps: i32 = (0..3).map(|k| (w[1][k] - w[0][k]).abs()).sum();
            assert_eq!(steps, 1, "{:?} -> {:?}", w[0], w[1]);
        }
        assert_eq!(voxels.len(), 23 + 12 + 13 + 1);
    }
}
