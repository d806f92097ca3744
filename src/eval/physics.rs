//! Grasp success by physics: rapier3d lifts the object with the two grippers.
//!
//! The object is a dynamic body whose collider is a compound of convex pieces (see
//! [`PhysicsObject::from_mesh`]); each gripper is a kinematic palm that follows the pair's TCP
//! pose, with two dynamic fingers on prismatic joints whose motors close at a set speed under a
//! force limit (each gripper's grip force, or DG16M's 60 N in the paper's trial). A trial closes the fingers without gravity,
//! turns gravity on, lifts both palms by `lift_height` and holds for `hold_time`; the pair
//! succeeds when the point of the object that was midway between the two TCPs at the end of
//! closing is still within `tolerance` of that midpoint.

use nalgebra::{Point3, Quaternion, Translation3, UnitQuaternion, Vector3};
use rapier3d::prelude::{
    ColliderBuilder, ColliderHandle, MotorModel, PhysicsWorld, PrismaticJointBuilder, RigidBodyBuilder,
    RigidBodyHandle, SharedShape,
};

use crate::config::Config;
use crate::geometry::Pose;
use crate::gripper::geometry::{FINGER_MINUS_Y, FINGER_PLUS_Y, PALM};
use crate::gripper::Gripper;
use crate::objects::Mesh;
use crate::quality::collision::{to_parry_point, to_parry_pose, to_parry_vector};

/// Why a mesh cannot become a physics body.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PhysicsError {
    /// No triangle of the mesh has area, so no convex piece could be built.
    #[error(
        "mesh with {triangles} triangles has no convex piece with volume: expected a closed mesh with area"
    )]
    NoPieces {
        /// Triangles in the mesh.
        triangles: usize,
    },
    /// A trial parameter is out of range.
    #[error("physics trial parameter {field}: expected {expected}, got {got}")]
    InvalidParameter {
        /// The parameter's name.
        field: &'static str,
        /// What it must be.
        expected: &'static str,
        /// The value given.
        got: f64,
    },
}

/// Parameters of one lift trial.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrialParams {
    /// Object mass, kg.
    pub mass: f64,
    /// Gravity, m/s^2 along world -z.
    pub gravity: f64,
    /// Coulomb friction between pads and object.
    pub friction: f64,
    /// Largest force each finger's motor pushes with, N, per gripper (`[k]` for gripper `k`).
    pub finger_forces: [f64; 2],
    /// Speed the fingers close at, m/s.
    pub closing_speed: f64,
    /// Time given to the fingers to close, s (gravity off).
    pub close_time: f64,
    /// How far both grippers lift, m.
    pub lift_height: f64,
    /// Time the lift takes, s.
    pub lift_time: f64,
    /// Time the lifted object is held, s.
    pub hold_time: f64,
    /// Largest drift of the held point from the grippers' midpoint for success, m.
    pub tolerance: f64,
    /// Simulation time step, s.
    pub dt: f64,
    /// Mass of each finger, kg.
    pub finger_mass: f64,
}

impl TrialParams {
    /// The paper's trial at DG16M's load: 6 kg under g = 10, friction 0.4, 60 N fingers; a
    /// 10 cm lift over 0.5 s, held 2 s, success within 3 cm.
    pub fn dg16m() -> TrialParams {
        TrialParams {
            mass: 6.0,
            gravity: 10.0,
            friction: 0.4,
            finger_forces: [60.0; 2],
            closing_speed: 0.1,
            close_time: 0.5,
            lift_height: 0.10,
            lift_time: 0.5,
            hold_time: 2.0,
            tolerance: 0.03,
            dt: 1.0 / 120.0,
            finger_mass: 0.2,
        }
    }

    /// The trial of this cell lifting `mass` kg: the configured gravity, friction and lift, each
    /// gripper's fingers pushing with its grip force; held 2 s, success within 3 cm.
    pub fn for_cell(cfg: &Config, mass: f64) -> TrialParams {
        let v = &cfg.verification;
        TrialParams {
            mass,
            gravity: v.gravity,
            friction: v.friction,
            finger_forces: [0, 1].map(|k| cfg.arms[k].gripper.grip_force),
            lift_height: v.lift_height,
            lift_time: v.lift_time.max(1e-3),
            ..TrialParams::dg16m()
        }
    }

    fn check(&self) -> Result<(), PhysicsError> {
        let positive = [
            ("mass", self.mass),
            ("closing_speed", self.closing_speed),
            ("close_time", self.close_time),
            ("lift_time", self.lift_time),
            ("tolerance", self.tolerance),
            ("dt", self.dt),
            ("finger_mass", self.finger_mass),
        ];
        for (field, got) in positive {
            if !(got > 0.0 && got.is_finite()) {
                return Err(PhysicsError::InvalidParameter {
                    field,
                    expected: "a finite value above 0",
                    got,
                });
            }
        }
        let non_negative = [
            ("gravity", self.gravity),
            ("friction", self.friction),
            ("finger_forces[0]", self.finger_forces[0]),
            ("finger_forces[1]", self.finger_forces[1]),
            ("lift_height", self.lift_height),
            ("hold_time", self.hold_time),
        ];
        for (field, got) in non_negative {
            if !(got >= 0.0 && got.is_finite()) {
                return Err(PhysicsError::InvalidParameter {
                    field,
                    expected: "a finite value of at least 0",
                    got,
                });
            }
        }
        Ok(())
    }
}

/// How a trial ended.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrialOutcome {
    /// The object stayed within the tolerance of the grippers to the end.
    pub held: bool,
    /// Distance at the end between the held point of the object and the grippers' midpoint, m.
    pub drift: f64,
    /// How far the object's centre rose over the trial, m (about `lift_height` when held).
    pub rise: f64,
    /// Per gripper, per finger (+y, -y): the finger touched the object when the jaws had
    /// closed, before the lift. A finger that closed past its TCP onto nothing is `false`.
    pub fingers_touching: [[bool; 2]; 2],
}

impl TrialOutcome {
    /// All four fingers were on the object when the jaws had closed.
    pub fn all_fingers_touching(&self) -> bool {
        self.fingers_touching.iter().flatten().all(|&t| t)
    }
}

/// The object as a rapier collider: a compound of convex pieces, built once per mesh.
#[derive(Clone)]
pub struct PhysicsObject {
    shape: SharedShape,
    pieces: usize,
}

impl std::fmt::Debug for PhysicsObject {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("PhysicsObject")
            .field("pieces", &self.pieces)
            .finish()
    }
}

/// Depth of the shell a non-convex part is replaced by, m: thinner than half the thinnest wall
/// of the library (4 mm), so the shell stays inside the solid, thick enough that the pads (moving
/// a fraction of a millimetre per step) cannot pass through it.
const SHELL_DEPTH: f64 = 0.0015;

impl PhysicsObject {
    /// Decomposes `mesh` into convex pieces: each connected part that is convex becomes its convex
    /// hull; a non-convex part becomes one thin convex prism per triangle (the triangle extruded
    /// inward by [`SHELL_DEPTH`]). Voxel-based decomposition (V-HACD) was not used because at any
    /// affordable resolution it thickens the 4 mm rims and walls the grippers take, so the jaws
    /// would start inside the object; the shell is exact where the pads touch.
    pub fn from_mesh(mesh: &Mesh) -> Result<PhysicsObject, PhysicsError> {
        let mut pieces: Vec<(rapier3d::math::Pose, SharedShape)> = Vec::new();
        for part in connected_parts(mesh) {
            let vertices: Vec<Point3<f64>> = part_vertices(mesh, &part);
            if is_convex(mesh, &part, &vertices) {
                let points: Vec<_> = vertices.iter().map(to_parry_point).collect();
                if let Some(hull) = SharedShape::convex_hull(&points) {
                    pieces.push((rapier3d::math::Pose::identity(), hull));
                    continue;
                }
            }
            for &t in &part {
                let (normal, area) = mesh.triangle_normal_area(t);
                if area <= 1e-12 {
                    continue;
                }
                let corners = mesh.triangles[t].map(|k| mesh.vertices[k as usize]);
                let prism: Vec<_> = corners
                    .iter()
                    .flat_map(|c| [*c, c - normal * SHELL_DEPTH])
                    .map(|p| to_parry_point(&p))
                    .collect();
                if let Some(piece) = SharedShape::convex_hull(&prism) {
                    pieces.push((rapier3d::math::Pose::identity(), piece));
                }
            }
        }
        if pieces.is_empty() {
            return Err(PhysicsError::NoPieces {
                triangles: mesh.triangles.len(),
            });
        }
        let count = pieces.len();
        Ok(PhysicsObject {
            shape: SharedShape::compound(pieces),
            pieces: count,
        })
    }

    /// Number of convex pieces.
    pub fn pieces(&self) -> usize {
        self.pieces
    }
}

/// Triangles grouped by the connected part (shared vertices) they belong to.
fn connected_parts(mesh: &Mesh) -> Vec<Vec<usize>> {
    let mut parent: Vec<usize> = (0..mesh.vertices.len()).collect();
    fn root(parent: &mut [usize], mut v: usize) -> usize {
        while parent[v] != v {
            parent[v] = parent[parent[v]];
            v = parent[v];
        }
        v
    }
    for t in &mesh.triangles {
        let a = root(&mut parent, t[0] as usize);
        for &v in &t[1..] {
            let b = root(&mut parent, v as usize);
            parent[b] = a;
        }
    }
    let mut by_root: std::collections::BTreeMap<usize, Vec<usize>> = std::collections::BTreeMap::new();
    for (i, t) in mesh.triangles.iter().enumerate() {
        by_root
            .entry(root(&mut parent, t[0] as usize))
            .or_default()
            .push(i);
    }
    by_root.into_values().collect()
}

fn part_vertices(mesh: &Mesh, part: &[usize]) -> Vec<Point3<f64>> {
    let mut ids: Vec<u32> = part.iter().flat_map(|&t| mesh.triangles[t]).collect();
    ids.sort_unstable();
    ids.dedup();
    ids.into_iter().map(|k| mesh.vertices[k as usize]).collect()
}

/// Whether every vertex of the part lies on the inner side of every one of its triangles' planes.
fn is_convex(mesh: &Mesh, part: &[usize], vertices: &[Point3<f64>]) -> bool {
    let (lo, hi) = vertices.iter().fold(
        (Vector3::repeat(f64::INFINITY), Vector3::repeat(f64::NEG_INFINITY)),
        |(lo, hi), p| (lo.inf(&p.coords), hi.sup(&p.coords)),
    );
    let eps = 1e-6 * (hi - lo).norm().max(1e-3);
    part.iter().all(|&t| {
        let (n, area) = mesh.triangle_normal_area(t);
        if area <= 1e-12 {
            return true;
        }
        let a = mesh.vertices[mesh.triangles[t][0] as usize];
        vertices.iter().all(|v| n.dot(&(v - a)) <= eps)
    })
}

fn from_parry_pose(p: &rapier3d::math::Pose) -> Pose {
    let t = p.translation;
    let q = p.rotation;
    Pose::from_parts(
        Translation3::new(t.x as f64, t.y as f64, t.z as f64),
        UnitQuaternion::from_quaternion(Quaternion::new(q.w as f64, q.x as f64, q.y as f64, q.z as f64)),
    )
}

/// One gripper in the world: its palm body and its pose at the start.
struct SimGripper {
    palm: RigidBodyHandle,
    start: Pose,
    /// The +y and the -y finger's colliders.
    fingers: [ColliderHandle; 2],
}

/// Adds a gripper at `tcp`: a kinematic palm body at the TCP carrying the palm box, and two
/// finger bodies at max opening on prismatic joints that close along the TCP's y.
fn add_gripper(
    world: &mut PhysicsWorld,
    g: &Gripper,
    tcp: &Pose,
    finger_force: f64,
    cfg: &TrialParams,
) -> SimGripper {
    let local = g.parts(&Pose::identity(), g.max_opening());
    let palm = world.insert_body(
        RigidBodyBuilder::kinematic_position_based()
            .pose(to_parry_pose(tcp))
            .build(),
    );
    let palm_part = local[PALM];
    world.insert_collider(
        ColliderBuilder::cuboid_from(&palm_part.half_extents)
            .position(to_parry_pose(&palm_part.pose))
            .friction(cfg.friction as f32)
            .build(),
        Some(palm),
    );
    let half_max = 0.5 * g.max_opening();
    let mut fingers = Vec::with_capacity(2);
    for (index, closing_sign) in [(FINGER_PLUS_Y, -1.0), (FINGER_MINUS_Y, 1.0)] {
        let part = local[index];
        let finger = world.insert_body(
            RigidBodyBuilder::dynamic()
                .pose(to_parry_pose(&(tcp * part.pose)))
                .can_sleep(false)
                .build(),
        );
        let h = part.half_extents;
        let volume = 8.0 * h.x * h.y * h.z;
        fingers.push(
            world.insert_collider(
                ColliderBuilder::cuboid_from(&h)
                    .density((cfg.finger_mass / volume) as f32)
                    .friction(cfg.friction as f32)
                    .build(),
                Some(finger),
            ),
        );
        // Travel along the closing direction from max opening to shut.
        let limits = if closing_sign < 0.0 {
            [-half_max as f32, 0.0]
        } else {
            [0.0, half_max as f32]
        };
        let joint = PrismaticJointBuilder::new(rapier3d::math::Vector::Y)
            .local_anchor1(to_parry_vector(&part.pose.translation.vector))
            .local_anchor2(rapier3d::math::Vector::ZERO)
            .limits(limits)
            .motor_model(MotorModel::ForceBased)
            // A stiff velocity motor: at the set closing speed until the pad meets the object,
            // then pushing with its force limit.
            .motor_velocity((closing_sign * cfg.closing_speed) as f32, 1.0e4)
            .motor_max_force(finger_force as f32)
            .contacts_enabled(false);
        world.insert_impulse_joint(palm, finger, joint);
    }
    SimGripper {
        palm,
        start: *tcp,
        fingers: [fingers[0], fingers[1]],
    }
}

trait CuboidFrom {
    fn cuboid_from(h: &Vector3<f64>) -> ColliderBuilder;
}

impl CuboidFrom for ColliderBuilder {
    fn cuboid_from(h: &Vector3<f64>) -> ColliderBuilder {
        ColliderBuilder::cuboid(h.x as f32, h.y as f32, h.z as f32)
    }
}

/// Runs one lift trial of the pair `tcps` (gripper `k` at `tcps[k]`) on `object`, whose mesh
/// coordinates are the world's.
pub fn run_trial(
    object: &PhysicsObject,
    grippers: [&Gripper; 2],
    tcps: [Pose; 2],
    cfg: &TrialParams,
) -> Result<TrialOutcome, PhysicsError> {
    cfg.check()?;
    let mut world = PhysicsWorld::new();
    world.gravity = rapier3d::math::Vector::ZERO;
    world.integration_parameters.dt = cfg.dt as f32;
    let body = world.insert_body(RigidBodyBuilder::dynamic().can_sleep(false).build());
    let object_collider = world.insert_collider(
        ColliderBuilder::new(object.shape.clone())
            .mass(cfg.mass as f32)
            .friction(cfg.friction as f32)
            .build(),
        Some(body),
    );
    let sims = [
        add_gripper(&mut world, grippers[0], &tcps[0], cfg.finger_forces[0], cfg),
        add_gripper(&mut world, grippers[1], &tcps[1], cfg.finger_forces[1], cfg),
    ];
    let steps = |t: f64| (t / cfg.dt).ceil() as usize;

    for _ in 0..steps(cfg.close_time) {
        world.step();
    }
    let touching = |finger: ColliderHandle| {
        world
            .narrow_phase
            .contact_pair(finger, object_collider)
            .is_some_and(|pair| pair.has_any_active_contact())
    };
    let fingers_touching = sims.each_ref().map(|sim| sim.fingers.map(touching));
    let midpoint = |lift: f64| {
        Point3::from(
            0.5 * (sims[0].start.translation.vector + sims[1].start.translation.vector)
                + Vector3::new(0.0, 0.0, lift),
        )
    };
    let closed = from_parry_pose(world.bodies[body].position());
    let held_point = closed.inverse_transform_point(&midpoint(0.0));
    let start_z = closed.translation.vector.z;

    world.gravity = rapier3d::math::Vector::new(0.0, 0.0, -cfg.gravity as f32);
    let lift_steps = steps(cfg.lift_time);
    for k in 1..=lift_steps + steps(cfg.hold_time) {
        let s = (k.min(lift_steps)) as f64 / lift_steps as f64;
        // Smoothstep: no jerk at the start and the end of the lift.
        let lift = cfg.lift_height * s * s * (3.0 - 2.0 * s);
        for sim in &sims {
            let target = Translation3::new(0.0, 0.0, lift) * sim.start;
            world.bodies[sim.palm].set_next_kinematic_position(to_parry_pose(&target));
        }
        world.step();
    }
    let end = from_parry_pose(world.bodies[body].position());
    let drift = (end * held_point - midpoint(cfg.lift_height)).norm();
    let drift = if drift.is_finite() { drift } else { f64::INFINITY };
    Ok(TrialOutcome {
        held: drift <= cfg.tolerance,
        drift,
        rise: end.translation.vector.z - start_z,
        fingers_touching,
    })
}
