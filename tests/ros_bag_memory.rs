//! `dagdiff replay` streams bags: on a 2 GB bag of D455-sized clouds written by the `rosbags`
//! library (an independent writer), MCAP and sqlite3, the replay's peak resident memory
//! (VmHWM) stays under 300 MB and within a few message sizes of its peak on a bag of 12 such
//! clouds: memory does not grow with the bag's length.
//!
//! The test re-executes itself in a private network namespace with only loopback
//! (`dagdiff::ros::netns`): replay publishes over DDS, and nothing may leave the machine.

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use dagdiff::ros::netns::in_private_netns;
use serde_json::Value;

mod common;
use common::{dagdiff_bin, venv_python};

/// realsense2_camera's cloud of a 848 x 480 depth image: 407,040 points of 20 bytes, 8.1 MB.
const D455_POINTS: u32 = 848 * 480;
/// 250 such clouds: 2.04 GB of payload, the Must-show size of issue 29.
const BIG_CLOUDS: u32 = 250;
/// More clouds than the replay's keep-last 5 writer history holds, so the small bag reaches the
/// steady state the big one stays in.
const SMALL_CLOUDS: u32 = 12;
const LIMIT_MB: f64 = 300.0;
/// How far above the small bag's peak the big bag's may go: two clouds.
const SLACK_MB: f64 = 2.0 * 8.2;

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

/// Writes a bag of `clouds` D455-sized clouds with rosbags; returns the payload bytes.
fn write_bag(out: &Path, storage: &str, clouds: u32) -> u64 {
    let started = Instant::now();
    let run = Command::new(venv_python())
        .arg(root().join("tests/fixtures/ros_bags.py"))
        .arg("big")
        .arg(out)
        .args(["--storage", storage])
        .args(["--clouds", &clouds.to_string()])
        .args(["--points", &D455_POINTS.to_string()])
        .output()
        .expect("run the rosbags fixture script");
    assert!(
        run.status.success(),
        "ros_bags.py big failed: {}",
        String::from_utf8_lossy(&run.stderr)
    );
    let info: Value = serde_json::from_slice(&run.stdout).expect("fixture prints JSON");
    assert_eq!(info["messages"], clouds);
    let bytes = info["payload_bytes"].as_u64().unwrap();
    eprintln!(
        "{storage}: {clouds} clouds, {:.0} MB written by rosbags in {:.1} s",
        bytes as f64 / 1e6,
        started.elapsed().as_secs_f64()
    );
    bytes
}

/// The `VmHWM` (peak resident set) of a running process, in kB; None once it has exited.
fn peak_kb(pid: u32) -> Option<u64> {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    line.split_whitespace().nth(1)?.parse().ok()
}

/// Replays `bag` to its end, as fast as the bag allows, and returns the replay's peak memory in
/// MB, read from /proc while it runs (VmHWM never decreases, so the last reading is the peak
/// up to the last 10 ms, which replay spends lingering for readers).
fn replay_peak_mb(bag: &Path, messages: u32, log: &Path) -> f64 {
    let stderr = std::fs::File::create(log).unwrap();
    let mut child = Command::new(dagdiff_bin())
        .arg("replay")
        .arg(bag)
        .args(["--rate", "1000"])
        .env("RUST_LOG", "info,rustdds=off,ros2_client=error")
        .stdout(Stdio::null())
        .stderr(stderr)
        .spawn()
        .expect("start dagdiff replay");
    let pid = child.id();
    let started = Instant::now();
    let mut peak = 0;
    let status = loop {
        if let Some(kb) = peak_kb(pid) {
            peak = peak.max(kb);
        }
        if let Some(status) = child.try_wait().unwrap() {
            break status;
        }
        if started.elapsed() > Duration::from_secs(300) {
            let _ = child.kill();
            break child.wait().unwrap();
        }
        std::thread::sleep(Duration::from_millis(10));
    };
    let err = std::fs::read_to_string(log).unwrap_or_default();
    assert!(status.success(), "replay of {}: {status}\n{err}", bag.display());
    let want = format!("replay: {messages} messages published, 0 skipped, 1 pass(es)");
    assert!(err.contains(&want), "expected {want:?} in:\n{err}");
    let mb = peak as f64 / 1024.0;
    eprintln!(
        "replay of {}: peak {mb:.1} MB (VmHWM), {:.1} s",
        bag.display(),
        started.elapsed().as_secs_f64()
    );
    mb
}

fn check_storage(storage: &str) {
    let dir = tempfile::tempdir().unwrap();
    let small = dir.path().join(format!("small_{storage}"));
    write_bag(&small, storage, SMALL_CLOUDS);
    let small_mb = replay_peak_mb(&small, SMALL_CLOUDS, &dir.path().join("small.log"));
    let big = dir.path().join(format!("big_{storage}"));
    let bytes = write_bag(&big, storage, BIG_CLOUDS);
    assert!(bytes > 2_000_000_000, "the big bag has {bytes} bytes of payload");
    let big_mb = replay_peak_mb(&big, BIG_CLOUDS, &dir.path().join("big.log"));
    // The bags go before the next storage's are written: 4 GB at once is more than /tmp needs.
    drop(dir);
    assert!(
        big_mb < LIMIT_MB,
        "{storage}: replaying {:.2} GB peaked at {big_mb:.1} MB, limit {LIMIT_MB} MB",
        bytes as f64 / 1e9
    );
    assert!(
        big_mb <= small_mb + SLACK_MB,
        "{storage}: peak {big_mb:.1} MB on {BIG_CLOUDS} clouds against {small_mb:.1} MB on {SMALL_CLOUDS}: memory grows with the bag"
    );
}

#[test]
fn replay_of_a_2gb_rosbags_bag_stays_under_300mb_and_does_not_grow_with_length() {
    if !in_private_netns("replay_of_a_2gb_rosbags_bag_stays_under_300mb_and_does_not_grow_with_length") {
        return;
    }
    check_storage("mcap");
    check_storage("sqlite3");
}
