//! Nearest-neighbour queries over a fixed set of points (kiddo's immutable k-d tree, which stays
//! balanced for any input, duplicates and planar clouds included).

use std::num::NonZero;

use kiddo::{ImmutableKdTree, NearestNeighbour, SquaredEuclidean};
use nalgebra::Point3;

/// A k-d tree over points; queries answer with indices into the slice it was built from.
pub struct PointIndex {
    tree: ImmutableKdTree<f64, 3>,
    len: usize,
}

impl std::fmt::Debug for PointIndex {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("PointIndex").field("len", &self.len).finish()
    }
}

impl PointIndex {
    /// Builds the index over `points`.
    pub fn new(points: &[Point3<f64>]) -> Self {
        let coordinates: Vec<[f64; 3]> = points.iter().map(|p| [p.x, p.y, p.z]).collect();
        PointIndex {
            tree: ImmutableKdTree::new_from_slice(&coordinates),
            len: points.len(),
        }
    }

    /// Number of points indexed.
    pub fn len(&self) -> usize {
        self.len
    }

    /// True when no point is indexed.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// The closest point to `query`: its index and its (Euclidean) distance.
    ///
    /// # Panics
    /// If the index is empty: there is no nearest point to return.
    pub fn nearest(&self, query: &Point3<f64>) -> (usize, f64) {
        assert!(!self.is_empty(), "PointIndex::nearest on an empty index");
        let hit = self
            .tree
            .nearest_one::<SquaredEuclidean>(&[query.x, query.y, query.z]);
        (hit.item as usize, hit.distance.sqrt())
    }

    /// Indices of the `k` points closest to `query`, nearest first (all points when fewer than
    /// `k`). A query point that is itself indexed comes back as its own nearest neighbour.
    pub fn knn(&self, query: &Point3<f64>, k: usize) -> Vec<usize> {
        let Some(k) = NonZero::new(k.min(self.len)) else {
            return Vec::new();
        };
        self.tree
            .nearest_n::<SquaredEuclidean>(&[query.x, query.y, query.z], k)
            .into_iter()
            .map(|n| n.item as usize)
            .collect()
    }

    /// Indices of the points within `radius` (inclusive) of `query`, nearest first.
    pub fn within(&self, query: &Point3<f64>, radius: f64) -> Vec<usize> {
        self.query_within(query, radius, |tree, q, r2| {
            tree.within::<SquaredEuclidean>(q, r2)
        })
    }

    /// [`PointIndex::within`] in no particular order: for callers that look at every neighbour
    /// anyway (collision and contact searches), which then skip the sort.
    pub fn within_any_order(&self, query: &Point3<f64>, radius: f64) -> Vec<usize> {
        self.query_within(query, radius, |tree, q, r2| {
            tree.within_unsorted::<SquaredEuclidean>(q, r2)
        })
    }

    /// Runs a radius query (`squared radius`) and returns the points' indices; nothing for an
    /// empty index or a radius that is negative or NaN.
    fn query_within(
        &self,
        query: &Point3<f64>,
        radius: f64,
        run: impl FnOnce(&ImmutableKdTree<f64, 3>, &[f64; 3], f64) -> Vec<NearestNeighbour<f64, u64>>,
    ) -> Vec<usize> {
        if self.is_empty() || radius < 0.0 || radius.is_nan() {
            return Vec::new();
        }
        run(&self.tree, &[query.x, query.y, query.z], radius * radius)
            .into_iter()
            .map(|n| n.item as usize)
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn grid() -> Vec<Point3<f64>> {
        let mut points = Vec::new();
        for i in 0..10 {
            for j in 0..10 {
                points.push(Point3::new(i as f64 * 0.1, j as f64 * 0.1, 0.0));
            }
        }
        points
    }

    #[test]
    fn queries_agree_with_brute_force() {
        let points = grid();
        let index = PointIndex::new(&points);
        let query = Point3::new(0.33, 0.52, 0.05);
        let mut by_distance: Vec<usize> = (0..points.len()).collect();
        by_distance.sort_by(|&a, &b| (points[a] - query).norm().total_cmp(&(points[b] - query).norm()));

        let (nearest, distance) = index.nearest(&query);
        assert_eq!(nearest, by_distance[0]);
        assert!((distance - (points[nearest] - query).norm()).abs() < 1e-12);

        assert_eq!(index.knn(&query, 5), by_distance[..5].to_vec());
        assert_eq!(index.knn(&query, 500).len(), 100);
        assert!(index.knn(&query, 0).is_empty());

        let radius = 0.2;
        let expected: Vec<usize> = by_distance
            .iter()
            .copied()
            .filter(|&i| (points[i] - query).norm() <= radius)
            .collect();
        assert_eq!(index.within(&query, radius), expected);
        let (mut any, mut set) = (index.within_any_order(&query, radius), expected.clone());
        any.sort_unstable();
        set.sort_unstable();
        assert_eq!(any, set);
    }

    #[test]
    fn empty_index_answers_empty() {
        let index = PointIndex::new(&[]);
        assert!(index.is_empty());
        assert!(index.knn(&Point3::origin(), 3).is_empty());
        assert!(index.within(&Point3::origin(), 1.0).is_empty());
        assert!(index.within_any_order(&Point3::origin(), 1.0).is_empty());
    }

    #[test]
    fn duplicate_points_are_all_found() {
        let points = vec![Point3::new(1.0, 1.0, 1.0); 100];
        let index = PointIndex::new(&points);
        assert_eq!(index.within(&Point3::new(1.0, 1.0, 1.0), 0.0).len(), 100);
        assert_eq!(index.nearest(&Point3::origin()).1, 3f64.sqrt());
    }
}
