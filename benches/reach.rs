//! Reach stage timing: IK per arm pose, and `Cell::assign` over 64 grasp pairs (both
//! assignments, grasp and pre-grasp IK, clearance). Targets (issue 7, this 2-core machine):
//! IK at most 1 ms per arm pose on average; 64 pairs at most 50 ms.
//!
//! `cargo bench --bench reach`. Also times k's own `JacobianIkSolver` on a few xArm7 targets,
//! the reason the crate runs its own solver on the k-loaded chain.
//!
//! Capability maps (issue 26): each arm's map built with the default params (target: at most
//! 60 s, once), its lookup per grasp against IK per grasp on the same grasps (target: at most
//! 5 us), and its false rejections and false keeps against IK. Also what `Cell::try_assign_as`'s
//! collision checks (table, self, arms at the pre-grasp) refuse on the generated pairs.

use std::f64::consts::PI;
use std::path::Path;
use std::time::{Duration, Instant};

use criterion::{black_box, criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use dagdiff::config::Config;
use dagdiff::geometry::{tcp_pose, Pose};
use dagdiff::reach::{Arm, CapabilityMap, CapabilityParams, Cell, GraspTarget, Refusal};
use k::prelude::InverseKinematicsSolver;
use nalgebra::{Point3, UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn cell_and_config() -> (Cell, Config) {
    let file = Path::new(env!("CARGO_MANIFEST_DIR")).join("config/dagdiff.yaml");
    let cfg = Config::load(&file).expect("default config");
    (Cell::from_config(&cfg).expect("default cell"), cfg)
}

/// TCP targets from FK of random in-limit configurations: reachable by construction.
fn reachable_targets(arm: &Arm, n: usize, seed: u64) -> Vec<Pose> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..n)
        .map(|_| {
            let q: Vec<f64> = arm
                .joint_limits()
                .iter()
                .map(|(lo, hi)| rng.random_range(*lo..=*hi))
                .collect();
            arm.fk_tcp(&q)
        })
        .collect()
}

/// How far the generated objects and grasps spread.
struct Spread {
    /// Object centres within this of the origin along x and y, m.
    centre: f64,
    /// Bar half-lengths, m.
    half: std::ops::Range<f64>,
    /// Approach tilt about the bar axis, either way, rad.
    tilt: f64,
}

/// Objects near the origin with moderate tilts: most pairs are assignable.
const TYPICAL: Spread = Spread {
    centre: 0.1,
    half: 0.1..0.3,
    tilt: 0.9,
};

/// Objects spread over the whole table with steep tilts: many pairs fail after IK, the slow
/// path (every start of the solver runs before a failure is certain).
const SPREAD: Spread = Spread {
    centre: 0.3,
    half: 0.1..0.3,
    tilt: 1.6,
};

/// Grasp pairs as a planner proposes them: the two ends of bar-like objects of dual-arm size,
/// at random yaw, height and approach tilt; some are not assignable (too far for the Lite 6,
/// tilted beyond a wrist, arms too close).
fn grasp_pairs(n: usize, seed: u64, spread: &Spread) -> Vec<[GraspTarget; 2]> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..n)
        .map(|_| {
            let centre = Vector3::new(
                rng.random_range(-spread.centre..spread.centre),
                rng.random_range(-spread.centre..spread.centre),
                0.0,
            );
            let yaw: f64 = rng.random_range(-0.6..0.6);
            let along = Vector3::new(-yaw.sin(), yaw.cos(), 0.0);
            let half = rng.random_range(spread.half.clone());
            let grasp = |end: f64, rng: &mut ChaCha8Rng| {
                let p = centre + along * (end * half) + Vector3::new(0.0, 0.0, rng.random_range(0.05..0.15));
                let tilt = UnitQuaternion::from_axis_angle(
                    &nalgebra::Unit::new_normalize(along),
                    rng.random_range(-spread.tilt..spread.tilt),
                );
                let approach = tilt * -Vector3::z();
                let closing = along.cross(&approach);
                GraspTarget {
                    tcp: tcp_pose(Point3::from(p), &approach, &closing).expect("orthogonal axes"),
                    width: rng.random_range(0.01..0.04),
                }
            };
            [grasp(-1.0, &mut rng), grasp(1.0, &mut rng)]
        })
        .collect()
}

fn bench_ik(c: &mut Criterion) {
    let (cell, _) = cell_and_config();
    let mut group = c.benchmark_group("ik_tcp");
    for arm in &cell.arms {
        let targets = reachable_targets(arm, 64, 99);
        let solved = targets.iter().filter(|t| arm.ik_tcp(t, &[]).is_some()).count();
        println!(
            "ik_tcp {}: {solved}/64 random reachable targets solved",
            arm.name()
        );
        group.throughput(Throughput::Elements(targets.len() as u64));
        group.bench_with_input(
            BenchmarkId::new("random_reachable_x64", arm.name()),
            &targets,
            |b, t| {
                b.iter(|| {
                    for target in t {
                        black_box(arm.ik_tcp(black_box(target), &[]));
                    }
                })
            },
        );
    }
    group.finish();
}

fn bench_assign(c: &mut Criterion) {
    let (cell, cfg) = cell_and_config();
    let approach = cfg.planner.approach_distance;
    let mut group = c.benchmark_group("assign");
    for (name, spread) in [("typical_pairs_x64", &TYPICAL), ("spread_pairs_x64", &SPREAD)] {
        let pairs = grasp_pairs(64, 5, spread);
        let assigned = pairs
            .iter()
            .filter(|p| cell.assign(p, approach).is_some())
            .count();
        println!("assign {name}: {assigned}/64 pairs assigned");
        group.throughput(Throughput::Elements(pairs.len() as u64));
        group.bench_function(name, |b| {
            b.iter(|| {
                for p in &pairs {
                    black_box(cell.assign(black_box(p), approach));
                }
            })
        });
    }
    group.finish();
}

/// k's JacobianIkSolver with the settings the reference measured (100 iterations, up to 20
/// random restarts), timed by hand on a few xArm7 flange targets: a comparison, not a target.
fn bench_k_reference(_c: &mut Criterion) {
    let (cell, _) = cell_and_config();
    let arm = &cell.arms[0];
    let robot = urdf_rs::read_file(arm.urdf_path()).expect("urdf");
    let tree = k::Chain::<f64>::from(&robot);
    let chain = k::SerialChain::from_end(tree.find_link(arm.flange_link()).expect("flange"));
    let solver = k::JacobianIkSolver::new(1e-4, 1e-3, 0.5, 100);
    let limits = arm.joint_limits();
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let targets = reachable_targets(arm, 16, 99);
    let start = Instant::now();
    let mut solved = 0;
    for t in &targets {
        let flange = arm.base().inverse() * t * arm.flange_to_tcp().inverse();
        let tr = flange.translation.vector;
        let q = flange.rotation.quaternion();
        let goal = k::Isometry3::from_parts(
            k::Translation3::new(tr.x, tr.y, tr.z),
            k::UnitQuaternion::from_quaternion(k::nalgebra::Quaternion::new(q.w, q.i, q.j, q.k)),
        );
        for attempt in 0..20 {
            let seed: Vec<f64> = if attempt == 0 {
                arm.home().to_vec()
            } else {
                limits
                    .iter()
                    .map(|(lo, hi)| rng.random_range(lo.max(-PI)..=hi.min(PI)))
                    .collect()
            };
            chain.set_joint_positions_clamped(&seed);
            if solver.solve(&chain, &goal).is_ok() {
                solved += 1;
                break;
            }
        }
    }
    let per = start.elapsed() / targets.len() as u32;
    println!(
        "k JacobianIkSolver (xarm7, 100 iterations x up to 20 starts): {solved}/16 solved, {per:?} per pose"
    );
}

/// Grasps for one arm in `region`: half FK of random in-limit configurations (IK-solvable by
/// construction), half uniform positions at uniform random orientations (mostly not).
fn capability_sample(arm: &Arm, region: [[f64; 3]; 2], n: usize, seed: u64) -> Vec<Pose> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let inside = |p: &Vector3<f64>| (0..3).all(|i| p[i] >= region[0][i] && p[i] < region[1][i]);
    let mut out = Vec::with_capacity(n);
    while out.len() < n / 2 {
        let q: Vec<f64> = arm
            .joint_limits()
            .iter()
            .map(|(lo, hi)| rng.random_range(*lo..=*hi))
            .collect();
        let tcp = arm.fk_tcp(&q);
        if inside(&tcp.translation.vector) {
            out.push(tcp);
        }
    }
    while out.len() < n {
        let p = Vector3::from_fn(|i, _| rng.random_range(region[0][i]..region[1][i]));
        let q = nalgebra::Quaternion::new(
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
        );
        if q.norm() > 0.1 && q.norm() <= 1.0 {
            out.push(Pose::from_parts(p.into(), UnitQuaternion::from_quaternion(q)));
        }
    }
    out
}

/// False rejections (IK solves, the map drops) and false keeps (IK fails, the map keeps) of
/// `map` on `grasps`; keeps are also counted among the grasps that pass the arm's reach bound.
fn capability_errors(arm: &Arm, map: &CapabilityMap, grasps: &[Pose]) -> String {
    let (mut solved, mut dropped, mut failed, mut kept, mut near, mut near_kept) = (0, 0, 0, 0, 0, 0);
    for g in grasps {
        let ik = arm.ik_grasp(g, &[]).is_some();
        let take = map.may_take(g);
        if ik {
            solved += 1;
            dropped += usize::from(!take);
        } else {
            failed += 1;
            kept += usize::from(take);
            if arm.may_reach(g) {
                near += 1;
                near_kept += usize::from(take);
            }
        }
    }
    let pc = |a: usize, b: usize| 100.0 * a as f64 / b.max(1) as f64;
    format!(
        "false rejections {dropped}/{solved} ({:.2} %), false keeps {kept}/{failed} ({:.1} %; {near_kept}/{near} = {:.1} % of those within the reach bound)",
        pc(dropped, solved),
        pc(kept, failed),
        pc(near_kept, near)
    )
}

fn bench_capability(c: &mut Criterion) {
    let (cell, _) = cell_and_config();
    let params = CapabilityParams::default();
    let mut group = c.benchmark_group("capability");
    for arm in &cell.arms {
        let start = Instant::now();
        let map = CapabilityMap::build(arm, &params).expect("capability map builds");
        println!(
            "capability {}: built in {:.1} s ({} threads), {:.1} % of cells reached",
            arm.name(),
            start.elapsed().as_secs_f64(),
            dagdiff::parallel::threads(),
            100.0 * map.reached_share()
        );
        let grasps = capability_sample(arm, params.region, 2000, 26);
        println!(
            "capability {}: {}",
            arm.name(),
            capability_errors(arm, &map, &grasps)
        );
        // Does reach depend on the roll about the approach? IK at three more rolls of 300 grasps.
        let (mut agree, mut differ) = (0, 0);
        for g in &grasps[..300] {
            let base = arm.ik_grasp(g, &[]).is_some();
            for k in 1..4 {
                let roll = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), k as f64 * PI / 4.0);
                if arm.ik_grasp(&(g * roll), &[]).is_some() == base {
                    agree += 1;
                } else {
                    differ += 1;
                }
            }
        }
        println!(
            "capability {}: rolls by pi/4, pi/2, 3pi/4 change IK's answer in {differ} of {} cases",
            arm.name(),
            agree + differ
        );
        // Lookup and IK per grasp on the same 256 grasps, timed here so their ratio comes from
        // one run; criterion then times both again.
        let few = &grasps[..256];
        let t = Instant::now();
        for g in few {
            black_box(arm.ik_grasp(black_box(g), &[]));
        }
        let ik = t.elapsed().as_secs_f64() / few.len() as f64;
        let t = Instant::now();
        for _ in 0..100 {
            for g in few {
                black_box(map.may_take(black_box(g)));
            }
        }
        let lookup = t.elapsed().as_secs_f64() / (100 * few.len()) as f64;
        println!(
            "capability {}: lookup {:.3} us per grasp, ik_grasp {:.1} us per grasp: lookup = 1/{:.0} of IK",
            arm.name(),
            lookup * 1e6,
            ik * 1e6,
            ik / lookup
        );
        group.throughput(Throughput::Elements(few.len() as u64));
        group.bench_with_input(BenchmarkId::new("may_take_x256", arm.name()), few, |b, g| {
            b.iter(|| g.iter().filter(|p| map.may_take(black_box(p))).count())
        });
        group.bench_with_input(BenchmarkId::new("ik_grasp_x256", arm.name()), few, |b, g| {
            b.iter(|| {
                g.iter()
                    .filter(|p| arm.ik_grasp(black_box(p), &[]).is_some())
                    .count()
            })
        });
    }
    group.finish();
}

/// What each of `try_assign_as`'s checks refuses, over both assignments of every pair, and the
/// pairs the checks before issue 26 (width, reach, IK, arms at the grasp) passed that the new
/// ones (table, self-collision, arms at the pre-grasp) refuse.
fn report_refusals(_c: &mut Criterion) {
    let (cell, cfg) = cell_and_config();
    let approach = cfg.planner.approach_distance;
    for (name, spread) in [("typical", &TYPICAL), ("spread", &SPREAD)] {
        let pairs = grasp_pairs(512, 5, spread);
        let mut reasons: std::collections::BTreeMap<String, usize> = Default::default();
        let (mut before, mut after) = (0, 0);
        for p in &pairs {
            let (mut old_ok, mut new_ok) = (false, false);
            for order in [[0usize, 1], [1, 0]] {
                let r = cell.try_assign_as(p, order, approach);
                let reason = match &r {
                    Ok(_) => "assigned".to_owned(),
                    Err(Refusal::Table { .. }) => "table".to_owned(),
                    Err(Refusal::SelfCollision { links, .. }) => format!("self ({} / {})", links.0, links.1),
                    Err(e) => format!("{:?}", e)
                        .split([' ', '{'])
                        .next()
                        .unwrap_or("")
                        .to_owned(),
                };
                *reasons.entry(reason).or_default() += 1;
                new_ok |= r.is_ok();
                old_ok |= matches!(
                    r,
                    Ok(_)
                        | Err(Refusal::Table { .. }
                            | Refusal::SelfCollision { .. }
                            | Refusal::ArmsAtPregrasp)
                );
            }
            before += usize::from(old_ok);
            after += usize::from(new_ok);
        }
        println!(
            "refusals {name} ({} assignments of 512 pairs): {reasons:?}",
            2 * pairs.len()
        );
        println!("refusals {name}: pairs assigned by the checks before issue 26 {before}/512, with the new checks {after}/512");
    }
}

fn config() -> Criterion {
    Criterion::default()
        .sample_size(20)
        .measurement_time(Duration::from_secs(3))
        .warm_up_time(Duration::from_secs(1))
}

criterion_group! {
    name = reach;
    config = config();
    targets = bench_ik, bench_assign, bench_k_reference, report_refusals, bench_capability
}
criterion_main!(reach);
