//! The object cloud: the largest Euclidean cluster of the merged points above the tables, and
//! its normals facing the cameras that saw each point, both over a hash grid of the points.

use nalgebra::{Point3, Vector3};

use super::params::FusionParams;
use super::voxels::{voxel_key, VoxelMap};
use super::FusionError;
use crate::cloud::icp::pca_normal;
use crate::geometry::Pose;

/// Points bucketed by a cubic grid of edge `cell`: the points of each occupied cell are
/// contiguous in `order`, so a neighbourhood query visits the 27 cells around a point.
struct CellGrid {
    cell: f64,
    /// Point indices sorted by cell.
    order: Vec<u32>,
    /// Each occupied cell's range in `order`.
    ranges: VoxelMap<(u32, u32)>,
}

impl CellGrid {
    fn new(points: &[Point3<f64>], cell: f64) -> Self {
        let keys: Vec<[i64; 3]> = points.iter().map(|p| voxel_key(p, cell)).collect();
        let mut order: Vec<u32> = (0..points.len() as u32).collect();
        order.sort_unstable_by_key(|&i| keys[i as usize]);
        let mut ranges = VoxelMap::with_capacity_and_hasher(points.len() / 4 + 1, Default::default());
        let mut start = 0;
        while start < order.len() {
            let key = keys[order[start] as usize];
            let mut end = start + 1;
            while end < order.len() && keys[order[end] as usize] == key {
                end += 1;
            }
            ranges.insert(key, (start as u32, end as u32));
            start = end;
        }
        CellGrid { cell, order, ranges }
    }

    /// Calls `visit` with every point index in the 27 cells around `p` (a superset of the
    /// points within `cell` of it).
    fn for_each_near(&self, p: &Point3<f64>, mut visit: impl FnMut(usize)) {
        let [x, y, z] = voxel_key(p, self.cell);
        for dx in -1..=1 {
            for dy in -1..=1 {
                for dz in -1..=1 {
                    if let Some(&(a, b)) = self.ranges.get(&[x + dx, y + dy, z + dz]) {
                        for &j in &self.order[a as usize..b as usize] {
                            visit(j as usize);
                        }
                    }
                }
            }
        }
    }
}

fn find_root(parent: &mut [u32], mut i: usize) -> usize {
    while parent[i] as usize != i {
        parent[i] = parent[parent[i] as usize];
        i = parent[i] as usize;
    }
    i
}

/// Euclidean clusters (points joined by steps of at most `tolerance`) of at least `min_size`
/// points, as `filters::euclidean_clusters` gives them (indices ascending, largest first, ties
/// by lowest index), found by union-find over a grid instead of a k-d tree.
///
/// The grid's cells have a diagonal just under `tolerance`, so the points of one cell are all
/// joined without a distance test; cells up to two apart along each axis may hold a joined
/// pair, and the test between two cells stops at the first pair found, or before it starts
/// when the cells are already in one cluster. On a surface most cell pairs end at once, where
/// a grid of cell `tolerance` tested every pair of points in 14 cells.
fn grid_clusters(points: &[Point3<f64>], tolerance: f64, min_size: usize) -> Vec<Vec<usize>> {
    let cell = tolerance / 3f64.sqrt() * (1.0 - 1e-9);
    let grid = CellGrid::new(points, cell);
    let mut parent: Vec<u32> = (0..points.len() as u32).collect();
    let limit = tolerance * tolerance;
    let join = |parent: &mut [u32], i: usize, j: usize| {
        let (a, b) = (find_root(parent, i), find_root(parent, j));
        if a != b {
            parent[a.max(b)] = a.min(b) as u32;
        }
    };
    for &(a, b) in grid.ranges.values() {
        let own = &grid.order[a as usize..b as usize];
        for &j in &own[1..] {
            join(&mut parent, own[0] as usize, j as usize);
        }
    }
    for (&[x, y, z], &(a, b)) in &grid.ranges {
        let own = &grid.order[a as usize..b as usize];
        for dx in -2i64..=2 {
            for dy in -2i64..=2 {
                for dz in -2i64..=2 {
                    // Each pair of cells once: the neighbours after this cell in lexicographic order.
                    if (dx, dy, dz) <= (0, 0, 0) {
                        continue;
                    }
                    let Some(&(c, d)) = grid.ranges.get(&[x + dx, y + dy, z + dz]) else {
                        continue;
                    };
                    let other = &grid.order[c as usize..d as usize];
                    if find_root(&mut parent, own[0] as usize) == find_root(&mut parent, other[0] as usize) {
                        continue;
                    }
                    'pairs: for &i in own {
                        for &j in other {
                            if (points[j as usize] - points[i as usize]).norm_squared() <= limit {
                                join(&mut parent, i as usize, j as usize);
                                break 'pairs;
                            }
                        }
                    }
                }
            }
        }
    }
    // Roots are each component's lowest index, so numbering components in index order and
    // pushing indices in order gives ascending members and first-index order among ties.
    let mut cluster_of_root = vec![u32::MAX; points.len()];
    let mut clusters: Vec<Vec<usize>> = Vec::new();
    for i in 0..points.len() {
        let root = find_root(&mut parent, i);
        if cluster_of_root[root] == u32::MAX {
            cluster_of_root[root] = clusters.len() as u32;
            clusters.push(Vec::new());
        }
        clusters[cluster_of_root[root] as usize].push(i);
    }
    clusters.retain(|c| c.len() >= min_size);
    // Stable: equal sizes keep the order of their first index.
    clusters.sort_by_key(|c| std::cmp::Reverse(c.len()));
    clusters
}

/// Unit normals by PCA of the points within `radius` of each point (`grid` built over `points`
/// with a cell of at least `radius`), each facing the cameras that saw the point (`seen_by` bit
/// masks over `camera_origins`). Points without a plane around them get the direction towards
/// their cameras.
fn camera_oriented_normals(
    points: &[Point3<f64>],
    grid: &CellGrid,
    seen_by: &[u32],
    camera_origins: &[Point3<f64>],
    radius: f64,
) -> Vec<Vector3<f64>> {
    let limit = radius * radius;
    let towards_cameras = |i: usize| -> Vector3<f64> {
        let p = points[i];
        camera_origins
            .iter()
            .enumerate()
            .filter(|(c, _)| seen_by[i] & (1 << (*c).min(31)) != 0)
            .fold(Vector3::zeros(), |s, (_, o)| s + (o - p).normalize())
    };
    let normal_of = |i: usize| -> Vector3<f64> {
        let view = towards_cameras(i);
        let p = points[i];
        let mut near = Vec::with_capacity(32);
        grid.for_each_near(&p, |j| {
            if (points[j] - p).norm_squared() <= limit {
                near.push(points[j]);
            }
        });
        match pca_normal(near.iter().copied()) {
            Some(n) if n.dot(&view) < 0.0 => -n,
            Some(n) => n,
            None => view.try_normalize(1e-12).unwrap_or_else(Vector3::z),
        }
    };
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get()).min(8);
    let chunk = points.len().div_ceil(threads).max(256);
    let mut normals = vec![Vector3::zeros(); points.len()];
    std::thread::scope(|scope| {
        for (c, out) in normals.chunks_mut(chunk).enumerate() {
            let normal_of = &normal_of;
            scope.spawn(move || {
                for (offset, n) in out.iter_mut().enumerate() {
                    *n = normal_of(c * chunk + offset);
                }
            });
        }
    });
    normals
}

/// The object: the largest cluster of `points` (merged above the tables) of at least
/// `fusion.min_cluster_points`, as its points and their cameras' bit masks (`seen_by`).
pub(super) fn object_cluster(
    points: &[Point3<f64>],
    seen_by: &[u32],
    cfg: &FusionParams,
) -> Result<(Vec<Point3<f64>>, Vec<u32>), FusionError> {
    let clusters = grid_clusters(points, cfg.cluster_tolerance, cfg.min_cluster_points);
    let Some(object) = clusters.first() else {
        return Err(FusionError::NoObject {
            remaining: points.len(),
            min_cluster_points: cfg.min_cluster_points,
        });
    };
    let object_points: Vec<Point3<f64>> = object.iter().map(|&i| points[i]).collect();
    let seen: Vec<u32> = object.iter().map(|&i| seen_by[i]).collect();
    Ok((object_points, seen))
}

/// The object's outward normals: PCA within `fusion.normal_radius`, facing the cameras (at
/// `poses`, after ICP) that saw each point.
pub(super) fn object_normals(
    points: &[Point3<f64>],
    seen: &[u32],
    poses: &[Pose],
    cfg: &FusionParams,
    voxel: f64,
) -> Vec<Vector3<f64>> {
    let cell = cfg.normal_radius.max(voxel);
    let object_grid = CellGrid::new(points, cell);
    let origins: Vec<Point3<f64>> = poses.iter().map(|p| Point3::from(p.translation.vector)).collect();
    camera_oriented_normals(points, &object_grid, seen, &origins, cfg.normal_radius)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cloud::filters::euclidean_clusters;

    #[test]
    fn grid_clusters_match_the_kd_tree_clusters() {
        // Three blobs, two of them joined by a bridge of points 1 cm apart, and a far speck.
        let mut points = Vec::new();
        for i in 0..400 {
            let t = i as f64 * 0.618;
            let r = 0.05 * ((i % 7) as f64 / 7.0);
            points.push(Point3::new(r * t.cos(), r * t.sin(), 0.01 * (i % 5) as f64));
            points.push(Point3::new(0.3 + r * t.cos(), r * t.sin(), 0.0));
        }
        for k in 0..25 {
            points.push(Point3::new(0.05 + 0.01 * k as f64, 0.0, 0.0));
        }
        for k in 0..30 {
            points.push(Point3::new(-0.5, 0.4, 0.001 * k as f64));
        }
        assert_eq!(
            grid_clusters(&points, 0.015, 20),
            euclidean_clusters(&points, 0.015, 20)
        );
    }

    #[test]
    fn grid_clusters_match_the_kd_tree_clusters_at_the_percolation_density() {
        // Uniform points just under the percolation density: hundreds of clusters of every
        // size, and many pairs near the tolerance, where a grid that skipped a pair would differ.
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        for (n, tolerance) in [(3000, 0.007), (3000, 0.009), (800, 0.016)] {
            let points: Vec<Point3<f64>> = (0..n)
                .map(|_| {
                    Point3::new(
                        rng.random_range(0.0..0.2),
                        rng.random_range(0.0..0.2),
                        rng.random_range(0.0..0.2),
                    )
                })
                .collect();
            let expected = euclidean_clusters(&points, tolerance, 1);
            assert!(expected.len() > 20, "{} clusters", expected.len());
            assert_eq!(grid_clusters(&points, tolerance, 1), expected);
        }
    }

    #[test]
    fn normals_face_the_camera_that_saw_them() {
        // A plane z = 0 seen from above by camera 0 and a plane x = 1 seen from +x by camera 1.
        let mut points = Vec::new();
        let mut seen = Vec::new();
        for i in 0..20 {
            for j in 0..20 {
                points.push(Point3::new(i as f64 * 0.01, j as f64 * 0.01, 0.0));
                seen.push(0b01);
                points.push(Point3::new(1.0, i as f64 * 0.01, j as f64 * 0.01));
                seen.push(0b10);
            }
        }
        let origins = [Point3::new(0.1, 0.1, 1.0), Point3::new(2.0, 0.1, 0.1)];
        let grid = CellGrid::new(&points, 0.025);
        let normals = camera_oriented_normals(&points, &grid, &seen, &origins, 0.025);
        for (i, n) in normals.iter().enumerate() {
            let expected = if seen[i] == 1 { Vector3::z() } else { Vector3::x() };
            assert!((n - expected).norm() < 1e-6, "point {i}: {n:?}");
        }
    }
}
