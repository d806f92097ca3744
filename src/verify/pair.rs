//! The pair's checks: the dual-arm wrench test at the requested load, robust to landing errors,
//! and what each arm can carry.

use super::*;

/// Whether the pair still holds the object when either gripper lands slightly off its pose.
///
/// Contacts on rounded rims or near edges change a lot with a millimetre of pose error, so a pair
/// that only holds at its exact pose would fail on the real object. Each gripper is re-closed on
/// the cloud at each displaced pose (the other held fixed) and the wrench test re-run.
pub fn holds_when_displaced(
    pair: [&Grasp; 2],
    grippers: [&Gripper; 2],
    scene: &CloudScene,
    test: &WrenchTest,
) -> bool {
    // Forces holding the weight at the exact pose, one set per gravity centre: most displaced
    // contacts are still held by them, squeezed and corrected, which proves it without a SOCP.
    let exact = pair_contacts(&pair[0].contacts, &pair[1].contacts);
    let centres: Vec<Point3<f64>> = scene.gravity_centres(&test.external_force).collect();
    let witnesses: Vec<HoldingForces> = centres
        .iter()
        .map(|centre| {
            test.holding_forces(&exact, centre, 1.0)
                .map(|(_, forces)| forces)
                .unwrap_or_default()
        })
        .collect();
    for moved in 0..2 {
        for (dt, dr) in PERTURBATIONS {
            let delta = Pose::from_parts(
                Translation3::new(dt[0], dt[1], dt[2]),
                nalgebra::UnitQuaternion::from_scaled_axis(Vector3::from(dr)),
            );
            let tcp = pair[moved].tcp * delta;
            let Ok(jaws) = close_on_indexed_cloud(grippers[moved], &tcp, scene.cloud, scene.index) else {
                return false;
            };
            let other = pair[1 - moved];
            let contacts = if moved == 0 {
                pair_contacts(&jaws.contacts, &other.contacts)
            } else {
                pair_contacts(&other.contacts, &jaws.contacts)
            };
            let held = centres
                .iter()
                .zip(&witnesses)
                .all(|(centre, witness)| test.holds_near(&contacts, centre, witness));
            if !held {
                return false;
            }
        }
    }
    true
}

/// The verdict on a pair of verified single grasps.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum PairVerdict {
    /// The two open grippers would touch each other.
    GrippersCollide,
    /// The four pad contacts hold at least the asked multiple of the weight: this many times.
    Holds(f64),
    /// The grippers would hold it, but the arms cannot carry it: `[k]` is true where arm `k`'s
    /// carry bound alone refuses the pair (both false: only the two bounds together do).
    ArmsCannotCarry([bool; 2]),
    /// They do not.
    Fails,
}

/// Checks a pair: the grippers keep `margin` from each other, then the dual-arm wrench test on
/// the four pad contacts with gravity at the scene's centre (and, with a centre tolerance, at
/// the corners around it: [`holds_over_centres`]), asking for `min_load` (at least 1) times the
/// weight with the arms carrying at most their payload of the weight itself; the load reported
/// is the smallest over those centres. A pair the grippers hold but an arm cannot carry is
/// [`PairVerdict::ArmsCannotCarry`].
pub fn verify_pair(
    pair: [&Grasp; 2],
    grippers: [&Gripper; 2],
    scene: &CloudScene,
    test: &WrenchTest,
    margin: f64,
    min_load: f64,
) -> PairVerdict {
    let [a, b] = pair;
    let [ga, gb] = grippers;
    if grippers_collide(ga, &a.tcp, ga.max_opening(), gb, &b.tcp, gb.max_opening(), margin) {
        return PairVerdict::GrippersCollide;
    }
    let contacts = pair_contacts(&a.contacts, &b.contacts);
    // `min_load` covers what the cloud gets wrong about the contacts; the arms' payloads are
    // rated limits on the load itself, so they are not asked to carry that margin as well.
    let test = &test.with_carry_scaled(min_load);
    let holds = |t: &WrenchTest| holds_over_centres(t, &contacts, scene, min_load);
    // The grippers' own test first: most pairs fail it, and only those passing it can have
    // been refused by an arm (the carry bounds only take admissible forces away).
    let grips_only = test.without_carry();
    if grips_only == *test {
        return holds(test).map_or(PairVerdict::Fails, PairVerdict::Holds);
    }
    if holds(&grips_only).is_none() {
        return PairVerdict::Fails;
    }
    match holds(test) {
        Some(load) => PairVerdict::Holds(load),
        None => PairVerdict::ArmsCannotCarry([0, 1].map(|k| holds(&test.with_carry_of(k)).is_none())),
    }
}

/// The wrench test of lifting `mass` kg in this cell: the configured friction and lift, each
/// gripper's grip force, and what each arm carries beyond its gripper
/// (`arms[].payload - arms[].gripper.mass`).
pub fn cell_wrench_test(arms: &[ArmParams], v: &VerificationParams, mass: f64) -> WrenchTest {
    let limits = [0, 1].map(|k| HandLimits {
        grip_force: arms[k].gripper.grip_force,
        carry_force: arms[k].carry_force(v.gravity),
    });
    WrenchTest::for_hands(v.friction, v.lift_force(mass), limits)
}
