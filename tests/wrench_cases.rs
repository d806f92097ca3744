//! Hand-solved cases of the dual-arm wrench test and the Ferrari-Canny margin.
//!
//! The object is a 0.5 kg box, 0.10 x 0.06 x 0.20 m (x, y, z), centred on the origin, gravity
//! 9.81 m/s^2 along -z. Contact normals point into the object (pushing).

use dagdiff::gripper::Contact;
use dagdiff::quality::margin::ferrari_canny;
use dagdiff::quality::wrench::{WrenchTest, DG16M_RESIDUAL_TOLERANCE};
use nalgebra::{Point3, Rotation3, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const MASS: f64 = 0.5;
const GRAVITY: f64 = 9.81;
const HALF_Y: f64 = 0.03;
const HALF_Z: f64 = 0.10;

fn weight() -> f64 {
    MASS * GRAVITY
}

fn contact(p: [f64; 3], n: [f64; 3]) -> Contact {
    Contact {
        point: Point3::new(p[0], p[1], p[2]),
        normal: Vector3::new(n[0], n[1], n[2]).normalize(),
    }
}

/// Two grippers pinching the +-y faces, one at x = +0.03 and one at x = -0.03, at mid height.
fn side_pinch() -> Vec<Contact> {
    vec![
        contact([0.03, HALF_Y, 0.0], [0.0, -1.0, 0.0]),
        contact([0.03, -HALF_Y, 0.0], [0.0, 1.0, 0.0]),
        contact([-0.03, HALF_Y, 0.0], [0.0, -1.0, 0.0]),
        contact([-0.03, -HALF_Y, 0.0], [0.0, 1.0, 0.0]),
    ]
}

fn test(friction: f64, force_bound: f64) -> WrenchTest {
    WrenchTest {
        friction,
        force_bound,
        external_force: Vector3::new(0.0, 0.0, -weight()),
        hands: None,
    }
}

/// Smallest force bound holding the side pinch. Each of the n contacts must carry m g / n
/// upwards (any other split needs a larger largest force: sum |f_i| >= m g sqrt(1 + 1/mu^2)),
/// as friction, so f_n >= m g / (n mu); DG16M bounds |f| = sqrt(f_n^2 + f_t^2), hence
/// F* = m g sqrt(1 + mu^2) / (n mu). The pairs of opposite normal forces cancel in force and
/// torque, and the equal lifts at (+-0.03, +-0.03) cancel in torque.
fn pinch_threshold(mu: f64, n: f64) -> f64 {
    weight() * (1.0 + mu * mu).sqrt() / (n * mu)
}

#[test]
fn side_pinch_holds_just_above_the_hand_threshold_and_fails_just_below() {
    let mu = 0.5;
    let threshold = pinch_threshold(mu, 4.0);
    assert!((threshold - 2.742_02).abs() < 1e-4, "hand value {threshold}");
    let centre = Point3::origin();

    let above = test(mu, threshold * 1.001).evaluate(&side_pinch(), &centre);
    assert_eq!(above.rank, 6);
    assert!(above.passed, "{above:?}");
    assert!(above.residual <= DG16M_RESIDUAL_TOLERANCE, "{above:?}");
    assert!(above.load_factor >= 1.0);

    let below = test(mu, threshold * 0.999).evaluate(&side_pinch(), &centre);
    assert!(!below.passed, "{below:?}");
    assert!(below.residual > DG16M_RESIDUAL_TOLERANCE, "{below:?}");
    assert!(below.load_factor < 1.0);
    // The load factor scales with the bound: 0.999 of what is needed.
    assert!((below.load_factor - 0.999).abs() < 1e-6, "{below:?}");
}

#[test]
fn side_pinch_load_factor_matches_the_friction_limited_hand_value() {
    // The same argument as the threshold: s m g = sum f_z <= n F / sqrt(1 + 1/mu^2), reached by
    // the symmetric split; i.e. s = n mu F / (m g sqrt(1 + mu^2)) (the brief's n mu F / (m g)
    // with F bounding f_n; DG16M's bound is on |f|).
    let (mu, bound) = (0.5, 60.0);
    let expected = 4.0 * mu * bound / (weight() * (1.0f64 + mu * mu).sqrt());
    let outcome = test(mu, bound).evaluate(&side_pinch(), &Point3::origin());
    assert!(outcome.passed);
    assert!(
        (outcome.load_factor - expected).abs() < 1e-6 * expected,
        "load factor {} vs hand {expected}",
        outcome.load_factor
    );
}

#[test]
fn all_contacts_pushing_from_one_side_fail() {
    // All four on the -y face, pushing +y, spread so that G has rank 6.
    let contacts: Vec<Contact> = [[0.03, 0.05], [0.03, -0.05], [-0.03, 0.05], [-0.03, -0.05]]
        .iter()
        .map(|&[x, z]| contact([x, -HALF_Y, z], [0.0, 1.0, 0.0]))
        .collect();
    let mu = 0.5;
    let outcome = test(mu, 60.0).evaluate(&contacts, &Point3::origin());
    assert_eq!(outcome.rank, 6);
    assert!(!outcome.passed);
    // Any lift needs a net push a along +y with lift <= mu a: the force error is at least
    // min_a sqrt(a^2 + (m g - mu a)^2) = m g / sqrt(1 + mu^2); f = 0 gives m g.
    let lower = weight() / (1.0 + mu * mu).sqrt();
    assert!(outcome.residual >= lower - 1e-6, "{outcome:?}");
    assert!(outcome.residual <= weight() + 1e-6, "{outcome:?}");
    // Balancing any multiple of the weight needs zero net push, hence zero force.
    assert!(outcome.load_factor < 1e-6, "{outcome:?}");
}

#[test]
fn collinear_contacts_are_rank_deficient_and_fail_even_when_balanced() {
    // Four supports under the box on one line along x: they can carry the weight (its line of
    // action meets theirs) but cannot resist a torque about that line.
    let contacts: Vec<Contact> = [-0.04, -0.01, 0.01, 0.04]
        .iter()
        .map(|&x| contact([x, 0.0, -HALF_Z], [0.0, 0.0, 1.0]))
        .collect();
    let outcome = test(0.5, 60.0).evaluate(&contacts, &Point3::origin());
    assert_eq!(outcome.rank, 5);
    assert!(!outcome.passed);
    assert!(outcome.residual <= DG16M_RESIDUAL_TOLERANCE, "{outcome:?}");
    assert_eq!(outcome.load_factor, 0.0);
}

#[test]
fn a_single_gripper_pinch_is_rank_deficient() {
    let contacts = &side_pinch()[..2];
    let outcome = test(0.5, 60.0).evaluate(contacts, &Point3::origin());
    assert_eq!(outcome.rank, 5);
    assert!(!outcome.passed);
}

#[test]
fn vertical_lift_from_below_passes_with_little_friction() {
    let contacts: Vec<Contact> = [[0.03, 0.02], [0.03, -0.02], [-0.03, 0.02], [-0.03, -0.02]]
        .iter()
        .map(|&[x, y]| contact([x, y, -HALF_Z], [0.0, 0.0, 1.0]))
        .collect();
    let bound = 60.0;
    let outcome = test(0.05, bound).evaluate(&contacts, &Point3::origin());
    assert_eq!(outcome.rank, 6);
    assert!(outcome.passed, "{outcome:?}");
    assert!(outcome.residual <= DG16M_RESIDUAL_TOLERANCE);
    // Pushing straight up with the full bound at each support: s = 4 F / (m g).
    let expected = 4.0 * bound / weight();
    assert!(
        (outcome.load_factor - expected).abs() < 1e-6 * expected,
        "{outcome:?}"
    );
}

#[test]
fn frictionless_side_pinch_fails_under_gravity_with_the_whole_weight_as_residual() {
    let outcome = test(0.0, 60.0).evaluate(&side_pinch(), &Point3::origin());
    assert!(!outcome.passed);
    // Horizontal forces only: the vertical error is m g whatever the forces.
    assert!((outcome.residual - weight()).abs() < 1e-9, "{outcome:?}");
    assert_eq!(outcome.load_factor, 0.0);
}

#[test]
fn no_external_load_is_balanced_by_any_full_rank_grasp() {
    let mut t = test(0.5, 60.0);
    t.external_force = Vector3::zeros();
    let outcome = t.evaluate(&side_pinch(), &Point3::origin());
    assert!(outcome.passed);
    assert_eq!(outcome.residual, 0.0);
    assert!(outcome.load_factor.is_infinite());
}

#[test]
fn the_dg16m_test_is_the_papers() {
    let t = WrenchTest::DG16M;
    assert_eq!(t.friction, 0.4);
    assert_eq!(t.force_bound, 60.0);
    assert_eq!(t.external_force, Vector3::new(0.0, 0.0, -60.0));
    // 6 kg pinched sideways at mu 0.4 needs 60 sqrt(1.16) / 1.6 = 40.4 N per contact: holds.
    let outcome = t.evaluate(&side_pinch(), &Point3::origin());
    assert!(outcome.passed);
    let expected = 4.0 * 0.4 * 60.0 / (60.0 * 1.16f64.sqrt());
    assert!((outcome.load_factor - expected).abs() < 1e-6 * expected);
}

/// Random four-contact grasps on the box faces, normals tilted a little from the face normals.
fn random_grasp(rng: &mut ChaCha8Rng) -> Vec<Contact> {
    let faces: [([f64; 3], [f64; 3]); 6] = [
        ([0.05, 0.0, 0.0], [-1.0, 0.0, 0.0]),
        ([-0.05, 0.0, 0.0], [1.0, 0.0, 0.0]),
        ([0.0, HALF_Y, 0.0], [0.0, -1.0, 0.0]),
        ([0.0, -HALF_Y, 0.0], [0.0, 1.0, 0.0]),
        ([0.0, 0.0, HALF_Z], [0.0, 0.0, -1.0]),
        ([0.0, 0.0, -HALF_Z], [0.0, 0.0, 1.0]),
    ];
    (0..4)
        .map(|_| {
            let (centre, normal) = faces[rng.random_range(0..6)];
            let mut p = centre;
            for (axis, value) in p.iter_mut().enumerate() {
                if normal[axis] == 0.0 {
                    let half = [0.05, HALF_Y, HALF_Z][axis];
                    *value = rng.random_range(-half..half);
                }
            }
            let tilt = Vector3::new(
                rng.random_range(-0.2..0.2),
                rng.random_range(-0.2..0.2),
                rng.random_range(-0.2..0.2),
            );
            let n = (Vector3::from(normal) + tilt).normalize();
            contact(p, [n.x, n.y, n.z])
        })
        .collect()
}

#[test]
fn load_factor_is_the_largest_weight_multiple_that_passes() {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let base = test(0.4, 10.0);
    let (mut passing, mut failing) = (0, 0);
    for _ in 0..200 {
        let contacts = random_grasp(&mut rng);
        let outcome = base.evaluate(&contacts, &Point3::origin());
        assert_eq!(outcome.passed, outcome.load_factor >= 1.0, "{outcome:?}");
        if outcome.passed {
            // Solver accuracy, not the threshold, limits a passing residual: keep a 10x margin.
            assert!(outcome.residual < 0.1 * DG16M_RESIDUAL_TOLERANCE, "{outcome:?}");
            passing += 1;
        } else {
            failing += 1;
        }
        let s = outcome.load_factor;
        if outcome.rank < 6 || !(0.01..1e3).contains(&s) {
            continue;
        }
        // Scaling the weight by the load factor moves the pass boundary there.
        let scaled = |factor: f64| WrenchTest {
            external_force: base.external_force * factor,
            ..base
        };
        let inside = scaled(s * (1.0 - 1e-3)).evaluate(&contacts, &Point3::origin());
        let outside = scaled(s * 1.05).evaluate(&contacts, &Point3::origin());
        assert!(inside.passed, "{s} {inside:?}");
        assert!(!outside.passed, "{s} {outside:?}");
        // And the load factor of the heavier object is the lighter one's divided by the ratio.
        assert!((outside.load_factor - 1.0 / 1.05).abs() < 1e-6, "{s} {outside:?}");
    }
    assert!(
        passing > 10 && failing > 10,
        "{passing} passing, {failing} failing"
    );
}

#[test]
fn ferrari_canny_is_zero_without_force_closure() {
    let centre = Point3::origin();
    // One gripper: the grasp spins freely about its contact line.
    assert_eq!(ferrari_canny(&side_pinch()[..2], &centre, 0.5, 8, 0.1), 0.0);
    // Frictionless point contacts: four can never close a 3-D object.
    assert_eq!(ferrari_canny(&side_pinch(), &centre, 0.0, 8, 0.1), 0.0);
    // All pushing from one side.
    let one_side: Vec<Contact> = [[0.03, 0.05], [0.03, -0.05], [-0.03, 0.05], [-0.03, -0.05]]
        .iter()
        .map(|&[x, z]| contact([x, -HALF_Y, z], [0.0, 1.0, 0.0]))
        .collect();
    assert_eq!(ferrari_canny(&one_side, &centre, 0.5, 8, 0.1), 0.0);
}

#[test]
fn ferrari_canny_of_the_symmetric_pinch_is_positive_bounded_and_rotation_invariant() {
    let centre = Point3::origin();
    let (mu, edges, scale) = (0.5, 8, 0.1);
    let epsilon = ferrari_canny(&side_pinch(), &centre, mu, edges, scale);
    assert!(epsilon > 0.0);
    // Hand bound: the ball fits inside the hull, so along any unit u its support max_j u . w_j is
    // at least epsilon. Along the pure force +x the best unit edge has x-component
    // sin(atan mu) = mu / sqrt(1 + mu^2) (all normals are along y; 8 edges include one along x).
    let sin_half_angle = mu / (1.0f64 + mu * mu).sqrt();
    assert!(epsilon <= sin_half_angle + 1e-9, "{epsilon}");
    // A rotation of the whole grasp about the centre rotates the wrench set: same ball. (Quarter
    // turns about world axes, so that the linearised cones, whose first edge follows the world
    // axes, map onto each other too.)
    let quarter = std::f64::consts::FRAC_PI_2;
    let rotation = Rotation3::from_euler_angles(quarter, 0.0, quarter);
    let rotated: Vec<Contact> = side_pinch()
        .iter()
        .map(|c| Contact {
            point: rotation * c.point,
            normal: rotation * c.normal,
        })
        .collect();
    let epsilon_rotated = ferrari_canny(&rotated, &centre, mu, edges, scale);
    assert!(
        (epsilon - epsilon_rotated).abs() < 1e-4 * epsilon,
        "{epsilon} vs {epsilon_rotated}"
    );
    // Listing the contacts in another order (the grippers swapped) describes the same grasp.
    let mut swapped = side_pinch();
    swapped.swap(0, 2);
    swapped.swap(1, 3);
    let epsilon_swapped = ferrari_canny(&swapped, &centre, mu, edges, scale);
    assert!((epsilon - epsilon_swapped).abs() < 1e-4 * epsilon);
}

#[test]
fn ferrari_canny_grows_with_friction() {
    let centre = Point3::origin();
    let values: Vec<f64> = [0.2, 0.4, 0.6, 0.8]
        .iter()
        .map(|&mu| ferrari_canny(&side_pinch(), &centre, mu, 8, 0.1))
        .collect();
    for pair in values.windows(2) {
        assert!(pair[1] > pair[0], "{values:?}");
    }
}

/// The shipped configuration: the cell's arms, grippers and lift.
fn shipped() -> dagdiff::config::Config {
    dagdiff::config::Config::load(
        &std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("config/dagdiff.yaml"),
    )
    .unwrap()
}

/// A bar along x pinched across y by the xArm at x = -0.2 and the Lite 6 at `x_lite`, the
/// centre of gravity at the origin. Point pinches resist no torque about their closing axis,
/// so the weight splits by the levers: the Lite 6 carries 0.2 / (0.2 + x_lite) of it.
fn bar_pair(x_lite: f64) -> Vec<Contact> {
    vec![
        contact([-0.2, 0.02, 0.0], [0.0, -1.0, 0.0]),
        contact([-0.2, -0.02, 0.0], [0.0, 1.0, 0.0]),
        contact([x_lite, 0.02, 0.0], [0.0, -1.0, 0.0]),
        contact([x_lite, -0.02, 0.0], [0.0, 1.0, 0.0]),
    ]
}

#[test]
fn the_lite6_payload_refuses_a_pair_its_grip_alone_would_hold() {
    let cfg = shipped();
    let test = dagdiff::plan::cell_wrench_test(&cfg.arms, &cfg.verification, 0.5);
    let [xarm, lite] = test.hands.expect("the cell's test has both arms' limits");
    // What the Lite 6 carries beyond its 0.28 kg gripper: 0.32 kg.
    assert!((lite.carry_force - 0.32 * 9.81).abs() < 1e-9, "{lite:?}");
    assert!((xarm.carry_force - (3.5 - 0.802) * 9.81).abs() < 1e-9, "{xarm:?}");
    // 0.5 kg lifted at the smoothstep's peak 2.4 m/s^2: 6.1 N.
    let load = 0.5 * (9.81 + 2.4);
    assert!((test.external_force.z + load).abs() < 1e-9);
    let centre = Point3::origin();

    // The Lite 6 at x = 0.05 takes 0.8 of 6.1 N = 4.9 N: within its grip (2 x 0.4 x 10 N of
    // friction) but beyond its 3.1 N payload.
    let near = bar_pair(0.05);
    let unlimited = test.without_carry();
    let grip_only = unlimited
        .holds_at_least(&near, &centre, 1.0)
        .expect("the grips hold it");
    assert!(grip_only > 1.0);
    assert_eq!(test.holds_at_least(&near, &centre, 1.0), None);
    assert!(test
        .with_carry_of(0)
        .holds_at_least(&near, &centre, 1.0)
        .is_some());
    assert_eq!(test.with_carry_of(1).holds_at_least(&near, &centre, 1.0), None);
    // The load factor with the payload is what the lever allows: 3.14 N / (0.8 x 6.1 N).
    let outcome = test.evaluate(&near, &centre);
    let expected = lite.carry_force / (0.8 * load);
    assert!(!outcome.passed);
    assert!(
        (outcome.load_factor - expected).abs() < 1e-5,
        "{outcome:?} vs {expected}"
    );

    // Symmetric about the centre, the Lite 6 takes half: 3.05 N, within its payload.
    let even = bar_pair(0.2);
    let held = test
        .holds_at_least(&even, &centre, 1.0)
        .expect("an even share holds");
    assert!((held - lite.carry_force / (0.5 * load)).abs() < 1e-5, "{held}");
    // DG16M's test knows no payload: at the same load it holds the lopsided pair too.
    let paper = WrenchTest {
        external_force: test.external_force,
        ..WrenchTest::DG16M
    };
    assert!(paper.holds_at_least(&near, &centre, 1.0).is_some());
}

#[test]
fn a_witness_beyond_an_arms_payload_certifies_nothing() {
    // holds_near may only vouch for displaced contacts within every limit.
    let cfg = shipped();
    let test = dagdiff::plan::cell_wrench_test(&cfg.arms, &cfg.verification, 0.5);
    let centre = Point3::origin();
    let (_, witness) = test
        .without_carry()
        .holding_forces(&bar_pair(0.05), &centre, 1.0)
        .expect("the grips hold it");
    let moved = bar_pair(0.052);
    assert!(!test.holds_near(&moved, &centre, &witness));
    assert_eq!(test.holds_at_least(&moved, &centre, 1.0), None);
}
