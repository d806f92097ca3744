//! Where the object stands, and each camera's voxel grid near it: the table elsewhere matters
//! to the table plane alone, which a thin sample of it gives.

use nalgebra::Point3;

use super::crop::CameraPoints;
use super::params::FusionParams;
use super::per_camera;
use super::table::{fit_table, Plane};
use super::voxels::{fast_voxel_downsample, thinned, voxel_key, VoxelMap};

/// An xy box (unbounded in z).
pub(super) type Region = (Point3<f64>, Point3<f64>);

/// Side of the xy cells [`object_region`] counts points in, m.
const REGION_CELL: f64 = 0.02;

/// How far above its table plane, in table thresholds, a camera's point must lie to mark where
/// the object stands ([`object_region`]): clear of the table's noise, below the 8 mm-and-up
/// walls of a tray.
const REGION_CLEARANCE: f64 = 2.0;

/// Points an xy cell needs to count as part of the object in [`object_region`]: depth noise
/// throws the odd table point well clear of the table, never several into one cell.
const REGION_MIN_POINTS: u32 = 4;

/// The xy box of what stands on the table, grown by `margin`: the cells holding at least
/// [`REGION_MIN_POINTS`] of the cameras' points that lie more than `clearance` above that
/// camera's table plane (every point above the table band counts). `None` when no cell does.
///
/// Objects lower than the table band (a 3.8 cm tray, a bar lying down) have no point above
/// it but the depth noise's: a box drawn around the high points alone was a box around a few
/// stray points, and every wall of the tray outside it was dropped (the test tray, seen from
/// 1 m at decimation 2, fused to 220 points of one corner).
fn object_region(cameras: &[CameraPoints], planes: &[Plane], clearance: f64, margin: f64) -> Option<Region> {
    // Columns of cells: every key's z is 0. The voxel grid's hasher, since every point above
    // the table band (most of a tall object's) passes through here on each fusion.
    let mut cells: VoxelMap<u32> = VoxelMap::default();
    for (camera, (normal, offset)) in cameras.iter().zip(planes) {
        let clear = camera
            .low
            .iter()
            .filter(|p| normal.dot(&p.coords) + offset > clearance);
        for p in camera.high.iter().chain(clear) {
            let [x, y, _] = voxel_key(p, REGION_CELL);
            *cells.entry([x, y, 0]).or_default() += 1;
        }
    }
    let (lo, hi) = cells.iter().filter(|(_, &n)| n >= REGION_MIN_POINTS).fold(
        None,
        |bounds: Option<([i64; 2], [i64; 2])>, (&[x, y, _], _)| {
            Some(match bounds {
                None => ([x, y], [x, y]),
                Some((lo, hi)) => ([lo[0].min(x), lo[1].min(y)], [hi[0].max(x), hi[1].max(y)]),
            })
        },
    )?;
    Some((
        Point3::new(
            lo[0] as f64 * REGION_CELL - margin,
            lo[1] as f64 * REGION_CELL - margin,
            f64::NEG_INFINITY,
        ),
        Point3::new(
            (hi[0] + 1) as f64 * REGION_CELL + margin,
            (hi[1] + 1) as f64 * REGION_CELL + margin,
            f64::INFINITY,
        ),
    ))
}

fn in_region(p: &Point3<f64>, region: &Option<Region>) -> bool {
    region
        .as_ref()
        .is_none_or(|(lo, hi)| p.x >= lo.x && p.x <= hi.x && p.y >= lo.y && p.y <= hi.y)
}

/// The camera's voxel grid near the object: every point above the table band and the low
/// points inside `region` (the object's foot and the table around it, which ICP uses).
fn object_voxels(camera: &CameraPoints, region: &Option<Region>, voxel: f64) -> Vec<Point3<f64>> {
    let near: Vec<Point3<f64>> = camera
        .high
        .iter()
        .chain(camera.low.iter().filter(|p| in_region(p, region)))
        .copied()
        .collect();
    fast_voxel_downsample(&near, voxel)
}

/// What fusion keeps of each camera once the object is found: a thin sample of its low points
/// with the table plane fitted to it, and its voxel grid near the object (`region`). ICP moves
/// the samples and the grids of the cameras it corrects.
pub(super) struct NearObject {
    /// Each camera's sample of its low points, for its table plane.
    pub(super) table_samples: Vec<Vec<Point3<f64>>>,
    /// Each camera's table plane, fitted to its sample before ICP.
    pub(super) planes: Vec<Plane>,
    /// The xy box of what stands on the table ([`object_region`]); `None` when nothing does.
    pub(super) region: Option<Region>,
    /// Each camera's voxel grid near the object ([`object_voxels`]).
    pub(super) voxels: Vec<Vec<Point3<f64>>>,
}

impl NearObject {
    /// Samples each camera's table, fits its plane, finds the object's region from the points
    /// clear of those planes and grids each camera near it (one thread per camera).
    pub(super) fn grid(cropped: &[CameraPoints], cfg: &FusionParams, voxel: f64) -> Self {
        let table_samples: Vec<Vec<Point3<f64>>> = cropped.iter().map(|c| thinned(&c.low, 3000)).collect();
        let planes: Vec<Plane> = table_samples.iter().map(|s| fit_table(s, cfg)).collect();
        let region = object_region(
            cropped,
            &planes,
            REGION_CLEARANCE * cfg.table_threshold,
            cfg.icp_region_margin,
        );
        let voxels = per_camera(cropped, |camera| object_voxels(camera, &region, voxel));
        NearObject {
            table_samples,
            planes,
            region,
            voxels,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector3;

    #[test]
    fn only_the_low_points_near_the_object_are_gridded() {
        let camera = CameraPoints {
            beyond: Vec::new(),
            high: (0..4).map(|k| Point3::new(0.006 * k as f64, 0.0, 0.2)).collect(),
            low: vec![Point3::new(0.05, 0.0, 0.0), Point3::new(0.5, 0.0, 0.0)],
            view_bounds: None,
        };
        let region = object_region(std::slice::from_ref(&camera), &[(Vector3::z(), 0.0)], 0.016, 0.1);
        let voxels = object_voxels(&camera, &region, 0.005);
        assert_eq!(voxels.len(), 5);
        assert!(voxels.iter().all(|p| p.x < 0.1));
    }

    #[test]
    fn an_object_lower_than_the_table_band_is_found_by_its_height_above_the_table() {
        // A tray's wall 3 cm high, under the 4 cm band, and one stray point above the band
        // far from it, as depth noise throws them; the table is 5 mm low in this camera.
        let plane = (Vector3::z(), 0.005);
        let wall: Vec<Point3<f64>> = (0..160)
            .map(|k| Point3::new(-0.2 + 0.0025 * k as f64, 0.105, 0.02))
            .collect();
        let table = [Point3::new(0.0, 0.15, -0.005), Point3::new(0.0, 0.45, -0.004)];
        let camera = CameraPoints {
            beyond: Vec::new(),
            high: vec![Point3::new(0.5, -0.5, 0.05)],
            low: wall.iter().chain(&table).copied().collect(),
            view_bounds: None,
        };
        let (lo, hi) = object_region(std::slice::from_ref(&camera), &[plane], 0.016, 0.1).unwrap();
        // The wall's cells, grown by the margin; the stray point's cell holds one point.
        assert!(
            (lo.x - (-0.20 - 0.1)).abs() < 1e-9 && (hi.x - (0.2 + 0.1)).abs() < 1e-9,
            "{lo} {hi}"
        );
        assert!(
            (lo.y - (0.10 - 0.1)).abs() < 1e-9 && (hi.y - (0.12 + 0.1)).abs() < 1e-9,
            "{lo} {hi}"
        );
        let voxels = object_voxels(&camera, &Some((lo, hi)), 0.005);
        assert!(voxels.iter().any(|p| (p - table[0]).norm() < 1e-9));
        assert!(voxels.iter().all(|p| (p - table[1]).norm() > 0.1));
        // Without a clear point, no region: every low point is kept.
        let bare = CameraPoints {
            low: table.to_vec(),
            high: Vec::new(),
            ..camera
        };
        assert!(object_region(std::slice::from_ref(&bare), &[plane], 0.016, 0.1).is_none());
    }
}
