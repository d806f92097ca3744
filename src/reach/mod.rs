//! Reachability: the two arms' URDFs, IK and arm assignment.
//!
//! Each arm's URDF (`urdf/xarm7.urdf`, `urdf/lite6.urdf`) is read with urdf-rs and turned into a
//! kinematic tree by `k`; the serial chain from the root to the configured flange link is then
//! copied into plain nalgebra 0.33 (k uses nalgebra 0.30: conversion happens in `arm.rs` and
//! nowhere else), where FK, the Jacobian and a damped least-squares IK with restarts run without
//! allocation. A [`Cell`] holds the two arms and decides, for a pair of grasps, which arm takes
//! which grasp ([`Cell::assign`]): gripper opening, IK for the grasp and the pre-grasp, and at
//! both of them each arm above the table and free of itself, and clearance between the two arms
//! (parry primitives: the URDF links' collision geometry plus one box per gripper).

mod arm;
mod capability;
mod collision;
mod kinematics;

use std::path::{Path, PathBuf};

pub use arm::{Arm, ArmParams, GraspSolution};
pub use capability::{CapabilityFilterParams, CapabilityMap, CapabilityParams};

use crate::geometry::Pose;

/// What went wrong loading an arm or the cell.
#[derive(Debug, thiserror::Error)]
pub enum ReachError {
    /// The URDF file did not read or parse.
    #[error("{}: cannot load URDF: {source}", file.display())]
    Urdf {
        /// The URDF file.
        file: PathBuf,
        /// urdf-rs's error.
        source: urdf_rs::UrdfError,
    },
    /// The configured flange link is not in the URDF.
    #[error("{}: no link `{link}` (the arm's flange_link); links are: {available}", file.display())]
    MissingLink {
        /// The URDF file.
        file: PathBuf,
        /// The configured flange link.
        link: String,
        /// The URDF's link names, comma-separated.
        available: String,
    },
    /// A joint between the root and the flange is not usable.
    #[error("{}: joint `{joint}`: {message}", file.display())]
    BadJoint {
        /// The URDF file.
        file: PathBuf,
        /// The joint's name in the URDF (the flange link when the chain's length is wrong).
        joint: String,
        /// What is wrong with it (type, limits, or the chain's joint count).
        message: String,
    },
    /// A link's collision geometry is not usable.
    #[error("{}: link `{link}` collision: {message}", file.display())]
    BadGeometry {
        /// The URDF file.
        file: PathBuf,
        /// The link's name in the URDF.
        link: String,
        /// What is wrong with its collision geometry (a size, or an unsupported shape).
        message: String,
    },
    /// The configured home configuration (`arms[].home`) does not fit the URDF.
    #[error("{}: arm `{arm}` home (config arms[].home): {message}", file.display())]
    Home {
        /// The URDF file.
        file: PathBuf,
        /// The arm's configured name.
        arm: String,
        /// What does not fit (joint count or limits).
        message: String,
    },
    /// The capability map's parameters are not usable.
    #[error("capability map parameters: {message}")]
    CapabilityParams {
        /// Which parameter, and the value it must have.
        message: String,
    },
    /// The URDF could not be read to key the capability map's cache.
    #[error("{}: cannot read the URDF for the capability map's cache key: {source}", file.display())]
    CacheKey {
        /// The URDF file.
        file: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The configuration does not hold exactly two arms.
    #[error("configuration in {}: arms: expected exactly two arms, got {count}", config_dir.display())]
    ArmCount {
        /// The folder the configuration was read from.
        config_dir: PathBuf,
        /// How many arms it holds.
        count: usize,
    },
}

/// One grasp of a pair, in the world frame: the TCP pose (docs/design.md: z = approach, y = closing
/// axis) and the jaw opening at contact.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GraspTarget {
    /// TCP pose, world frame.
    pub tcp: Pose,
    /// Jaw opening at contact, m.
    pub width: f64,
}

/// Which arm takes which grasp of a pair, with the joint solutions, in grasp order: entry `i`
/// of every array belongs to grasp `i`.
#[derive(Debug, Clone, PartialEq)]
pub struct Assignment {
    /// Index into [`Cell::arms`] of the arm that takes grasp `i`.
    pub arm_for_grasp: [usize; 2],
    /// Joint positions at the grasp, in that arm's URDF order.
    pub joints: [Vec<f64>; 2],
    /// Joint positions at the pre-grasp, reached from `joints` by the straight approach.
    pub pregrasp_joints: [Vec<f64>; 2],
    /// Pre-grasp TCP poses (world): `grasp_tcp` backed off along its -z by the approach
    /// distance.
    pub pregrasp: [Pose; 2],
    /// The TCP poses `joints` reach (world): each grasp's target, or that target rolled by pi
    /// about its approach axis (the same parallel-jaw grasp) when that was further from the
    /// joint limits.
    pub grasp_tcp: [Pose; 2],
    /// Reachability, higher is better: the smallest normalised distance to a joint limit over
    /// both arms at grasp and pre-grasp (1 = every joint mid-range, 0 = one at a limit).
    pub score: f64,
}

/// Why [`Cell::try_assign_as`] refused an assignment: the first check that failed, in the order
/// they run (cheap rejects, IK, then the collision checks).
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Refusal {
    /// Grasp `grasp`'s width is outside its arm's gripper opening.
    Width {
        /// Index of the grasp in the pair (0 or 1).
        grasp: usize,
    },
    /// Grasp `grasp` is outside its arm's reach bound or capability map.
    OutOfReach {
        /// Index of the grasp in the pair (0 or 1).
        grasp: usize,
    },
    /// IK found no solution within the joint limits for grasp `grasp` (`pregrasp`: for its
    /// pre-grasp, reached by the straight approach from the grasp's solution).
    Ik {
        /// Index of the grasp in the pair (0 or 1).
        grasp: usize,
        /// Whether it was the pre-grasp that failed.
        pregrasp: bool,
    },
    /// The two arms come closer than the clearance margin at the grasp.
    ArmsAtGrasp,
    /// Grasp `grasp`'s arm puts `link` below the table top (at the pre-grasp when `pregrasp`).
    Table {
        /// Index of the grasp in the pair (0 or 1).
        grasp: usize,
        /// Whether it was at the pre-grasp.
        pregrasp: bool,
        /// The URDF link below the table top.
        link: String,
    },
    /// Grasp `grasp`'s arm runs `links.0` into its own `links.1`.
    SelfCollision {
        /// Index of the grasp in the pair (0 or 1).
        grasp: usize,
        /// Whether it was at the pre-grasp.
        pregrasp: bool,
        /// The two parts that overlap: URDF links, or a link and the gripper.
        links: (String, String),
    },
    /// The two arms come closer than the clearance margin at the pre-grasp.
    ArmsAtPregrasp,
}

impl std::fmt::Display for Refusal {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let at = |p: bool| if p { "pre-grasp" } else { "grasp" };
        match self {
            Refusal::Width { grasp } => write!(f, "grasp {grasp}: width outside the gripper's opening"),
            Refusal::OutOfReach { grasp } => write!(f, "grasp {grasp}: out of the arm's reach"),
            Refusal::Ik { grasp, pregrasp } => write!(f, "grasp {grasp}: no IK at the {}", at(*pregrasp)),
            Refusal::ArmsAtGrasp => write!(f, "the arms collide at the grasp"),
            Refusal::Table {
                grasp,
                pregrasp,
                link,
            } => {
                write!(
                    f,
                    "grasp {grasp}: {link} below the table at the {}",
                    at(*pregrasp)
                )
            }
            Refusal::SelfCollision {
                grasp,
                pregrasp,
                links,
            } => write!(
                f,
                "grasp {grasp}: {} hits {} at the {}",
                links.0,
                links.1,
                at(*pregrasp)
            ),
            Refusal::ArmsAtPregrasp => write!(f, "the arms collide at the pre-grasp"),
        }
    }
}

/// The two arms of the cell, in the configuration's order.
#[derive(Debug, Clone)]
pub struct Cell {
    /// The arms, in the configuration's order: `Assignment::arm_for_grasp` indexes this.
    pub arms: [Arm; 2],
    /// Smallest allowed distance between the two arms' bodies (links and grippers), m: the
    /// configuration's `verification.collision_margin`.
    pub clearance_margin: f64,
    /// Each arm's capability map, when one is attached: [`Cell::may_take`] asks it.
    capability: [Option<CapabilityMap>; 2],
}

/// Per-grasp result for one arm: IK at grasp and pre-grasp.
struct ArmReach {
    grasp: GraspSolution,
    pregrasp: Pose,
    pregrasp_joints: Vec<f64>,
    score: f64,
}

impl Cell {
    /// Load both arms (URDF paths resolve against `config_dir`, the configuration's folder);
    /// their grippers keep `clearance_margin` from each other's arm.
    pub fn new(arms: &[ArmParams], config_dir: &Path, clearance_margin: f64) -> Result<Cell, ReachError> {
        if arms.len() != 2 {
            return Err(ReachError::ArmCount {
                config_dir: config_dir.to_owned(),
                count: arms.len(),
            });
        }
        let a = Arm::from_config(&arms[0], config_dir)?;
        let b = Arm::from_config(&arms[1], config_dir)?;
        Ok(Cell {
            arms: [a, b],
            clearance_margin,
            capability: [None, None],
        })
    }

    /// Load (or build and cache) both arms' capability maps under `cache_dir` and attach them;
    /// see [`CapabilityMap::load_or_build`].
    pub fn load_capability_maps(
        &mut self,
        params: &CapabilityParams,
        cache_dir: &Path,
    ) -> Result<(), ReachError> {
        for i in 0..2 {
            self.capability[i] = Some(CapabilityMap::load_or_build(&self.arms[i], params, cache_dir)?);
        }
        Ok(())
    }

    /// Arm `arm`'s capability map, if one is attached.
    pub fn capability_map(&self, arm: usize) -> Option<&CapabilityMap> {
        self.capability[arm].as_ref()
    }

    /// Whether arm `arm` may reach the world TCP pose `tcp` by its capability map: a lookup of
    /// microseconds, conservative (IK may still fail); true when no map is attached.
    pub fn may_take(&self, arm: usize, tcp: &Pose) -> bool {
        self.capability[arm].as_ref().is_none_or(|m| m.may_take(tcp))
    }

    /// Smallest distance between the two arms' bodies (0 when they overlap), m, with arm `i` at
    /// `joints[i]`.
    ///
    /// # Panics
    /// If a joint vector's length is not its arm's [`Arm::dof`].
    pub fn clearance(&self, joints: [&[f64]; 2]) -> f64 {
        self.closest_links(joints).0
    }

    /// The two arms' closest links (or grippers) with arm `i` at `joints[i]`: the distance, m
    /// (0 when they overlap), then the link of arm 0 and the link of arm 1.
    ///
    /// # Panics
    /// If a joint vector's length is not its arm's [`Arm::dof`].
    pub fn closest_links(&self, joints: [&[f64]; 2]) -> (f64, String, String) {
        let a = self.arms[0].placed_body(joints[0]);
        let b = self.arms[1].placed_body(joints[1]);
        let c = collision::min_distance(&a, &b, 0.0);
        let (la, lb) = c.links.unwrap_or_default();
        (c.distance, la.to_owned(), lb.to_owned())
    }

    /// Whether the two arms keep at least `clearance_margin` apart with arm `i` at `joints[i]`.
    pub fn arms_clear(&self, joints: [&[f64]; 2]) -> bool {
        let a = self.arms[0].placed_body(joints[0]);
        let b = self.arms[1].placed_body(joints[1]);
        collision::min_distance(&a, &b, self.clearance_margin).distance >= self.clearance_margin
    }

    /// Arm `arm` at grasp `g` (grasp `index` of the pair): IK at the grasp (both rolls) and the
    /// pre-grasp.
    fn reach_one(
        &self,
        arm: usize,
        g: &GraspTarget,
        approach_distance: f64,
        index: usize,
    ) -> Result<ArmReach, Refusal> {
        let a = &self.arms[arm];
        let ik = |pregrasp| Refusal::Ik {
            grasp: index,
            pregrasp,
        };
        let grasp = a.ik_grasp(&g.tcp, &[]).ok_or(ik(false))?;
        let pregrasp = grasp.tcp * Pose::translation(0.0, 0.0, -approach_distance);
        let pregrasp_joints = a.ik_from(&pregrasp, &grasp.joints).ok_or(ik(true))?;
        let score = grasp.score.min(a.limit_margin(&pregrasp_joints));
        Ok(ArmReach {
            grasp,
            pregrasp,
            pregrasp_joints,
            score,
        })
    }

    /// Assign the pair's two grasps to the two arms. Both assignments are tried; one is valid
    /// when each arm's gripper opens to its grasp's width, each arm reaches its grasp and the
    /// pre-grasp `approach_distance` back along the approach axis (IK within the joint limits),
    /// and at both the grasp and the pre-grasp no arm link dips below the table top, no arm runs
    /// into itself and the arms keep `clearance_margin` apart ([`Cell::try_assign_as`]). The
    /// valid one with the higher score is returned; `None` when neither is valid.
    pub fn assign(&self, grasps: &[GraspTarget; 2], approach_distance: f64) -> Option<Assignment> {
        let mut best: Option<Assignment> = None;
        for arm_for_grasp in [[0usize, 1], [1, 0]] {
            if let Some(a) = self.assign_as(grasps, arm_for_grasp, approach_distance) {
                if best.as_ref().is_none_or(|b| a.score > b.score) {
                    best = Some(a);
                }
            }
        }
        best
    }

    /// Reaches `grasps` with one given assignment: grasp `g` taken by arm `arm_for_grasp[g]`.
    /// The planner uses it when each grasp was sampled (and collision-checked) for one
    /// particular arm's gripper, so the other assignment would need its own verification.
    /// `None` where [`Cell::try_assign_as`] refuses.
    pub fn assign_as(
        &self,
        grasps: &[GraspTarget; 2],
        arm_for_grasp: [usize; 2],
        approach_distance: f64,
    ) -> Option<Assignment> {
        self.try_assign_as(grasps, arm_for_grasp, approach_distance).ok()
    }

    /// [`Cell::assign_as`], saying why when it refuses. Valid when each arm's gripper opens to
    /// its grasp's width, each arm reaches its grasp and the pre-grasp (IK within the joint
    /// limits), and at both the grasp and the pre-grasp no arm link is below the table top, no
    /// arm runs into itself, and the arms keep `clearance_margin` apart.
    pub fn try_assign_as(
        &self,
        grasps: &[GraspTarget; 2],
        arm_for_grasp: [usize; 2],
        approach_distance: f64,
    ) -> Result<Assignment, Refusal> {
        // Cheap rejects for both grasps before any IK.
        for (g, grasp) in grasps.iter().enumerate() {
            let arm = &self.arms[arm_for_grasp[g]];
            if !arm.takes_width(grasp.width) {
                return Err(Refusal::Width { grasp: g });
            }
            if !arm.may_reach(&grasp.tcp) {
                return Err(Refusal::OutOfReach { grasp: g });
            }
        }
        let first = self.reach_one(arm_for_grasp[0], &grasps[0], approach_distance, 0)?;
        let second = self.reach_one(arm_for_grasp[1], &grasps[1], approach_distance, 1)?;
        // Arm order for the clearance checks: arm 0's joints first.
        let mut at_grasp: [&[f64]; 2] = [&[], &[]];
        at_grasp[arm_for_grasp[0]] = &first.grasp.joints;
        at_grasp[arm_for_grasp[1]] = &second.grasp.joints;
        if !self.arms_clear(at_grasp) {
            return Err(Refusal::ArmsAtGrasp);
        }
        for (g, r) in [&first, &second].into_iter().enumerate() {
            let arm = &self.arms[arm_for_grasp[g]];
            for (pregrasp, q) in [(false, &r.grasp.joints), (true, &r.pregrasp_joints)] {
                if let Some(link) = arm.link_below_table(q) {
                    let link = link.to_owned();
                    return Err(Refusal::Table {
                        grasp: g,
                        pregrasp,
                        link,
                    });
                }
                if let Some((a, b)) = arm.self_collision(q) {
                    let links = (a.to_owned(), b.to_owned());
                    return Err(Refusal::SelfCollision {
                        grasp: g,
                        pregrasp,
                        links,
                    });
                }
            }
        }
        let mut at_pregrasp: [&[f64]; 2] = [&[], &[]];
        at_pregrasp[arm_for_grasp[0]] = &first.pregrasp_joints;
        at_pregrasp[arm_for_grasp[1]] = &second.pregrasp_joints;
        if !self.arms_clear(at_pregrasp) {
            return Err(Refusal::ArmsAtPregrasp);
        }
        Ok(Assignment {
            arm_for_grasp,
            pregrasp: [first.pregrasp, second.pregrasp],
            grasp_tcp: [first.grasp.tcp, second.grasp.tcp],
            score: first.score.min(second.score),
            joints: [first.grasp.joints, second.grasp.joints],
            pregrasp_joints: [first.pregrasp_joints, second.pregrasp_joints],
        })
    }
}
