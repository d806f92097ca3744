//! A truncated signed distance volume in sparse voxel blocks, integrated from point clouds either
//! projectively, as nvblox does (Millane et al., ICRA 2024; [`Integrator::Projective`], see
//! `super::projective`), or along each camera's rays, as Voxblox's "merged" integrator does
//! (Oleynikova et al., IROS 2017; [`Integrator::RayCast`], see `super::raycast`). Either way a
//! voxel near the surface takes its distance to the surface, truncated, voxels in front of the
//! surface up to `max_carve_distance` are carved (observed free, at `+truncation`), and behind
//! it an observation's weight falls off to zero at `-truncation` (Voxblox's drop-off), because
//! there a view says little about where the solid ends.
//!
//! Each voxel then is [`VoxelState::Unknown`] (weight below `min_weight`: no ray crossed it),
//! [`VoxelState::Occupied`] (observed, fused distance <= 0: its centre is on or behind the
//! surface) or [`VoxelState::Free`] (observed, distance > 0). A Free voxel next to the surface
//! is partly solid; collision checks read [`TsdfVolume::distance`] against a margin, not the
//! state alone.
//!
//! Voxel `g` (integer index) covers `[g, g + 1) * voxel_size` and its value belongs to its
//! centre, `(g + 0.5) * voxel_size`, in the world frame.

use std::collections::HashMap;
use std::hash::{BuildHasherDefault, Hasher};

use nalgebra::{Point3, Unit, Vector3};

use super::SceneError;
use crate::geometry::Pose;

/// Voxels along each edge of a block.
pub const BLOCK_SIDE: i32 = 8;
const BLOCK_VOXELS: usize = (BLOCK_SIDE * BLOCK_SIDE * BLOCK_SIDE) as usize;

/// Integer index of a voxel (or of a block) in the world grid.
pub type VoxelIndex = [i32; 3];

/// An axis-aligned box in the world frame, m.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SceneBox {
    /// Lowest corner.
    pub min: Point3<f64>,
    /// Highest corner.
    pub max: Point3<f64>,
}

impl SceneBox {
    /// Whether `p` lies in the box (faces included).
    pub fn contains(&self, p: &Point3<f64>) -> bool {
        (0..3).all(|k| p[k] >= self.min[k] && p[k] <= self.max[k])
    }
}

/// How the volume is built. The defaults are for a D455 1.2-1.4 m from the object, whose depth
/// noise there is 3.5-4.7 mm RMS along the ray.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TsdfParams {
    /// Voxel edge, m. Default 0.004: the depth noise is averaged over the observations of each
    /// voxel, so voxels at about one noise sigma keep the object's 4-44 mm rims and handles a
    /// few voxels thick without averaging one face into the other.
    pub voxel_size: f64,
    /// Truncation distance in voxels. Default 4 (16 mm): about 3.5 to 4.5 sigma of the noise at
    /// 1.2-1.4 m, so a noisy point's band still covers the true surface; longer bands reach
    /// through thin walls into the far face.
    pub truncation_voxels: f64,
    /// Upper bound of a voxel's accumulated weight. Default 10,000: far above the observations a
    /// pair of static captures gives, so every observation counts equally (a lower bound makes
    /// the volume a running average that favours recent scans).
    pub max_weight: f32,
    /// Below this weight a voxel counts as unobserved. Default 0.01 (a hundredth of one point's
    /// observation): the drop-off behind the surface leaves weights near zero there, which say
    /// nothing. At 1 (one face-on point) the captured rod's surface fell into 23 pieces.
    pub min_weight: f32,
    /// Whether observations behind the surface (distance below minus one voxel) lose weight
    /// linearly to zero at minus the truncation (Voxblox's drop-off). Default true.
    pub drop_off: bool,
    /// How far in front of the truncation band each ray carves free space, m. Default 0.10:
    /// the open grippers' 5 cm back-off and their pads' travel; every ray of the table carves
    /// too, and at 0.25 m two captures allocated 30,000 blocks (120 MB) inside the workspace.
    pub max_carve_distance: f64,
    /// Voxels outside this box are never allocated or updated (the workspace). Default `None`.
    pub bounds: Option<SceneBox>,
    /// Distances to the plane of each ray's surface point (its normal from the bundles within
    /// `normal_radius_voxels`) instead of along the ray, and each ray weighted by the cosine of
    /// its incidence. Default true: along the ray, a voxel beside a grazing ray takes the ray's
    /// distance whatever its own offset from the surface (noise-free spheres came out up to
    /// 1.7 mm off that way); the plane's distance is exact on flat faces whatever the angle.
    pub point_to_plane: bool,
    /// Radius of the neighbourhood of bundles whose means fit each ray's surface plane, in
    /// voxels; with projective integration, how many pixels either side the tangents of each
    /// pixel's normal span (a pixel is about a voxel). Default 2 (20 mm): one voxel either side
    /// fits the 4 mm noise poorly.
    pub normal_radius_voxels: i32,
    /// How observations reach the voxels. Default [`Integrator::Projective`]: it gives the same
    /// surface as ray casting at a small fraction of the cost (see `benches/scene.rs`).
    pub integrator: Integrator,
    /// Angular pitch of the range image projective integration bins each cloud into. Default
    /// `ImagePitch::Voxels(1.0)`: a pixel about a voxel wide at the points' median depth, so
    /// every voxel on the surface reads its own pixel and each pixel averages the one to three
    /// points a D455 puts in a 4 mm voxel at 1.4 m.
    pub image_pitch: ImagePitch,
    /// Projective integration: each pixel's surface point is the mean of the points within this
    /// many pixels either side (on the same surface). Default 1 (3 x 3 pixels, 12 mm): the
    /// ray-cast integrator's plane through the bundles within one voxel, against the same noise.
    pub smoothing_radius_px: usize,
    /// Projective integration: neighbouring pixels whose depths differ by more than this many
    /// truncation distances are on different surfaces and are not averaged, differenced or
    /// interpolated together. Default 2 (32 mm): a face at 80 deg to the rays steps about
    /// 23 mm between 4 mm pixels, while an object's silhouette against the table steps by
    /// its height.
    pub depth_edge_truncations: f64,
    /// Projective integration: voxels within the truncation band take the bilinear blend of
    /// the four pixels around their projection (those on the same surface) instead of the
    /// nearest pixel's distance. Default true: the nearest pixel gives a staircase of planes
    /// that shows up in the surface's normals.
    pub interpolate: bool,
    /// Threads projective integration updates the blocks on. Default 0: one per available
    /// core; each voxel is updated by one thread, so the result does not depend on it.
    pub threads: usize,
}

/// How each camera's observation reaches the voxels.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Integrator {
    /// Every voxel of the blocks near the observed surface is projected into a range image
    /// of the cloud and takes the distance to the surface seen along its pixel (nvblox). The
    /// default: each voxel costs one projection and a lookup, where ray casting walks every
    /// ray voxel by voxel through a hash map and fits a plane per ray.
    #[default]
    Projective,
    /// Each bundle of points is a ray walked voxel by voxel (Voxblox's merged integrator),
    /// with a plane fitted to the neighbouring bundles. Kept to compare against, and for clouds
    /// that do not fit one pinhole view (points all round the camera).
    RayCast,
}

/// The angular pitch of a projective range image.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ImagePitch {
    /// A pixel spans this many voxels at the points' median depth.
    Voxels(f64),
    /// The points' own spacing: the square root of their tangent-plane extent per point, the
    /// sensor's pixel pitch for a capture that fills its field of view (full resolution).
    PointSpacing,
}

impl Default for TsdfParams {
    fn default() -> Self {
        TsdfParams {
            voxel_size: 0.004,
            truncation_voxels: 4.0,
            max_weight: 10_000.0,
            min_weight: 0.01,
            drop_off: true,
            max_carve_distance: 0.10,
            bounds: None,
            point_to_plane: true,
            normal_radius_voxels: 2,
            integrator: Integrator::Projective,
            image_pitch: ImagePitch::Voxels(1.0),
            smoothing_radius_px: 1,
            depth_edge_truncations: 2.0,
            interpolate: true,
            threads: 0,
        }
    }
}

impl TsdfParams {
    /// The truncation distance, m.
    pub fn truncation(&self) -> f64 {
        self.truncation_voxels * self.voxel_size
    }

    fn check(&self) -> Result<(), SceneError> {
        let bad = |field, expected, got: String| Err(SceneError::InvalidParameter { field, expected, got });
        if !(self.voxel_size > 0.0 && self.voxel_size.is_finite()) {
            return bad(
                "voxel_size",
                "a length > 0 in metres",
                self.voxel_size.to_string(),
            );
        }
        if !(self.truncation_voxels >= 1.0 && self.truncation_voxels.is_finite()) {
            return bad(
                "truncation_voxels",
                "at least one voxel",
                self.truncation_voxels.to_string(),
            );
        }
        if !(self.min_weight > 0.0 && self.max_weight > self.min_weight && self.max_weight.is_finite()) {
            return bad(
                "min_weight/max_weight",
                "0 < min_weight < max_weight, finite",
                format!("{} / {}", self.min_weight, self.max_weight),
            );
        }
        if !(self.max_carve_distance >= 0.0 && self.max_carve_distance.is_finite()) {
            return bad(
                "max_carve_distance",
                "a length >= 0 in metres",
                self.max_carve_distance.to_string(),
            );
        }
        if self.normal_radius_voxels < 1 {
            return bad(
                "normal_radius_voxels",
                "at least 1",
                self.normal_radius_voxels.to_string(),
            );
        }
        if let ImagePitch::Voxels(v) = self.image_pitch {
            if !(v > 0.0 && v.is_finite()) {
                return bad("image_pitch", "a pixel of > 0 voxels", v.to_string());
            }
        }
        if !(self.depth_edge_truncations > 0.0 && self.depth_edge_truncations.is_finite()) {
            return bad(
                "depth_edge_truncations",
                "a positive number of truncation distances",
                self.depth_edge_truncations.to_string(),
            );
        }
        if let Some(b) = self.bounds {
            if !(0..3).all(|k| b.min[k].is_finite() && b.max[k].is_finite() && b.min[k] < b.max[k]) {
                return bad("bounds", "a finite box with min < max", format!("{b:?}"));
            }
        }
        Ok(())
    }
}

/// One voxel: the fused truncated distance of its centre to the surface (m, positive in front
/// of it) and the weight of the observations fused into it.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Voxel {
    /// Fused truncated signed distance, m.
    pub distance: f32,
    /// Accumulated observation weight (0: never observed).
    pub weight: f32,
}

/// What the volume knows about a point's voxel.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum VoxelState {
    /// No observation (or too little weight): it may be solid or empty.
    Unknown,
    /// Observed, its centre on or behind the surface (fused distance <= 0).
    Occupied,
    /// Observed, its centre in front of the surface (fused distance > 0).
    Free,
}

/// Voxels of one block, x fastest, then y, then z.
#[derive(Clone)]
pub(super) struct Block {
    pub(super) voxels: [Voxel; BLOCK_VOXELS],
}

impl Block {
    pub(super) fn empty() -> Block {
        Block {
            voxels: [Voxel::default(); BLOCK_VOXELS],
        }
    }
}

/// Largest dense block index, in blocks (16 MB of slots): a workspace of 1.2 x 1.2 x 1.05 m
/// at 4 mm voxels takes 47,652.
const MAX_DENSE_BLOCKS: usize = 4 << 20;

/// Where each block's voxels are in the volume's block list. Inside bounds the index is a
/// dense array over the bounds' blocks: surface extraction and trilinear reads look blocks up
/// tens of millions of times, and an array read is several times cheaper than a hash probe.
enum BlockIndex {
    /// Slot + 1 per block of the box `lo .. lo + dims` (0: not allocated).
    Dense {
        lo: VoxelIndex,
        dims: [usize; 3],
        slots: Vec<u32>,
    },
    Sparse(GridMap<VoxelIndex, u32>),
}

impl BlockIndex {
    fn new(params: &TsdfParams) -> BlockIndex {
        if let Some(b) = params.bounds {
            let lo = [0, 1, 2].map(|k| (b.min[k] / params.voxel_size).floor() as i64);
            let hi = [0, 1, 2].map(|k| (b.max[k] / params.voxel_size).floor() as i64);
            let (lo, hi) = (
                lo.map(|c| c.div_euclid(BLOCK_SIDE as i64)),
                hi.map(|c| c.div_euclid(BLOCK_SIDE as i64)),
            );
            let dims = [0, 1, 2].map(|k| (hi[k] - lo[k] + 1) as usize);
            let fits = lo.iter().chain(&hi).all(|c| c.abs() < (i32::MAX / 2) as i64);
            if fits
                && dims
                    .iter()
                    .try_fold(1usize, |n, d| n.checked_mul(*d))
                    .is_some_and(|n| n <= MAX_DENSE_BLOCKS)
            {
                return BlockIndex::Dense {
                    lo: lo.map(|c| c as i32),
                    dims,
                    slots: vec![0; dims[0] * dims[1] * dims[2]],
                };
            }
        }
        BlockIndex::Sparse(GridMap::default())
    }

    /// The dense array's cell of block `b`, `None` outside it.
    #[inline]
    fn cell(lo: &VoxelIndex, dims: &[usize; 3], b: VoxelIndex) -> Option<usize> {
        let r = [0, 1, 2].map(|k| (b[k] - lo[k]) as u32 as usize);
        (r[0] < dims[0] && r[1] < dims[1] && r[2] < dims[2]).then(|| r[0] + dims[0] * (r[1] + dims[1] * r[2]))
    }

    #[inline]
    fn get(&self, b: VoxelIndex) -> Option<usize> {
        match self {
            BlockIndex::Dense { lo, dims, slots } => {
                let s = slots[BlockIndex::cell(lo, dims, b)?];
                (s != 0).then(|| s as usize - 1)
            }
            BlockIndex::Sparse(map) => map.get(&b).map(|&s| s as usize),
        }
    }

    /// Whether block `b` may be allocated: inside the dense array when there is one.
    fn admits(&self, b: VoxelIndex) -> bool {
        match self {
            BlockIndex::Dense { lo, dims, .. } => BlockIndex::cell(lo, dims, b).is_some(),
            BlockIndex::Sparse(_) => true,
        }
    }

    /// Records `slot` for block `b` (which [`Self::admits`]).
    fn set(&mut self, b: VoxelIndex, slot: usize) {
        match self {
            BlockIndex::Dense { lo, dims, slots } => {
                let cell = BlockIndex::cell(lo, dims, b).expect("a block inside the dense index");
                slots[cell] = slot as u32 + 1;
            }
            BlockIndex::Sparse(map) => {
                map.insert(b, slot as u32);
            }
        }
    }

    fn remove(&mut self, b: VoxelIndex) {
        match self {
            BlockIndex::Dense { lo, dims, slots } => {
                if let Some(cell) = BlockIndex::cell(lo, dims, b) {
                    slots[cell] = 0;
                }
            }
            BlockIndex::Sparse(map) => {
                map.remove(&b);
            }
        }
    }
}

/// FxHash-style mixing for integer grid keys: the standard SipHash costs more than the voxel
/// update it looks up, and the keys are not attacker-controlled.
#[derive(Default)]
pub(crate) struct GridHasher(u64);

impl Hasher for GridHasher {
    fn finish(&self) -> u64 {
        self.0
    }
    fn write(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.write_u64(b as u64);
        }
    }
    fn write_i32(&mut self, i: i32) {
        self.write_u64(i as u32 as u64);
    }
    fn write_u64(&mut self, i: u64) {
        self.0 = (self.0.rotate_left(5) ^ i).wrapping_mul(0x51_7c_c1_b7_27_22_0a_95);
    }
    fn write_usize(&mut self, i: usize) {
        self.write_u64(i as u64);
    }
}

/// A hash map keyed by grid indices.
pub(crate) type GridMap<K, V> = HashMap<K, V, BuildHasherDefault<GridHasher>>;

#[inline]
pub(super) fn block_of(g: VoxelIndex) -> (VoxelIndex, usize) {
    let b = g.map(|c| c.div_euclid(BLOCK_SIDE));
    let l = g.map(|c| c.rem_euclid(BLOCK_SIDE) as usize);
    (
        b,
        l[0] + BLOCK_SIDE as usize * (l[1] + BLOCK_SIDE as usize * l[2]),
    )
}

/// What one integration did, for the logs and the memory budget.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct IntegrationStats {
    /// Points given (after the bounds).
    pub points: usize,
    /// Rays: with ray casting, one per voxel the points landed in; with projective
    /// integration, the range image's pixels holding a depth.
    pub rays: usize,
    /// Voxel updates along those rays.
    pub voxel_updates: usize,
    /// Blocks in the volume afterwards.
    pub blocks: usize,
}

/// The sparse volume.
pub struct TsdfVolume {
    pub(super) params: TsdfParams,
    index: BlockIndex,
    /// Each allocated block's index, in allocation order.
    keys: Vec<VoxelIndex>,
    /// The blocks' voxels, in the order of `keys`.
    blocks: Vec<Block>,
}

impl std::fmt::Debug for TsdfVolume {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("TsdfVolume")
            .field("params", &self.params)
            .field("blocks", &self.blocks.len())
            .finish()
    }
}

impl TsdfVolume {
    /// An empty volume (every voxel unknown).
    pub fn new(params: TsdfParams) -> Result<TsdfVolume, SceneError> {
        params.check()?;
        Ok(TsdfVolume {
            params,
            index: BlockIndex::new(&params),
            keys: Vec::new(),
            blocks: Vec::new(),
        })
    }

    /// The parameters it was built with.
    pub fn params(&self) -> &TsdfParams {
        &self.params
    }

    /// Voxel edge, m.
    pub fn voxel_size(&self) -> f64 {
        self.params.voxel_size
    }

    /// Allocated blocks (8^3 voxels each).
    pub fn block_count(&self) -> usize {
        self.blocks.len()
    }

    /// Bytes the voxel blocks take.
    pub fn memory_bytes(&self) -> usize {
        self.blocks.len() * std::mem::size_of::<Block>()
    }

    /// The index of the voxel holding `p`.
    pub fn voxel_index(&self, p: &Point3<f64>) -> VoxelIndex {
        [0, 1, 2].map(|k| (p[k] / self.params.voxel_size).floor() as i32)
    }

    /// The centre of voxel `g`, m.
    pub fn voxel_centre(&self, g: VoxelIndex) -> Point3<f64> {
        Point3::from(g.map(|c| (c as f64 + 0.5) * self.params.voxel_size))
    }

    /// Voxel `g` when it was ever allocated.
    #[inline]
    pub fn voxel(&self, g: VoxelIndex) -> Option<&Voxel> {
        let (b, i) = block_of(g);
        self.index.get(b).map(|slot| &self.blocks[slot].voxels[i])
    }

    /// Voxel `g` when it is observed (weight at least `min_weight`).
    #[inline]
    pub fn observed(&self, g: VoxelIndex) -> Option<&Voxel> {
        self.voxel(g).filter(|v| v.weight >= self.params.min_weight)
    }

    /// Every allocated voxel with its index, block by block.
    pub fn voxels(&self) -> impl Iterator<Item = (VoxelIndex, &Voxel)> + '_ {
        self.keys.iter().zip(&self.blocks).flat_map(|(b, block)| {
            block.voxels.iter().enumerate().map(move |(i, v)| {
                let side = BLOCK_SIDE as usize;
                let local = [i % side, (i / side) % side, i / (side * side)];
                ([0, 1, 2].map(|k| b[k] * BLOCK_SIDE + local[k] as i32), v)
            })
        })
    }

    /// The state of the voxel holding `p`.
    pub fn state(&self, p: &Point3<f64>) -> VoxelState {
        match self.observed(self.voxel_index(p)) {
            None => VoxelState::Unknown,
            Some(v) if v.distance <= 0.0 => VoxelState::Occupied,
            Some(_) => VoxelState::Free,
        }
    }

    /// The fused signed distance at `p` (m, positive in front of the surface), trilinear over
    /// the eight voxel centres around it; `None` unless all eight are observed.
    pub fn distance(&self, p: &Point3<f64>) -> Option<f64> {
        let (base, frac) = self.cell_of(p);
        self.trilinear(base, &frac)
    }

    /// The trilinear blend at `frac` in the cell of centres whose lowest corner is voxel
    /// `base`; `None` unless all eight are observed. A cell inside one block (343 of its 512)
    /// looks that block up once.
    #[inline]
    fn trilinear(&self, base: VoxelIndex, frac: &[f64; 3]) -> Option<f64> {
        let weights = |o: [usize; 3]| -> f64 {
            (0..3)
                .map(|k| if o[k] == 1 { frac[k] } else { 1.0 - frac[k] })
                .product()
        };
        let (b, i) = block_of(base);
        let local = base.map(|c| c.rem_euclid(BLOCK_SIDE));
        let min_weight = self.params.min_weight;
        let mut sum = 0.0;
        if local.iter().all(|&l| l < BLOCK_SIDE - 1) {
            let block = &self.blocks[self.index.get(b)?];
            let side = BLOCK_SIDE as usize;
            for corner in 0..8 {
                let o = [corner & 1, (corner >> 1) & 1, (corner >> 2) & 1];
                let v = &block.voxels[i + o[0] + side * (o[1] + side * o[2])];
                if v.weight < min_weight {
                    return None;
                }
                sum += weights(o) * v.distance as f64;
            }
            return Some(sum);
        }
        for corner in 0..8 {
            let o = [corner & 1, (corner >> 1) & 1, (corner >> 2) & 1];
            let v = self.observed([0, 1, 2].map(|k| base[k] + o[k] as i32))?;
            sum += weights(o) * v.distance as f64;
        }
        Some(sum)
    }

    /// The gradient of the fused distance at `p` (central differences of [`Self::distance`]
    /// one voxel either side), pointing out of the object; `None` where a sample is unobserved.
    pub fn gradient(&self, p: &Point3<f64>) -> Option<Vector3<f64>> {
        let h = self.params.voxel_size;
        // One voxel either side moves the cell by one voxel and keeps the fractions.
        let (base, frac) = self.cell_of(p);
        let mut g = Vector3::zeros();
        for k in 0..3 {
            let (mut up, mut down) = (base, base);
            up[k] += 1;
            down[k] -= 1;
            g[k] = (self.trilinear(up, &frac)? - self.trilinear(down, &frac)?) / (2.0 * h);
        }
        Some(g)
    }

    /// The outward surface normal at `p`: the normalised gradient, `None` where it is unknown
    /// or vanishes.
    pub fn normal(&self, p: &Point3<f64>) -> Option<Unit<Vector3<f64>>> {
        Unit::try_new(self.gradient(p)?, 1e-9)
    }

    /// The voxel whose centre is the lowest corner of the cell of centres around `p`, and `p`'s
    /// fractional position in that cell.
    fn cell_of(&self, p: &Point3<f64>) -> (VoxelIndex, [f64; 3]) {
        let u = [0, 1, 2].map(|k| p[k] / self.params.voxel_size - 0.5);
        (u.map(|c| c.floor() as i32), u.map(|c| c - c.floor()))
    }
}

impl TsdfVolume {
    /// Integrates one camera's cloud, its points in the camera's optical frame and
    /// `camera_pose` its pose in the world (`world <- optical`): the rays start at the pose's
    /// origin. Points outside `bounds` are skipped.
    pub fn integrate_capture(&mut self, camera_pose: &Pose, points: &[Point3<f64>]) -> IntegrationStats {
        match self.params.integrator {
            Integrator::Projective => self.integrate_projective(camera_pose, points),
            Integrator::RayCast => {
                let world: Vec<Point3<f64>> = points.iter().map(|p| camera_pose * p).collect();
                self.integrate_rays(&Point3::from(camera_pose.translation.vector), &world)
            }
        }
    }

    /// Integrates one camera's cloud, points in the world frame, seen from the optical centre
    /// `origin` (world frame). Points outside `bounds` are skipped. Projective integration
    /// looks through a pinhole along the points' mean direction from `origin` and leaves out
    /// points more than about 76 deg off it; a cloud all round `origin` wants ray casting.
    pub fn integrate(&mut self, origin: &Point3<f64>, points: &[Point3<f64>]) -> IntegrationStats {
        match self.params.integrator {
            Integrator::Projective => {
                let pose = super::projective::facing_pose(origin, points);
                let to_camera = pose.inverse();
                let local: Vec<Point3<f64>> = points.iter().map(|p| to_camera * p).collect();
                self.integrate_projective(&pose, &local)
            }
            Integrator::RayCast => self.integrate_rays(origin, points),
        }
    }

    /// The weight factor of an observation `sdf` from the surface (see [`drop_off`]).
    pub(super) fn drop_off(&self, sdf: f64) -> f32 {
        drop_off(&self.params, sdf)
    }

    pub(super) fn update(&mut self, g: VoxelIndex, sdf: f32, w: f32) {
        let (b, i) = block_of(g);
        let slot = self.allocate(b);
        fuse(&mut self.blocks[slot].voxels[i], sdf, w, self.params.max_weight);
    }

    /// The slot of block `b`, allocated (every voxel unknown) if it was not.
    pub(super) fn allocate(&mut self, b: VoxelIndex) -> usize {
        if let Some(slot) = self.index.get(b) {
            return slot;
        }
        let slot = self.blocks.len();
        self.index.set(b, slot);
        self.keys.push(b);
        self.blocks.push(Block::empty());
        slot
    }

    /// Whether block `b` may hold observations: inside the bounds' blocks.
    pub(super) fn admits_block(&self, b: VoxelIndex) -> bool {
        self.index.admits(b)
    }

    /// The allocated blocks' keys and voxels, in slot order, for readers that walk blocks.
    pub(super) fn blocks(&self) -> (&[VoxelIndex], &[Block]) {
        (&self.keys, &self.blocks)
    }

    /// The slot of block `b` in [`Self::blocks`], when it is allocated.
    #[inline]
    pub(super) fn slot(&self, b: VoxelIndex) -> Option<usize> {
        self.index.get(b)
    }

    /// Blocks allocated so far, the blocks' keys and their voxels, for integrators that update
    /// many blocks at once.
    pub(super) fn blocks_mut(&mut self) -> (&[VoxelIndex], &mut [Block]) {
        (&self.keys, &mut self.blocks)
    }

    /// Drops the blocks from slot `from` on that hold no observation (every weight zero):
    /// allocated for a camera whose observations missed them.
    pub(super) fn drop_empty_blocks_from(&mut self, from: usize) {
        let mut kept = from;
        for slot in from..self.blocks.len() {
            let key = self.keys[slot];
            if self.blocks[slot].voxels.iter().all(|v| v.weight == 0.0) {
                self.index.remove(key);
                continue;
            }
            if kept != slot {
                self.blocks.swap(kept, slot);
                self.keys[kept] = key;
                self.index.set(key, kept);
            }
            kept += 1;
        }
        self.blocks.truncate(kept);
        self.keys.truncate(kept);
    }
}

/// The weight factor of an observation `sdf` from the surface: 1 in front of it and up to one
/// voxel behind, then (with `drop_off`) falling linearly to 0 at minus the truncation.
#[inline]
pub(super) fn drop_off(params: &TsdfParams, sdf: f64) -> f32 {
    let (voxel, trunc) = (params.voxel_size, params.truncation());
    if !params.drop_off || sdf >= -voxel || trunc <= voxel {
        return 1.0;
    }
    (((trunc + sdf) / (trunc - voxel)).clamp(0.0, 1.0)) as f32
}

/// Fuses the observation `sdf` with weight `w` into `voxel`: the weighted running mean, the
/// weight capped at `max_weight`.
#[inline]
pub(super) fn fuse(voxel: &mut Voxel, sdf: f32, w: f32, max_weight: f32) {
    let total = voxel.weight + w;
    voxel.distance = (voxel.distance * voxel.weight + sdf * w) / total;
    voxel.weight = total.min(max_weight);
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Points on the wall x = `x` over |y|, |z| <= 0.1 m, 2 mm apart.
    fn wall(x: f64) -> Vec<Point3<f64>> {
        let mut points = Vec::new();
        for i in -50..=50 {
            for j in -50..=50 {
                points.push(Point3::new(x, i as f64 * 0.002, j as f64 * 0.002));
            }
        }
        points
    }

    const BOTH: [Integrator; 2] = [Integrator::Projective, Integrator::RayCast];

    fn volume(integrator: Integrator) -> TsdfVolume {
        TsdfVolume::new(TsdfParams {
            integrator,
            ..TsdfParams::default()
        })
        .unwrap()
    }

    #[test]
    fn a_wall_is_occupied_behind_free_in_front_and_unknown_beyond_the_carve() {
        for integrator in BOTH {
            wall_states(integrator);
        }
    }

    fn wall_states(integrator: Integrator) {
        let mut tsdf = volume(integrator);
        let stats = tsdf.integrate(&Point3::origin(), &wall(0.5));
        assert!(
            stats.rays > 2000 && stats.rays < stats.points,
            "{integrator:?}: {stats:?}"
        );
        let at = |x: f64| Point3::new(x, 0.011, -0.023);
        assert_eq!(tsdf.state(&at(0.505)), VoxelState::Occupied);
        assert_eq!(tsdf.state(&at(0.49)), VoxelState::Free);
        assert_eq!(tsdf.state(&at(0.40)), VoxelState::Free);
        // The carve reaches 0.10 m in front of the 16 mm band, to x = 0.384 on the axis.
        assert_eq!(tsdf.state(&at(0.37)), VoxelState::Unknown);
        assert_eq!(tsdf.state(&at(0.53)), VoxelState::Unknown);
        let d = tsdf.distance(&at(0.494)).unwrap();
        assert!((d - 0.006).abs() < 5e-4, "{d}");
        let carved = tsdf.distance(&at(0.45)).unwrap();
        assert!((carved - 0.016).abs() < 1e-6, "{carved}");
        let n = tsdf.normal(&at(0.4995)).unwrap();
        assert!(n.x < -0.999, "{integrator:?}: {n:?}");
    }

    #[test]
    fn observations_are_averaged_by_weight() {
        for integrator in BOTH {
            let mut tsdf = volume(integrator);
            tsdf.integrate(&Point3::origin(), &wall(0.500));
            tsdf.integrate(&Point3::origin(), &wall(0.504));
            let d = tsdf.distance(&Point3::new(0.496, 0.0, 0.0)).unwrap();
            // Halfway between 4 and 8 mm in front of the two walls.
            assert!((d - 0.006).abs() < 5e-4, "{integrator:?}: {d}");
        }
    }

    #[test]
    fn the_drop_off_lowers_the_weight_behind_the_surface() {
        for integrator in BOTH {
            let mut tsdf = volume(integrator);
            tsdf.integrate(&Point3::origin(), &wall(0.5));
            let weight = |x: f64| {
                tsdf.voxel(tsdf.voxel_index(&Point3::new(x, 0.001, 0.001)))
                    .unwrap()
                    .weight
            };
            // 14 mm behind: a sixth of the weight in front.
            assert!(
                weight(0.513) < 0.3 * weight(0.497),
                "{integrator:?}: {} {}",
                weight(0.513),
                weight(0.497)
            );
        }
    }

    #[test]
    fn nothing_is_allocated_outside_the_bounds() {
        for integrator in BOTH {
            let params = TsdfParams {
                bounds: Some(SceneBox {
                    min: Point3::new(0.45, -1.0, -1.0),
                    max: Point3::new(1.0, 1.0, 1.0),
                }),
                integrator,
                ..TsdfParams::default()
            };
            let mut tsdf = TsdfVolume::new(params).unwrap();
            tsdf.integrate(&Point3::origin(), &wall(0.5));
            assert!(tsdf.block_count() > 0);
            assert!(tsdf
                .voxels()
                .all(|(g, v)| v.weight == 0.0 || tsdf.voxel_centre(g).x >= 0.45));
            // Every block lies in the bounds' blocks (32 mm), none wholly outside them.
            assert!(tsdf.voxels().all(|(g, _)| tsdf.voxel_centre(g).x > 0.45 - 0.033));
            assert_eq!(tsdf.state(&Point3::new(0.44, 0.0, 0.0)), VoxelState::Unknown);
            assert_eq!(tsdf.state(&Point3::new(0.46, 0.0, 0.0)), VoxelState::Free);
        }
    }

    #[test]
    fn projective_blocks_are_the_ones_observed_and_the_thread_count_changes_nothing() {
        let run = |threads| {
            let mut tsdf = TsdfVolume::new(TsdfParams {
                threads,
                ..TsdfParams::default()
            })
            .unwrap();
            let stats = tsdf.integrate(&Point3::origin(), &wall(0.5));
            (tsdf, stats)
        };
        let (one, stats) = run(1);
        let (two, _) = run(2);
        assert!(stats.voxel_updates > 0 && stats.blocks == one.block_count());
        // Blocks no voxel of which was observed were dropped again.
        assert!(one.blocks.iter().all(|b| b.voxels.iter().any(|v| v.weight > 0.0)));
        let mut a: Vec<_> = one.voxels().map(|(g, v)| (g, *v)).collect();
        let mut b: Vec<_> = two.voxels().map(|(g, v)| (g, *v)).collect();
        a.sort_by_key(|(g, _)| *g);
        b.sort_by_key(|(g, _)| *g);
        assert_eq!(a, b);
    }

    #[test]
    fn a_dense_and_a_sparse_index_hold_the_same_voxels() {
        let bounded = TsdfParams {
            bounds: Some(SceneBox {
                min: Point3::new(-1.0, -1.0, -1.0),
                max: Point3::new(1.0, 1.0, 1.0),
            }),
            ..TsdfParams::default()
        };
        let mut dense = TsdfVolume::new(bounded).unwrap();
        assert!(matches!(dense.index, BlockIndex::Dense { .. }));
        let mut sparse = volume(Integrator::Projective);
        assert!(matches!(sparse.index, BlockIndex::Sparse(_)));
        dense.integrate(&Point3::origin(), &wall(0.5));
        sparse.integrate(&Point3::origin(), &wall(0.5));
        assert_eq!(dense.block_count(), sparse.block_count());
        for (g, v) in sparse.voxels() {
            assert_eq!(dense.voxel(g), Some(v));
        }
    }

    #[test]
    fn bad_parameters_are_refused() {
        for params in [
            TsdfParams {
                voxel_size: 0.0,
                ..TsdfParams::default()
            },
            TsdfParams {
                truncation_voxels: 0.5,
                ..TsdfParams::default()
            },
            TsdfParams {
                max_carve_distance: f64::NAN,
                ..TsdfParams::default()
            },
            TsdfParams {
                image_pitch: ImagePitch::Voxels(0.0),
                ..TsdfParams::default()
            },
            TsdfParams {
                depth_edge_truncations: -1.0,
                ..TsdfParams::default()
            },
        ] {
            assert!(matches!(
                TsdfVolume::new(params),
                Err(SceneError::InvalidParameter { .. })
            ));
        }
    }
}
