//! The dual-arm wrench-resistance test of DG16M, with pushing (inward) contact normals.
//!
//! Four point contacts with Coulomb friction (two jaw contacts per gripper) must balance the
//! object's weight, applied at its centre, with forces inside exact circular friction cones and
//! under a per-contact force bound. DG16M minimises the balance error `||G f + w_ext||` and passes a
//! pair when it is below 1e-5; we report that residual and, beside it, the load factor: how many
//! times the weight the same contacts can hold. The load factor is the margin the planner ranks by.
//!
//! DG16M bounds every contact force by one figure (60 N for its 6 kg load). A real cell's arms
//! differ: the cell's test ([`WrenchTest::for_hands`]) bounds each contact by its own gripper's
//! grip force and adds, per arm, a bound on the net force of that gripper's two contacts on the
//! object: what the arm carries beyond its gripper's own weight. A squeeze whose two jaws push
//! against each other costs the arm nothing; a share of the weight, or a net push, does. That is
//! one more second-order cone per arm, `|f_a + f_b| <= carry`.
//!
//! Formulation (contact `i` at `p_i`, relative to the object centre, with frame `R_i = [t1 t2 n]`,
//! `n` the inward normal): `W_i = [R_i ; [p_i]x R_i]` (6x3), `G = [W_1 .. W_n]` (6x3n), forces
//! `f_i = (f_t1, f_t2, f_n)` in contact frames. Torques are about the centre, in N*m.
//!
//! Solver: clarabel (interior point). Forces are scaled by the largest force bound so that every variable
//! is O(1); clarabel's default tolerances (1e-8, absolute and relative, on gap and feasibility) then
//! bound the error of the residual by about `1e-8 * force_bound` (6e-7 N at DG16M's 60 N), more
//! than ten times below the 1e-5 pass threshold, so the threshold decides and not solver noise.
//! Only fully solved programs are used; otherwise the sound bounds `f = 0` gives (residual
//! `|w_ext|`, load factor 0) stand in, and a warning is logged.
//!
//! `passed` follows DG16M (rank 6 and residual <= 1e-5). In exact arithmetic the residual is 0
//! exactly when the load factor is at least 1; in the thin band where the weight is balanced only
//! to within the tolerance (true load factor a hair under 1) the load factor is reported as 1, so
//! that `passed == (load_factor >= 1)` always holds.
//!
//! Cost: a [`WrenchWorkspace`] keeps the two clarabel solvers of a contact count and only
//! overwrites their data (no allocation, no symbolic refactorisation) between pairs. Passing pairs
//! cost one SOCP (the load factor; a load factor of at least 1 proves the residual is 0), failing
//! pairs two (load factor, then the residual). Two exact pre-checks skip the solver: a
//! rank-deficient `G` fails without the load-factor SOCP, and when no contact's friction cone has a
//! component against gravity the answer is known in closed form. The planner asks a narrower
//! question, whether a pair holds at least 1.2 times its weight ([`WrenchTest::holds_at_least`]),
//! which the load factor alone answers: one SOCP for every pair.

use nalgebra::{Point3, Vector3};

use crate::gripper::Contact;

mod bounds;
mod formulation;
mod solver;

use bounds::{carry_bound_below, certify, load_bound_below};
pub(crate) use formulation::contact_frame;
use formulation::{balance_error, Prepared};
pub use solver::WrenchWorkspace;
use solver::{problems_for, with_thread_workspace};

/// Target of the wrench test's log lines, wherever in the module they are logged.
const LOG_TARGET: &str = module_path!();

/// DG16M's pass threshold on the balance residual `min ||G f + w_ext||` (N, N*m mixed).
pub const DG16M_RESIDUAL_TOLERANCE: f64 = 1e-5;

/// What one gripper, and the arm carrying it, can do for the two contacts that gripper makes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HandLimits {
    /// Bound on the magnitude of each of this gripper's contact forces, N: its grip force.
    pub grip_force: f64,
    /// Bound on the magnitude of the net force of this gripper's two contacts on the object, N:
    /// what its arm carries beyond the gripper's own weight (its share of the object's weight
    /// and of the squeeze's net force). Infinite: no bound.
    pub carry_force: f64,
}

/// Parameters of the dual-arm wrench test.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WrenchTest {
    /// Coulomb friction coefficient at every contact (DG16M: 0.4). Negative values act as 0.
    pub friction: f64,
    /// Bound on each contact force's magnitude, N (DG16M: 60 N), where `hands` does not apply.
    pub force_bound: f64,
    /// External force on the object, applied at its centre, N: its weight, e.g. (0, 0, -60).
    pub external_force: Vector3<f64>,
    /// Each gripper's limits, for a pair's four contacts (0 and 1 the first gripper's, 2 and 3
    /// the second's); they replace `force_bound` there. None, or any other contact count:
    /// `force_bound` at every contact and no carry bound (DG16M's test).
    pub hands: Option<[HandLimits; 2]>,
}

/// Result of [`WrenchTest::evaluate`] on one set of contacts.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WrenchOutcome {
    /// Rank 6 and `residual <= DG16M_RESIDUAL_TOLERANCE`; agrees with `load_factor >= 1`.
    pub passed: bool,
    /// `min ||G f + w_ext||` over admissible contact forces (N; torque rows in N*m).
    pub residual: f64,
    /// Largest `s >= 0` such that `G f = -s w_ext` is admissible: how many times its weight the
    /// grasp holds. Infinite when `w_ext = 0`; 0 when `G` is rank-deficient (the grasp cannot
    /// resist a rotation about its contact line at all, and DG16M rejects it).
    pub load_factor: f64,
    /// Numerical rank of `G` (numpy's `matrix_rank` tolerance, as DG16M).
    pub rank: usize,
}

impl WrenchTest {
    /// DG16M's test, as the paper's metrics use it: 6 kg under g = 10 at 60 N per contact and
    /// friction 0.4, no carry bound.
    pub const DG16M: WrenchTest = WrenchTest {
        friction: 0.4,
        force_bound: 60.0,
        external_force: Vector3::new(0.0, 0.0, -60.0),
        hands: None,
    };

    /// The test of a pair held by two grippers with these limits (`limits[k]` for the pair's
    /// grasp `k`), resisting `load` (N, world frame: the weight and the lift's inertia).
    pub fn for_hands(friction: f64, load: Vector3<f64>, limits: [HandLimits; 2]) -> Self {
        Self {
            friction,
            force_bound: limits[0].grip_force.max(limits[1].grip_force),
            external_force: load,
            hands: Some(limits),
        }
    }

    /// The same test without the arms' carry bounds: grip bounds only.
    pub fn without_carry(&self) -> Self {
        self.map_carry(|_, _| f64::INFINITY)
    }

    /// The same test with each arm's carry bound times `factor`: asked to hold `factor` times
    /// the load, the arms still carry no more than their payload of the load itself.
    pub fn with_carry_scaled(&self, factor: f64) -> Self {
        self.map_carry(|_, carry| carry * factor)
    }

    /// The same test with only hand `k`'s carry bound.
    pub fn with_carry_of(&self, k: usize) -> Self {
        self.map_carry(|h, carry| if h == k { carry } else { f64::INFINITY })
    }

    /// The same test with hand `h`'s carry bound `f(h, carry)`.
    fn map_carry(&self, f: impl Fn(usize, f64) -> f64) -> Self {
        let mut out = *self;
        if let Some(hands) = out.hands.as_mut() {
            for (h, hand) in hands.iter_mut().enumerate() {
                hand.carry_force = f(h, hand.carry_force);
            }
        }
        out
    }

    /// Run the test on `contacts` (normals pointing into the object), with torques about `centre`.
    ///
    /// Uses a per-thread [`WrenchWorkspace`]; call [`WrenchTest::evaluate_with`] to manage one
    /// yourself.
    pub fn evaluate(&self, contacts: &[Contact], centre: &Point3<f64>) -> WrenchOutcome {
        with_thread_workspace(|ws| self.evaluate_with(ws, contacts, centre))
    }

    /// [`WrenchTest::evaluate`] with caller-owned solver state, reused across calls.
    pub fn evaluate_with(
        &self,
        workspace: &mut WrenchWorkspace,
        contacts: &[Contact],
        centre: &Point3<f64>,
    ) -> WrenchOutcome {
        let ready = match self.prepare(workspace, contacts, centre) {
            Ok(ready) => ready,
            Err(known) => return known,
        };
        let (rank, scale, scaled_weight) = (ready.rank, ready.scale, ready.scaled_weight);
        let full_rank = rank == 6;
        let problems = problems_for(&mut workspace.problems, contacts.len(), ready.carried());

        let mut load_factor = 0.0;
        if full_rank {
            match problems.solve_load_factor(&workspace.grasp, &ready) {
                Some((s, u)) if s >= 1.0 => {
                    // f/s balances the weight exactly, so the minimum residual is 0; report the
                    // balance error of that solution, i.e. the solver's accuracy.
                    let residual = scale * balance_error(&workspace.grasp, &u, 1.0 / s, &scaled_weight);
                    return WrenchOutcome {
                        passed: true,
                        residual,
                        load_factor: s,
                        rank,
                    };
                }
                Some((s, _)) => load_factor = s.max(0.0),
                None => load_factor = 0.0,
            }
        }

        let residual = match problems.solve_residual(&workspace.grasp, &ready) {
            Some(u) => scale * balance_error(&workspace.grasp, &u, 1.0, &scaled_weight),
            // f = 0 is admissible, so |w| is a sound upper bound.
            None => self.external_force.norm(),
        };
        let passed = full_rank && residual <= DG16M_RESIDUAL_TOLERANCE;
        if passed {
            // Load factor just under 1 and weight balanced within DG16M's tolerance: the pair
            // holds its weight to that tolerance, and passed and load_factor >= 1 must agree.
            load_factor = load_factor.max(1.0);
        } else {
            load_factor = load_factor.min(1.0 - f64::EPSILON);
        }
        WrenchOutcome {
            passed,
            residual,
            load_factor,
            rank,
        }
    }

    /// Whether `contacts` hold at least `min_load` (at least 1) times the weight: the load factor
    /// if they do. The planner's question, at one SOCP a pair: unlike [`WrenchTest::evaluate`] it
    /// never solves for DG16M's residual, which only decides pairs holding less than their weight.
    /// Uses the per-thread workspace.
    pub fn holds_at_least(&self, contacts: &[Contact], centre: &Point3<f64>, min_load: f64) -> Option<f64> {
        self.holding_forces(contacts, centre, min_load)
            .map(|(load, _)| load)
    }

    /// [`WrenchTest::holds_at_least`] with, when the contacts hold, forces that hold exactly the
    /// weight: the load-factor program's solution divided by its load (empty when the answer
    /// was known without the solver).
    pub fn holding_forces(
        &self,
        contacts: &[Contact],
        centre: &Point3<f64>,
        min_load: f64,
    ) -> Option<(f64, HoldingForces)> {
        assert!(
            min_load >= 1.0,
            "holds_at_least needs min_load >= 1, got {min_load}"
        );
        with_thread_workspace(|ws| {
            let (load, scaled, scale) = match self.prepare(ws, contacts, centre) {
                Ok(ready) => {
                    let (load, scaled) = load_factor_at_least(ws, contacts, centre, &ready, min_load);
                    (load, scaled, ready.scale)
                }
                Err(known) => (known.load_factor, Vec::new(), 0.0),
            };
            if load < min_load {
                return None;
            }
            // Back to newtons in the world frame, at once the weight.
            let per_newton = scale / load;
            let forces = if scaled.len() == 3 * contacts.len() && load.is_finite() {
                contacts
                    .iter()
                    .zip(scaled.chunks_exact(3))
                    .map(|(c, u)| {
                        let [t1, t2, n] = contact_frame(&c.normal);
                        (t1 * u[0] + t2 * u[1] + n * u[2]) * per_newton
                    })
                    .collect()
            } else {
                Vec::new()
            };
            Some((load, HoldingForces(forces)))
        })
    }

    /// Whether `contacts` hold at least their weight (load factor at least 1), given forces that
    /// held it on contacts a little away ([`WrenchTest::holding_forces`]): the answer of
    /// `holds_at_least(contacts, centre, 1.0).is_some()`, usually without its SOCP.
    ///
    /// Why it can skip the solver: the witness, squeezed a little harder along the new normals
    /// and corrected by the least change of force that balances the weight on the new contacts,
    /// is most often admissible there (inside every friction cone, under every force bound),
    /// and an admissible force set is a proof. It is checked with slack, at slightly more than
    /// the weight, so a proof is never one the SOCP would refuse (unless the solver fails to
    /// converge: then the proof stands, where the SOCP alone would fail the pair). When no
    /// squeeze gives a proof, the SOCP decides.
    pub fn holds_near(&self, contacts: &[Contact], centre: &Point3<f64>, witness: &HoldingForces) -> bool {
        with_thread_workspace(|ws| {
            let ready = match self.prepare(ws, contacts, centre) {
                Ok(ready) => ready,
                Err(known) => return known.load_factor >= 1.0,
            };
            if ready.rank == 6
                && witness.0.len() == contacts.len()
                && certify(&ws.grasp, contacts, &ready, &witness.0)
            {
                return true;
            }
            load_factor_at_least(ws, contacts, centre, &ready, 1.0).0 >= 1.0
        })
    }
}

/// The load factor of prepared contacts and the scaled forces reaching it, when it may be at
/// least `min_load`: rank-deficient grasps hold nothing, the dual bound rejects most that hold
/// too little, and the SOCP decides the rest (0 and no forces where it does not converge).
fn load_factor_at_least(
    ws: &mut WrenchWorkspace,
    contacts: &[Contact],
    centre: &Point3<f64>,
    ready: &Prepared,
    min_load: f64,
) -> (f64, Vec<f64>) {
    if ready.rank != 6
        || carry_bound_below(ready, min_load)
        || load_bound_below(contacts, centre, ready, min_load)
    {
        return (0.0, Vec::new());
    }
    problems_for(&mut ws.problems, contacts.len(), ready.carried())
        .solve_load_factor(&ws.grasp, ready)
        .unwrap_or((0.0, Vec::new()))
}

/// Contact forces that hold an object's weight, one per contact, in newtons in the contacts'
/// frame (the world's): a witness for contacts that moved a little ([`WrenchTest::holds_near`]).
/// Empty when none was computed.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct HoldingForces(pub Vec<Vector3<f64>>);

#[cfg(test)]
mod tests {
    use nalgebra::{DMatrix, Vector6};

    use super::formulation::{fill_grasp_matrix, numerical_rank};
    use super::*;

    fn contact(p: [f64; 3], n: [f64; 3]) -> Contact {
        Contact {
            point: Point3::from(p),
            normal: Vector3::from(n).normalize(),
        }
    }

    /// DG16M's test: mu 0.4, 60 N per contact, a 6 kg object.
    fn dg16m() -> WrenchTest {
        WrenchTest::DG16M
    }

    fn pinch(offset: f64) -> Vec<Contact> {
        vec![
            contact([offset, 0.03, 0.0], [0.0, -1.0, 0.1]),
            contact([offset, -0.03, 0.0], [0.0, 1.0, 0.1]),
            contact([-offset, 0.03, 0.01], [0.0, -1.0, 0.0]),
            contact([-offset, -0.03, 0.01], [0.0, 1.0, 0.0]),
        ]
    }

    #[test]
    fn contact_frames_are_right_handed_orthonormal_with_the_normal_last() {
        for n in [
            [0.0, 0.0, 1.0],
            [1.0, 0.0, 0.0],
            [0.3, -0.8, 0.2],
            [0.0, -1.0, 1e-9],
        ] {
            let normal = Vector3::from(n).normalize();
            let [t1, t2, z] = contact_frame(&normal);
            assert!((z - normal).norm() < 1e-12);
            assert!(t1.dot(&t2).abs() < 1e-12 && t1.dot(&z).abs() < 1e-12);
            assert!((t1.norm() - 1.0).abs() < 1e-12 && (t2.norm() - 1.0).abs() < 1e-12);
            assert!((t1.cross(&t2) - z).norm() < 1e-12);
        }
    }

    #[test]
    fn a_reused_workspace_gives_what_a_fresh_one_gives() {
        let test = WrenchTest {
            friction: 0.4,
            force_bound: 20.0,
            external_force: Vector3::new(0.0, 0.0, -30.0),
            hands: None,
        };
        let hand = |carry_force| HandLimits {
            grip_force: 20.0,
            carry_force,
        };
        // With both arms' carry bounds, one, and none: the workspace keeps a program per shape.
        let carried = WrenchTest::for_hands(0.4, test.external_force, [hand(12.0), hand(20.0)]);
        let tests = [test, carried, carried.with_carry_of(1), carried.without_carry()];
        let mut reused = WrenchWorkspace::new();
        // Fill the workspace with a very different grasp first (its equilibration is kept).
        let wide: Vec<Contact> = pinch(0.2);
        test.evaluate_with(&mut reused, &wide, &Point3::origin());
        for offset in [0.01, 0.03, 0.08] {
            let grasp = pinch(offset);
            for t in &tests {
                let fresh = t.evaluate_with(&mut WrenchWorkspace::new(), &grasp, &Point3::origin());
                let again = t.evaluate_with(&mut reused, &grasp, &Point3::origin());
                // Bit for bit: plans must not depend on which thread's workspace tested a pair.
                assert_eq!(fresh, again);
            }
        }
        assert_eq!(reused.problems.len(), 3, "{reused:?}");
        // Grip bounds alone equal to force_bound: the same program as DG16M's, the same answer.
        let grips = carried.without_carry();
        for offset in [0.01, 0.03, 0.08] {
            let a = grips.evaluate(&pinch(offset), &Point3::origin());
            let b = test.evaluate(&pinch(offset), &Point3::origin());
            assert!((a.load_factor - b.load_factor).abs() < 1e-9, "{a:?} {b:?}");
        }
    }

    #[test]
    fn a_carry_bound_caps_the_load_at_what_the_arms_carry() {
        // Grips that hold several times the weight, each arm taking half of it: the load factor
        // is the weaker arm's carry over half the weight.
        let weight = 10.0;
        let limits = |carry_force| HandLimits {
            grip_force: 60.0,
            carry_force,
        };
        // Each gripper pinches across y, at x = -0.05 and 0.05: point pinches resist no torque
        // about their closing axis, so the levers split the weight evenly.
        let grasp = vec![
            contact([-0.05, 0.03, 0.0], [0.0, -1.0, 0.0]),
            contact([-0.05, -0.03, 0.0], [0.0, 1.0, 0.0]),
            contact([0.05, 0.03, 0.0], [0.0, -1.0, 0.0]),
            contact([0.05, -0.03, 0.0], [0.0, 1.0, 0.0]),
        ];
        let free = WrenchTest::for_hands(0.4, Vector3::new(0.0, 0.0, -weight), [limits(f64::INFINITY); 2]);
        let free_load = free.evaluate(&grasp, &Point3::origin()).load_factor;
        assert!(free_load > 4.0, "{free_load}");
        for carry in [1.0, 2.5, 8.0] {
            let capped = WrenchTest::for_hands(0.4, free.external_force, [limits(100.0), limits(carry)]);
            let load = capped.evaluate(&grasp, &Point3::origin()).load_factor;
            let expected = (carry / (0.5 * weight)).min(free_load);
            assert!(
                (load - expected).abs() < 1e-6 * expected.max(1.0),
                "{carry}: {load} vs {expected}"
            );
            // The planner's fast paths agree with the full test.
            let fast = capped.holds_at_least(&grasp, &Point3::origin(), 1.0);
            assert_eq!(fast.is_some(), expected >= 1.0, "{carry}");
        }
        // Both arms together below the weight: refused without a program.
        let starved = WrenchTest::for_hands(0.4, free.external_force, [limits(4.0), limits(4.0)]);
        assert_eq!(starved.holds_at_least(&grasp, &Point3::origin(), 1.0), None);
    }

    #[test]
    fn holds_at_least_agrees_with_the_full_test() {
        let test = dg16m();
        // Pinches from wide (holding several times the weight) to narrow, tilted and
        // rank-deficient ones (one contact line), against the full test at several margins.
        let mut grasps: Vec<Vec<Contact>> = [0.005, 0.02, 0.05, 0.1, 0.3].map(pinch).to_vec();
        grasps.push(
            (0..4)
                .map(|i| contact([0.01 * i as f64, 0.0, 0.0], [0.0, 1.0, 0.0]))
                .collect(),
        );
        grasps.push(vec![
            contact([0.1, 0.03, 0.0], [0.3, -1.0, 0.5]),
            contact([0.1, -0.03, 0.0], [0.0, 1.0, -0.2]),
            contact([-0.1, 0.03, 0.0], [0.0, -1.0, 0.0]),
            contact([-0.1, -0.03, 0.0], [-0.2, 1.0, 0.3]),
        ]);
        let mut both = 0;
        for grasp in &grasps {
            let full = test.evaluate(grasp, &Point3::origin());
            for min_load in [1.0, 1.2, 2.0] {
                let fast = test.holds_at_least(grasp, &Point3::origin(), min_load);
                let expected = full.passed && full.load_factor >= min_load;
                assert_eq!(fast.is_some(), expected, "{grasp:?} at {min_load}: {full:?}");
                if let Some(load) = fast {
                    assert!((load - full.load_factor).abs() < 1e-6 * load);
                    both += 1;
                }
            }
        }
        assert!(both > 0 && both < 3 * grasps.len(), "the cases must split");
    }

    /// `contacts` with the first two (one gripper's) moved by `shift` and their normals
    /// turned by `turn` rad about x: a displaced gripper, the other held.
    fn displaced(contacts: &[Contact], shift: [f64; 3], turn: f64) -> Vec<Contact> {
        let rot = nalgebra::Rotation3::from_axis_angle(&Vector3::x_axis(), turn);
        contacts
            .iter()
            .enumerate()
            .map(|(i, c)| {
                if i < 2 {
                    Contact {
                        point: c.point + Vector3::from(shift),
                        normal: rot * c.normal,
                    }
                } else {
                    *c
                }
            })
            .collect()
    }

    #[test]
    fn holds_near_agrees_with_the_socp_and_mostly_skips_it() {
        let test = dg16m();
        let centre = Point3::origin();
        let (mut certified, mut holding, mut failing) = (0, 0, 0);
        for offset in [0.02, 0.05, 0.1] {
            let exact = pinch(offset);
            let (_, witness) = test
                .holding_forces(&exact, &centre, 1.0)
                .expect("the pinch holds");
            assert_eq!(witness.0.len(), 4);
            // The witness holds exactly the weight at the exact contacts, inside the bounds.
            let net: Vector3<f64> = witness.0.iter().sum();
            assert!((net + test.external_force).norm() < 1e-5, "{net:?}");
            assert!(witness
                .0
                .iter()
                .all(|f| f.norm() <= test.force_bound * (1.0 + 1e-6)));
            for shift in [[0.002, 0.0, 0.0], [0.0, 0.0, -0.002], [0.0, 0.01, 0.04]] {
                for turn in [0.0, 0.14, -0.14, 1.2] {
                    let moved = displaced(&exact, shift, turn);
                    let socp = test.holds_at_least(&moved, &centre, 1.0).is_some();
                    assert_eq!(
                        test.holds_near(&moved, &centre, &witness),
                        socp,
                        "offset {offset} shift {shift:?} turn {turn}"
                    );
                    // A certificate is a proof: it must never vouch for contacts that fail.
                    let with_witness = with_thread_workspace(|ws| match test.prepare(ws, &moved, &centre) {
                        Ok(ready) if ready.rank == 6 => certify(&ws.grasp, &moved, &ready, &witness.0),
                        _ => false,
                    });
                    assert!(
                        !with_witness || socp,
                        "offset {offset} shift {shift:?} turn {turn}"
                    );
                    certified += usize::from(with_witness);
                    if socp {
                        holding += 1;
                    } else {
                        failing += 1;
                    }
                }
            }
        }
        assert!(failing > 0, "some displacement must fail the test");
        assert!(
            2 * certified > holding,
            "most holding displacements should be certified: {certified} of {holding}"
        );
        // A witness for other contacts (here: none) leaves the answer to the SOCP.
        let moved = displaced(&pinch(0.05), [0.002, 0.0, 0.0], 0.0);
        let empty = HoldingForces::default();
        assert_eq!(
            test.holds_near(&moved, &centre, &empty),
            test.holds_at_least(&moved, &centre, 1.0).is_some()
        );
    }

    #[test]
    fn the_dual_bound_rejects_only_what_the_socp_rejects() {
        use rand::{Rng, SeedableRng};
        let test = dg16m();
        let centre = Point3::origin();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        let (mut failing, mut rejected, mut passing) = (0, 0, 0);
        for n in 0..600 {
            // Half of them two pinches across a box (many hold), half anywhere (few do).
            let contacts: Vec<Contact> = if n % 2 == 0 {
                let mut cs = Vec::new();
                for _ in 0..2 {
                    let axis = rng.random_range(0..3);
                    let mut p = [0.0; 3];
                    for v in &mut p {
                        *v = rng.random_range(-0.1..0.1);
                    }
                    for side in [1.0, -1.0] {
                        let mut q = p;
                        q[axis] = side * 0.1;
                        let mut normal = [0.0; 3];
                        normal[axis] = -side;
                        for v in &mut normal {
                            *v += rng.random_range(-0.3..0.3);
                        }
                        cs.push(contact(q, normal));
                    }
                }
                cs
            } else {
                (0..4)
                    .map(|_| {
                        let p = [0; 3].map(|_| rng.random_range(-0.15..0.15));
                        let normal = [0; 3].map(|_| rng.random_range(-1.0..1.0));
                        contact(p, normal)
                    })
                    .collect()
            };
            let full = test.evaluate(&contacts, &centre);
            with_thread_workspace(|ws| {
                let Ok(ready) = test.prepare(ws, &contacts, &centre) else {
                    return;
                };
                for min_load in [1.0, 1.2, 2.0] {
                    let below = load_bound_below(&contacts, &centre, &ready, min_load);
                    if full.load_factor >= min_load {
                        passing += 1;
                        assert!(!below, "{contacts:?} holds {} >= {min_load}", full.load_factor);
                    } else {
                        failing += 1;
                        rejected += usize::from(below);
                    }
                }
            });
        }
        assert!(passing > 50, "too few holding cases to test the bound: {passing}");
        assert!(
            2 * rejected > failing,
            "the bound should reject most failing cases: {rejected} of {failing}"
        );
    }

    #[test]
    fn the_gravity_precheck_agrees_with_the_residual_socp() {
        // Four contacts on the top face pushing down, cones far from vertical: the pre-check
        // applies (normal . up = -1 <= -sin(atan 0.4)), and the SOCP must give |w| too.
        let contacts: Vec<Contact> = [[0.02, 0.02], [0.02, -0.02], [-0.02, 0.02], [-0.02, -0.01]]
            .iter()
            .map(|&[x, y]| contact([x, y, 0.05], [0.0, 0.0, -1.0]))
            .collect();
        let test = dg16m();
        let outcome = test.evaluate(&contacts, &Point3::origin());
        assert_eq!(outcome.residual, 60.0);
        assert_eq!(outcome.load_factor, 0.0);
        let mut ws = WrenchWorkspace::new();
        let ready = Prepared {
            mu: 0.4,
            rank: 6,
            least_singular_value: 1.0,
            scaled_weight: Vector6::new(0.0, 0.0, -1.0, 0.0, 0.0, 0.0),
            scale: 60.0,
            radii: vec![1.0; 4],
            carry: None,
        };
        fill_grasp_matrix(&mut ws.grasp, &contacts, &Point3::origin());
        let w = ready.scaled_weight;
        let programs = problems_for(&mut ws.problems, 4, [false; 2]);
        let u = programs.solve_residual(&ws.grasp, &ready).expect("solves");
        assert!((60.0 * balance_error(&ws.grasp, &u, 1.0, &w) - 60.0).abs() < 1e-5);
    }

    #[test]
    fn rank_follows_collinearity_of_the_contact_points() {
        let mut g = DMatrix::zeros(6, 0);
        let line: Vec<Contact> = (0..4)
            .map(|i| contact([0.01 * i as f64, 0.0, 0.0], [0.0, 0.0, 1.0]))
            .collect();
        fill_grasp_matrix(&mut g, &line, &Point3::new(0.0, 0.0, 0.1));
        assert_eq!(numerical_rank(&g), 5);
        fill_grasp_matrix(&mut g, &pinch(0.03), &Point3::origin());
        assert_eq!(numerical_rank(&g), 6);
        fill_grasp_matrix(&mut g, &[], &Point3::origin());
        assert_eq!(numerical_rank(&g), 0);
    }
}
