//! `dagdiff replay BAG [--rate R] [--loop]`: publish a bag's messages with their recorded
//! timing and QoS, as `ros2 bag play` does.
//!
//! Messages go out unchanged (their CDR bodies as recorded, see [`RawCdr`]), so any message
//! type replays, known to this crate or not. Each message is sent at
//! `start + (stamp - first stamp) / rate`.
//!
//! A thread reads the bag one message at a time ([`Bag::messages`]) a couple of messages ahead
//! of the publishing loop, so memory does not grow with the bag's length and file reads never
//! block the runtime's single worker, which also serves DDS.

use std::path::Path;
use std::time::{Duration, Instant};

use anyhow::{bail, Context as _};

use crate::ros::bag::{Bag, BagError, BagMessage, BagTopic};
use crate::ros::cdr::RawCdr;
use crate::ros::cli::ReplayArgs;
use crate::ros::dds::{topic_name, DdsParams};
use crate::ros::msgs::split_ros_type;

/// Counts of one playback.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
struct ReplayStats {
    /// Messages published.
    published: u64,
    /// Messages whose payload was not little-endian CDR, or that the writer refused.
    skipped: u64,
    /// Times through the bag.
    passes: u64,
}

/// When a message stamped `stamp` is due, relative to the start of a pass whose first message
/// is stamped `first`, at `rate`.
fn due(first: u64, stamp: u64, rate: f64) -> Duration {
    Duration::from_secs_f64(stamp.saturating_sub(first) as f64 * 1e-9 / rate)
}

/// What the reading thread hands the publishing loop.
enum Read {
    Message(BagMessage),
    /// The pass is over (the next message, with `--loop`, starts another).
    PassEnd,
}

/// How many messages the reading thread may be ahead: one to publish, one read meanwhile.
const READ_AHEAD: usize = 2;

/// Reads the bag's passes (one, or until the receiver goes with `repeat`) into `tx`; an error
/// ends the reading.
fn read_passes(bag: &Bag, repeat: bool, tx: &tokio::sync::mpsc::Sender<Result<Read, BagError>>) {
    loop {
        let messages = match bag.messages() {
            Ok(m) => m,
            Err(e) => {
                let _ = tx.blocking_send(Err(e));
                return;
            }
        };
        for m in messages {
            let failed = m.is_err();
            if tx.blocking_send(m.map(Read::Message)).is_err() || failed {
                return;
            }
        }
        if tx.blocking_send(Ok(Read::PassEnd)).is_err() || !repeat {
            return;
        }
    }
}

/// A publisher for each of the bag's topics (by topic index), with its recorded QoS.
fn create_publishers(
    node: &mut ros2_client::Node,
    bag: &Bag,
    path: &Path,
) -> anyhow::Result<Vec<ros2_client::Publisher<RawCdr>>> {
    let mut publishers = Vec::with_capacity(bag.topics.len());
    for t in &bag.topics {
        if t.serialization_format != "cdr" {
            anyhow::bail!(
                "{}: topic {} is {:?}: expected cdr",
                path.display(),
                t.name,
                t.serialization_format
            );
        }
        let (package, name) = split_ros_type(&t.ros_type).with_context(|| {
            format!(
                "{}: topic {}: type {:?} is not pkg/msg/Type",
                path.display(),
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
    Ok(publishers)
}

/// Publishes what the reading thread sends, each message at its due time, until the reading
/// ends.
async fn play(
    rx: &mut tokio::sync::mpsc::Receiver<Result<Read, BagError>>,
    publishers: &[ros2_client::Publisher<RawCdr>],
    topics: &[BagTopic],
    args: &ReplayArgs,
) -> anyhow::Result<ReplayStats> {
    let mut stats = ReplayStats::default();
    tokio::time::sleep(Duration::from_secs_f64(args.delay)).await;
    // The pass's start and its first message's stamp.
    let mut pass: Option<(Instant, u64)> = None;
    while let Some(read) = rx.recv().await {
        let m = match read? {
            Read::Message(m) => m,
            Read::PassEnd => {
                stats.passes += 1;
                pass = None;
                if args.repeat {
                    tokio::time::sleep(Duration::from_secs_f64(args.delay)).await;
                }
                continue;
            }
        };
        let (start, first) = *pass.get_or_insert_with(|| (Instant::now(), m.timestamp));
        tokio::time::sleep_until((start + due(first, m.timestamp, args.rate)).into()).await;
        let name = &topics[m.topic].name;
        match RawCdr::from_payload(&m.payload) {
            Ok(raw) => match publishers[m.topic].publish(raw) {
                Ok(()) => stats.published += 1,
                Err(e) => {
                    stats.skipped += 1;
                    tracing::warn!("replay: {name}: publish failed: {e:?}");
                }
            },
            Err(e) => {
                stats.skipped += 1;
                tracing::warn!("replay: {name}: {e}");
            }
        }
    }
    Ok(stats)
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
    if bag.messages()?.next().transpose()?.is_none() {
        bail!("{}: the bag has no messages", args.bag.display());
    }
    let settings = DdsParams::from_env()?;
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
        let publishers = create_publishers(&mut node, &bag, &args.bag)?;
        let spinner = node.spinner().map_err(|e| anyhow::anyhow!("spinner: {e:?}"))?;
        tokio::spawn(spinner.spin());
        let (tx, mut rx) = tokio::sync::mpsc::channel(READ_AHEAD);
        let topics = bag.topics.clone();
        let repeat = args.repeat;
        std::thread::Builder::new()
            .name("replay-read".into())
            .spawn(move || read_passes(&bag, repeat, &tx))
            .context("cannot start the bag reading thread")?;
        let play = play(&mut rx, &publishers, &topics, &args);
        let mut sigterm = tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate())
            .context("SIGTERM handler")?;
        // Give reliable readers a moment to fetch the last samples before the writers go away.
        let linger = Duration::from_millis(300);
        let stats = tokio::select! {
            s = play => { tokio::time::sleep(linger).await; s? }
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
    fn due_times_keep_recorded_gaps_scaled_by_rate() {
        let first = 1_000_000_000u64;
        assert_eq!(due(first, first, 2.0), Duration::ZERO);
        assert!((due(first, 1_100_000_000, 2.0).as_secs_f64() - 0.05).abs() < 1e-9);
        assert!((due(first, 1_500_000_000, 2.0).as_secs_f64() - 0.25).abs() < 1e-9);
        // A stamp before the first (out of order in the bag) is due at once.
        assert_eq!(due(first, 10, 1.0), Duration::ZERO);
    }
}
