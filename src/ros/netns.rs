//! Private network namespaces for DDS tests, benchmarks and demos.
//!
//! DDS discovers peers by multicast; a test that joined the host's network would talk to every
//! ROS 2 machine on the LAN. Each DDS test therefore re-executes itself inside a fresh network
//! namespace (`unshare --net`, root only) in which only `lo` exists and is up, and it also sets
//! `ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`. If the namespace cannot be made the test fails: it
//! never falls back to the host network.

use std::path::Path;
use std::process::Command;

/// Set (to `1`) in a process that runs inside the private namespace this module made.
const INSIDE_ENV: &str = "DAGDIFF_PRIVATE_NETNS";

/// The network interfaces of this process's namespace, with whether each is up (from
/// `ip -o link`; /sys/class/net shows the namespace sysfs was mounted in, not ours).
fn interfaces() -> Vec<(String, bool)> {
    let Ok(out) = Command::new("ip").args(["-o", "link", "show"]).output() else {
        return Vec::new();
    };
    let mut found: Vec<(String, bool)> = String::from_utf8_lossy(&out.stdout)
        .lines()
        .filter_map(|line| {
            // "1: lo: <LOOPBACK,UP,LOWER_UP> mtu 65536 ..."
            let mut parts = line.splitn(3, ": ");
            let _index = parts.next()?;
            let name = parts.next()?.split('@').next()?.to_string();
            let flags = parts.next()?;
            let up = flags
                .split_once('<')
                .and_then(|(_, f)| f.split_once('>'))
                .is_some_and(|(f, _)| f.split(',').any(|x| x == "UP"));
            Some((name, up))
        })
        .collect();
    found.sort();
    found
}

/// Whether this process is in a namespace whose only interface is loopback, and that is up.
fn only_loopback() -> bool {
    interfaces() == [("lo".to_string(), true)]
}

/// A command that runs `program args` inside a new network namespace with only `lo`, up.
pub fn private_netns_command(program: &Path, args: &[String]) -> Command {
    let mut cmd = Command::new("unshare");
    cmd.arg("--net")
        .arg("--")
        .arg("sh")
        .arg("-c")
        .arg("ip link set lo up && exec \"$0\" \"$@\"")
        .arg(program)
        .args(args)
        .env(INSIDE_ENV, "1")
        .env("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
        .env_remove("ROS_LOCALHOST_ONLY");
    cmd
}

/// Whether this process was started by [`private_netns_command`]; panics if it claims so but
/// sees any interface besides an up `lo`.
pub fn in_private_netns_env() -> bool {
    if std::env::var(INSIDE_ENV).as_deref() != Ok("1") {
        return false;
    }
    assert!(
        only_loopback(),
        "{INSIDE_ENV} is set but this namespace has interfaces {:?} (expected only lo, up)",
        interfaces()
    );
    true
}

/// For a `#[test]` function named `test_name` (its path inside the test crate): returns `true`
/// when already inside a private loopback-only namespace, so the test body should run; else runs
/// this test binary again, only this test, inside one, panics if that run fails, and returns
/// `false` (the caller returns at once).
///
/// ```no_run
/// #[test]
/// fn talks_over_dds() {
///     if !dagdiff::ros::netns::in_private_netns("talks_over_dds") {
///         return;
///     }
///     // ... DDS work, loopback only ...
/// }
/// ```
pub fn in_private_netns(test_name: &str) -> bool {
    if in_private_netns_env() {
        return true;
    }
    let exe = std::env::current_exe().expect("the test binary's path");
    let args = [
        test_name.to_string(),
        "--exact".into(),
        "--nocapture".into(),
        "--test-threads=1".into(),
    ];
    let status = private_netns_command(&exe, &args).status().unwrap_or_else(|e| {
        panic!("cannot run `unshare --net` for a private network namespace (needs root): {e}")
    });
    assert!(
        status.success(),
        "{test_name} inside a private network namespace: {status} (`unshare --net` needs root; \
         see the output above)"
    );
    false
}
