//! `dagdiff replay BAG [--rate R] [--loop]`: publish a bag's messages with their recorded
//! timing and QoS, as `ros2 bag play` does.
//!
//! Messages go out unchanged (their CDR bodies as recorded, see [`RawCdr`]), so any message
//! type replays, known to this crate or not. Each message is sent at
//! `start + (stamp - first stamp) / rate`.

use std::time::{Duration, Instant};

use anyhow::{bail, Context as _};

use crate::ros::bag::Bag;
use crate::ros::cdr::RawCdr;
use crate::ros::cli::ReplayArgs;
use crate::ros::dds::{topic_name, DdsSettings};
use crate::ros::msgs::split_ros_type;

/// Counts of one playback.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ReplayStats {
    /// Messages published.
    pub published: u64,
    /// Messages whose payload was not little-endian CDR, or that the writer refused.
    pub skipped: u64,
    /// Times through the bag.
    pub passes: u64,
}

/// When each message of a bag is due, relative to the start of a pass, at `rate`.
pub fn schedule(timestamps: &[u64], rate: f64) -> Vec<Duration> {
    let first = timestamps.first().copied().unwrap_or(0);
    timestamps
        .iter()
        .map(|t| Duration::from_secs_f64(t.saturating_sub(first) as f64 * 1e-9 / rate))
        .collect()
}

/// Runs `dagdiff replay` until the bag ends (or, with `--loop`, until SIGINT / SIGTERM).
pub fn run(args: ReplayArgs) -> anyhow::Result<()> {
    if !(args.rate.is_finite() && args.rate > 0.0) {
        bail!("--rate: expected a number > 0, got {}", args.rate);
    }
    if !(args.delay.is_finite() && args.delay >= 0.0) {
        bail!("--delay: expected seconds >= 0, got {}", args.delay);
    }
    let bag = Bag::open(&args.bag)?;
    if bag.messages.is_empty() {
        bail!("{}: the bag has no messages", args.bag.display());
    }
    let settings = DdsSettings::from_env()?;
    let bag_path = args.bag.clone();
    let runtime = crate::ros::dds::runtime()?;
    let stats = runtime.block_on(async move {
        let context = settings.context()?;
        let mut node = context
            .new_node(
                ros2_client::NodeName::new("/", &format!("dagdiff_replay_{}", std::process::id()))
                    .map_err(|e| anyhow::anyhow!("node name: {e}"))?,
                ros2_client::NodeOptions::new().enable_rosout(true),
            )
            .map_err(|e| anyhow::anyhow!("cannot create the replay node: {e:?}"))?;
        let mut publishers = Vec::with_capacity(bag.topics.len());
        for t in &bag.topics {
            if t.serialization_format != "cdr" {
                bail!(
                    "{}: topic {} is {:?}: expected cdr",
                    args.bag.display(),
                    t.name,
                    t.serialization_format
                );
            }
            let (package, name) = split_ros_type(&t.ros_type).with_context(|| {
                format!(
                    "{}: topic {}: type {:?} is not pkg/msg/Type",
                    args.bag.display(),
                    t.name,
                    t.ros_type
                )
            })?;
            let qos = t.replay_qos().to_ros();
            let topic = node
                .create_topic(
                    &topic_name(&t.name)?,
                    ros2_client::MessageTypeName::new(package, name),
                    &qos,
                )
                .map_err(|e| anyhow::anyhow!("topic {}: {e:?}", t.name))?;
            let publisher = node
                .create_publisher::<RawCdr>(&topic, Some(qos))
                .map_err(|e| anyhow::anyhow!("publisher {}: {e:?}", t.name))?;
            publishers.push(publisher);
        }
        let spinner = node.spinner().map_err(|e| anyhow::anyhow!("spinner: {e:?}"))?;
        tokio::spawn(spinner.spin());
        let timestamps: Vec<u64> = bag.messages.iter().map(|m| m.timestamp).collect();
        let due = schedule(&timestamps, args.rate);
        let play = async {
            let mut stats = ReplayStats::default();
            loop {
                tokio::time::sleep(Duration::from_secs_f64(args.delay)).await;
                let start = Instant::now();
                for (m, at) in bag.messages.iter().zip(&due) {
                    tokio::time::sleep_until((start + *at).into()).await;
                    match RawCdr::from_payload(&m.payload) {
                        Ok(raw) => match publishers[m.topic].publish(raw) {
                            Ok(()) => stats.published += 1,
                            Err(e) => {
                                stats.skipped += 1;
                                tracing::warn!("replay: {}: publish failed: {e:?}", bag.topics[m.topic].name);
                            }
                        },
                        Err(e) => {
                            stats.skipped += 1;
                            tracing::warn!("replay: {}: {e}", bag.topics[m.topic].name);
                        }
                    }
                }
                stats.passes += 1;
                if !args.repeat {
                    return stats;
                }
            }
        };
        let mut sigterm = tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate())
            .context("SIGTERM handler")?;
        // Give reliable readers a moment to fetch the last samples before the writers go away.
        let linger = Duration::from_millis(300);
        let stats = tokio::select! {
            s = play => { tokio::time::sleep(linger).await; s }
            _ = tokio::signal::ctrl_c() => ReplayStats::default(),
            _ = sigterm.recv() => ReplayStats::default(),
        };
        anyhow::Ok(stats)
    })?;
    if stats.passes > 0 {
        eprintln!(
            "replay: {} messages published, {} skipped, {} pass(es) of {}",
            stats.published,
            stats.skipped,
            stats.passes,
            bag_path.display()
        );
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn schedule_keeps_recorded_gaps_scaled_by_rate() {
        let ts = [1_000_000_000u64, 1_100_000_000, 1_500_000_000];
        let at = schedule(&ts, 2.0);
        assert_eq!(at[0], Duration::ZERO);
        assert!((at[1].as_secs_f64() - 0.05).abs() < 1e-9);
        assert!((at[2].as_secs_f64() - 0.25).abs() < 1e-9);
        assert!(schedule(&[], 1.0).is_empty());
    }
}
