//! The voxel grid fusion works on: a cheap hash for voxel keys, the merged grid of several
//! cameras, and even thinning of a point list.

use std::collections::HashMap;
use std::hash::{BuildHasherDefault, Hasher};

use nalgebra::{Point3, Vector3};

/// A multiply-xorshift hash for voxel keys: the default SipHash costs more than the rest of
/// the voxel grid together, and voxel keys need no protection from adversarial collisions.
#[derive(Default)]
pub(super) struct VoxelHasher(u64);

impl Hasher for VoxelHasher {
    fn finish(&self) -> u64 {
        self.0
    }
    // `Hash for [i64; 3]` hands the three coordinates over as 24 bytes in one `write`: mixing
    // them a word at a time, not a byte at a time, made the hash 8x cheaper (it was the
    // largest single cost of fusion, ahead of the ICP's k-d tree).
    fn write(&mut self, bytes: &[u8]) {
        let mut words = bytes.chunks_exact(8);
        for word in &mut words {
            self.write_u64(u64::from_ne_bytes(word.try_into().expect("8 bytes")));
        }
        for &b in words.remainder() {
            self.write_u64(b as u64);
        }
    }
    fn write_u64(&mut self, v: u64) {
        self.0 = (self.0.rotate_left(5) ^ v).wrapping_mul(0x9E37_79B9_7F4A_7C15);
    }
    fn write_i64(&mut self, v: i64) {
        self.write_u64(v as u64);
    }
}

/// A map keyed by voxel, with the voxel hasher.
pub(super) type VoxelMap<V> = HashMap<[i64; 3], V, BuildHasherDefault<VoxelHasher>>;

/// The voxel of edge `voxel` that holds `p`.
pub(super) fn voxel_key(p: &Point3<f64>, voxel: f64) -> [i64; 3] {
    [
        (p.x / voxel).floor() as i64,
        (p.y / voxel).floor() as i64,
        (p.z / voxel).floor() as i64,
    ]
}

/// The merged voxel grid of several cameras' (downsampled) points: one centroid per voxel and
/// a bit mask of the cameras that put a point in it.
pub(super) fn merge_voxels(clouds: &[&[Point3<f64>]], voxel: f64) -> (Vec<Point3<f64>>, Vec<u32>) {
    let capacity = clouds.iter().map(|c| c.len()).sum();
    let mut slot_of: VoxelMap<usize> = VoxelMap::with_capacity_and_hasher(capacity, Default::default());
    let mut sums: Vec<(Vector3<f64>, u32, u32)> = Vec::with_capacity(capacity);
    for (camera, cloud) in clouds.iter().enumerate() {
        let bit = 1u32 << camera.min(31);
        // Camera points come in scan order, so neighbours often share a voxel: remembering the
        // last voxel skips most hash lookups.
        let mut last: Option<([i64; 3], usize)> = None;
        for p in *cloud {
            let key = voxel_key(p, voxel);
            let slot = match last {
                Some((k, slot)) if k == key => slot,
                _ => {
                    let slot = *slot_of.entry(key).or_insert_with(|| {
                        sums.push((Vector3::zeros(), 0, 0));
                        sums.len() - 1
                    });
                    last = Some((key, slot));
                    slot
                }
            };
            let s = &mut sums[slot];
            s.0 += p.coords;
            s.1 += 1;
            s.2 |= bit;
        }
    }
    sums.into_iter()
        .map(|(sum, n, mask)| (Point3::from(sum / n as f64), mask))
        .unzip()
}

/// One point per voxel (the centroid), like `filters::voxel_downsample` but with the cheaper
/// hash and the scan-order shortcut: this grid sees every camera point near the object.
pub(super) fn fast_voxel_downsample(points: &[Point3<f64>], voxel: f64) -> Vec<Point3<f64>> {
    merge_voxels(&[points], voxel).0
}

/// At most `count` of `points`, spread evenly along them (all of them when there are fewer). A
/// whole stride (every `len / count`-th point, rounded down) would keep up to twice `count`.
pub(super) fn thinned(points: &[Point3<f64>], count: usize) -> Vec<Point3<f64>> {
    let count = points.len().min(count);
    (0..count).map(|i| points[i * points.len() / count]).collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cloud::filters::voxel_downsample;

    #[test]
    fn merged_voxels_remember_their_cameras() {
        let a = vec![Point3::new(0.001, 0.001, 0.001), Point3::new(0.5, 0.5, 0.5)];
        let b = vec![Point3::new(0.003, 0.003, 0.003), Point3::new(-0.5, 0.0, 0.0)];
        let (points, masks) = merge_voxels(&[&a, &b], 0.01);
        assert_eq!(points.len(), 3);
        assert!((points[0] - Point3::new(0.002, 0.002, 0.002)).norm() < 1e-12);
        assert_eq!(masks, vec![0b11, 0b01, 0b10]);
    }

    #[test]
    fn thinning_keeps_at_most_the_count_spread_along_the_points() {
        let points: Vec<Point3<f64>> = (0..1900).map(|i| Point3::new(i as f64, 0.0, 0.0)).collect();
        // 1.9 times the count: a rounded-down stride of 1 would have kept all 1,900.
        let kept = thinned(&points, 1000);
        assert_eq!(kept.len(), 1000);
        assert_eq!(kept[0], points[0]);
        assert!(kept.windows(2).all(|w| (1.0..=2.0).contains(&(w[1].x - w[0].x))));
        assert!(kept[999].x >= 1897.0);
        assert_eq!(thinned(&points[..10], 1000), points[..10].to_vec());
        assert!(thinned(&points, 0).is_empty());
        assert!(thinned(&[], 10).is_empty());
    }

    #[test]
    fn fast_grid_matches_the_filters_grid() {
        let points: Vec<Point3<f64>> = (0..2000)
            .map(|i| {
                let t = i as f64 * 0.37;
                Point3::new(t.sin() * 0.3, t.cos() * 0.2, (t * 0.1).sin() * 0.1)
            })
            .collect();
        assert_eq!(
            fast_voxel_downsample(&points, 0.01),
            voxel_downsample(&points, 0.01)
        );
    }
}
