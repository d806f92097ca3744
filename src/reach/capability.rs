//! Capability maps (Zacharias et al. 2007; ROS's reuleaux): for one arm, which TCP positions
//! (cubic voxels over a world box) and approach directions (bins on a Fibonacci sphere), and
//! optionally which rolls about the approach, its IK reaches within the joint limits.
//!
//! Built once from the arm's URDF chain by the arm's own IK, in parallel over columns of voxels
//! (each solve seeded from the voxel below and from neighbouring directions, which is what keeps
//! the build to seconds), then dilated by one cell so that it errs towards keeping a grasp:
//! a centre's IK answers for the whole cell only approximately. Cached on disk under a hash of
//! everything the answer depends on. A lookup is a voxel index, a nearest direction and a bit.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

use nalgebra::{Rotation3, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

use super::{Arm, ReachError};
use crate::geometry::Pose;

/// Reach first (`reach::CapabilityMap`): which TCP positions and approaches each arm's IK
/// reaches, built once from its URDF and cached on disk.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CapabilityFilterParams {
    /// Drop single grasps the arm's map refuses before pairing (false: only the cheap wrist
    /// bound).
    pub enabled: bool,
    /// Folder of the cached maps, relative to the configuration's folder; `null`:
    /// `$XDG_CACHE_HOME/dagdiff`, else `~/.cache/dagdiff`.
    pub cache_dir: Option<PathBuf>,
    /// Edge of the TCP-position voxels, m.
    pub voxel_size: f64,
    /// Approach directions (bins on a Fibonacci sphere).
    pub directions: usize,
    /// Random IK starts per cell after the neighbours' solutions and home.
    pub ik_attempts: usize,
}

impl Default for CapabilityFilterParams {
    fn default() -> Self {
        CapabilityFilterParams {
            enabled: true,
            cache_dir: None,
            voxel_size: 0.05,
            directions: 100,
            ik_attempts: 2,
        }
    }
}

impl CapabilityFilterParams {
    /// The folder the maps are cached in (`config_dir`: the configuration's folder).
    pub fn cache_folder(&self, config_dir: &std::path::Path) -> PathBuf {
        if let Some(dir) = &self.cache_dir {
            return config_dir.join(dir);
        }
        let home_cache = || std::env::var_os("HOME").map(|h| PathBuf::from(h).join(".cache"));
        std::env::var_os("XDG_CACHE_HOME")
            .filter(|v| !v.is_empty())
            .map(PathBuf::from)
            .or_else(home_cache)
            .unwrap_or_else(std::env::temp_dir)
            .join("dagdiff")
    }
}

/// Bumped whenever the build or the file layout changes, so old cache files are rebuilt.
const FORMAT_VERSION: u32 = 1;
const MAGIC: &[u8; 8] = b"DAGCAPM\0";
/// Direction neighbours per bin: a Fibonacci sphere is close to a hexagonal lattice.
const NEIGHBOURS: usize = 6;
/// Most bits one voxel may hold (directions times roll bins).
const MAX_BITS_PER_VOXEL: usize = 4096;
/// Most voxels a map may have (about 1 GB of bits at the largest per-voxel count).
const MAX_VOXELS: usize = 2_000_000;

/// How a [`CapabilityMap`] samples the arm's workspace, in the manner of parry's
/// `IntegrationParameters`: build with `CapabilityParams::default()` and change what you need.
/// Every field but `threads` is part of the cache key.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CapabilityParams {
    /// Edge of the cubic TCP-position voxels, m. Halving it costs eight times the build.
    pub voxel_size: f64,
    /// Approach directions, spread evenly over the whole sphere (a Fibonacci sphere): about
    /// `sqrt(4 pi / directions)` rad apart.
    pub directions: usize,
    /// Bins of the roll about the approach over [0, pi) (a parallel-jaw grasp rolled by pi is
    /// the same grasp); 1: the map says whether some roll is reached. An arm whose last joint
    /// turns the TCP about its approach through a full turn reaches every roll or none, so its
    /// bins are solved once and are all equal.
    pub roll_bins: usize,
    /// Random IK starts per cell after the seeds (the solutions of the voxel below and of
    /// neighbouring directions, then home): more trades build time for fewer cells missed.
    pub ik_attempts: usize,
    /// Also mark the 26 voxels around every reached cell (same direction and roll): a cell is
    /// judged by its centre, so a grasp near a cell's edge may be reached though its centre is
    /// not.
    pub dilate_voxels: bool,
    /// Also mark the neighbouring directions of every reached cell (same voxel and roll). Off by
    /// default: with the voxel dilation no IK-solvable grasp of the measured samples was
    /// dropped, and this one about doubles the IK-failing grasps kept.
    pub dilate_directions: bool,
    /// World box the map covers, `[min, max]`, m. Poses outside it are not judged (the lookup
    /// keeps them). The default is the configuration's default workspace.
    pub region: [[f64; 3]; 2],
    /// Build threads; 0: one per core.
    #[serde(skip)]
    pub threads: usize,
}

impl Default for CapabilityParams {
    fn default() -> Self {
        CapabilityParams {
            voxel_size: 0.05,
            directions: 100,
            roll_bins: 1,
            ik_attempts: 2,
            dilate_voxels: true,
            dilate_directions: false,
            region: [[-0.6, -0.6, -0.05], [0.6, 0.6, 1.0]],
            threads: 0,
        }
    }
}

impl CapabilityParams {
    fn validate(&self) -> Result<(), ReachError> {
        let bad = |message: String| Err(ReachError::CapabilityParams { message });
        if !(self.voxel_size.is_finite() && self.voxel_size >= 0.005) {
            return bad(format!(
                "voxel_size must be at least 0.005 m, got {}",
                self.voxel_size
            ));
        }
        if self.directions < 2 || self.roll_bins < 1 {
            return bad(format!(
                "expected directions >= 2 and roll_bins >= 1, got {} and {}",
                self.directions, self.roll_bins
            ));
        }
        if self.directions * self.roll_bins > MAX_BITS_PER_VOXEL {
            return bad(format!(
                "directions x roll_bins must be at most {MAX_BITS_PER_VOXEL}, got {}",
                self.directions * self.roll_bins
            ));
        }
        let [lo, hi] = self.region;
        if !(0..3).all(|i| lo[i].is_finite() && hi[i].is_finite() && lo[i] < hi[i]) {
            return bad(format!(
                "region must be [min, max] with min < max, got {:?}",
                self.region
            ));
        }
        let voxels = Grid::new(self).count();
        if voxels > MAX_VOXELS {
            return bad(format!(
                "{voxels} voxels: more than {MAX_VOXELS}; use a larger voxel_size"
            ));
        }
        Ok(())
    }
}

/// Cubic voxels over the params' region; voxel `(i, j, k)` is number `(i * ny + j) * nz + k`, so
/// that a column of voxels along z is contiguous.
#[derive(Debug, Clone, PartialEq)]
struct Grid {
    origin: Vector3<f64>,
    voxel: f64,
    dims: [usize; 3],
}

impl Grid {
    fn new(p: &CapabilityParams) -> Grid {
        let [lo, hi] = p.region;
        let n = |i: usize| (((hi[i] - lo[i]) / p.voxel_size).ceil() as usize).max(1);
        Grid {
            origin: Vector3::from(lo),
            voxel: p.voxel_size,
            dims: [n(0), n(1), n(2)],
        }
    }

    fn count(&self) -> usize {
        self.dims.iter().product()
    }

    fn index(&self, p: &Vector3<f64>) -> Option<usize> {
        let mut at = [0usize; 3];
        for (i, a) in at.iter_mut().enumerate() {
            let f = ((p[i] - self.origin[i]) / self.voxel).floor();
            if !(f >= 0.0 && f < self.dims[i] as f64) {
                return None;
            }
            *a = f as usize;
        }
        Some(self.flat(at))
    }

    fn flat(&self, [i, j, k]: [usize; 3]) -> usize {
        (i * self.dims[1] + j) * self.dims[2] + k
    }

    fn centre(&self, at: [usize; 3]) -> Vector3<f64> {
        self.origin + Vector3::new(at[0] as f64 + 0.5, at[1] as f64 + 0.5, at[2] as f64 + 0.5) * self.voxel
    }
}

/// Approach-direction bins: a Fibonacci sphere, each bin's roll-zero x axis, its neighbours and
/// an order of the bins in which each one after the first has an earlier neighbour (for seeding).
#[derive(Debug, Clone)]
struct Directions {
    axes: Vec<Vector3<f64>>,
    reference: Vec<Vector3<f64>>,
    neighbours: Vec<[usize; NEIGHBOURS]>,
    order: Vec<usize>,
}

impl Directions {
    fn new(n: usize) -> Directions {
        let golden = std::f64::consts::PI * (3.0 - 5f64.sqrt());
        let axes: Vec<Vector3<f64>> = (0..n)
            .map(|i| {
                let z = 1.0 - (2.0 * i as f64 + 1.0) / n as f64;
                let r = (1.0 - z * z).max(0.0).sqrt();
                let phi = golden * i as f64;
                Vector3::new(r * phi.cos(), r * phi.sin(), z)
            })
            .collect();
        let reference = axes
            .iter()
            .map(|a| {
                // The world axis least along `a`, made orthogonal to it.
                let w = if a.x.abs() < 0.6 {
                    Vector3::x()
                } else {
                    Vector3::y()
                };
                (w - a * a.dot(&w)).normalize()
            })
            .collect();
        let neighbours: Vec<[usize; NEIGHBOURS]> = axes
            .iter()
            .enumerate()
            .map(|(i, a)| {
                let mut by_angle: Vec<usize> = (0..n).filter(|&j| j != i).collect();
                by_angle.sort_by(|&x, &y| a.dot(&axes[y]).total_cmp(&a.dot(&axes[x])));
                std::array::from_fn(|k| by_angle[k.min(by_angle.len() - 1)])
            })
            .collect();
        let order = breadth_first(&neighbours);
        Directions {
            axes,
            reference,
            neighbours,
            order,
        }
    }

    fn nearest(&self, v: &Vector3<f64>) -> usize {
        let mut best = (f64::NEG_INFINITY, 0);
        for (i, a) in self.axes.iter().enumerate() {
            let d = a.dot(v);
            if d > best.0 {
                best = (d, i);
            }
        }
        best.1
    }

    /// The roll bin (of `bins` over [0, pi)) of a TCP x axis `x` about bin `d`'s axis.
    fn roll_bin(&self, d: usize, x: &Vector3<f64>, bins: usize) -> usize {
        let (a, r) = (&self.axes[d], &self.reference[d]);
        let angle = x
            .dot(&a.cross(r))
            .atan2(x.dot(r))
            .rem_euclid(std::f64::consts::PI);
        ((angle / std::f64::consts::PI * bins as f64) as usize).min(bins - 1)
    }

    /// The TCP rotation of bin `d` at roll bin `r`'s middle: z along the axis.
    fn rotation(&self, d: usize, r: usize, bins: usize) -> UnitQuaternion<f64> {
        let roll = (r as f64 + 0.5) * std::f64::consts::PI / bins as f64;
        let z = self.axes[d];
        let x = UnitQuaternion::from_axis_angle(&nalgebra::Unit::new_unchecked(z), roll) * self.reference[d];
        let y = z.cross(&x);
        UnitQuaternion::from_rotation_matrix(&Rotation3::from_basis_unchecked(&[x, y, z]))
    }
}

/// An order of the bins in which every bin reached from an earlier one comes after it.
fn breadth_first(neighbours: &[[usize; NEIGHBOURS]]) -> Vec<usize> {
    let n = neighbours.len();
    let mut seen = vec![false; n];
    let mut order = Vec::with_capacity(n);
    for start in 0..n {
        if seen[start] {
            continue;
        }
        seen[start] = true;
        order.push(start);
        let mut head = order.len() - 1;
        while head < order.len() {
            for &m in &neighbours[order[head]] {
                if !seen[m] {
                    seen[m] = true;
                    order.push(m);
                }
            }
            head += 1;
        }
    }
    order
}

/// Bits of one map: `words` u64 per voxel, bit `d * roll_bins + r` for direction `d` and roll
/// bin `r`.
#[derive(Clone)]
struct Inner {
    arm: String,
    grid: Grid,
    dirs: Directions,
    roll_bins: usize,
    words: usize,
    bits: Vec<u64>,
    from_cache: bool,
}

/// One arm's capability map: which TCP poses (position voxel, approach direction, roll bin) its
/// IK reaches. Conservative by construction: it may keep a pose IK then fails on (and does,
/// near the edges of the reachable set), and rarely drops one IK solves. Cheap to clone.
#[derive(Clone)]
pub struct CapabilityMap {
    inner: Arc<Inner>,
}

impl std::fmt::Debug for CapabilityMap {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let m = &self.inner;
        f.debug_struct("CapabilityMap")
            .field("arm", &m.arm)
            .field("voxels", &m.grid.dims)
            .field("directions", &m.dirs.axes.len())
            .field("roll_bins", &m.roll_bins)
            .field("reached_share", &self.reached_share())
            .finish()
    }
}

/// Maps loaded in this process, by cache file, with the file's bytes they came from.
type Loaded = std::collections::HashMap<PathBuf, (Vec<u8>, CapabilityMap)>;
static LOADED: std::sync::LazyLock<std::sync::Mutex<Loaded>> = std::sync::LazyLock::new(Default::default);

impl CapabilityMap {
    /// The map for `arm` under `params`: read from `cache_dir` when a file there was built from
    /// the same URDF, arm configuration and params, else built (tens of seconds in a release
    /// build) and written there. A corrupt or mismatched file is rebuilt with a warning; a cache
    /// that cannot be written only warns.
    pub fn load_or_build(
        arm: &Arm,
        params: &CapabilityParams,
        cache_dir: &Path,
    ) -> Result<CapabilityMap, ReachError> {
        params.validate()?;
        let key = cache_key(arm, params)?;
        let file = cache_file_for(arm, &key, cache_dir);
        // One map per cache file and process while the file holds what it did: planners made
        // one after another (tests, eval) share it, and two made at once wait for one build
        // instead of both building.
        let mut loaded = LOADED.lock().unwrap_or_else(|poisoned| poisoned.into_inner());
        if let Some((bytes, map)) = loaded.get(&file) {
            if std::fs::read(&file).is_ok_and(|now| now == *bytes) {
                // As good as read from the cache again.
                let inner = Inner {
                    from_cache: true,
                    ..(*map.inner).clone()
                };
                return Ok(CapabilityMap {
                    inner: Arc::new(inner),
                });
            }
        }
        let (map, cached) = Self::load_or_build_file(arm, params, &key, &file)?;
        if let Some(bytes) = cached {
            loaded.insert(file, (bytes, map.clone()));
        }
        Ok(map)
    }

    /// [`CapabilityMap::load_or_build`] from and to `file`, whose key is `key`; with the bytes
    /// the file now holds, when it holds the map (read from it, or written to it).
    fn load_or_build_file(
        arm: &Arm,
        params: &CapabilityParams,
        key: &[u8; 32],
        file: &Path,
    ) -> Result<(CapabilityMap, Option<Vec<u8>>), ReachError> {
        let empty = Inner::empty(arm, params);
        match std::fs::read(file) {
            Ok(bytes) => match empty.decode(&bytes, key) {
                Ok(bits) => {
                    tracing::debug!("{}: capability map from {}", arm.name(), file.display());
                    let inner = Inner {
                        bits,
                        from_cache: true,
                        ..empty
                    };
                    let map = CapabilityMap {
                        inner: Arc::new(inner),
                    };
                    return Ok((map, Some(bytes)));
                }
                Err(why) => tracing::warn!(
                    "{}: capability map cache {} not used ({why}); rebuilding",
                    arm.name(),
                    file.display()
                ),
            },
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
            Err(e) => tracing::warn!("{}: cannot read {} ({e}); rebuilding", arm.name(), file.display()),
        }
        let map = Self::build(arm, params)?;
        let bytes = map.inner.encode(key);
        match write_atomically(file, &bytes) {
            Ok(()) => Ok((map, Some(bytes))),
            Err(e) => {
                tracing::warn!(
                    "{}: capability map not cached: cannot write {} ({e})",
                    arm.name(),
                    file.display()
                );
                Ok((map, None))
            }
        }
    }

    /// The map for `arm` under `params`, built now (no cache).
    pub fn build(arm: &Arm, params: &CapabilityParams) -> Result<CapabilityMap, ReachError> {
        params.validate()?;
        let started = Instant::now();
        let mut inner = Inner::empty(arm, params);
        let solved = solve_all(arm, params, &inner);
        let words = inner.words;
        inner.bits = solved;
        if params.dilate_voxels {
            inner.bits = dilate_voxels(&inner.grid, words, &inner.bits);
        }
        if params.dilate_directions {
            dilate_directions(&mut inner);
        }
        let map = CapabilityMap {
            inner: Arc::new(inner),
        };
        tracing::info!(
            "{}: capability map built in {:.1} s: {} voxels x {} directions x {} rolls, {:.1} % reached",
            arm.name(),
            started.elapsed().as_secs_f64(),
            map.inner.grid.count(),
            params.directions,
            params.roll_bins,
            100.0 * map.reached_share()
        );
        Ok(map)
    }

    /// The cache file [`CapabilityMap::load_or_build`] reads and writes for `arm` and `params`
    /// under `cache_dir`: named by the arm and a hash of the URDF's bytes, the arm's
    /// configuration and the params.
    pub fn cache_file(arm: &Arm, params: &CapabilityParams, cache_dir: &Path) -> Result<PathBuf, ReachError> {
        Ok(cache_file_for(arm, &cache_key(arm, params)?, cache_dir))
    }

    /// Whether the arm may reach the TCP pose `tcp` (world frame; docs/design.md: z approach,
    /// y closing axis): false only where the map's cell holding it was not reached. Poses
    /// outside the map's region are kept.
    pub fn may_take(&self, tcp: &Pose) -> bool {
        let m = &*self.inner;
        let Some(v) = m.grid.index(&tcp.translation.vector) else {
            return true;
        };
        let d = m.dirs.nearest(&(tcp.rotation * Vector3::z()));
        let r = match m.roll_bins {
            1 => 0,
            n => m.dirs.roll_bin(d, &(tcp.rotation * Vector3::x()), n),
        };
        m.bit(v, d * m.roll_bins + r)
    }

    /// Share of the map's cells marked reached.
    pub fn reached_share(&self) -> f64 {
        let m = &*self.inner;
        let set: u64 = m.bits.iter().map(|w| u64::from(w.count_ones())).sum();
        set as f64 / (m.grid.count() * m.dirs.axes.len() * m.roll_bins) as f64
    }

    /// Whether this map was read from the cache rather than built.
    pub fn from_cache(&self) -> bool {
        self.inner.from_cache
    }
}

impl Inner {
    fn empty(arm: &Arm, p: &CapabilityParams) -> Inner {
        let grid = Grid::new(p);
        let words = (p.directions * p.roll_bins).div_ceil(64);
        Inner {
            arm: arm.name().to_owned(),
            bits: vec![0; grid.count() * words],
            grid,
            dirs: Directions::new(p.directions),
            roll_bins: p.roll_bins,
            words,
            from_cache: false,
        }
    }

    fn bit(&self, voxel: usize, bit: usize) -> bool {
        self.bits[voxel * self.words + bit / 64] >> (bit % 64) & 1 == 1
    }
}

/// IK for every cell, in parallel over the columns of voxels along z; returns the bits.
fn solve_all(arm: &Arm, p: &CapabilityParams, m: &Inner) -> Vec<u64> {
    let [nx, ny, _] = m.grid.dims;
    let columns: Vec<[usize; 2]> = (0..nx).flat_map(|i| (0..ny).map(move |j| [i, j])).collect();
    let bar = indicatif::ProgressBar::new(columns.len() as u64).with_style(
        indicatif::ProgressStyle::with_template(
            "capability map {msg} {elapsed_precise} [{bar:30}] {pos}/{len} columns",
        )
        .expect("a valid progress template")
        .progress_chars("=> "),
    );
    bar.set_message(arm.name().to_owned());
    let threads = match p.threads {
        0 => crate::parallel::threads(),
        n => n,
    };
    let per_column = crate::parallel::map_in_blocks(&columns, threads, 1, |&[i, j]| {
        let bits = solve_column(arm, p, m, i, j);
        bar.inc(1);
        bits
    });
    bar.finish_and_clear();
    per_column.concat()
}

/// One column of voxels, bottom to top: each cell's IK is seeded with the same direction's
/// solution in the voxel below and a solved neighbouring direction's in this voxel, which
/// usually converge in a few iterations; home and random starts follow.
fn solve_column(arm: &Arm, p: &CapabilityParams, m: &Inner, i: usize, j: usize) -> Vec<u64> {
    let nz = m.grid.dims[2];
    let n = m.dirs.axes.len();
    let rolls = if arm.roll_is_free() { 1 } else { m.roll_bins };
    let mut bits = vec![0u64; nz * m.words];
    let mut below: Vec<Option<Vec<f64>>> = vec![None; n * rolls];
    for k in 0..nz {
        let centre = m.grid.centre([i, j, k]);
        let mut here: Vec<Option<Vec<f64>>> = vec![None; n * rolls];
        for &d in &m.dirs.order {
            for r in 0..rolls {
                let rotation = m.dirs.rotation(d, r, rolls);
                let target = Pose::from_parts(centre.into(), rotation);
                let neighbour = m.dirs.neighbours[d]
                    .iter()
                    .find_map(|&e| here[e * rolls + r].as_deref());
                let seeds: Vec<&[f64]> = [below[d * rolls + r].as_deref(), neighbour, Some(arm.home())]
                    .into_iter()
                    .flatten()
                    .collect();
                let rng_seed = ((m.grid.flat([i, j, k]) * n + d) * rolls + r) as u64;
                let mut q = arm.ik_cell(&target, &seeds, p.ik_attempts, rng_seed);
                if q.is_none() && !arm.roll_is_free() {
                    // The same parallel-jaw grasp, rolled by pi.
                    let flipped =
                        target * UnitQuaternion::from_axis_angle(&Vector3::z_axis(), std::f64::consts::PI);
                    q = arm.ik_cell(&flipped, &seeds, p.ik_attempts, rng_seed);
                }
                if q.is_some() {
                    // Every roll bin at once where the last joint turns the TCP through a turn.
                    let bins = if rolls == 1 { 0..m.roll_bins } else { r..r + 1 };
                    for b in bins {
                        let bit = d * m.roll_bins + b;
                        bits[k * m.words + bit / 64] |= 1 << (bit % 64);
                    }
                }
                here[d * rolls + r] = q;
            }
        }
        below = here;
    }
    bits
}

/// `bits` with every reached cell's 26 neighbouring voxels marked too (same bit).
fn dilate_voxels(grid: &Grid, words: usize, bits: &[u64]) -> Vec<u64> {
    let [nx, ny, nz] = grid.dims;
    let mut out = bits.to_vec();
    let span = |c: usize, n: usize| c.saturating_sub(1)..(c + 2).min(n);
    for i in 0..nx {
        for j in 0..ny {
            for k in 0..nz {
                let to = grid.flat([i, j, k]) * words;
                for a in span(i, nx) {
                    for b in span(j, ny) {
                        for c in span(k, nz) {
                            let from = grid.flat([a, b, c]) * words;
                            for w in 0..words {
                                out[to + w] |= bits[from + w];
                            }
                        }
                    }
                }
            }
        }
    }
    out
}

/// Every reached cell's neighbouring directions marked too (same voxel and roll bin).
fn dilate_directions(m: &mut Inner) {
    let rolls = m.roll_bins;
    let words = m.words;
    let n = m.dirs.axes.len();
    for v in 0..m.grid.count() {
        let before: Vec<u64> = m.bits[v * words..(v + 1) * words].to_vec();
        let set = |bit: usize| before[bit / 64] >> (bit % 64) & 1 == 1;
        for d in 0..n {
            for r in 0..rolls {
                if set(d * rolls + r) {
                    for &e in &m.dirs.neighbours[d] {
                        let bit = e * rolls + r;
                        m.bits[v * words + bit / 64] |= 1 << (bit % 64);
                    }
                }
            }
        }
    }
}

/// SHA-256 of what the map depends on: the format, the URDF's bytes, the arm's configuration
/// as IK sees it, and the params (not the thread count).
fn cache_key(arm: &Arm, p: &CapabilityParams) -> Result<[u8; 32], ReachError> {
    let urdf = std::fs::read(arm.urdf_path()).map_err(|source| ReachError::CacheKey {
        file: arm.urdf_path().to_owned(),
        source,
    })?;
    let params = serde_json::to_string(p).expect("params serialise");
    let mut h = Sha256::new();
    h.update(MAGIC);
    h.update(FORMAT_VERSION.to_le_bytes());
    h.update((urdf.len() as u64).to_le_bytes());
    h.update(&urdf);
    h.update(arm.reach_fingerprint().as_bytes());
    h.update(params.as_bytes());
    Ok(h.finalize().into())
}

fn cache_file_for(arm: &Arm, key: &[u8; 32], dir: &Path) -> PathBuf {
    let name: String = arm
        .name()
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '-' || c == '_' {
                c
            } else {
                '_'
            }
        })
        .collect();
    let hex: String = key[..8].iter().map(|b| format!("{b:02x}")).collect();
    dir.join(format!("capability-{name}-{hex}.bin"))
}

impl Inner {
    /// The file: magic, version, key, dims, words per voxel, the bits, then a SHA-256 of all
    /// that (a truncated or damaged file fails it).
    fn encode(&self, key: &[u8; 32]) -> Vec<u8> {
        let mut out = Vec::with_capacity(64 + 8 * self.bits.len() + 32);
        out.extend_from_slice(MAGIC);
        out.extend_from_slice(&FORMAT_VERSION.to_le_bytes());
        out.extend_from_slice(key);
        for d in self.grid.dims {
            out.extend_from_slice(&(d as u64).to_le_bytes());
        }
        out.extend_from_slice(&(self.words as u64).to_le_bytes());
        for w in &self.bits {
            out.extend_from_slice(&w.to_le_bytes());
        }
        let sum: [u8; 32] = Sha256::digest(&out).into();
        out.extend_from_slice(&sum);
        out
    }

    /// The bits of a cache file, if it is intact and was written for `key` and this layout;
    /// otherwise why not.
    fn decode(&self, bytes: &[u8], key: &[u8; 32]) -> Result<Vec<u64>, String> {
        let header = 8 + 4 + 32 + 4 * 8;
        let expected = header + 8 * self.bits.len() + 32;
        if bytes.len() != expected {
            return Err(format!("{} bytes, expected {expected}", bytes.len()));
        }
        let (body, sum) = bytes.split_at(expected - 32);
        if Sha256::digest(body).as_slice() != sum {
            return Err("checksum mismatch (damaged file)".into());
        }
        if &body[..8] != MAGIC || body[8..12] != FORMAT_VERSION.to_le_bytes() {
            return Err("not a capability map of this version".into());
        }
        if &body[12..44] != key {
            return Err("built for another URDF, arm configuration or params".into());
        }
        let u64_at = |at: usize| u64::from_le_bytes(body[at..at + 8].try_into().expect("8 bytes"));
        let layout: Vec<u64> = (0..4).map(|i| u64_at(44 + 8 * i)).collect();
        let ours: Vec<u64> = self
            .grid
            .dims
            .iter()
            .chain([&self.words])
            .map(|&d| d as u64)
            .collect();
        if layout != ours {
            return Err(format!("layout {layout:?}, expected {ours:?}"));
        }
        Ok((0..self.bits.len()).map(|i| u64_at(header + 8 * i)).collect())
    }
}

/// Write `bytes` to `file` through a temporary file in the same folder and a rename, so that
/// a reader (or a second planner) never sees a half-written map.
fn write_atomically(file: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let dir = file.parent().unwrap_or(Path::new("."));
    std::fs::create_dir_all(dir)?;
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.subsec_nanos());
    let tmp = dir.join(format!(
        ".{}.{}-{nanos}.tmp",
        file.file_name().and_then(|n| n.to_str()).unwrap_or("capability"),
        std::process::id()
    ));
    let written = std::fs::File::create(&tmp).and_then(|mut f| {
        f.write_all(bytes)?;
        f.sync_all()
    });
    match written.and_then(|()| std::fs::rename(&tmp, file)) {
        Ok(()) => Ok(()),
        Err(e) => {
            let _ = std::fs::remove_file(&tmp);
            Err(e)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fibonacci_bins_cover_the_sphere_and_find_the_nearest() {
        let dirs = Directions::new(100);
        assert_eq!(dirs.order.len(), 100);
        let mut sorted = dirs.order.clone();
        sorted.sort_unstable();
        assert_eq!(sorted, (0..100).collect::<Vec<_>>());
        // Every unit vector is within 0.3 rad of its bin (spacing about 0.35 rad; 0.26 measured).
        let mut worst = 0.0f64;
        for i in 0..2000 {
            let t = i as f64 * 0.731;
            let z = 1.0 - 2.0 * ((i as f64 * 0.618_034) % 1.0);
            let r = (1.0 - z * z).sqrt();
            let v = Vector3::new(r * t.cos(), r * t.sin(), z);
            let d = dirs.nearest(&v);
            worst = worst.max(v.dot(&dirs.axes[d]).clamp(-1.0, 1.0).acos());
        }
        assert!(worst < 0.3, "{worst}");
        // A bin's own rotation lands in its own roll bin.
        for d in [0, 17, 99] {
            for r in 0..4 {
                let rot = dirs.rotation(d, r, 4);
                assert_eq!(dirs.nearest(&(rot * Vector3::z())), d);
                assert_eq!(dirs.roll_bin(d, &(rot * Vector3::x()), 4), r);
            }
        }
    }

    #[test]
    fn voxel_dilation_marks_the_26_neighbours_only() {
        let p = CapabilityParams {
            region: [[0.0; 3], [0.25; 3]],
            ..CapabilityParams::default()
        };
        let grid = Grid::new(&p);
        assert_eq!(grid.dims, [5, 5, 5]);
        let mut bits = vec![0u64; grid.count()];
        bits[grid.flat([2, 2, 2])] = 1;
        let out = dilate_voxels(&grid, 1, &bits);
        assert_eq!(out.iter().filter(|w| **w == 1).count(), 27);
        assert_eq!(out[grid.flat([1, 3, 2])], 1);
        assert_eq!(out[grid.flat([0, 2, 2])], 0);
        assert_eq!(grid.index(&grid.centre([4, 0, 3])), Some(grid.flat([4, 0, 3])));
        assert_eq!(grid.index(&Vector3::new(0.3, 0.1, 0.1)), None);
    }
}
