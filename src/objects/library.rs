//! The dual-arm object library: parametric families of objects two arms would carry together,
//! in the spirit of DAGDiff's and DG16M's objects (trays, buckets, pans, furniture, frames).
//!
//! Every object is drawn from its family's parameter ranges by a seed (rand_chacha, so the same
//! (family, seed) gives the same object on every machine), built from closed, outward-facing
//! parts (a union of closed parts: [`crate::quality::collision::MeshShape`] decides inside and
//! outside by the winding number there), then moved to stand on z = 0 centred on x = y = 0 (the
//! centre of its bounding box). Sizes are metric, 0.25 to 1.0 m in the largest extent, and every
//! family has thin parts the jaws can take: rims, handles, legs, edges 4 to 44 mm across, where
//! the Lite 6 gripper (44 mm opening) can close, and some the xArm Gripper (85 mm) can.
//!
//! Each object lists its [`GraspFeature`]s: a TCP pose (docs/design.md's frame: z approach, y
//! closing) at which the jaws close across a known thickness of a thin part. They document what
//! the family offers and let the tests and the evaluation check grasps against the truth.
//!
//! Objects are split by a hash of (family, seed) into train, validation and test (80/10/10),
//! and four whole families, [`HELD_OUT_FAMILIES`], are kept out of training altogether.
//!
//! The builders live by kind in `library/`: open containers (`containers.rs`), furniture and
//! panels (`furniture.rs`), frames and bars (`frames.rs`), objects carried by handles, lids and
//! knobs (`lidded.rs`), rails, rungs, rods and legs (`racks.rs`) and round objects lying on
//! their sides (`turned.rs`), with the parts they share in `parts.rs`.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use nalgebra::{Point3, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::parametric::{circle_footprint, sweep_solid};
use super::{sample_surface, write_obj, Mesh, ObjError};
use crate::cloud::CloudError;
use crate::geometry::{quat_xyzw, tcp_pose, Pose};

mod containers;
mod frames;
mod furniture;
mod lidded;
mod parts;
mod racks;
mod turned;

/// Sides of the circle of a rim, seat or vessel footprint.
const ROUND_SEGMENTS: usize = 96;
/// Sides of the circle of a rod (handles, legs, tubes).
const ROD_SEGMENTS: usize = 20;
/// How far below the top edge of a part a from-above grasp puts the TCP, m: the pads of both
/// grippers then lie mostly on the part (half pad lengths 7.5 and 12.5 mm).
const TOP_INSET: f64 = 0.006;
/// Extra jaw width a feature may show over its nominal thickness on straight parts, m (facets of
/// round parts, the f32 rounding of the collision mesh).
const STRAIGHT_SPREAD: f64 = 0.001;

/// The four families kept out of training and tuning entirely (every seed is
/// [`Split::HeldOut`]), each a new category built from parts the training families show: a
/// frying pan (its flared rim and rod handle are seen on the saucepan and the basin, never
/// together), a chair (legs, seat and rails are seen on the stool and the table, never the
/// back), a ladder (rails like the crate's slats and the sawhorse's beam, rungs like the stool's
/// and the shoe rack's rods) and a lidded stock pot (a lid's edge and loop handles taken from
/// the side like the cooler box's, a knob from above like the drone frame's motors). They
/// measure how the planner generalises.
pub const HELD_OUT_FAMILIES: [&str; 4] = ["frying_pan", "chair", "ladder", "stock_pot"];

/// What went wrong building or writing a library object.
#[derive(Debug, thiserror::Error)]
pub enum LibraryError {
    /// No family has this name.
    #[error("unknown object family {name:?}: expected one of {known}")]
    UnknownFamily {
        /// The name asked for.
        name: String,
        /// The families there are, comma separated.
        known: String,
    },
    /// The output folder could not be created, or a parameter file not written.
    #[error("{path}: cannot write: {source}")]
    Io {
        /// The folder or file.
        path: PathBuf,
        /// What the operating system said.
        source: std::io::Error,
    },
    /// The mesh could not be written as OBJ.
    #[error(transparent)]
    Obj(#[from] ObjError),
    /// The sampled cloud could not be written as PLY.
    #[error(transparent)]
    Cloud(#[from] CloudError),
    /// The parameters could not be put into YAML.
    #[error("{path}: cannot write the parameters as YAML: {source}")]
    Yaml {
        /// The file.
        path: PathBuf,
        /// What serde_yaml said.
        source: serde_yaml::Error,
    },
}

/// A place on an object where parallel jaws close across a thin part of known thickness.
#[derive(Debug, Clone, PartialEq)]
pub struct GraspFeature {
    /// What the part is, e.g. "rim", "handle", "leg".
    pub name: &'static str,
    /// A TCP pose (in the object's frame) that closes across the part: z approach, y closing.
    pub tcp: Pose,
    /// The part's nominal thickness along the closing axis, m.
    pub width: f64,
    /// How much wider than `width` the jaws may meet it, m: where the part slopes within the
    /// pads' reach (a flared wall) the pads meet its widest point there.
    pub spread: f64,
}

/// One library object: its mesh (standing on z = 0, centred on x = y = 0), the parameters it
/// was drawn with, and its grasp features.
#[derive(Debug, Clone)]
pub struct Object {
    /// The family's name.
    pub family: &'static str,
    /// The seed it was drawn with.
    pub seed: u64,
    /// Closed, outward-facing triangle mesh, metres.
    pub mesh: Mesh,
    /// The drawn (and a few derived) parameters, in drawing order: name, value (metres, radians
    /// or counts).
    pub parameters: Vec<(&'static str, f64)>,
    /// Where the jaws can close across a thin part.
    pub features: Vec<GraspFeature>,
}

impl Object {
    /// The value of the named parameter, if the family has it.
    pub fn parameter(&self, name: &str) -> Option<f64> {
        self.parameters.iter().find(|(n, _)| *n == name).map(|&(_, v)| v)
    }

    /// Axis-aligned bounds of the mesh: (min, max).
    pub fn bounds(&self) -> (Point3<f64>, Point3<f64>) {
        bounds(&self.mesh)
    }

    /// The largest side of the axis-aligned bounding box, m.
    pub fn largest_extent(&self) -> f64 {
        let (lo, hi) = self.bounds();
        (hi - lo).max()
    }

    /// Which split the object belongs to.
    pub fn split(&self) -> Split {
        split_of(self.family, self.seed)
    }
}

/// One parametric family of objects.
pub struct Family {
    /// Name used on the command line and in file names, e.g. "bucket".
    pub name: &'static str,
    /// One line on what the objects are and where they are grasped.
    pub description: &'static str,
    builder: fn(&mut Draw) -> Shape,
}

impl std::fmt::Debug for Family {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Family").field("name", &self.name).finish()
    }
}

impl Family {
    /// Draws the object of this family for `seed`. The same seed always gives the same object;
    /// families draw independently (the seed is mixed with the family's name).
    pub fn build(&self, seed: u64) -> Object {
        let mut draw = Draw {
            rng: ChaCha8Rng::seed_from_u64(mix(self.name, seed, PARAMETER_SALT)),
            parameters: Vec::new(),
        };
        let mut shape = (self.builder)(&mut draw);
        shape.stand_centred();
        Object {
            family: self.name,
            seed,
            mesh: shape.mesh,
            parameters: draw.parameters,
            features: shape.features,
        }
    }
}

static FAMILIES: [Family; 24] = [
    Family {
        name: "tray",
        description: "open rectangular tray with thin walls; taken at the rims",
        builder: containers::build_tray,
    },
    Family {
        name: "bucket",
        description: "round bucket with a rolled rim and a wire bail handle; rim or handle",
        builder: containers::build_bucket,
    },
    Family {
        name: "saucepan",
        description: "straight-walled pot with a long flat handle; handle or rim",
        builder: containers::build_saucepan,
    },
    Family {
        name: "frying_pan",
        description: "shallow flared pan with a long round handle, raised; handle or rim",
        builder: containers::build_frying_pan,
    },
    Family {
        name: "tote_box",
        description: "deep open box with hand slots in its end walls; rims or the slot bars",
        builder: containers::build_tote_box,
    },
    Family {
        name: "monitor",
        description: "flat panel on a neck and a base plate; panel edges",
        builder: furniture::build_monitor,
    },
    Family {
        name: "stool",
        description: "round seat on three or four splayed round legs with rungs; seat edge, legs",
        builder: furniture::build_stool,
    },
    Family {
        name: "chair",
        description: "four-legged chair with a back and a top rail; top rail, seat edge",
        builder: furniture::build_chair,
    },
    Family {
        name: "table",
        description: "small four-legged table; tabletop edges",
        builder: furniture::build_table,
    },
    Family {
        name: "drone_frame",
        description: "quadcopter X frame: plate, tube arms, motor mounts, landing skids; arms",
        builder: frames::build_drone_frame,
    },
    Family {
        name: "ironing_board",
        description: "table-top ironing board with a pointed nose on two leg frames; edges",
        builder: furniture::build_ironing_board,
    },
    Family {
        name: "bar",
        description: "round or square bar lying on the table; anywhere along it",
        builder: frames::build_bar,
    },
    Family {
        name: "basin",
        description: "wide flared basin with a flat lip; taken over the lip",
        builder: containers::build_basin,
    },
    Family {
        name: "crate",
        description: "slatted crate: corner posts, side slats, floor; top slats",
        builder: containers::build_crate,
    },
    Family {
        name: "stock_pot",
        description: "lidded pot: lid skirt over a flange, knob, side loop handles; handles, skirt, knob",
        builder: lidded::build_stock_pot,
    },
    Family {
        name: "cooler_box",
        description: "closed box with an overhanging lid and bar handles off its ends; handles, lid lip",
        builder: lidded::build_cooler_box,
    },
    Family {
        name: "jerry_can",
        description: "tall can with a bar handle on two posts along its top and a spout; top handle",
        builder: lidded::build_jerry_can,
    },
    Family {
        name: "ladder",
        description: "short ladder lying flat, askew: rails on edge, round rungs; rails or rungs",
        builder: racks::build_ladder,
    },
    Family {
        name: "shelf_unit",
        description: "open shelf unit: end panels, shelves, a back; panel tops, top shelf's front",
        builder: racks::build_shelf_unit,
    },
    Family {
        name: "shoe_rack",
        description: "end panels joined by two tiers of round rods; top back rod, panel tops",
        builder: racks::build_shoe_rack,
    },
    Family {
        name: "sawhorse",
        description: "top beam on two pairs of splayed, braced legs; beam from above, legs from the end",
        builder: racks::build_sawhorse,
    },
    Family {
        name: "picture_frame",
        description: "picture or window frame lying flat at any angle; its bars, from above",
        builder: racks::build_picture_frame,
    },
    Family {
        name: "pipe_section",
        description: "pipe lying on its side at any angle; its end walls, from the ends",
        builder: turned::build_pipe_section,
    },
    Family {
        name: "cable_reel",
        description: "reel lying on its side: two flanges on a wound drum; flange rims from above",
        builder: turned::build_cable_reel,
    },
];

/// Every family, in a fixed order.
pub fn families() -> &'static [Family] {
    &FAMILIES
}

/// The family of this name.
pub fn family(name: &str) -> Result<&'static Family, LibraryError> {
    FAMILIES
        .iter()
        .find(|f| f.name == name)
        .ok_or_else(|| LibraryError::UnknownFamily {
            name: name.to_owned(),
            known: FAMILIES.iter().map(|f| f.name).collect::<Vec<_>>().join(", "),
        })
}

/// Draws the object of `family` for `seed` (see [`Family::build`]).
pub fn build(family_name: &str, seed: u64) -> Result<Object, LibraryError> {
    Ok(family(family_name)?.build(seed))
}

// ---------------------------------------------------------------------------------------------
// Split

/// Which part of the data an object belongs to.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Split {
    /// Training objects (80 % of each training family's seeds).
    Train,
    /// Validation objects (10 %).
    Val,
    /// Test objects (10 %).
    Test,
    /// Every object of the [`HELD_OUT_FAMILIES`]: never trained on.
    HeldOut,
}

impl Split {
    /// Lower-case name: train, val, test, held_out.
    pub fn name(self) -> &'static str {
        match self {
            Split::Train => "train",
            Split::Val => "val",
            Split::Test => "test",
            Split::HeldOut => "held_out",
        }
    }
}

impl std::fmt::Display for Split {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// Salts that keep the parameter draw and the split assignment independent of each other.
const PARAMETER_SALT: u64 = 0x7061_7261_6d73; // "params"
const SPLIT_SALT: u64 = 0x0073_706c_6974; // "split"

/// A stable 64-bit hash of (family name, seed, salt): FNV-1a over the name, then the seed and
/// salt folded in through the SplitMix64 finaliser. Fixed here (not std's hasher, which may
/// change between releases) so splits and objects never move.
fn mix(family: &str, seed: u64, salt: u64) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in family.bytes() {
        h ^= b as u64;
        h = h.wrapping_mul(0x0100_0000_01b3);
    }
    let mut z = h ^ seed.wrapping_mul(0x9e37_79b9_7f4a_7c15) ^ salt.rotate_left(17);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// The split of (family, seed): [`Split::HeldOut`] for the held-out families, otherwise train,
/// val or test by a stable hash (80/10/10). Any name gets an answer; only library families are
/// meaningful.
pub fn split_of(family: &str, seed: u64) -> Split {
    if HELD_OUT_FAMILIES.contains(&family) {
        return Split::HeldOut;
    }
    match mix(family, seed, SPLIT_SALT) % 10 {
        0..=7 => Split::Train,
        8 => Split::Val,
        _ => Split::Test,
    }
}

/// The first `count_per_family` seeds (counting up from 0) of every family that falls in
/// `split`, family by family in [`families`] order. Held-out families appear only under
/// [`Split::HeldOut`], the others only under train, val and test.
pub fn objects_in(split: Split, count_per_family: usize) -> Vec<(&'static str, u64)> {
    let mut out = Vec::new();
    for f in families() {
        if HELD_OUT_FAMILIES.contains(&f.name) != (split == Split::HeldOut) {
            continue;
        }
        out.extend(
            (0u64..)
                .filter(|&seed| split_of(f.name, seed) == split)
                .take(count_per_family)
                .map(|seed| (f.name, seed)),
        );
    }
    out
}

// ---------------------------------------------------------------------------------------------
// Writing

/// The files [`write_object`] wrote.
#[derive(Debug, Clone, PartialEq)]
pub struct WrittenObject {
    /// The mesh, OBJ.
    pub mesh: PathBuf,
    /// The sampled cloud with outward normals, binary PLY (x y z nx ny nz, doubles).
    pub cloud: PathBuf,
    /// Family, seed, split, parameters and grasp features, YAML.
    pub parameters: PathBuf,
    /// The object's split.
    pub split: Split,
}

#[derive(serde::Serialize)]
struct FeatureRecord {
    name: &'static str,
    width: f64,
    spread: f64,
    /// TCP position, m, object frame.
    position: [f64; 3],
    /// TCP orientation, quaternion [x, y, z, w].
    orientation_xyzw: [f64; 4],
}

#[derive(serde::Serialize)]
struct ObjectRecord {
    family: &'static str,
    seed: u64,
    split: &'static str,
    largest_extent: f64,
    mesh: String,
    cloud: String,
    cloud_points: usize,
    parameters: BTreeMap<&'static str, f64>,
    features: Vec<FeatureRecord>,
}

/// Builds the object of `family` for `seed` and writes, into `out_dir` (created if missing),
/// `FAMILY_SEED.obj` (the mesh), `FAMILY_SEED.ply` (`points` area-weighted surface samples with
/// outward normals, drawn with the object's seed) and `FAMILY_SEED.yaml` (its parameters, split
/// and grasp features). This is what `dagdiff objects --family F --seed S --out DIR` runs.
pub fn write_object(
    family_name: &str,
    seed: u64,
    points: usize,
    out_dir: &Path,
) -> Result<WrittenObject, LibraryError> {
    let object = build(family_name, seed)?;
    std::fs::create_dir_all(out_dir).map_err(|source| LibraryError::Io {
        path: out_dir.to_owned(),
        source,
    })?;
    let stem = format!("{}_{seed}", object.family);
    let mesh_path = out_dir.join(format!("{stem}.obj"));
    let cloud_path = out_dir.join(format!("{stem}.ply"));
    let yaml_path = out_dir.join(format!("{stem}.yaml"));
    write_obj(&object.mesh, &mesh_path)?;
    let cloud = sample_surface(&object.mesh, points, seed);
    crate::cloud::io::write_ply(&cloud_path, &cloud.points, Some(&cloud.normals), true)?;
    let file_name = |p: &Path| {
        p.file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default()
    };
    let record = ObjectRecord {
        family: object.family,
        seed,
        split: object.split().name(),
        largest_extent: object.largest_extent(),
        mesh: file_name(&mesh_path),
        cloud: file_name(&cloud_path),
        cloud_points: cloud.len(),
        parameters: object.parameters.iter().copied().collect(),
        features: object
            .features
            .iter()
            .map(|f| FeatureRecord {
                name: f.name,
                width: f.width,
                spread: f.spread,
                position: f.tcp.translation.vector.into(),
                orientation_xyzw: quat_xyzw(&f.tcp),
            })
            .collect(),
    };
    let text = serde_yaml::to_string(&record).map_err(|source| LibraryError::Yaml {
        path: yaml_path.clone(),
        source,
    })?;
    std::fs::write(&yaml_path, text).map_err(|source| LibraryError::Io {
        path: yaml_path.clone(),
        source,
    })?;
    Ok(WrittenObject {
        mesh: mesh_path,
        cloud: cloud_path,
        parameters: yaml_path,
        split: object.split(),
    })
}

// ---------------------------------------------------------------------------------------------
// Building blocks

/// Parameter draws of one object, recorded as they are made.
struct Draw {
    rng: ChaCha8Rng,
    parameters: Vec<(&'static str, f64)>,
}

impl Draw {
    /// A value uniform in [lo, hi], recorded under `name`.
    fn uniform(&mut self, name: &'static str, lo: f64, hi: f64) -> f64 {
        let v = self.rng.random_range(lo..=hi);
        self.record(name, v)
    }

    /// A whole number uniform in [lo, hi], recorded under `name`.
    fn count(&mut self, name: &'static str, lo: u32, hi: u32) -> u32 {
        let v = self.rng.random_range(lo..=hi);
        self.record(name, v as f64);
        v
    }

    /// Records a value derived from the draws (so the parameter file says it).
    fn record(&mut self, name: &'static str, v: f64) -> f64 {
        self.parameters.push((name, v));
        v
    }
}

/// An object under construction: its parts so far and its grasp features.
#[derive(Default)]
struct Shape {
    mesh: Mesh,
    features: Vec<GraspFeature>,
}

impl Shape {
    fn part(&mut self, m: Mesh) {
        self.mesh.append(&m);
    }

    /// A grasp feature with the TCP at `at`, approaching along `approach`, closing along
    /// `closing` (perpendicular to it by construction) across `width`.
    fn feature(
        &mut self,
        name: &'static str,
        at: [f64; 3],
        approach: Vector3<f64>,
        closing: Vector3<f64>,
        width: f64,
        spread: f64,
    ) {
        let tcp = tcp_pose(Point3::from(at), &approach, &closing)
            .expect("feature approach and closing axes are perpendicular by construction");
        self.features.push(GraspFeature {
            name,
            tcp,
            width,
            spread,
        });
    }

    /// Moves the shape so its bounding box is centred on x = y = 0 with its bottom on z = 0.
    fn stand_centred(&mut self) {
        let (lo, hi) = bounds(&self.mesh);
        let shift = Vector3::new(-0.5 * (lo.x + hi.x), -0.5 * (lo.y + hi.y), -lo.z);
        for v in &mut self.mesh.vertices {
            *v += shift;
        }
        for f in &mut self.features {
            f.tcp.translation.vector += shift;
        }
    }
}

fn bounds(mesh: &Mesh) -> (Point3<f64>, Point3<f64>) {
    let mut lo = Point3::from([f64::INFINITY; 3]);
    let mut hi = Point3::from([f64::NEG_INFINITY; 3]);
    for p in &mesh.vertices {
        lo = lo.inf(p);
        hi = hi.sup(p);
    }
    (lo, hi)
}

/// An axis-aligned box between two corners.
fn block(lo: [f64; 3], hi: [f64; 3]) -> Mesh {
    let (lo, hi) = (Point3::from(lo), Point3::from(hi));
    Mesh::cuboid(nalgebra::center(&lo, &hi), 0.5 * (hi - lo))
}

/// A vertical round prism (disc, post, motor can) of `radius` about (x, y) from z0 to z1.
fn disc(x: f64, y: f64, radius: f64, z0: f64, z1: f64) -> Mesh {
    let mut m = sweep_solid(&circle_footprint(radius, ROUND_SEGMENTS), &[(0.0, z0), (0.0, z1)]);
    for v in &mut m.vertices {
        v.x += x;
        v.y += y;
    }
    m
}

fn p(x: f64, y: f64, z: f64) -> Point3<f64> {
    Point3::new(x, y, z)
}

const DOWN: Vector3<f64> = Vector3::new(0.0, 0.0, -1.0);
const X: Vector3<f64> = Vector3::new(1.0, 0.0, 0.0);
const Y: Vector3<f64> = Vector3::new(0.0, 1.0, 0.0);
const Z: Vector3<f64> = Vector3::new(0.0, 0.0, 1.0);

/// Half the widest pad across its face (the xArm Gripper's 32 mm finger), m: a round rim curves
/// away from a straight pad over this half width.
const WIDEST_PAD_HALF: f64 = 0.016;
/// Half the longest pad along the approach (the xArm's 25 mm), m.
const LONGEST_PAD_HALF: f64 = 0.0125;
/// How far below the top a from-above grasp on a flared rim puts the TCP, m: less than
/// [`TOP_INSET`], so the pads reach less far down the leaning inner wall.
const FLARED_TOP_INSET: f64 = 0.003;

/// Width spread of a from-above grasp across a round rim whose inner wall has radius `inner`
/// and leans in by `slope` (horizontal per vertical) going down, the TCP `inset` below the top:
/// a flat pad spans a chord, so the inner wall meets it at the chord's ends (the sagitta, plus
/// the polygon's chord error over one segment), and the pads reach down the leaning wall.
fn round_rim_spread(inner: f64, slope: f64, inset: f64) -> f64 {
    let sagitta = WIDEST_PAD_HALF * WIDEST_PAD_HALF / (2.0 * inner);
    let facets = inner * (1.0 - (std::f64::consts::PI / ROUND_SEGMENTS as f64).cos());
    sagitta + facets + slope * (inset + LONGEST_PAD_HALF) + STRAIGHT_SPREAD
}

/// How far behind a round part's axis (towards the palm) a TCP closing across it sits, m: the
/// Lite 6 gripper's palm face is only 15.5 mm behind its TCP, so a TCP on the axis of a 16 mm
/// radius leg would put the palm into it; 5 mm back keeps both pads over the axis plane (they
/// reach 7.5 mm either side of the TCP along the approach).
const ROUND_PART_BACKOFF: f64 = 0.005;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mix_is_pinned() {
        // Pinned values: a change here moves objects between splits and redraws every object.
        assert_eq!(mix("tray", 0, SPLIT_SALT), 0x19d6_7800_009e_440a);
        assert_eq!(mix("bucket", 41, PARAMETER_SALT), 0xc551_ff6f_8728_bee6);
        assert_ne!(mix("tray", 0, SPLIT_SALT), mix("tray", 1, SPLIT_SALT));
        assert_ne!(mix("tray", 0, SPLIT_SALT), mix("tray", 0, PARAMETER_SALT));
        assert_ne!(mix("tray", 0, SPLIT_SALT), mix("crate", 0, SPLIT_SALT));
    }

    #[test]
    fn family_names_are_unique_and_held_out_ones_exist() {
        let names: std::collections::HashSet<_> = families().iter().map(|f| f.name).collect();
        assert_eq!(names.len(), families().len());
        for h in HELD_OUT_FAMILIES {
            assert!(names.contains(h), "{h}");
        }
        assert!(matches!(
            family("teapot"),
            Err(LibraryError::UnknownFamily { .. })
        ));
    }
}
