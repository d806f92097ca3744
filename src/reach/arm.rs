//! One arm of the cell: its URDF chain (loaded with urdf-rs and k), base pose, gripper and body.

use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

use k::nalgebra as kna;
use nalgebra::{Quaternion, Translation3, UnitQuaternion, Vector3};
use parry3d::shape::{Ball, Capsule, Cuboid, Cylinder};

use super::collision::{self, Attachment, BodyPart, PlacedPart, Primitive};
use super::kinematics::{IkParams, JointChain, ReachBound, RevoluteJoint};
use super::ReachError;
use crate::geometry::{Pose, XyzRpy};
use crate::gripper::GripperParams;

/// One arm of the cell.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ArmParams {
    /// Name used in published messages, e.g. "xarm7".
    pub name: String,
    /// URDF file, relative to the configuration file's folder when not absolute.
    pub urdf: PathBuf,
    /// Link whose frame is the flange the gripper mounts on.
    pub flange_link: String,
    /// Arm base in the world frame.
    pub base: XyzRpy,
    /// Joint configuration IK starts from (URDF joint order).
    pub home: Vec<f64>,
    /// Rated payload at the flange, kg, the gripper included (the vendor's figure).
    pub payload: f64,
    /// The gripper mounted on the flange.
    pub gripper: GripperParams,
    /// The arm driver's prefix of this arm's link and joint names (xarm_ros2's dual driver:
    /// `L_` and `R_`): published joint names and the base's TF frame carry it.
    #[serde(default)]
    pub prefix: String,
}

impl ArmParams {
    /// The force this arm can carry beyond its gripper's weight, N, under `gravity` (m/s^2):
    /// what is left of its payload for the object.
    pub fn carry_force(&self, gravity: f64) -> f64 {
        (self.payload - self.gripper.mass).max(0.0) * gravity
    }
}

/// Seed of the random IK restarts: fixed, so that a plan is reproducible.
const IK_RNG_SEED: u64 = 0x0da6_d1ff;

/// How far a link may dip below the table top and still count as above it, m: float rounding
/// of parts that rest on it, not a real allowance.
const TABLE_TOLERANCE: f64 = 1e-4;

/// One arm: kinematics from its URDF (base link to `flange_link`), placed in the world at its
/// base pose, with the gripper's TCP at `tcp_offset` along the flange z axis.
///
/// All poses it takes and returns are in the world frame; joint vectors are in the URDF's joint
/// order from the base to the flange. An `Arm` holds no mutable state, so one can serve IK from
/// several threads at once.
#[derive(Debug, Clone)]
pub struct Arm {
    name: String,
    urdf: PathBuf,
    /// The URDF's root link: the frame `base` places in the world.
    root_link: String,
    flange_link: String,
    base: Pose,
    base_inverse: Pose,
    /// Base frame -> TCP.
    chain: JointChain,
    flange_to_tcp: Pose,
    home: Vec<f64>,
    gripper: GripperParams,
    body: Vec<BodyPart>,
    /// Pairs of `body` indices the self-collision check tests: MoveIt's allowed-collision
    /// matrix, in short (no pair on one link or on adjacent links, none touching at home).
    self_pairs: Vec<(usize, usize)>,
    /// Indices of `body` kept above the table top: all but the base-mounted parts, the gripper
    /// (the planner checks it against the scene) and any part already below it at home.
    table_parts: Vec<usize>,
    /// Where the TCP can possibly be: rejects far targets before IK.
    reach: ReachBound,
    /// True when rolling the TCP by pi about its z axis is the same as turning the last joint
    /// by pi (its axis is the TCP z axis and its range spans a full turn): then the rolled grasp
    /// needs no second IK.
    roll_is_last_joint: bool,
    settings: IkParams,
}

/// An IK solution for a parallel-jaw grasp, which is the same grasp after a pi roll about the
/// approach axis.
#[derive(Debug, Clone, PartialEq)]
pub struct GraspSolution {
    /// Joint positions, URDF order.
    pub joints: Vec<f64>,
    /// The TCP pose those joints reach (world): the target, or the target rolled by pi about
    /// its z axis, whichever scored better.
    pub tcp: Pose,
    /// Normalised distance to the nearest joint limit of `joints` (1 mid-range, 0 at a limit).
    pub score: f64,
}

fn from_k(p: &kna::Isometry3<f64>) -> Pose {
    let t = p.translation.vector;
    let q = p.rotation.quaternion();
    Pose::from_parts(
        Translation3::new(t.x, t.y, t.z),
        UnitQuaternion::new_unchecked(Quaternion::new(q.w, q.i, q.j, q.k)),
    )
}

fn from_k_vector(v: &kna::Vector3<f64>) -> Vector3<f64> {
    Vector3::new(v.x, v.y, v.z)
}

/// A URDF collision geometry as a parry primitive placed at `origin` in its link frame.
fn primitive_from_k(
    file: &Path,
    link: &str,
    origin: Pose,
    geometry: &k::link::Geometry<f64>,
) -> Result<(Pose, Primitive), ReachError> {
    use k::link::Geometry;
    let along_z = Pose::from_parts(origin.translation, origin.rotation * collision::y_to_z());
    let positive = |what: &str, v: f64| {
        if v.is_finite() && v > 0.0 {
            Ok(v as f32)
        } else {
            Err(ReachError::BadGeometry {
                file: file.to_owned(),
                link: link.to_owned(),
                message: format!("{what} must be a finite number > 0, got {v}"),
            })
        }
    };
    Ok(match geometry {
        Geometry::Box { depth, width, height } => (
            origin,
            Primitive::Cuboid(Cuboid::new(parry3d::math::Vector::new(
                positive("box size x", *depth)? / 2.0,
                positive("box size y", *width)? / 2.0,
                positive("box size z", *height)? / 2.0,
            ))),
        ),
        Geometry::Cylinder { radius, length } => (
            along_z,
            Primitive::Cylinder(Cylinder::new(
                positive("cylinder length", *length)? / 2.0,
                positive("cylinder radius", *radius)?,
            )),
        ),
        Geometry::Capsule { radius, length } => (
            along_z,
            Primitive::Capsule(Capsule::new_y(
                positive("capsule length", *length)? / 2.0,
                positive("capsule radius", *radius)?,
            )),
        ),
        Geometry::Sphere { radius } => (
            origin,
            Primitive::Ball(Ball::new(positive("sphere radius", *radius)?)),
        ),
        Geometry::Mesh { filename, .. } => {
            return Err(ReachError::BadGeometry {
                file: file.to_owned(),
                link: link.to_owned(),
                message: format!(
                    "collision mesh {filename}: expected box, cylinder, capsule or sphere \
                     primitives (meshes make the clearance check too slow)"
                ),
            })
        }
    })
}

/// The gripper as one box in the TCP frame, from the flange to the fingertips, wide enough for
/// the palm and the fully open fingers: a conservative envelope for arm-arm clearance.
fn gripper_box(g: &GripperParams) -> (Pose, Primitive) {
    // The pad is centred on the TCP and ends at the fingertip (docs/design.md, GripperParams).
    let fingertip = 0.5 * g.pad_length;
    let palm_face = fingertip - g.finger_length;
    let back = (-g.tcp_offset).min(palm_face - g.palm[2]);
    let half_x = 0.5 * g.palm[0].max(g.finger_width);
    let half_y = 0.5 * g.palm[1].max(g.max_opening + 2.0 * g.finger_thickness);
    let half_z = 0.5 * (fingertip - back);
    (
        Pose::translation(0.0, 0.0, 0.5 * (fingertip + back)),
        Primitive::Cuboid(Cuboid::new(parry3d::math::Vector::new(
            half_x as f32,
            half_y as f32,
            half_z as f32,
        ))),
    )
}

/// The pairs of parts the self-collision check tests (indices into the body, whose parts are
/// `at_home`), as MoveIt's setup assistant builds its allowed-collision matrix, link by link:
/// no pair on one link or on adjacent links (`ranks`), and none on two links any of whose parts
/// overlap at home.
fn self_check_pairs(arm: &str, at_home: &[PlacedPart<'_>], ranks: &[usize]) -> Vec<(usize, usize)> {
    let n = at_home.len();
    let candidates = (0..n).flat_map(|i| (i + 1..n).map(move |j| (i, j)));
    let allowed: std::collections::BTreeSet<(usize, usize)> = candidates
        .clone()
        .filter(|&(i, j)| ranks[i].abs_diff(ranks[j]) > 1 && collision::overlap(&at_home[i], &at_home[j]))
        .map(|(i, j)| (ranks[i], ranks[j]))
        .collect();
    for &(a, b) in &allowed {
        let link = |r: usize| at_home[ranks.iter().position(|&x| x == r).unwrap_or(0)].link();
        tracing::debug!(
            "{arm}: {} and {} overlap at home; their collisions are allowed",
            link(a),
            link(b)
        );
    }
    candidates
        .filter(|&(i, j)| ranks[i].abs_diff(ranks[j]) > 1 && !allowed.contains(&(ranks[i], ranks[j])))
        .collect()
}

/// The parts the table check keeps above world z = 0: not those mounted on the base (they stand
/// on the table by construction), not the gripper (the planner checks it against the table and
/// the object), and not a part already below the table at home (warned: check `arms[].home`).
fn table_check_parts(arm: &str, body: &[BodyPart], at_home: &[PlacedPart<'_>]) -> Vec<usize> {
    (0..body.len())
        .filter(|&i| !matches!(body[i].attachment, Attachment::Base | Attachment::Tool))
        .filter(|&i| {
            let z = collision::lowest_z(&at_home[i]);
            if z < -TABLE_TOLERANCE {
                tracing::warn!(
                    "{arm}: link {} is {:.3} m below the table top at home; not checked against it",
                    body[i].link,
                    -z
                );
            }
            z >= -TABLE_TOLERANCE
        })
        .collect()
}

/// The URDF's root: the one link no joint has as its child.
fn root_link(robot: &urdf_rs::Robot) -> String {
    robot
        .links
        .iter()
        .find(|l| !robot.joints.iter().any(|j| j.child.link == l.name))
        .map(|l| l.name.clone())
        .unwrap_or_default()
}

/// The URDF's serial chain from its root to `flange_link`.
fn flange_chain(
    file: &Path,
    robot: &urdf_rs::Robot,
    flange_link: &str,
) -> Result<k::SerialChain<f64>, ReachError> {
    check_revolute_limits(file, robot)?;
    let tree = k::Chain::<f64>::from(robot);
    let flange = tree
        .find_link(flange_link)
        .ok_or_else(|| ReachError::MissingLink {
            file: file.to_owned(),
            link: flange_link.to_owned(),
            available: robot
                .links
                .iter()
                .map(|l| l.name.as_str())
                .collect::<Vec<_>>()
                .join(", "),
        })?;
    Ok(k::SerialChain::from_end(flange))
}

/// Every revolute joint of the URDF has finite limits with lower < upper. The `k` crate panics
/// on lower > upper and drops equal limits (a revolute joint without a `<limit>` reads as 0 .. 0),
/// which would make the joint continuous; both are the URDF's error, named here.
fn check_revolute_limits(file: &Path, robot: &urdf_rs::Robot) -> Result<(), ReachError> {
    for joint in &robot.joints {
        let (lower, upper) = (joint.limit.lower, joint.limit.upper);
        if matches!(joint.joint_type, urdf_rs::JointType::Revolute)
            && !(lower.is_finite() && upper.is_finite() && lower < upper)
        {
            return Err(ReachError::BadJoint {
                file: file.to_owned(),
                joint: joint.name.clone(),
                message: format!("expected finite limits with lower < upper, got {lower} .. {upper}"),
            });
        }
    }
    Ok(())
}

/// A revolute joint's limits: the URDF's, or two turns either way for a continuous joint.
fn revolute_limits(file: &Path, joint: &k::joint::Joint<f64>) -> Result<(f64, f64), ReachError> {
    match &joint.limits {
        Some(r) if r.min.is_finite() && r.max.is_finite() && r.min < r.max => Ok((r.min, r.max)),
        // URDF continuous joints carry no limits: allow two turns either way, as the arms' own
        // unlimited joints do.
        None => Ok((-std::f64::consts::TAU, std::f64::consts::TAU)),
        Some(r) => Err(ReachError::BadJoint {
            file: file.to_owned(),
            joint: joint.name.clone(),
            message: format!(
                "expected finite limits with lower < upper, got {} .. {}",
                r.min, r.max
            ),
        }),
    }
}

/// The URDF chain walked from the base to the flange: fixed joints folded into the next
/// revolute joint's origin (or into the flange transform at the end), and each link's collision
/// primitives attached to the frame of the last revolute joint before it.
struct ChainWalk {
    joints: Vec<RevoluteJoint>,
    body: Vec<BodyPart>,
    /// Rank of each part's link among the links with geometry, root first: links one rank
    /// apart are adjacent (a link with no geometry, such as the flange, does not count).
    ranks: Vec<usize>,
    /// The rank of the next link with geometry.
    rank: usize,
    /// The fixed joints since the last revolute joint.
    pending: Pose,
}

impl ChainWalk {
    /// Walks `serial`, the chain of the URDF in `file` from its root to `flange_link`.
    fn new(file: &Path, serial: &k::SerialChain<f64>, flange_link: &str) -> Result<ChainWalk, ReachError> {
        let mut walk = ChainWalk {
            joints: Vec::new(),
            body: Vec::new(),
            ranks: Vec::new(),
            rank: 0,
            pending: Pose::identity(),
        };
        for node in serial.iter() {
            // The joint's and the link's guards lock one node: one at a time.
            walk.add_joint(file, &node.joint())?;
            walk.attach_link(file, node.link().as_ref())?;
        }
        if walk.joints.is_empty() || walk.joints.len() > super::kinematics::MAX_DOF {
            return Err(ReachError::BadJoint {
                file: file.to_owned(),
                joint: flange_link.to_owned(),
                message: format!(
                    "expected 1 to {} revolute joints between the root and the flange, got {}",
                    super::kinematics::MAX_DOF,
                    walk.joints.len()
                ),
            });
        }
        Ok(walk)
    }

    /// A fixed joint joins the pending transform; a revolute one takes it as its origin.
    fn add_joint(&mut self, file: &Path, joint: &k::joint::Joint<f64>) -> Result<(), ReachError> {
        let origin = from_k(joint.origin());
        match &joint.joint_type {
            k::JointType::Fixed => self.pending *= origin,
            k::JointType::Rotational { axis } => {
                let (lower, upper) = revolute_limits(file, joint)?;
                self.joints.push(RevoluteJoint {
                    name: joint.name.clone(),
                    origin: self.pending * origin,
                    axis: nalgebra::Unit::new_normalize(from_k_vector(axis)),
                    lower,
                    upper,
                });
                self.pending = Pose::identity();
            }
            k::JointType::Linear { .. } => {
                return Err(ReachError::BadJoint {
                    file: file.to_owned(),
                    joint: joint.name.clone(),
                    message: "expected revolute or fixed joints, got a prismatic one".into(),
                })
            }
        }
        Ok(())
    }

    /// The link's collision primitives, on the frame of the last revolute joint so far.
    fn attach_link(&mut self, file: &Path, link: Option<&k::link::Link<f64>>) -> Result<(), ReachError> {
        let attachment = match self.joints.len() {
            0 => Attachment::Base,
            n => Attachment::Joint(n - 1),
        };
        if let Some(link) = link {
            for c in &link.collisions {
                let (offset, primitive) =
                    primitive_from_k(file, &link.name, self.pending * from_k(c.origin()), &c.geometry)?;
                self.body
                    .push(BodyPart::new(link.name.clone(), attachment, offset, primitive));
                self.ranks.push(self.rank);
            }
            if !link.collisions.is_empty() {
                self.rank += 1;
            }
        }
        Ok(())
    }

    /// The chain to the TCP, `flange_to_tcp` past the flange, and the body with the gripper's
    /// box on the tool (with its rank).
    fn finish(
        mut self,
        gripper: &GripperParams,
        flange_to_tcp: Pose,
    ) -> (JointChain, Vec<BodyPart>, Vec<usize>) {
        let flange_from_last_joint = self.pending;
        let (box_offset, box_primitive) = gripper_box(gripper);
        self.body.push(BodyPart::new(
            gripper.model.clone(),
            Attachment::Tool,
            box_offset,
            box_primitive,
        ));
        self.ranks.push(self.rank);
        let chain = JointChain {
            joints: self.joints,
            tip: flange_from_last_joint * flange_to_tcp,
        };
        (chain, self.body, self.ranks)
    }
}

/// Refuses a home position of the wrong length or outside the joints' limits.
fn check_home(file: &Path, cfg: &ArmParams, chain: &JointChain) -> Result<(), ReachError> {
    if cfg.home.len() != chain.dof() {
        return Err(ReachError::Home {
            file: file.to_owned(),
            arm: cfg.name.clone(),
            message: format!(
                "expected {} joint positions (the URDF's revolute joints up to {}), got {}",
                chain.dof(),
                cfg.flange_link,
                cfg.home.len()
            ),
        });
    }
    if let Some((j, q)) = chain
        .joints
        .iter()
        .zip(&cfg.home)
        .find(|(j, q)| !(j.lower..=j.upper).contains(*q))
    {
        return Err(ReachError::Home {
            file: file.to_owned(),
            arm: cfg.name.clone(),
            message: format!(
                "{} = {q} is outside its limits {} .. {}",
                j.name, j.lower, j.upper
            ),
        });
    }
    Ok(())
}

/// Whether rolling the TCP by pi about its z axis is turning the last joint by pi: its axis is
/// the TCP z axis and its range spans a full turn.
fn roll_is_last_joint(chain: &JointChain) -> bool {
    let last = chain.joints.last().expect("at least one joint");
    let tip = &chain.tip;
    let tip_axis = tip.rotation * Vector3::z();
    tip_axis.cross(&last.axis).norm() < 1e-9
        && tip.translation.vector.cross(&last.axis).norm() < 1e-9
        && last.upper - last.lower >= std::f64::consts::TAU
}

impl Arm {
    /// Load an arm: its URDF (`cfg.urdf`, relative to `base_dir` when not absolute,
    /// [`crate::yaml::resolve_path`]) from the root link to `cfg.flange_link`, placed at `cfg.base`.
    pub fn from_config(cfg: &ArmParams, base_dir: &Path) -> Result<Arm, ReachError> {
        let file = crate::yaml::resolve_path(base_dir, &cfg.urdf);
        let robot = urdf_rs::read_file(&file).map_err(|source| ReachError::Urdf {
            file: file.clone(),
            source,
        })?;
        let serial = flange_chain(&file, &robot, &cfg.flange_link)?;
        let walk = ChainWalk::new(&file, &serial, &cfg.flange_link)?;
        let flange_to_tcp = Pose::translation(0.0, 0.0, cfg.gripper.tcp_offset);
        let (chain, body, ranks) = walk.finish(&cfg.gripper, flange_to_tcp);
        check_home(&file, cfg, &chain)?;

        let reach = chain.reach_bound();
        let roll_is_last_joint = roll_is_last_joint(&chain);
        let base = cfg.base.to_pose();
        let root_link = root_link(&robot);
        let at_home = collision::place(&body, &base, &chain.frames(&cfg.home));
        let self_pairs = self_check_pairs(&cfg.name, &at_home, &ranks);
        let table_parts = table_check_parts(&cfg.name, &body, &at_home);
        Ok(Arm {
            name: cfg.name.clone(),
            urdf: file,
            root_link,
            flange_link: cfg.flange_link.clone(),
            base,
            base_inverse: base.inverse(),
            chain,
            flange_to_tcp,
            home: cfg.home.clone(),
            gripper: cfg.gripper.clone(),
            body,
            self_pairs,
            table_parts,
            reach,
            roll_is_last_joint,
            settings: IkParams::default(),
        })
    }

    /// The arm's name from the configuration.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// The URDF's root link, whose frame is the arm's base.
    pub fn root_link(&self) -> &str {
        &self.root_link
    }

    /// The URDF file the arm was loaded from.
    pub fn urdf_path(&self) -> &Path {
        &self.urdf
    }

    /// The URDF link the gripper mounts on.
    pub fn flange_link(&self) -> &str {
        &self.flange_link
    }

    /// Number of joints (revolute joints between the root and the flange).
    pub fn dof(&self) -> usize {
        self.chain.dof()
    }

    /// Joint names, URDF order.
    pub fn joint_names(&self) -> Vec<&str> {
        self.chain.joints.iter().map(|j| j.name.as_str()).collect()
    }

    /// Joint limits `(lower, upper)`, rad, URDF order.
    pub fn joint_limits(&self) -> Vec<(f64, f64)> {
        self.chain.joints.iter().map(|j| (j.lower, j.upper)).collect()
    }

    /// The arm base in the world frame.
    pub fn base(&self) -> &Pose {
        &self.base
    }

    /// The configuration IK starts from first.
    pub fn home(&self) -> &[f64] {
        &self.home
    }

    /// The gripper on this arm.
    pub fn gripper(&self) -> &GripperParams {
        &self.gripper
    }

    /// Flange -> TCP: `tcp_offset` along the flange z axis.
    pub fn flange_to_tcp(&self) -> &Pose {
        &self.flange_to_tcp
    }

    /// Whether the gripper can hold a feature `width` wide (its opening range).
    pub fn takes_width(&self, width: f64) -> bool {
        width >= self.gripper.min_opening && width <= self.gripper.max_opening
    }

    /// Whether `q` has one value per joint, each within its limits.
    pub fn within_limits(&self, q: &[f64]) -> bool {
        self.chain.within_limits(q)
    }

    /// Normalised distance of `q` to its nearest joint limit: 1 when every joint is mid-range,
    /// 0 when one is at a limit.
    pub fn limit_margin(&self, q: &[f64]) -> f64 {
        self.chain.limit_margin(q)
    }

    /// The flange pose in the world at `q`.
    ///
    /// # Panics
    /// If `q.len()` is not [`Arm::dof`].
    fn fk_flange(&self, q: &[f64]) -> Pose {
        self.fk_tcp(q) * self.flange_to_tcp.inverse()
    }

    /// The flange pose in the arm's base frame at `q` (what the URDF alone gives).
    ///
    /// # Panics
    /// If `q.len()` is not [`Arm::dof`].
    pub fn fk_flange_in_base(&self, q: &[f64]) -> Pose {
        self.base_inverse * self.fk_flange(q)
    }

    /// The TCP pose in the world at `q`.
    ///
    /// # Panics
    /// If `q.len()` is not [`Arm::dof`].
    pub fn fk_tcp(&self, q: &[f64]) -> Pose {
        assert_eq!(q.len(), self.dof(), "{}: joint vector length", self.name);
        self.base * self.chain.tip_pose(q)
    }

    /// A cheap necessary condition for reaching `target` (world TCP pose): the wrist point it
    /// implies lies within the arm's reach of the shoulder.
    pub fn may_reach(&self, target: &Pose) -> bool {
        let in_base = self.base_inverse * target;
        self.reach.admits(&(in_base * self.chain.tip.inverse()))
    }

    /// Full 6-DoF IK for the TCP at `target` (world), within the joint limits. Starts from each
    /// seed in turn, then from home, then from random configurations (reproducibly seeded).
    /// Seeds of the wrong length are skipped. Returns joint positions, URDF order.
    pub fn ik_tcp(&self, target: &Pose, seeds: &[Vec<f64>]) -> Option<Vec<f64>> {
        if !self.may_reach(target) {
            return None;
        }
        let in_base = self.base_inverse * target;
        let starts = seeds
            .iter()
            .map(Vec::as_slice)
            .chain(std::iter::once(self.home.as_slice()));
        self.chain
            .solve(&in_base, starts, &self.settings, IK_RNG_SEED, true)
    }

    /// IK for a parallel-jaw grasp at `target`: the grasp is the same after a pi roll about the
    /// approach (TCP z) axis, so both are tried and the one further from the joint limits kept.
    pub fn ik_grasp(&self, target: &Pose, seeds: &[Vec<f64>]) -> Option<GraspSolution> {
        let rolled = target * UnitQuaternion::from_axis_angle(&Vector3::z_axis(), std::f64::consts::PI);
        let first = self.ik_tcp(target, seeds).map(|q| GraspSolution {
            score: self.limit_margin(&q),
            joints: q,
            tcp: *target,
        });
        let second = match &first {
            // Same reachable set, and the rolled solution is one turn of the last joint away.
            Some(f) if self.roll_is_last_joint => self.roll_last_joint(&f.joints),
            Some(f) => {
                let mut with_first = vec![f.joints.clone()];
                with_first.extend(seeds.iter().cloned());
                self.ik_tcp(&rolled, &with_first)
            }
            None if self.roll_is_last_joint => None,
            None => self.ik_tcp(&rolled, seeds),
        }
        .map(|q| GraspSolution {
            score: self.limit_margin(&q),
            joints: q,
            tcp: rolled,
        });
        match (first, second) {
            (Some(a), Some(b)) => Some(if b.score > a.score { b } else { a }),
            (a, b) => a.or(b),
        }
    }

    /// `q` with the last joint turned by pi, the way that stays within limits and nearer
    /// mid-range.
    fn roll_last_joint(&self, q: &[f64]) -> Option<Vec<f64>> {
        let last = self.chain.joints.last()?;
        let mid = 0.5 * (last.lower + last.upper);
        let n = q.len();
        [q[n - 1] - std::f64::consts::PI, q[n - 1] + std::f64::consts::PI]
            .into_iter()
            .filter(|v| (last.lower..=last.upper).contains(v))
            .min_by(|a, b| (a - mid).abs().total_cmp(&(b - mid).abs()))
            .map(|v| {
                let mut r = q.to_vec();
                r[n - 1] = v;
                r
            })
    }

    /// IK for `target` reached by a straight move from `from` (a solution for a nearby pose):
    /// seeded only from `from`, through intermediate poses if the direct solve fails, so the
    /// answer stays on `from`'s IK branch (an approach the driver can execute).
    pub fn ik_from(&self, target: &Pose, from: &[f64]) -> Option<Vec<f64>> {
        if from.len() != self.dof() || !self.may_reach(target) {
            return None;
        }
        let start = self.fk_tcp(from);
        let seeded_only = IkParams {
            random_restarts: 0,
            ..self.settings
        };
        // Direct first; then in halves, then in quarters of the move.
        'split: for steps in [1usize, 2, 4] {
            let mut q = from.to_vec();
            for k in 1..=steps {
                let via = start.lerp_slerp(target, k as f64 / steps as f64);
                let in_base = self.base_inverse * via;
                match self
                    .chain
                    .solve(&in_base, [q.as_slice()], &seeded_only, IK_RNG_SEED, false)
                {
                    Some(next) => q = next,
                    None => continue 'split,
                }
            }
            return Some(q);
        }
        None
    }

    /// IK for the TCP at `target` (world) for the capability map's build: each seed, then
    /// `random_restarts` random starts drawn from `rng_seed`. No wrapping of multi-turn joints:
    /// the answer seeds the neighbouring cells' solves.
    pub(super) fn ik_cell(
        &self,
        target: &Pose,
        seeds: &[&[f64]],
        random_restarts: usize,
        rng_seed: u64,
    ) -> Option<Vec<f64>> {
        if !self.may_reach(target) {
            return None;
        }
        let settings = IkParams {
            random_restarts,
            ..self.settings
        };
        let in_base = self.base_inverse * target;
        self.chain
            .solve(&in_base, seeds.iter().copied(), &settings, rng_seed, false)
    }

    /// Whether any roll of the TCP about its approach axis is reached by turning the last joint
    /// alone (so a pose's reachability does not depend on its roll).
    pub(super) fn roll_is_free(&self) -> bool {
        self.roll_is_last_joint
    }

    /// What the arm's IK depends on besides the URDF, as text: the capability map's cache key
    /// hashes it (with the URDF's bytes) so that any change rebuilds the map.
    pub(super) fn reach_fingerprint(&self) -> String {
        let t = self.base.translation.vector;
        let q = self.base.rotation.quaternion();
        format!(
            "flange {}; base {:?} {:?}; tcp {:?}; home {:?}; gripper {}; ik {:?}",
            self.flange_link,
            [t.x, t.y, t.z],
            [q.w, q.i, q.j, q.k],
            self.flange_to_tcp.translation.vector.as_slice(),
            self.home,
            serde_json::to_string(&self.gripper).unwrap_or_default(),
            self.settings,
        )
    }

    /// The arm's body parts placed in the world at `q`.
    pub(crate) fn placed_body(&self, q: &[f64]) -> Vec<PlacedPart<'_>> {
        collision::place(&self.body, &self.base, &self.chain.frames(q))
    }

    /// The first link of the arm below the table top (world z = 0) at `q`, if any. Parts on the
    /// base and the gripper are not checked (see the arm's table check).
    ///
    /// # Panics
    /// If `q.len()` is not [`Arm::dof`].
    pub fn link_below_table(&self, q: &[f64]) -> Option<&str> {
        let placed = self.placed_body(q);
        self.table_parts
            .iter()
            .find(|&&i| collision::lowest_z(&placed[i]) < -TABLE_TOLERANCE)
            .map(|&i| self.body[i].link.as_str())
    }

    /// The first pair of the arm's own links (or link and gripper) that overlap at `q`, among
    /// the pairs its allowed-collision matrix checks; `None` when it is free of itself.
    ///
    /// # Panics
    /// If `q.len()` is not [`Arm::dof`].
    pub fn self_collision(&self, q: &[f64]) -> Option<(&str, &str)> {
        let placed = self.placed_body(q);
        self.self_pairs
            .iter()
            .find(|&&(i, j)| collision::overlap(&placed[i], &placed[j]))
            .map(|&(i, j)| (self.body[i].link.as_str(), self.body[j].link.as_str()))
    }

    /// Number of part pairs the self-collision check tests.
    pub fn self_check_pair_count(&self) -> usize {
        self.self_pairs.len()
    }

    /// Number of collision primitives (URDF links plus the gripper box).
    pub fn body_part_count(&self) -> usize {
        self.body.len()
    }
}
