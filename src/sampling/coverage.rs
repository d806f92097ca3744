//! Coverage of a candidate set: which candidates make one feature of the object (a handle, a
//! stretch of rim, an edge), and a budget shared out over the features so that a thin part keeps
//! its share however small it is next to the rest.
//!
//! A global farthest-point cap spreads candidates by area: a handle that is 3 % of the surface
//! keeps about 3 % of the budget, a few grasps, and pairing and reachability then remove them.
//! Here every feature first gets as many as it has, up to an equal share (water filling), and
//! farthest-point sampling spreads each feature's share over it.

use nalgebra::{Point3, Vector3};

use crate::cloud::filters::{farthest_point_sampling, linked_groups};

/// How alike two candidates must be to belong to one feature.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FeatureLink {
    /// Farthest two neighbouring candidates' centres lie apart, m.
    pub distance: f64,
    /// Smallest |cos| of the angle between their closing axes (either sign).
    pub min_axis_cos: f64,
    /// Largest difference of their jaw widths, m.
    pub max_width_difference: f64,
}

impl Default for FeatureLink {
    fn default() -> Self {
        FeatureLink {
            distance: 0.015,
            // 30 degrees: the facets of a round handle, the flare of a pot's wall.
            min_axis_cos: 0.866,
            max_width_difference: 0.005,
        }
    }
}

/// One candidate's place, closing axis (unit) and jaw width, as the grouping sees it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Candidate {
    /// Midpoint between the jaws, in the cloud's frame.
    pub centre: Point3<f64>,
    /// Closing axis, unit; a grasp and its flip (opposite axis) agree.
    pub axis: Vector3<f64>,
    /// Jaw opening at contact, m.
    pub width: f64,
}

/// Groups `candidates` into features: flood fill over centres within `link.distance` of each
/// other whose axes and widths agree. Each feature lists its members in ascending order;
/// features come in the order of their lowest member.
pub fn features(candidates: &[Candidate], link: &FeatureLink) -> Vec<Vec<usize>> {
    let centres: Vec<Point3<f64>> = candidates.iter().map(|c| c.centre).collect();
    linked_groups(&centres, link.distance, |i, j| {
        let (a, b) = (&candidates[i], &candidates[j]);
        a.axis.dot(&b.axis).abs() >= link.min_axis_cos
            && (a.width - b.width).abs() <= link.max_width_difference
    })
}

/// Shares `budget` over groups of `sizes`: each gets min(size, level), the level as high as the
/// budget allows; what rounding leaves goes to the largest groups first.
pub fn quotas(sizes: &[usize], budget: usize) -> Vec<usize> {
    let total: usize = sizes.iter().sum();
    if total <= budget {
        return sizes.to_vec();
    }
    // The highest level whose filled total stays within the budget (binary search: the total
    // grows with the level).
    let filled = |level: usize| sizes.iter().map(|&s| s.min(level)).sum::<usize>();
    let (mut lo, mut hi) = (0usize, sizes.iter().copied().max().unwrap_or(0));
    while lo < hi {
        let mid = lo + (hi - lo).div_ceil(2);
        if filled(mid) <= budget {
            lo = mid;
        } else {
            hi = mid - 1;
        }
    }
    let mut out: Vec<usize> = sizes.iter().map(|&s| s.min(lo)).collect();
    let mut left = budget - filled(lo);
    let mut order: Vec<usize> = (0..sizes.len()).filter(|&k| sizes[k] > lo).collect();
    order.sort_by_key(|&k| std::cmp::Reverse(sizes[k]));
    for k in order {
        if left == 0 {
            break;
        }
        out[k] += 1;
        left -= 1;
    }
    out
}

/// At most `budget` indices into `keys`, spread over `features` (groups of indices into `keys`):
/// each feature's quota ([`quotas`]) chosen by farthest-point sampling over its members' keys,
/// starting from its first member. Ascending order.
pub fn cover(keys: &[Point3<f64>], features: &[Vec<usize>], budget: usize) -> Vec<usize> {
    let sizes: Vec<usize> = features.iter().map(Vec::len).collect();
    let mut out = Vec::with_capacity(budget.min(keys.len()));
    for (feature, quota) in features.iter().zip(quotas(&sizes, budget)) {
        if quota == feature.len() {
            out.extend_from_slice(feature);
            continue;
        }
        let own: Vec<Point3<f64>> = feature.iter().map(|&i| keys[i]).collect();
        out.extend(
            farthest_point_sampling(&own, quota, 0)
                .into_iter()
                .map(|k| feature[k]),
        );
    }
    out.sort_unstable();
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn candidate(x: f64, axis: Vector3<f64>, width: f64) -> Candidate {
        Candidate {
            centre: Point3::new(x, 0.0, 0.0),
            axis,
            width,
        }
    }

    #[test]
    fn quotas_fill_small_groups_and_share_the_rest_evenly() {
        assert_eq!(quotas(&[3, 100, 50], 200), vec![3, 100, 50]);
        let q = quotas(&[3, 100, 50], 60);
        assert_eq!(q.iter().sum::<usize>(), 60);
        assert_eq!(q[0], 3);
        assert!((q[1] as i64 - q[2] as i64).abs() <= 1, "{q:?}");
        assert_eq!(quotas(&[10, 10], 5).iter().sum::<usize>(), 5);
        assert_eq!(quotas(&[], 5), Vec::<usize>::new());
    }

    #[test]
    fn features_split_on_distance_axis_and_width() {
        let y = Vector3::y();
        let tilted = Vector3::new(0.0, 1.0, 1.0).normalize();
        let c = [
            candidate(0.0, y, 0.01),
            candidate(0.01, -y, 0.012), // same feature: sign of the axis does not matter
            candidate(0.02, tilted, 0.01), // 45 degrees off: another feature
            candidate(0.1, y, 0.01),    // too far
            candidate(0.11, y, 0.03),   // another width
        ];
        let f = features(&c, &FeatureLink::default());
        assert_eq!(f, vec![vec![0, 1], vec![2], vec![3], vec![4]]);
    }

    #[test]
    fn a_thin_feature_keeps_its_candidates_under_a_tight_budget() {
        // A 2-candidate handle beside a 1000-candidate wall: a global cap of 20 by area would
        // keep the handle's share (0.2 %) at nothing; the cover keeps both of its candidates.
        let mut keys: Vec<Point3<f64>> = (0..1000)
            .map(|k| Point3::new((k % 40) as f64 * 0.01, (k / 40) as f64 * 0.01, 0.0))
            .collect();
        keys.push(Point3::new(2.0, 0.0, 0.0));
        keys.push(Point3::new(2.01, 0.0, 0.0));
        let wall: Vec<usize> = (0..1000).collect();
        let chosen = cover(&keys, &[wall, vec![1000, 1001]], 20);
        assert_eq!(chosen.len(), 20);
        assert!(chosen.contains(&1000) && chosen.contains(&1001));
    }
}
