//! The node's latency and sustained rate over DDS, inside a private loopback-only network
//! namespace (the bench re-executes itself there).
//!
//! `cargo bench --bench ros` starts `dagdiff node` with `config/dagdiff.yaml`, then
//! 1. latency: 20 times, publishes camera1's cloud and 5 ms later camera2's, and times from the
//!    second cloud's publish to the `/dual_grasps` message for that pair;
//! 2. rate: streams both cameras at 15 Hz for `DAGDIFF_BENCH_SECONDS` (default 60; the issue's
//!    target is 600) and reports plans per second and the node's resident memory after warm-up.
//!
//! The object is `DAGDIFF_BENCH_OBJECT` (default `tray`) of the bundled test objects; each camera
//! sends its simulated D455 capture (`ros::capture::camera_captures`: the object, the table and
//! the floor) at decimation `DAGDIFF_BENCH_DECIMATION` (default 2: 424 x 240, about 100 000
//! points a cloud).

use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use dagdiff::calib::Extrinsics;
use dagdiff::config::Config;
use dagdiff::ros::capture::camera_captures;
use dagdiff::ros::dds::{reliable_qos, sensor_data_qos, topic_name, DdsParams};
use dagdiff::ros::msgs::{now_stamp, stamp_nanos, DualGraspArray, RosMessage};
use dagdiff::ros::netns::{in_private_netns_env, private_netns_command};
use dagdiff::ros::pointcloud2::{encode_points, Header, PointCloud2};
use dagdiff::sim::capture::CaptureParams;
use futures::StreamExt;
use nalgebra::Point3;

struct Node(Child);

impl Drop for Node {
    fn drop(&mut self) {
        // SIGTERM first: the node shuts down cleanly on it.
        let _ = Command::new("kill").arg(self.0.id().to_string()).status();
        let start = Instant::now();
        while start.elapsed() < Duration::from_secs(10) {
            if let Ok(Some(_)) = self.0.try_wait() {
                return;
            }
            std::thread::sleep(Duration::from_millis(50));
        }
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn rss_kib(pid: u32) -> Option<u64> {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    status
        .lines()
        .find(|l| l.starts_with("VmRSS:"))?
        .split_whitespace()
        .nth(1)?
        .parse()
        .ok()
}

fn percentile(sorted: &[f64], p: f64) -> f64 {
    let i = ((sorted.len() - 1) as f64 * p).round() as usize;
    sorted[i]
}

fn main() -> anyhow::Result<()> {
    // `cargo bench` passes --bench; libtest-style filters are ignored.
    if !in_private_netns_env() {
        let exe = std::env::current_exe()?;
        let args: Vec<String> = std::env::args().skip(1).collect();
        let status = private_netns_command(&exe, &args).status()?;
        std::process::exit(status.code().unwrap_or(1));
    }
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let config = root.join("config/dagdiff.yaml");
    let cfg = Config::load(&config)?;
    let ext = Extrinsics::load(&cfg.resolve(&cfg.extrinsics))?;
    let object_name = std::env::var("DAGDIFF_BENCH_OBJECT").unwrap_or_else(|_| "tray".into());
    let seconds: f64 = std::env::var("DAGDIFF_BENCH_SECONDS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(60.0);
    let mesh = dagdiff::objects::test_objects()
        .into_iter()
        .find(|(n, _)| *n == object_name)
        .map(|(_, m)| m)
        .ok_or_else(|| anyhow::anyhow!("DAGDIFF_BENCH_OBJECT={object_name}: not a test object"))?;
    let decimation: u32 = std::env::var("DAGDIFF_BENCH_DECIMATION")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(2);
    let shot = CaptureParams {
        decimation,
        ..CaptureParams::default()
    };
    let views: Vec<Vec<Point3<f64>>> = camera_captures(&mesh, &ext, &cfg.cameras, &shot, 7)?;

    let node = Node(
        // DAGDIFF_BIN overrides the binary (a build folder shared by checkouts may hold another's).
        Command::new(std::env::var("DAGDIFF_BIN").unwrap_or_else(|_| env!("CARGO_BIN_EXE_dagdiff").into()))
            .arg("node")
            .arg("--config")
            .arg(&config)
            .env("RUST_LOG", "warn,rustdds=off")
            .stdout(Stdio::null())
            .spawn()?,
    );
    let pid = node.0.id();

    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(1)
        .enable_all()
        .build()?;
    rt.block_on(async {
        let ctx = DdsParams::from_env()?.context()?;
        let mut ros = ctx
            .new_node(
                ros2_client::NodeName::new("/", "dagdiff_bench").unwrap(),
                ros2_client::NodeOptions::new().enable_rosout(false),
            )
            .map_err(|e| anyhow::anyhow!("{e:?}"))?;
        let mut pubs = Vec::new();
        for cam in &cfg.cameras {
            let t = ros
                .create_topic(&topic_name(&cam.topic)?, PointCloud2::message_type_name(), &sensor_data_qos())
                .map_err(|e| anyhow::anyhow!("{e:?}"))?;
            pubs.push(
                ros.create_publisher::<PointCloud2>(&t, Some(reliable_qos(5)))
                    .map_err(|e| anyhow::anyhow!("{e:?}"))?,
            );
        }
        let t = ros
            .create_topic(
                &topic_name(&dagdiff::ros::cli::RosArgs::default().remap(&cfg.node.grasps_topic))?,
                DualGraspArray::message_type_name(),
                &reliable_qos(10),
            )
            .map_err(|e| anyhow::anyhow!("{e:?}"))?;
        let sub = ros
            .create_subscription::<DualGraspArray>(&t, Some(reliable_qos(10)))
            .map_err(|e| anyhow::anyhow!("{e:?}"))?;
        let spinner = ros.spinner().map_err(|e| anyhow::anyhow!("{e:?}"))?;
        tokio::spawn(spinner.spin());
        let mut results = Box::pin(sub.async_stream());
        let clouds = |stamp| -> Vec<PointCloud2> {
            cfg.cameras
                .iter()
                .zip(&views)
                .map(|(c, v)| {
                    encode_points(v, Header { stamp, frame_id: c.frame_id.clone() })
                })
                .collect()
        };
        // Node start-up (URDF, planner) and discovery.
        tokio::time::sleep(Duration::from_secs(3)).await;

        let mut latencies = Vec::new();
        let mut planning = Vec::new();
        let mut pairs = Vec::new();
        let mut candidates = Vec::new();
        for _ in 0..20 {
            let stamp = now_stamp();
            let [a, b]: [PointCloud2; 2] = clouds(stamp).try_into().expect("two cameras");
            pubs[0].publish(a).map_err(|e| anyhow::anyhow!("{e:?}"))?;
            tokio::time::sleep(Duration::from_millis(5)).await;
            let second = Instant::now();
            pubs[1].publish(b).map_err(|e| anyhow::anyhow!("{e:?}"))?;
            let deadline = second + Duration::from_secs(30);
            loop {
                let next = tokio::time::timeout_at(deadline.into(), results.next()).await;
                match next {
                    Ok(Some(Ok((msg, _)))) if stamp_nanos(&msg.header.stamp) == stamp_nanos(&stamp) => {
                        latencies.push(second.elapsed().as_secs_f64());
                        planning.push(f64::from(msg.planning_time));
                        pairs.push(msg.grasps.len());
                        candidates.push(msg.candidates);
                        break;
                    }
                    Ok(Some(_)) => continue,
                    _ => anyhow::bail!("no /dual_grasps for a published pair within 30 s"),
                }
            }
            tokio::time::sleep(Duration::from_millis(300)).await;
        }
        latencies.sort_by(f64::total_cmp);
        planning.sort_by(f64::total_cmp);
        println!(
            "latency, second cloud published -> /dual_grasps received ({} pairs, object {object_name}, \
             {} + {} points): median {:.1} ms, p90 {:.1} ms, max {:.1} ms; node's planning_time median {:.1} ms; \
             candidate pairs per plan {:?}, pairs published per plan {:?}",
            latencies.len(),
            views[0].len(),
            views[1].len(),
            1e3 * percentile(&latencies, 0.5),
            1e3 * percentile(&latencies, 0.9),
            1e3 * latencies.last().copied().unwrap_or(f64::NAN),
            1e3 * percentile(&planning, 0.5),
            candidates.iter().min().zip(candidates.iter().max()),
            pairs.iter().min().zip(pairs.iter().max())
        );

        // Sustained: both cameras at 15 Hz.
        let period = Duration::from_secs_f64(1.0 / 15.0);
        let start = Instant::now();
        let mut tick = tokio::time::interval(period);
        let mut received = 0u64;
        let mut sent = 0u64;
        let mut rss = Vec::new();
        let mut last_rss = Instant::now();
        while start.elapsed().as_secs_f64() < seconds {
            tokio::select! {
                _ = tick.tick() => {
                    let stamp = now_stamp();
                    for (p, c) in pubs.iter().zip(clouds(stamp)) {
                        p.publish(c).map_err(|e| anyhow::anyhow!("{e:?}"))?;
                    }
                    sent += 1;
                    if last_rss.elapsed() >= Duration::from_secs(1) {
                        last_rss = Instant::now();
                        if let Some(kib) = rss_kib(pid) {
                            rss.push((start.elapsed().as_secs_f64(), kib));
                        }
                    }
                }
                Some(Ok(_)) = results.next() => received += 1,
            }
        }
        let elapsed = start.elapsed().as_secs_f64();
        let warm: Vec<u64> = rss
            .iter()
            .filter(|(t, _)| *t >= 0.2 * seconds)
            .map(|(_, k)| *k)
            .collect();
        let (lo, hi) = warm
            .iter()
            .fold((u64::MAX, 0), |(lo, hi), &k| (lo.min(k), hi.max(k)));
        // Single samples swing by tens of MB as 4 MB clouds come and go; growth shows in the
        // mean of the first tenth of the warm window against the last tenth.
        let tenth = (warm.len() / 10).max(1);
        let mean = |v: &[u64]| v.iter().sum::<u64>() as f64 / v.len().max(1) as f64 / 1024.0;
        let first = mean(&warm[..tenth.min(warm.len())]);
        let last = mean(&warm[warm.len().saturating_sub(tenth)..]);
        println!(
            "sustained, both cameras at 15 Hz for {elapsed:.0} s: {sent} pairs sent, {received} plans \
             published ({:.2} Hz); node RSS after warm-up {:.1}-{:.1} MB, mean of its first tenth \
             {first:.1} MB, of its last tenth {last:.1} MB ({:+.1} %)",
            received as f64 / elapsed,
            lo as f64 / 1024.0,
            hi as f64 / 1024.0,
            100.0 * (last - first) / first.max(1e-9)
        );
        anyhow::Ok(())
    })?;
    drop(node);
    Ok(())
}
