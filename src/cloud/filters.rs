//! Cloud filters on the way from camera points to an `ObjectCloud`: crop, voxel grid, outlier
//! removal, normals, table-plane RANSAC, Euclidean clustering, farthest-point sampling.
//!
//! All are deterministic: the same input (and seed) gives the same output in the same order, so
//! plans can be replayed exactly.

use std::cmp::Reverse;
use std::collections::{BinaryHeap, HashMap};

use nalgebra::{Matrix3, Point3, SymmetricEigen, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::index::PointIndex;

/// The points inside the axis-aligned box `[min, max]` (bounds included), in input order.
pub fn crop_box(points: &[Point3<f64>], min: &Point3<f64>, max: &Point3<f64>) -> Vec<Point3<f64>> {
    points
        .iter()
        .filter(|p| (0..3).all(|i| p[i] >= min[i] && p[i] <= max[i]))
        .copied()
        .collect()
}

/// One point per occupied cubic voxel of edge `voxel` (voxels aligned to the origin): the
/// centroid of the points in it. Voxels come out in the order their first point comes in.
/// Points are expected finite (as `read_cloud` and `decode_points` return them).
///
/// # Panics
/// If `voxel` is not positive and finite.
pub fn voxel_downsample(points: &[Point3<f64>], voxel: f64) -> Vec<Point3<f64>> {
    assert!(
        voxel > 0.0 && voxel.is_finite(),
        "voxel_downsample: voxel size must be positive, got {voxel}"
    );
    let mut slot_of_voxel: HashMap<[i64; 3], usize> = HashMap::new();
    let mut sums: Vec<(Vector3<f64>, usize)> = Vec::new();
    for p in points {
        let key = [0, 1, 2].map(|i| (p[i] / voxel).floor() as i64);
        let slot = *slot_of_voxel.entry(key).or_insert_with(|| {
            sums.push((Vector3::zeros(), 0));
            sums.len() - 1
        });
        sums[slot].0 += p.coords;
        sums[slot].1 += 1;
    }
    sums.into_iter()
        .map(|(sum, n)| Point3::from(sum / n as f64))
        .collect()
}

/// One point's index per occupied cubic voxel of edge `voxel` (voxels aligned to the origin):
/// the point nearest the voxel's centre, ties to the lower index. Ascending. An even subset of
/// the cloud's own points (with their normals), as dense as the voxel asks.
///
/// # Panics
/// If `voxel` is not positive and finite.
pub fn voxel_downsample_indices(points: &[Point3<f64>], voxel: f64) -> Vec<usize> {
    assert!(
        voxel > 0.0 && voxel.is_finite(),
        "voxel_downsample_indices: voxel size must be positive, got {voxel}"
    );
    let mut best: HashMap<[i64; 3], (f64, usize)> = HashMap::new();
    for (i, p) in points.iter().enumerate() {
        let key = [0, 1, 2].map(|k| (p[k] / voxel).floor() as i64);
        let centre = Vector3::from(key.map(|c| (c as f64 + 0.5) * voxel));
        let d = (p.coords - centre).norm_squared();
        best.entry(key)
            .and_modify(|b| {
                if d < b.0 {
                    *b = (d, i);
                }
            })
            .or_insert((d, i));
    }
    let mut out: Vec<usize> = best.into_values().map(|(_, i)| i).collect();
    out.sort_unstable();
    out
}

/// Indices of the points whose mean distance to their `k` nearest neighbours is at most
/// `std_ratio` standard deviations above the mean of that distance over the cloud (PCL's
/// statistical outlier filter), ascending.
pub fn statistical_inliers(points: &[Point3<f64>], k: usize, std_ratio: f64) -> Vec<usize> {
    if points.len() < 2 || k == 0 {
        return (0..points.len()).collect();
    }
    let index = PointIndex::new(points);
    let mean_distances: Vec<f64> = points
        .iter()
        .enumerate()
        .map(|(i, p)| {
            // Ask for one more: the point finds itself (or a duplicate of itself) first.
            let neighbours: Vec<usize> = index
                .knn(p, k + 1)
                .into_iter()
                .filter(|&j| j != i)
                .take(k)
                .collect();
            neighbours.iter().map(|&j| (points[j] - p).norm()).sum::<f64>() / neighbours.len() as f64
        })
        .collect();
    let n = mean_distances.len() as f64;
    let mean = mean_distances.iter().sum::<f64>() / n;
    let std = (mean_distances.iter().map(|d| (d - mean).powi(2)).sum::<f64>() / n).sqrt();
    let limit = mean + std_ratio * std;
    (0..points.len())
        .filter(|&i| mean_distances[i] <= limit)
        .collect()
}

/// The points `statistical_inliers` keeps, in input order.
pub fn remove_statistical_outliers(points: &[Point3<f64>], k: usize, std_ratio: f64) -> Vec<Point3<f64>> {
    statistical_inliers(points, k, std_ratio)
        .into_iter()
        .map(|i| points[i])
        .collect()
}

/// The points whose indices are not in `indices`, in input order (e.g. a cloud without the
/// inliers of its table plane).
pub fn remove_indices(points: &[Point3<f64>], indices: &[usize]) -> Vec<Point3<f64>> {
    let mut removed = vec![false; points.len()];
    for &i in indices {
        if let Some(r) = removed.get_mut(i) {
            *r = true;
        }
    }
    points
        .iter()
        .zip(removed)
        .filter(|(_, r)| !r)
        .map(|(p, _)| *p)
        .collect()
}

/// The mean of the points, `None` for none.
pub(crate) fn centroid(points: impl Iterator<Item = Point3<f64>>) -> Option<Point3<f64>> {
    let (sum, n) = points.fold((Vector3::zeros(), 0usize), |(s, n), p| (s + p.coords, n + 1));
    (n > 0).then(|| Point3::from(sum / n as f64))
}

/// Least-squares plane through points: their centroid and the unit direction of least spread
/// (`None` when fewer than three points or all coincide, so that no direction is least).
fn fit_plane(points: impl Iterator<Item = Point3<f64>> + Clone) -> Option<(Point3<f64>, Vector3<f64>)> {
    let c = centroid(points.clone())?;
    let mut covariance = Matrix3::zeros();
    let mut n = 0;
    for p in points {
        let d = p - c;
        covariance += d * d.transpose();
        n += 1;
    }
    if n < 3 {
        return None;
    }
    let eigen = SymmetricEigen::new(covariance);
    let largest = eigen.eigenvalues.max();
    if largest <= 0.0 || !largest.is_finite() {
        return None;
    }
    let smallest = eigen.eigenvalues.imin();
    let normal = eigen.eigenvectors.column(smallest).into_owned();
    let norm = normal.norm();
    (norm > 0.0).then(|| (c, normal / norm))
}

/// Unit normals by PCA of each point's `k` nearest neighbours (itself included; at least 3),
/// oriented outward.
///
/// Orientation is Hoppe et al.'s: a sign is propagated along a minimum spanning tree of the
/// neighbour graph weighted by `1 - |n_i . n_j|`, so it travels across flat regions first and
/// crosses sharp edges last. Each connected part of the graph starts from its point farthest
/// from the cloud's centroid, facing away from it, and is flipped as a whole if afterwards most
/// of its normals face the centroid. Points whose neighbourhood has no plane (fewer than three
/// distinct points) get the direction from the centroid to them.
pub fn estimate_normals(points: &[Point3<f64>], k: usize) -> Vec<Vector3<f64>> {
    let n = points.len();
    let Some(center) = centroid(points.iter().copied()) else {
        return Vec::new();
    };
    let index = PointIndex::new(points);
    let k = k.max(3).min(n);
    let neighbours: Vec<Vec<usize>> = points.iter().map(|p| index.knn(p, k)).collect();
    let mut normals: Vec<Vector3<f64>> = neighbours
        .iter()
        .enumerate()
        .map(|(i, near)| {
            fit_plane(near.iter().map(|&j| points[j]))
                .map_or_else(|| away_from(&center, &points[i]), |(_, normal)| normal)
        })
        .collect();
    let graph = symmetric_neighbours(&neighbours);
    let mut by_distance_from_center: Vec<usize> = (0..n).collect();
    by_distance_from_center.sort_by(|&a, &b| {
        (points[b] - center)
            .norm_squared()
            .total_cmp(&(points[a] - center).norm_squared())
            .then(a.cmp(&b))
    });
    let mut oriented = vec![false; n];
    for &seed in &by_distance_from_center {
        if oriented[seed] {
            continue;
        }
        if normals[seed].dot(&away_from(&center, &points[seed])) < 0.0 {
            normals[seed] = -normals[seed];
        }
        let component = orient_from(seed, &graph, &mut normals, &mut oriented);
        let outward = component
            .iter()
            .filter(|&&i| normals[i].dot(&(points[i] - center)) > 0.0)
            .count();
        if 2 * outward < component.len() {
            for &i in &component {
                normals[i] = -normals[i];
            }
        }
    }
    normals
}

/// The unit direction from `center` to `p` (+z when they coincide).
fn away_from(center: &Point3<f64>, p: &Point3<f64>) -> Vector3<f64> {
    let d = p - center;
    if d.norm() > 0.0 {
        d.normalize()
    } else {
        Vector3::z()
    }
}

/// The neighbour relation made symmetric: j near i or i near j.
fn symmetric_neighbours(neighbours: &[Vec<usize>]) -> Vec<Vec<usize>> {
    let mut graph: Vec<Vec<usize>> = neighbours.to_vec();
    for (i, near) in neighbours.iter().enumerate() {
        for &j in near {
            if j != i {
                graph[j].push(i);
            }
        }
    }
    graph
}

/// Propagates `seed`'s normal sign over the minimum spanning tree of its connected part of
/// `graph` (weights `1 - |n_i . n_j|`), marking its points `oriented`; returns them in the
/// order they were reached.
fn orient_from(
    seed: usize,
    graph: &[Vec<usize>],
    normals: &mut [Vector3<f64>],
    oriented: &mut [bool],
) -> Vec<usize> {
    // Prim's algorithm; weights are in [0, 1], where the bits of an f64 order as the values
    // do, which gives the heap an exact integer key.
    let mut component = Vec::new();
    let mut heap = BinaryHeap::new();
    heap.push(Reverse((0u64, seed, seed)));
    while let Some(Reverse((_, node, parent))) = heap.pop() {
        if oriented[node] {
            continue;
        }
        if normals[node].dot(&normals[parent]) < 0.0 {
            normals[node] = -normals[node];
        }
        oriented[node] = true;
        component.push(node);
        for &next in &graph[node] {
            if !oriented[next] {
                let weight = (1.0 - normals[node].dot(&normals[next]).abs()).max(0.0);
                heap.push(Reverse((weight.to_bits(), next, node)));
            }
        }
    }
    component
}

/// Flips each normal that faces away from `viewpoint` (a camera's optical centre): a surface a
/// camera sees faces the camera.
pub fn orient_towards(points: &[Point3<f64>], normals: &mut [Vector3<f64>], viewpoint: &Point3<f64>) {
    for (p, n) in points.iter().zip(normals.iter_mut()) {
        if n.dot(&(viewpoint - p)) < 0.0 {
            *n = -*n;
        }
    }
}

/// A plane `normal . p + offset = 0` and the points near it.
#[derive(Debug, Clone, PartialEq)]
pub struct PlaneFit {
    /// Unit normal, signed so that its z component is positive (for a table: pointing up); a
    /// vertical plane's normal has positive y, or positive x if it is also perpendicular to y.
    pub normal: Vector3<f64>,
    /// Minus the distance from the origin along `normal`.
    pub offset: f64,
    /// Indices of the points within the threshold of the plane, ascending.
    pub inliers: Vec<usize>,
}

impl PlaneFit {
    /// Signed distance of `p` from the plane, positive on the side the normal points to.
    pub fn signed_distance(&self, p: &Point3<f64>) -> f64 {
        self.normal.dot(&p.coords) + self.offset
    }
}

fn canonical_sign(normal: Vector3<f64>) -> Vector3<f64> {
    let first_nonzero = [normal.z, normal.y, normal.x]
        .into_iter()
        .find(|c| *c != 0.0)
        .unwrap_or(0.0);
    if first_nonzero < 0.0 {
        -normal
    } else {
        normal
    }
}

fn plane_inliers(points: &[Point3<f64>], normal: &Vector3<f64>, offset: f64, threshold: f64) -> Vec<usize> {
    (0..points.len())
        .filter(|&i| (normal.dot(&points[i].coords) + offset).abs() <= threshold)
        .collect()
}

/// The dominant plane by RANSAC: `iterations` planes through three random points (ChaCha8
/// seeded with `seed`), the one with most points within `threshold` wins, then it is refitted
/// by least squares to those inliers and its inliers are taken again.
///
/// `None` when fewer than three points, or every sample was degenerate (collinear points).
pub fn segment_plane(
    points: &[Point3<f64>],
    threshold: f64,
    iterations: usize,
    seed: u64,
) -> Option<PlaneFit> {
    let n = points.len();
    if n < 3 {
        return None;
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut best: Option<(usize, Vector3<f64>, f64)> = None;
    for _ in 0..iterations {
        let a = rng.random_range(0..n);
        let mut b = rng.random_range(0..n - 1);
        if b >= a {
            b += 1;
        }
        let mut c = rng.random_range(0..n - 2);
        for taken in [a.min(b), a.max(b)] {
            if c >= taken {
                c += 1;
            }
        }
        let cross = (points[b] - points[a]).cross(&(points[c] - points[a]));
        let norm = cross.norm();
        if norm.is_nan() || norm <= 1e-12 {
            continue;
        }
        let normal = cross / norm;
        let offset = -normal.dot(&points[a].coords);
        let count = points
            .iter()
            .filter(|p| (normal.dot(&p.coords) + offset).abs() <= threshold)
            .count();
        if best.is_none_or(|(best_count, _, _)| count > best_count) {
            best = Some((count, normal, offset));
        }
    }
    let (_, normal, offset) = best?;
    let ransac_inliers = plane_inliers(points, &normal, offset, threshold);
    let (normal, offset) = match fit_plane(ransac_inliers.iter().map(|&i| points[i])) {
        Some((c, refit)) => (refit, -refit.dot(&c.coords)),
        None => (normal, offset),
    };
    let signed = canonical_sign(normal);
    let offset = if signed == normal { offset } else { -offset };
    let inliers = plane_inliers(points, &signed, offset, threshold);
    Some(PlaneFit {
        normal: signed,
        offset,
        inliers,
    })
}

/// Groups of points connected by steps of at most `tolerance`, each with at least `min_size`
/// points: indices ascending within a group, groups largest first (ties: lowest first index).
pub fn euclidean_clusters(points: &[Point3<f64>], tolerance: f64, min_size: usize) -> Vec<Vec<usize>> {
    let mut clusters: Vec<Vec<usize>> = linked_groups(points, tolerance, |_, _| true)
        .into_iter()
        .filter(|c| c.len() >= min_size)
        .collect();
    // Stable sort: equal sizes keep the order of their first index.
    clusters.sort_by_key(|c| Reverse(c.len()));
    clusters
}

/// The groups of points joined by chains of neighbours within `tolerance` of each other for
/// which `linked(i, j)` holds (flood fill from the lowest index not yet grouped). Each group
/// lists its indices in ascending order; groups come in the order of their lowest index.
pub fn linked_groups(
    points: &[Point3<f64>],
    tolerance: f64,
    linked: impl Fn(usize, usize) -> bool,
) -> Vec<Vec<usize>> {
    let index = PointIndex::new(points);
    let mut assigned = vec![false; points.len()];
    let mut groups = Vec::new();
    for start in 0..points.len() {
        if assigned[start] {
            continue;
        }
        assigned[start] = true;
        let mut group = vec![start];
        let mut frontier = 0;
        while frontier < group.len() {
            let here = group[frontier];
            frontier += 1;
            // Any order: the group is sorted at the end.
            for next in index.within_any_order(&points[here], tolerance) {
                if !assigned[next] && linked(here, next) {
                    assigned[next] = true;
                    group.push(next);
                }
            }
        }
        group.sort_unstable();
        groups.push(group);
    }
    groups
}

/// `n` indices (all, when fewer points) chosen greedily so that each is the point farthest from
/// those chosen before, starting from `first`; ties go to the lowest index.
///
/// # Panics
/// If `first` is not an index of `points` while points and `n` are non-zero.
pub fn farthest_point_sampling(points: &[Point3<f64>], n: usize, first: usize) -> Vec<usize> {
    let n = n.min(points.len());
    if n == 0 {
        return Vec::new();
    }
    assert!(
        first < points.len(),
        "farthest_point_sampling: first = {first} but only {} points",
        points.len()
    );
    let mut chosen = Vec::with_capacity(n);
    let mut distance_to_chosen = vec![f64::INFINITY; points.len()];
    let mut next = first;
    while chosen.len() < n {
        chosen.push(next);
        let newest = points[next];
        let mut farthest = (f64::NEG_INFINITY, 0usize);
        for (i, d) in distance_to_chosen.iter_mut().enumerate() {
            *d = d.min((points[i] - newest).norm_squared());
            if *d > farthest.0 {
                farthest = (*d, i);
            }
        }
        next = farthest.1;
    }
    chosen
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Roughly uniform points on a sphere (Fibonacci lattice).
    fn sphere(center: Point3<f64>, radius: f64, n: usize) -> Vec<Point3<f64>> {
        let golden = std::f64::consts::PI * (3.0 - 5f64.sqrt());
        (0..n)
            .map(|i| {
                let z = 1.0 - 2.0 * (i as f64 + 0.5) / n as f64;
                let r = (1.0 - z * z).sqrt();
                let phi = golden * i as f64;
                center + radius * Vector3::new(r * phi.cos(), r * phi.sin(), z)
            })
            .collect()
    }

    /// A grid of points on the axis-aligned box surface [min, max], spacing about `step`.
    fn box_surface(min: Point3<f64>, max: Point3<f64>, step: f64) -> Vec<Point3<f64>> {
        let mut points = Vec::new();
        let count = |a: f64, b: f64| ((b - a) / step).round().max(1.0) as usize;
        let (nx, ny, nz) = (count(min.x, max.x), count(min.y, max.y), count(min.z, max.z));
        for i in 0..=nx {
            for j in 0..=ny {
                for k in 0..=nz {
                    let on_surface = i == 0 || i == nx || j == 0 || j == ny || k == 0 || k == nz;
                    if on_surface {
                        let t = |lo: f64, hi: f64, s: usize, m: usize| lo + (hi - lo) * s as f64 / m as f64;
                        points.push(Point3::new(
                            t(min.x, max.x, i, nx),
                            t(min.y, max.y, j, ny),
                            t(min.z, max.z, k, nz),
                        ));
                    }
                }
            }
        }
        points
    }

    /// A grid on the plane z = 0 over [-half, half]^2.
    fn table(half: f64, step: f64) -> Vec<Point3<f64>> {
        let m = (2.0 * half / step).round() as i64;
        let mut points = Vec::new();
        for i in 0..=m {
            for j in 0..=m {
                points.push(Point3::new(-half + i as f64 * step, -half + j as f64 * step, 0.0));
            }
        }
        points
    }

    #[test]
    fn crop_box_keeps_inside_and_bounds() {
        let points = vec![
            Point3::new(0.0, 0.0, 0.0),
            Point3::new(1.0, 1.0, 1.0),
            Point3::new(1.0, 1.0, 1.01),
        ];
        let kept = crop_box(&points, &Point3::new(0.0, 0.0, 0.0), &Point3::new(1.0, 1.0, 1.0));
        assert_eq!(kept, points[..2].to_vec());
    }

    #[test]
    fn voxel_downsample_counts_and_centroids() {
        // A 10 x 10 x 10 grid of step 1 cm in 2 cm voxels: 5^3 voxels of 8 points each.
        let mut points = Vec::new();
        for i in 0..10 {
            for j in 0..10 {
                for k in 0..10 {
                    points.push(Point3::new(i as f64, j as f64, k as f64) * 0.01 + Vector3::repeat(0.001));
                }
            }
        }
        let down = voxel_downsample(&points, 0.02);
        assert_eq!(down.len(), 125);
        // First voxel seen is the one at the origin; its centroid is the mean of 0.001 and 0.011.
        assert!((down[0] - Point3::new(0.006, 0.006, 0.006)).norm() < 1e-12);
        // Deterministic order: a second run gives the same output exactly.
        assert_eq!(voxel_downsample(&points, 0.02), down);
        assert_eq!(voxel_downsample(&points, 1.0).len(), 1);
    }

    #[test]
    fn statistical_outliers_are_removed() {
        let mut points = sphere(Point3::origin(), 0.05, 500);
        points.push(Point3::new(0.5, 0.0, 0.0));
        points.push(Point3::new(0.0, -0.4, 0.3));
        let kept = statistical_inliers(&points, 8, 2.0);
        assert!(!kept.contains(&500) && !kept.contains(&501), "outliers kept");
        assert!(
            kept.len() >= 490,
            "removed too many sphere points: kept {}",
            kept.len()
        );
        assert_eq!(remove_statistical_outliers(&points, 8, 2.0).len(), kept.len());
    }

    #[test]
    fn sphere_normals_all_point_outward() {
        let center = Point3::new(0.3, -0.2, 0.5);
        let points = sphere(center, 0.04, 800);
        let normals = estimate_normals(&points, 12);
        for (p, n) in points.iter().zip(&normals) {
            assert!((n.norm() - 1.0).abs() < 1e-9);
            let radial = (p - center).normalize();
            assert!(n.dot(&radial) > 0.9, "normal {n} at {p} is not outward");
        }
    }

    #[test]
    fn box_normals_point_out_of_each_face() {
        let (min, max) = (Point3::new(0.0, 0.0, 0.0), Point3::new(0.12, 0.06, 0.03));
        let points = box_surface(min, max, 0.005);
        let normals = estimate_normals(&points, 10);
        let center = Point3::from((min.coords + max.coords) / 2.0);
        // Away from edges the normal is the face's: count points on a face interior whose normal
        // agrees with it.
        let mut interior = 0;
        let mut agree = 0;
        for (p, n) in points.iter().zip(&normals) {
            let margin = 0.006;
            let faces: Vec<Vector3<f64>> = (0..3)
                .flat_map(|i| {
                    let mut out = Vec::new();
                    if (p[i] - min[i]).abs() < 1e-9 {
                        out.push(-Vector3::ith(i, 1.0));
                    }
                    if (p[i] - max[i]).abs() < 1e-9 {
                        out.push(Vector3::ith(i, 1.0));
                    }
                    out
                })
                .collect();
            let near_edge = (0..3)
                .filter(|&i| p[i] - min[i] < margin || max[i] - p[i] < margin)
                .count()
                > 1;
            if faces.len() == 1 && !near_edge {
                interior += 1;
                if n.dot(&faces[0]) > 0.95 {
                    agree += 1;
                }
            }
            assert!(
                n.dot(&(p - center)) > -1e-9 || near_edge,
                "inward normal {n} at {p}"
            );
        }
        assert!(interior > 100);
        assert_eq!(agree, interior);
    }

    #[test]
    fn orient_towards_faces_the_camera() {
        let points = table(0.1, 0.02);
        let mut normals = vec![-Vector3::z(); points.len()];
        normals[3] = Vector3::z();
        orient_towards(&points, &mut normals, &Point3::new(0.0, 0.0, 1.0));
        assert!(normals.iter().all(|n| *n == Vector3::z()));
    }

    #[test]
    fn plane_plus_box_plane_removed_box_is_one_cluster() {
        let mut points = table(0.3, 0.01);
        let plane_count = points.len();
        let object = box_surface(
            Point3::new(-0.05, -0.03, 0.01),
            Point3::new(0.05, 0.03, 0.09),
            0.005,
        );
        let object_count = object.len();
        points.extend(object);
        // A little out-of-plane noise on the table, well inside the threshold.
        for (i, p) in points.iter_mut().take(plane_count).enumerate() {
            p.z += 0.001 * ((i * 7919 % 13) as f64 / 13.0 - 0.5);
        }

        let plane = segment_plane(&points, 0.004, 200, 7).expect("plane found");
        assert!(
            (plane.normal - Vector3::z()).norm() < 1e-3,
            "normal {}",
            plane.normal
        );
        assert!(plane.offset.abs() < 1e-3, "offset {}", plane.offset);
        assert_eq!(plane.inliers, (0..plane_count).collect::<Vec<_>>());
        assert!(plane.signed_distance(&Point3::new(0.0, 0.0, 0.05)) > 0.0);
        // Same seed, same answer.
        assert_eq!(segment_plane(&points, 0.004, 200, 7), Some(plane.clone()));

        let rest = remove_indices(&points, &plane.inliers);
        assert_eq!(rest.len(), object_count);
        let clusters = euclidean_clusters(&rest, 0.008, 10);
        assert_eq!(clusters.len(), 1);
        assert_eq!(clusters[0].len(), object_count);
    }

    #[test]
    fn clusters_are_largest_first_and_small_ones_dropped() {
        let mut points = sphere(Point3::new(1.0, 0.0, 0.0), 0.02, 50);
        points.extend(sphere(Point3::new(0.0, 0.0, 0.0), 0.03, 200));
        points.push(Point3::new(5.0, 5.0, 5.0));
        let clusters = euclidean_clusters(&points, 0.01, 2);
        assert_eq!(clusters.len(), 2);
        assert_eq!(clusters[0], (50..250).collect::<Vec<_>>());
        assert_eq!(clusters[1], (0..50).collect::<Vec<_>>());
    }

    #[test]
    fn segment_plane_needs_three_non_collinear_points() {
        assert_eq!(
            segment_plane(&[Point3::origin(), Point3::new(1.0, 0.0, 0.0)], 0.01, 10, 0),
            None
        );
        let line: Vec<Point3<f64>> = (0..10).map(|i| Point3::new(i as f64, 0.0, 0.0)).collect();
        assert_eq!(segment_plane(&line, 0.01, 50, 0), None);
    }

    #[test]
    fn farthest_point_sampling_spreads() {
        // Corners of a cube plus a dense cluster at its centre: FPS must pick the corners first.
        let mut points: Vec<Point3<f64>> = sphere(Point3::new(0.5, 0.5, 0.5), 0.01, 100);
        for corner in 0..8 {
            points.push(Point3::new(
                (corner & 1) as f64,
                ((corner >> 1) & 1) as f64,
                ((corner >> 2) & 1) as f64,
            ));
        }
        let chosen = farthest_point_sampling(&points, 8, 100);
        let mut sorted = chosen.clone();
        sorted.sort_unstable();
        assert_eq!(sorted, (100..108).collect::<Vec<_>>());
        assert_eq!(chosen[1], 107, "the opposite corner comes second");
        // Asking for more than there are gives every index once.
        let all = farthest_point_sampling(&points, 1000, 0);
        let mut all_sorted = all.clone();
        all_sorted.sort_unstable();
        assert_eq!(all_sorted, (0..points.len()).collect::<Vec<_>>());
        assert!(farthest_point_sampling(&points, 0, 0).is_empty());
    }

    #[test]
    fn farthest_point_sampling_min_gap_beats_random_on_a_sphere() {
        let points = sphere(Point3::origin(), 1.0, 2000);
        let chosen = farthest_point_sampling(&points, 32, 0);
        let min_gap = |idx: &[usize]| {
            let mut best = f64::INFINITY;
            for (a, &i) in idx.iter().enumerate() {
                for &j in &idx[a + 1..] {
                    best = best.min((points[i] - points[j]).norm());
                }
            }
            best
        };
        // 32 points spread evenly on a unit sphere are about 0.6 apart; the first 32 lattice
        // points (a polar cap) are much closer together.
        let fps_gap = min_gap(&chosen);
        assert!(fps_gap > 0.45, "fps min gap {fps_gap}");
        assert!(fps_gap > 3.0 * min_gap(&(0..32).collect::<Vec<_>>()));
    }
}
