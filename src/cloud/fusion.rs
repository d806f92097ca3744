//! Fusing the cameras' clouds into one object cloud in the world frame (docs/design.md's path):
//! to world by the extrinsics, crop to the workspace, voxel-downsample each camera near the
//! object, refine every camera after the first against the first by ICP (starting from the
//! table-plane alignment, with the table top and its edge faces in the overlap; falling back to
//! the extrinsics, with a warning, when ICP is not trusted), remove each camera's table plane,
//! merge, keep the object cluster, estimate normals.
//!
//! Speed comes from working on downsampled clouds as early as possible: only the crop sees
//! every camera point; the voxel grid sees the points above the table and the table near the
//! object; the table RANSAC sees a thin sample of the low points; ICP sees at most
//! `fusion.icp_max_points` camera2 points; clustering and normals use a hash grid over the
//! object's voxels. Normals are PCA within `fusion.normal_radius`, oriented towards the cameras
//! that saw each point (a camera sees a surface from outside), which is both faster and more
//! reliable on a partial view than a propagated orientation.

use serde::{Deserialize, Serialize};
use std::collections::HashMap;
use std::hash::{BuildHasherDefault, Hasher};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use nalgebra::{Point3, Vector3};

use super::filters::segment_plane;
#[cfg(test)]
use super::filters::{euclidean_clusters, voxel_downsample};
use super::icp::IcpConfig;
use super::icp::{icp_from, pca_normal, IcpRejection, IcpResult, IcpTarget};
use super::index::PointIndex;
use super::io::read_cloud;
use super::views::FreeSpaceConfig;
use super::views::{DepthView, FreeSpace, ViewBounds};
use super::{CloudError, ObjectCloud};
use crate::cell::CameraConfig;
use crate::cell::{CameraExtrinsics, Extrinsics};
use crate::cloud::prepare::CloudConfig;
use crate::geometry::BoxConfig;
use crate::geometry::Pose;

/// Fusing the two cameras' clouds into one object cloud (`cloud::fusion`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FusionConfig {
    /// Refine the second camera against the first by ICP (false: trust the extrinsics).
    pub refine: bool,
    /// Points lower than this above the world z = 0 plane are table candidates for RANSAC, m.
    pub table_band: f64,
    /// Points within this distance of the fitted table plane (or below it) are removed, m.
    pub table_threshold: f64,
    /// RANSAC planes tried for the table.
    pub table_iterations: usize,
    /// ICP uses the points within this margin (xy) of the first camera's object, m.
    pub icp_region_margin: f64,
    /// Object clustering: points closer than this are connected, m.
    pub cluster_tolerance: f64,
    /// Smallest cluster kept as the object, points.
    pub min_cluster_points: usize,
    /// Object normals: PCA of the fused points within this radius of each point, m (about a
    /// dozen 5 mm voxels on a surface).
    pub normal_radius: f64,
    /// Most camera2 points ICP matches (thinned evenly): a few thousand constrain a rigid
    /// motion as well as all of them, and ICP's time grows with the count.
    pub icp_max_points: usize,
    /// Point-to-plane ICP of camera2 against camera1.
    pub icp: IcpConfig,
    /// The table top's known outline, whose edge faces anchor ICP.
    pub table_top: TableTopConfig,
    /// What the cameras saw as free, for verification on the fused cloud.
    pub free_space: FreeSpaceConfig,
    /// The steadiness of pad contacts' normals, for verification on the fused cloud.
    pub contact_normals: ContactNormalConfig,
    /// On the fused cloud the centre of gravity is estimated from the seen sides only: pairs
    /// must hold with it anywhere within this distance across gravity (a square of this
    /// half-side about the estimate), m. 0: at the estimate only. A lopsided object seen from
    /// opposite sides is held within at least 1 cm of its estimate whatever this says
    /// (`verify::observed_centre`).
    pub centre_tolerance: f64,
}

/// The table top the objects stand on, as the cell is built: its top is the world's z = 0
/// over an axis-aligned rectangle, and its four vertical edge faces reach `thickness` below.
/// With `anchor`, ICP matches camera2's view of those faces against them as well as against
/// camera1's points: a camera beyond the other corner of the table sees edge faces camera1
/// does not, and without them the two views share only horizontal planes (the table top, the
/// objects' tops), which fix neither the slides nor the yaw.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TableTopConfig {
    /// Match camera2's view of the edge faces against them (false: against camera1 alone).
    pub anchor: bool,
    /// Centre of the top's rectangle in the world xy plane, m.
    pub centre: [f64; 2],
    /// Its extent along world x and y, m.
    pub size: [f64; 2],
    /// Height of the edge faces below the top, m.
    pub thickness: f64,
}

impl Default for TableTopConfig {
    fn default() -> Self {
        TableTopConfig {
            anchor: true,
            centre: [0.0, 0.0],
            size: [1.2, 0.8],
            thickness: 0.04,
        }
    }
}

/// On a fused cloud, a pad contact counts only where its normal is the same at two scales
/// (`verify::ContactNormalCheck`). Measured on opposite cameras with
/// `fusion.normal_radius: 0.02`: without it 15 pairs were published, 6 holding on the true mesh
/// (the drone frame's 7 all failing); with it at 40 deg, 8, 7 holding.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ContactNormalConfig {
    /// Check it (false: the cloud's normal is trusted as it is).
    pub check: bool,
    /// The two PCA radii, m.
    pub radii: [f64; 2],
    /// Largest angle between the cloud's normal and the two PCA normals, any two, rad.
    pub max_angle: f64,
}

impl Default for ContactNormalConfig {
    fn default() -> Self {
        ContactNormalConfig {
            check: true,
            radii: [0.01, 0.02],
            max_angle: 40f64.to_radians(),
        }
    }
}

impl Default for FusionConfig {
    fn default() -> Self {
        FusionConfig {
            refine: true,
            table_band: 0.04,
            table_threshold: 0.008,
            table_iterations: 100,
            icp_region_margin: 0.1,
            cluster_tolerance: 0.015,
            min_cluster_points: 50,
            normal_radius: 0.01,
            icp_max_points: 1500,
            icp: IcpConfig::default(),
            table_top: TableTopConfig::default(),
            free_space: FreeSpaceConfig::default(),
            contact_normals: ContactNormalConfig::default(),
            centre_tolerance: 0.0,
        }
    }
}

/// What went wrong fusing clouds.
#[derive(Debug, thiserror::Error)]
pub enum FusionError {
    /// `fuse` was given no capture.
    #[error("no camera cloud to fuse: expected at least one")]
    NoCaptures,
    /// A camera's cloud has no point inside the workspace box.
    #[error("camera {frame_id:?}: none of its {points} points lies in the workspace {min:?}..{max:?} after its extrinsics")]
    EmptyAfterCrop {
        /// The camera's frame.
        frame_id: String,
        /// Points it had.
        points: usize,
        /// Workspace minimum corner.
        min: [f64; 3],
        /// Workspace maximum corner.
        max: [f64; 3],
    },
    /// Nothing but the table (and specks smaller than `min_cluster_points`) was seen.
    #[error("no object above the table: {remaining} points left after table removal, none in a cluster of at least {min_cluster_points}")]
    NoObject {
        /// Points left after removing the table.
        remaining: usize,
        /// The clustering gate.
        min_cluster_points: usize,
    },
    /// A cloud file could not be read.
    #[error(transparent)]
    Cloud(#[from] CloudError),
    /// The clouds and the cameras do not pair up.
    #[error("{detail}")]
    Cameras {
        /// Which camera or file is missing.
        detail: String,
    },
}

/// Everything fusion needs from the configuration.
#[derive(Debug, Clone, PartialEq)]
pub struct FusionSettings {
    /// Frame of the fused cloud.
    pub world_frame: String,
    /// Points outside this world box are dropped first.
    pub workspace: BoxConfig,
    /// Voxel edge and normal neighbours.
    pub cloud: CloudConfig,
    /// ICP, table and clustering parameters.
    pub fusion: FusionConfig,
    /// The cameras, in the order their clouds are given (camera1 first).
    pub cameras: Vec<CameraConfig>,
}

/// How one camera's ICP refinement went.
#[derive(Debug, Clone, PartialEq)]
pub struct IcpReport {
    /// The refined camera's frame.
    pub frame_id: String,
    /// What ICP found (`correction` is `world <- world`, applied on the left of the camera's
    /// extrinsics), its fitness, RMSE and the gate that failed, if any.
    pub result: IcpResult,
    /// True when the correction was applied; false when the extrinsics were used as they are.
    pub applied: bool,
    /// The camera pose the fused cloud used: `correction * extrinsics` when applied.
    pub camera_pose: Pose,
}

impl IcpReport {
    /// Why the correction was not applied (`None` when it was).
    pub fn rejection(&self) -> Option<&IcpRejection> {
        self.result.rejection.as_ref()
    }
}

/// Wall time of each fusion stage.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct StageTimings {
    /// Transforming every camera point to the world frame and cropping to the workspace.
    pub to_world_crop: Duration,
    /// The per-camera voxel grid.
    pub downsample: Duration,
    /// Choosing the ICP points and running ICP.
    pub icp: Duration,
    /// Merging the cameras into one voxel grid.
    pub merge: Duration,
    /// Table-plane RANSAC and removal.
    pub table: Duration,
    /// Euclidean clustering.
    pub cluster: Duration,
    /// Normal estimation and orientation.
    pub normals: Duration,
    /// The cameras' depth views (free space), built on a thread of their own beside the
    /// stages from the downsampling on: not part of `total` unless the other stages finish
    /// first.
    pub views: Duration,
    /// The whole of `fuse`.
    pub total: Duration,
}

/// The fused object and how it was made.
#[derive(Debug, Clone, PartialEq)]
pub struct FusionResult {
    /// The object's points and outward normals in the world frame.
    pub cloud: ObjectCloud,
    /// One report per camera after the first (each refined against the first).
    pub icp: Vec<IcpReport>,
    /// The table plane removed from each camera's points, as `(unit normal, offset)` with
    /// `normal . p + offset = 0` (world frame, after the ICP correction).
    pub table_planes: Vec<(Vector3<f64>, f64)>,
    /// Points per camera inside the workspace, before downsampling.
    pub cropped_points: Vec<usize>,
    /// What the cameras saw: each camera's depth view (from all its points, at its pose after
    /// the ICP correction), for the free-space check of grasps planned on this cloud; `None`
    /// when `fusion.free_space.check` is off.
    pub free_space: Option<FreeSpace>,
    /// Time per stage.
    pub timings: StageTimings,
}

/// A multiply-xorshift hash for voxel keys: the default SipHash costs more than the rest of
/// the voxel grid together, and voxel keys need no protection from adversarial collisions.
#[derive(Default)]
struct VoxelHasher(u64);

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

/// A plane `normal . p + offset = 0`: unit normal and offset.
type Plane = (Vector3<f64>, f64);

type VoxelMap<V> = HashMap<[i64; 3], V, BuildHasherDefault<VoxelHasher>>;

fn voxel_key(p: &Point3<f64>, voxel: f64) -> [i64; 3] {
    [
        (p.x / voxel).floor() as i64,
        (p.y / voxel).floor() as i64,
        (p.z / voxel).floor() as i64,
    ]
}

/// The merged voxel grid of several cameras' (downsampled) points: one centroid per voxel and
/// a bit mask of the cameras that put a point in it.
fn merge_voxels(clouds: &[&[Point3<f64>]], voxel: f64) -> (Vec<Point3<f64>>, Vec<u32>) {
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
fn fast_voxel_downsample(points: &[Point3<f64>], voxel: f64) -> Vec<Point3<f64>> {
    merge_voxels(&[points], voxel).0
}

/// One camera's workspace points in the world frame, split at the table band: the points
/// above it (the object, wherever it stands) and those below (mostly table).
struct CameraPoints {
    high: Vec<Point3<f64>>,
    low: Vec<Point3<f64>>,
    /// Low points outside the workspace but near the table's edge faces (see [`edge_reach`]).
    beyond: Vec<Point3<f64>>,
    /// The extent of all the camera's points (cropped or not) for its depth view, when one is
    /// built.
    view_bounds: Option<ViewBounds>,
}

/// Where a camera's view of the table's edge faces can be, beyond the workspace: the table's
/// footprint and edge height grown by as far as a calibration error ICP could still correct
/// moves points (the first correspondence distance). The workspace may end at the table's
/// edge (it does in the shipped config), and a camera that is off by a centimetre would have
/// its edge faces cropped away.
fn edge_reach(table: &TableTopConfig, band: f64, reach: f64) -> BoxConfig {
    let half = [0.5 * table.size[0] + reach, 0.5 * table.size[1] + reach];
    BoxConfig {
        min: [
            table.centre[0] - half[0],
            table.centre[1] - half[1],
            -table.thickness - reach,
        ],
        max: [table.centre[0] + half[0], table.centre[1] + half[1], band],
    }
}

/// Points inside the world box, after `pose` takes them from the camera frame to the world,
/// split at height `band` (and, with `edge_reach`, the low points outside the box within it);
/// with `view_bounds`, the extent of every point for the depth view too (this pass reads them
/// anyway).
fn to_world_cropped(
    points: &[Point3<f64>],
    pose: &Pose,
    workspace: &BoxConfig,
    band: f64,
    edge_reach: Option<BoxConfig>,
    view_bounds: bool,
) -> CameraPoints {
    let mut split = CameraPoints {
        high: Vec::new(),
        low: Vec::with_capacity(points.len()),
        beyond: Vec::new(),
        view_bounds: view_bounds.then(ViewBounds::default),
    };
    for p in points {
        if let Some(bounds) = &mut split.view_bounds {
            bounds.include(p);
        }
        let p = pose * p;
        if workspace.contains(&p) {
            if p.z > band {
                split.high.push(p);
            } else {
                split.low.push(p);
            }
        } else if edge_reach.is_some_and(|reach| reach.contains(&p)) {
            split.beyond.push(p);
        }
    }
    split
}

/// An xy box (unbounded in z).
type Region = (Point3<f64>, Point3<f64>);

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

/// At most `count` of `points`, spread evenly along them (all of them when there are fewer). A
/// whole stride (every `len / count`-th point, rounded down) would keep up to twice `count`.
fn thinned(points: &[Point3<f64>], count: usize) -> Vec<Point3<f64>> {
    let count = points.len().min(count);
    (0..count).map(|i| points[i * points.len() / count]).collect()
}

/// The table plane from a sample of one camera's low points (RANSAC; the plane z = 0 when none
/// tilted less than 20 deg is found).
fn fit_table(low_sample: &[Point3<f64>], cfg: &FusionConfig) -> Plane {
    segment_plane(low_sample, cfg.table_threshold, cfg.table_iterations, 0)
        .filter(|plane| plane.normal.z > 20f64.to_radians().cos())
        .map_or((Vector3::z(), 0.0), |plane| (plane.normal, plane.offset))
}

/// The rigid motion that lays `plane` onto `reference` (both `normal . p + offset = 0`): the
/// shortest rotation between their normals, about the point of `plane` under the object
/// region's centre (so the object barely moves sideways), then the shift along the normal.
/// Thousands of table points fix the height, roll and pitch of a camera far better than the
/// object's overlap does, and ICP then starts with only the slides and the yaw to find.
fn table_alignment(plane: &Plane, reference: &Plane, region: &Option<Region>) -> Pose {
    let (n, d) = *plane;
    let (n_ref, d_ref) = *reference;
    let centre = region.as_ref().map_or(Point3::origin(), |(lo, hi)| {
        Point3::new(0.5 * (lo.x + hi.x), 0.5 * (lo.y + hi.y), 0.0)
    });
    // The foot of the centre on `plane`.
    let pivot = centre - n * (n.dot(&centre.coords) + d);
    let rotation = nalgebra::UnitQuaternion::rotation_between(&n, &n_ref).unwrap_or_default();
    let turned = Pose::from_parts((pivot.coords - rotation * pivot.coords).into(), rotation);
    // After turning, the pivot is still on the plane, now with normal n_ref: shift onto the
    // reference plane along its normal.
    let height = n_ref.dot(&pivot.coords) + d_ref;
    Pose::from_parts((-n_ref * height).into(), nalgebra::UnitQuaternion::identity()) * turned
}

/// The voxel grid of the points on the table's edge faces: those more than twice the table
/// threshold below the camera's own table plane (nothing else in the workspace is below it),
/// in the workspace or `beyond` it.
fn table_edge_voxels(
    low: &[Point3<f64>],
    beyond: &[Point3<f64>],
    plane: &Plane,
    cfg: &FusionConfig,
    voxel: f64,
) -> Vec<Point3<f64>> {
    let below: Vec<Point3<f64>> = low
        .iter()
        .chain(beyond)
        .filter(|p| plane.0.dot(&p.coords) + plane.1 < -2.0 * cfg.table_threshold)
        .copied()
        .collect();
    fast_voxel_downsample(&below, voxel)
}

/// Points on the known table top's four edge faces, one per `voxel` square, each with its
/// face's outward normal: over the heights where a camera's own edge points lie (more than
/// twice the table threshold below the top, see [`table_edge_voxels`]).
fn table_edge_model(
    table: &TableTopConfig,
    cfg: &FusionConfig,
    voxel: f64,
) -> Vec<(Point3<f64>, Vector3<f64>)> {
    let half = [0.5 * table.size[0], 0.5 * table.size[1]];
    let top_gap = 2.0 * cfg.table_threshold;
    let heights: Vec<f64> = (0..)
        .map(|k| -table.thickness + (k as f64 + 0.5) * voxel)
        .take_while(|z| *z < -top_gap)
        .collect();
    let mut faces = Vec::new();
    // The two faces across x (at x = centre -+ half, running along y), then the two across y.
    for axis in 0..2 {
        let along = 1 - axis;
        let steps = (table.size[along] / voxel).floor() as usize;
        for side in [-1.0, 1.0] {
            let mut normal = Vector3::zeros();
            normal[axis] = side;
            for k in 0..=steps {
                for &z in &heights {
                    let mut p = Point3::new(0.0, 0.0, z);
                    p[axis] = table.centre[axis] + side * half[axis];
                    p[along] = table.centre[along] - half[along] + k as f64 * voxel;
                    faces.push((p, normal));
                }
            }
        }
    }
    faces
}

/// The points more than `threshold` above `plane`.
fn above_plane(points: &[Point3<f64>], plane: &Plane, threshold: f64) -> Vec<Point3<f64>> {
    points
        .iter()
        .filter(|p| plane.0.dot(&p.coords) + plane.1 > threshold)
        .copied()
        .collect()
}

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

/// PCA normals of `points` from their `k` nearest neighbours in `cloud`, facing `viewpoint`
/// (the camera that saw them).
fn normals_facing(
    points: &[Point3<f64>],
    cloud: &[Point3<f64>],
    k: usize,
    viewpoint: &Point3<f64>,
) -> Vec<Vector3<f64>> {
    let index = PointIndex::new(cloud);
    crate::parallel::map(points, crate::parallel::threads(), |p| {
        let near = index.knn(p, k);
        // No plane: a zero normal matches nothing, so the point sits ICP out.
        match pca_normal(near.iter().map(|&j| cloud[j])) {
            Some(n) if n.dot(&(viewpoint - p)) < 0.0 => -n,
            Some(n) => n,
            None => Vector3::zeros(),
        }
    })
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

/// Runs `work` on every item, one scoped thread each, and collects the results in order.
fn per_camera<T: Sync, R: Send>(items: &[T], work: impl Fn(&T) -> R + Sync) -> Vec<R> {
    std::thread::scope(|scope| {
        let work = &work;
        let handles: Vec<_> = items.iter().map(|item| scope.spawn(move || work(item))).collect();
        handles
            .into_iter()
            .map(|h| h.join().expect("fusion worker thread"))
            .collect()
    })
}

/// The ICP source of one camera, from its voxels near the object and on the table's edge
/// faces: one voxel per `source_voxel` cell (a real voxel centroid, not an average over the
/// coarser cell, which would sit inside corners), at most `max_points` of them, with normals
/// facing the camera. Only the points the reference camera could see too (normal within 75 deg
/// of the direction to it) are kept, so the parts the reference never saw do not pull the fit.
/// With `edges_anchored` the table's model stands in for the reference on its edge faces: the
/// edge voxels are kept whichever way they face, at the full grid rather than one per
/// `source_voxel` cell (the faces are a few centimetres tall, and what they fix, the slides
/// along them and the yaw, nothing else in the view may), up to a third of `max_points` more.
fn icp_source(
    voxels: &[Point3<f64>],
    edges: &[Point3<f64>],
    edges_anchored: bool,
    viewpoint: &Point3<f64>,
    reference_origin: &Point3<f64>,
    cfg: &FusionConfig,
) -> (Vec<Point3<f64>>, Vec<Vector3<f64>>) {
    let all: Vec<Point3<f64>> = voxels.iter().chain(edges).copied().collect();
    let pooled = if edges_anchored { voxels } else { &all[..] };
    let mut first_in_cell: VoxelMap<()> = VoxelMap::default();
    let coarse: Vec<Point3<f64>> = pooled
        .iter()
        .filter(|p| {
            first_in_cell
                .insert(voxel_key(p, cfg.icp.source_voxel), ())
                .is_none()
        })
        .copied()
        .collect();
    let mut candidates = thinned(&coarse, cfg.icp_max_points);
    let object_points = candidates.len();
    if edges_anchored {
        // At full resolution a camera sees a thousand or more edge voxels; a third of the
        // object's budget, evenly along the faces, fixes the slides as well for less matching.
        candidates.extend(thinned(edges, cfg.icp_max_points / 3));
    }
    let normals = normals_facing(&candidates, &all, cfg.icp.normal_neighbours, viewpoint);
    let min_cos = 75f64.to_radians().cos();
    candidates
        .into_iter()
        .zip(normals)
        .enumerate()
        .filter(|(i, (p, n))| {
            *i >= object_points || n.dot(&(reference_origin - p)) > min_cos * (reference_origin - p).norm()
        })
        .map(|(_, pn)| pn)
        .unzip()
}

/// Fuses camera clouds (points in each camera's optical frame, with its extrinsics) into one
/// object cloud in the world frame. The first capture is the reference; every other one is
/// refined against it by ICP when `settings.fusion.refine`.
pub fn fuse(
    captures: &[(&[Point3<f64>], &CameraExtrinsics)],
    settings: &FusionSettings,
) -> Result<FusionResult, FusionError> {
    let start = Instant::now();
    let mut timings = StageTimings::default();
    if captures.is_empty() {
        return Err(FusionError::NoCaptures);
    }
    let cfg = &settings.fusion;
    let voxel = settings.cloud.voxel;

    let mut stage = Instant::now();
    let mut poses: Vec<Pose> = captures.iter().map(|(_, e)| e.pose()).collect();
    let edge_reach = (cfg.refine && cfg.table_top.anchor && captures.len() > 1)
        .then(|| edge_reach(&cfg.table_top, cfg.table_band, cfg.icp.initial_max_distance));
    let jobs: Vec<(&[Point3<f64>], Pose)> = captures.iter().map(|c| c.0).zip(poses.iter().copied()).collect();
    let cropped = per_camera(&jobs, |(points, pose)| {
        to_world_cropped(
            points,
            pose,
            &settings.workspace,
            cfg.table_band,
            edge_reach,
            cfg.free_space.check,
        )
    });
    for ((points, extrinsics), kept) in captures.iter().zip(&cropped) {
        if kept.high.is_empty() && kept.low.is_empty() {
            return Err(FusionError::EmptyAfterCrop {
                frame_id: extrinsics.frame_id.clone(),
                points: points.len(),
                min: settings.workspace.min,
                max: settings.workspace.max,
            });
        }
    }
    timings.to_world_crop = stage.elapsed();

    std::thread::scope(|scope| {
        // Every point a camera returned (table and background too, before any grid) bounds
        // the space it saw empty. The grid is in the camera's optical frame and needs nothing
        // but the camera's own points, so it is built beside the rest of fusion, on the core
        // that its serial stages (table, merge, clustering) leave idle; the ICP-refined pose
        // places it afterwards.
        let depth_views = cfg.free_space.check.then(|| {
            let cropped = &cropped;
            scope.spawn(move || {
                let started = Instant::now();
                let views: Vec<DepthView> = captures
                    .iter()
                    .zip(cropped)
                    .map(|((points, ext), camera)| {
                        // The crop pass gathered the bounds, since the check is on.
                        let bounds = camera.view_bounds.unwrap_or_else(|| ViewBounds::of(points));
                        DepthView::from_bounded_points(
                            &ext.frame_id,
                            points,
                            &bounds,
                            &Pose::identity(),
                            cfg.free_space.bin_angle,
                        )
                    })
                    .collect();
                (views, started.elapsed())
            })
        });

        // Only the object's neighbourhood is gridded: the table elsewhere matters to the table
        // plane alone, which a thin sample of it gives.
        stage = Instant::now();
        let mut table_samples: Vec<Vec<Point3<f64>>> =
            cropped.iter().map(|c| thinned(&c.low, 3000)).collect();
        let planes: Vec<Plane> = table_samples.iter().map(|s| fit_table(s, cfg)).collect();
        let region = object_region(
            &cropped,
            &planes,
            REGION_CLEARANCE * cfg.table_threshold,
            cfg.icp_region_margin,
        );
        let mut voxels = per_camera(&cropped, |camera| object_voxels(camera, &region, voxel));
        timings.downsample = stage.elapsed();

        stage = Instant::now();
        let mut reports = Vec::new();
        if cfg.refine && voxels.len() > 1 {
            let reference_origin = Point3::from(poses[0].translation.vector);
            // The table's edge faces, which every camera on that side sees, tie down the slides
            // and the yaw that an object's own faces may leave free (a drum spins on its axis).
            let edges = per_camera(&(0..cropped.len()).collect::<Vec<_>>(), |&c| {
                table_edge_voxels(&cropped[c].low, &cropped[c].beyond, &planes[c], cfg, voxel)
            });
            let mut target: Vec<Point3<f64>> = voxels[0].iter().chain(&edges[0]).copied().collect();
            let mut known_normals: Vec<Option<Vector3<f64>>> = vec![None; target.len()];
            if cfg.table_top.anchor {
                for (p, n) in table_edge_model(&cfg.table_top, cfg, cfg.icp.source_voxel) {
                    target.push(p);
                    known_normals.push(Some(n));
                }
            }
            let target = IcpTarget {
                points: &target,
                viewpoint: Some(reference_origin),
                known_normals: Some(&known_normals),
            };
            for camera in 1..voxels.len() {
                let viewpoint = Point3::from(poses[camera].translation.vector);
                let (source, source_normals) = icp_source(
                    &voxels[camera],
                    &edges[camera],
                    cfg.table_top.anchor,
                    &viewpoint,
                    &reference_origin,
                    cfg,
                );
                let guess = table_alignment(&planes[camera], &planes[0], &region);
                let result = icp_from(&source, Some(&source_normals), &target, &guess, &cfg.icp);
                let frame_id = captures[camera].1.frame_id.clone();
                let applied = result.accepted();
                if applied {
                    let t = result.correction;
                    for p in voxels[camera].iter_mut().chain(table_samples[camera].iter_mut()) {
                        *p = t * *p;
                    }
                    poses[camera] = t * poses[camera];
                    tracing::info!(
                        camera = %frame_id,
                        fitness = result.fitness,
                        rmse = result.rmse,
                        constraint = result.constraint,
                        cost = result.cost,
                        extrinsics_cost = result.extrinsics_cost,
                        moved = result.moved,
                        translation = result.correction.translation.vector.norm(),
                        rotation_deg = result.correction.rotation.angle().to_degrees(),
                        "ICP correction applied"
                    );
                } else if result
                    .rejection
                    .as_ref()
                    .is_some_and(IcpRejection::extrinsics_fit_as_well)
                {
                    tracing::info!(
                        camera = %frame_id,
                        cost = result.cost,
                        extrinsics_cost = result.extrinsics_cost,
                        "ICP found no better fit than the extrinsics: using them as they are"
                    );
                } else {
                    tracing::warn!(
                        camera = %frame_id,
                        reason = %result.rejection.as_ref().map(ToString::to_string).unwrap_or_default(),
                        "ICP not trusted: using the extrinsics as they are"
                    );
                }
                reports.push(IcpReport {
                    frame_id,
                    result,
                    applied,
                    camera_pose: poses[camera],
                });
            }
        }
        timings.icp = stage.elapsed();

        // Each camera's own table plane: a camera whose calibration ICP could not fix sees the
        // table tilted, and one shared plane would leave a wedge of its table behind.
        stage = Instant::now();
        let table_planes: Vec<Plane> = table_samples.iter().map(|s| fit_table(s, cfg)).collect();
        let above: Vec<Vec<Point3<f64>>> = voxels
            .iter()
            .zip(&table_planes)
            .map(|(v, plane)| above_plane(v, plane, cfg.table_threshold))
            .collect();
        timings.table = stage.elapsed();

        stage = Instant::now();
        let views: Vec<&[Point3<f64>]> = above.iter().map(Vec::as_slice).collect();
        let (above_points, seen_by) = merge_voxels(&views, voxel);
        timings.merge = stage.elapsed();

        stage = Instant::now();
        let clusters = grid_clusters(&above_points, cfg.cluster_tolerance, cfg.min_cluster_points);
        let Some(object) = clusters.first() else {
            return Err(FusionError::NoObject {
                remaining: above_points.len(),
                min_cluster_points: cfg.min_cluster_points,
            });
        };
        let points: Vec<Point3<f64>> = object.iter().map(|&i| above_points[i]).collect();
        let seen: Vec<u32> = object.iter().map(|&i| seen_by[i]).collect();
        timings.cluster = stage.elapsed();

        stage = Instant::now();
        let cell = cfg.normal_radius.max(voxel);
        let object_grid = CellGrid::new(&points, cell);
        let origins: Vec<Point3<f64>> = poses.iter().map(|p| Point3::from(p.translation.vector)).collect();
        let normals = camera_oriented_normals(&points, &object_grid, &seen, &origins, cfg.normal_radius);
        timings.normals = stage.elapsed();

        let free_space = depth_views.map(|building| {
            let (mut views, took) = building.join().expect("depth view thread");
            for (view, pose) in views.iter_mut().zip(&poses) {
                view.set_pose(pose);
            }
            timings.views = took;
            FreeSpace::new(views, cfg.free_space.margin, cfg.free_space.travel_stop)
                .with_face_angle(Some(cfg.free_space.face_angle))
        });
        timings.total = start.elapsed();

        Ok(FusionResult {
            cloud: ObjectCloud {
                frame_id: settings.world_frame.clone(),
                points,
                normals,
                // A partial view: gravity is estimated from what was seen (`observed_centre`).
                surface_centroid: None,
            },
            icp: reports,
            table_planes,
            cropped_points: cropped.iter().map(|c| c.high.len() + c.low.len()).collect(),
            free_space,
            timings,
        })
    })
}

/// Reads one cloud file per camera of `settings.cameras` (in that order: camera1's file first;
/// the points in that camera's optical frame), looks each camera up in `extrinsics` by name,
/// and fuses them.
pub fn fuse_camera_files(
    files: &[PathBuf],
    extrinsics: &Extrinsics,
    settings: &FusionSettings,
) -> Result<FusionResult, FusionError> {
    let cameras_in_order = &settings.cameras;
    if files.len() > cameras_in_order.len() {
        return Err(FusionError::Cameras {
            detail: format!(
                "{} cloud files but the configuration names {} cameras",
                files.len(),
                cameras_in_order.len()
            ),
        });
    }
    let mut clouds = Vec::with_capacity(files.len());
    let mut cameras = Vec::with_capacity(files.len());
    for (file, camera) in files.iter().zip(cameras_in_order) {
        let ext = extrinsics
            .cameras
            .get(&camera.name)
            .ok_or_else(|| FusionError::Cameras {
                detail: format!(
                    "{}: camera {:?} is not in the extrinsics file (it has {:?})",
                    file.display(),
                    camera.name,
                    extrinsics.cameras.keys().collect::<Vec<_>>()
                ),
            })?;
        clouds.push(read_cloud(Path::new(file))?.points);
        cameras.push(ext);
    }
    let captures: Vec<(&[Point3<f64>], &CameraExtrinsics)> = clouds
        .iter()
        .map(Vec::as_slice)
        .zip(cameras.iter().copied())
        .collect();
    fuse(&captures, settings)
}

#[cfg(test)]
mod tests {
    use super::*;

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

    #[test]
    fn the_table_model_lines_its_four_edge_faces_with_outward_normals() {
        let cfg = FusionConfig::default();
        let table = TableTopConfig {
            centre: [0.1, -0.05],
            ..TableTopConfig::default()
        };
        let faces = table_edge_model(&table, &cfg, 0.005);
        let half = [0.6, 0.4];
        for (p, n) in &faces {
            // On the face its normal names (corners are on two), pointing out of the slab.
            let axis = (0..2).find(|&a| n[a] != 0.0).expect("a horizontal normal");
            assert!(
                ((p[axis] - table.centre[axis]).abs() - half[axis]).abs() < 1e-12,
                "{p:?} {n:?}"
            );
            assert_eq!(n[axis], (p[axis] - table.centre[axis]).signum(), "{p:?} {n:?}");
            assert_eq!(n.norm(), 1.0);
            assert!(
                p.z < -2.0 * cfg.table_threshold && p.z > -table.thickness,
                "{p:?}"
            );
        }
        // Five heights (z = -0.0375 ... -0.0175) along the 4 m of edge, every 5 mm.
        assert_eq!(faces.len(), 5 * 2 * (241 + 161));
    }

    #[test]
    fn edge_points_beyond_the_workspace_are_kept_for_icp_alone() {
        let workspace = BoxConfig {
            min: [-0.6, -0.6, -0.05],
            max: [0.6, 0.6, 1.0],
        };
        let reach = edge_reach(&TableTopConfig::default(), 0.04, 0.08);
        let points = [
            Point3::new(0.0, 0.0, 0.2),     // the object
            Point3::new(0.0, -0.4, -0.02),  // the -y edge face, inside the workspace
            Point3::new(-0.61, 0.0, -0.02), // the -x edge face seen 1 cm out
            Point3::new(-0.75, 0.0, -0.02), // beyond what ICP could pull in
            Point3::new(0.0, 0.0, -0.5),    // below the table
        ];
        let split = to_world_cropped(&points, &Pose::identity(), &workspace, 0.04, Some(reach), false);
        assert_eq!(split.high, vec![points[0]]);
        assert_eq!(split.low, vec![points[1]]);
        assert_eq!(split.beyond, vec![points[2]]);
        let without = to_world_cropped(&points, &Pose::identity(), &workspace, 0.04, None, false);
        assert!(without.beyond.is_empty());
    }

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
