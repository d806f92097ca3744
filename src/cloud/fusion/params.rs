//! Fusion's parameters: the `fusion` section of the configuration file, and the settings
//! [`fuse`](super::fuse) takes from the whole of it.

use serde::{Deserialize, Serialize};

use crate::cell::CameraParams;
use crate::cloud::icp::IcpParams;
use crate::cloud::prepare::CloudParams;
use crate::cloud::views::FreeSpaceParams;
use crate::geometry::Aabb;

/// Fusing the two cameras' clouds into one object cloud (`cloud::fusion`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FusionParams {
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
    pub icp: IcpParams,
    /// The table top's known outline, whose edge faces anchor ICP.
    pub table_top: TableTopParams,
    /// What the cameras saw as free, for verification on the fused cloud.
    pub free_space: FreeSpaceParams,
    /// The steadiness of pad contacts' normals, for verification on the fused cloud.
    pub contact_normals: ContactNormalParams,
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
pub struct TableTopParams {
    /// Match camera2's view of the edge faces against them (false: against camera1 alone).
    pub anchor: bool,
    /// Centre of the top's rectangle in the world xy plane, m.
    pub centre: [f64; 2],
    /// Its extent along world x and y, m.
    pub size: [f64; 2],
    /// Height of the edge faces below the top, m.
    pub thickness: f64,
}

impl Default for TableTopParams {
    fn default() -> Self {
        TableTopParams {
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
pub struct ContactNormalParams {
    /// Check it (false: the cloud's normal is trusted as it is).
    pub check: bool,
    /// The two PCA radii, m.
    pub radii: [f64; 2],
    /// Largest angle between the cloud's normal and the two PCA normals, any two, rad.
    pub max_angle: f64,
}

impl Default for ContactNormalParams {
    fn default() -> Self {
        ContactNormalParams {
            check: true,
            radii: [0.01, 0.02],
            max_angle: 40f64.to_radians(),
        }
    }
}

impl Default for FusionParams {
    fn default() -> Self {
        FusionParams {
            refine: true,
            table_band: 0.04,
            table_threshold: 0.008,
            table_iterations: 100,
            icp_region_margin: 0.1,
            cluster_tolerance: 0.015,
            min_cluster_points: 50,
            normal_radius: 0.01,
            icp_max_points: 1500,
            icp: IcpParams::default(),
            table_top: TableTopParams::default(),
            free_space: FreeSpaceParams::default(),
            contact_normals: ContactNormalParams::default(),
            centre_tolerance: 0.0,
        }
    }
}

/// Everything fusion needs from the configuration.
#[derive(Debug, Clone, PartialEq)]
pub struct FusionSetup {
    /// Frame of the fused cloud.
    pub world_frame: String,
    /// Points outside this world box are dropped first.
    pub workspace: Aabb,
    /// Voxel edge and normal neighbours.
    pub cloud: CloudParams,
    /// ICP, table and clustering parameters.
    pub fusion: FusionParams,
    /// The cameras, in the order their clouds are given (camera1 first).
    pub cameras: Vec<CameraParams>,
}
