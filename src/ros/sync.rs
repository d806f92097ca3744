//! Pairing the two cameras' clouds by stamp, and the one-slot mailbox between DDS and the
//! planning worker.
//!
//! Pairing keeps only the newest cloud of each camera: a cloud pairs with the other camera's
//! newest when their stamps differ by at most the slop; otherwise it waits (replacing any older
//! cloud of its camera). When the other camera has been silent past the timeout, a cloud is
//! planned on alone. A camera not yet heard from is silent from the first cloud of either
//! camera, not from the node's start: drivers launched a moment apart, after the node, still
//! have their first clouds paired. Nothing queues: memory is two clouds, whatever the rates.
//! Two cameras that both stream but never pair (their clocks further apart than the slop) would
//! otherwise leave the node silent with no reason given: [`CloudPairer::stalled`] reports it.

use std::sync::{Condvar, Mutex};
use std::time::{Duration, Instant};

/// A cloud waiting for its partner.
#[derive(Debug, Clone)]
pub struct Stamped<T> {
    /// Header stamp, ns since the epoch.
    pub stamp: i64,
    /// When it arrived here.
    pub arrived: Instant,
    /// The cloud, as the node decoded it (a `CameraCloud`).
    pub cloud: T,
}

/// What the pairer hands to planning.
#[derive(Debug, Clone)]
pub enum Ready<T> {
    /// One cloud per camera, in camera order, stamps within the slop.
    Pair([Stamped<T>; 2]),
    /// One camera's cloud alone; `silent` is the index of the camera that said nothing for
    /// longer than the timeout (or `None` when only one camera is configured).
    Single {
        /// Index of the camera the cloud came from, in configuration order.
        camera: usize,
        /// The cloud, with its stamp and arrival.
        cloud: Stamped<T>,
        /// Index of the camera silent past the timeout; `None` with one camera configured.
        silent: Option<usize>,
    },
}

impl<T> Ready<T> {
    /// Arrival of the last cloud the plan waited for (where its latency starts).
    pub fn last_arrival(&self) -> Instant {
        match self {
            Ready::Pair([a, b]) => a.arrived.max(b.arrived),
            Ready::Single { cloud, .. } => cloud.arrived,
        }
    }

    /// The stamp to publish: the newer of the clouds planned on.
    pub fn stamp(&self) -> i64 {
        match self {
            Ready::Pair([a, b]) => a.stamp.max(b.stamp),
            Ready::Single { cloud, .. } => cloud.stamp,
        }
    }
}

/// A camera's newest cloud, waiting for its partner.
#[derive(Debug)]
struct Waiting<T> {
    cloud: Stamped<T>,
    /// Arrival of the first of the clouds that have waited, each replacing the last, since the
    /// camera's last cloud was planned on: a camera streaming faster than one cloud per slop
    /// replaces each cloud before it has waited a slop itself.
    since: Instant,
}

/// Pairs clouds from one or two cameras by stamp.
#[derive(Debug)]
pub struct CloudPairer<T> {
    cameras: usize,
    slop_ns: i64,
    timeout: Duration,
    /// Arrival of the first cloud offered, from either camera.
    first_arrival: Option<Instant>,
    newest: [Option<Waiting<T>>; 2],
    last_seen: [Option<Instant>; 2],
    /// When each camera's clouds last came back after a pause both cameras shared.
    resumed: [Option<Instant>; 2],
    /// When clouds were last handed out to plan on (a pair or one alone).
    last_ready: Option<Instant>,
    /// Stamp difference, camera 1 minus camera 0, of the last two clouds that failed to pair.
    last_gap_ns: Option<i64>,
    /// The current stall has been reported.
    stall_reported: bool,
}

/// Both cameras stream, yet nothing has been ready to plan on for longer than the timeout.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Stall {
    /// Since the last plan (or the first cloud), s.
    pub seconds: f64,
    /// Stamp difference of the last two newest clouds that failed to pair, camera 1 minus
    /// camera 0, s.
    pub gap: f64,
}

impl<T> CloudPairer<T> {
    /// `cameras` is 1 or 2; `slop` the largest stamp difference of a pair; `timeout` how long a
    /// camera may be silent before the other's clouds are planned on alone.
    pub fn new(cameras: usize, slop: Duration, timeout: Duration) -> Self {
        assert!(cameras == 1 || cameras == 2, "one or two cameras");
        CloudPairer {
            cameras,
            slop_ns: slop.as_nanos().min(i64::MAX as u128) as i64,
            timeout,
            first_arrival: None,
            newest: [None, None],
            last_seen: [None, None],
            resumed: [None, None],
            last_ready: None,
            last_gap_ns: None,
            stall_reported: false,
        }
    }

    /// Whether `camera` has said nothing for the timeout while the other camera streamed. After
    /// both paused (cameras stopped, a bag between replays) the silence counts from the other
    /// camera's return: the first cloud waits up to the timeout for its partner instead of
    /// taking it for dead at once.
    fn silent(&self, camera: usize, now: Instant) -> bool {
        // Before any cloud there is nothing to plan on, so nothing to decide.
        let Some(heard) = self.last_seen[camera].or(self.first_arrival) else {
            return false;
        };
        let since = match self.resumed[1 - camera] {
            Some(back) => heard.max(back),
            None => heard,
        };
        now.saturating_duration_since(since) > self.timeout
    }

    /// Offers a cloud from `camera`; returns what is ready to plan, if anything.
    pub fn offer(&mut self, camera: usize, cloud: Stamped<T>) -> Option<Ready<T>> {
        let now = cloud.arrived;
        // Back after a silence of its own, with the other camera's clouds having stopped at about
        // the same time: both paused, and the other is given the timeout to come back too.
        if let (Some(mine), Some(other)) = (self.last_seen[camera], self.last_seen[1 - camera]) {
            let apart = mine
                .saturating_duration_since(other)
                .max(other.saturating_duration_since(mine));
            if now.saturating_duration_since(mine) > self.timeout && apart <= self.timeout {
                self.resumed[camera] = Some(now);
            }
        }
        self.last_seen[camera] = Some(now);
        self.first_arrival.get_or_insert(now);
        if self.cameras == 1 {
            self.handed_out(now);
            return Some(Ready::Single {
                camera,
                cloud,
                silent: None,
            });
        }
        let other = 1 - camera;
        if let Some(waiting) = self.newest[other].take() {
            let partner = &waiting.cloud;
            if (partner.stamp - cloud.stamp).abs() <= self.slop_ns {
                self.newest[camera] = None;
                self.handed_out(now);
                let partner = waiting.cloud;
                let pair = if camera == 0 {
                    [cloud, partner]
                } else {
                    [partner, cloud]
                };
                return Some(Ready::Pair(pair));
            }
            let gap = partner.stamp - cloud.stamp;
            self.last_gap_ns = Some(if camera == 0 { gap } else { -gap });
            // A partner newer than this cloud stays: a later cloud of ours may match it.
            if partner.stamp > cloud.stamp {
                self.newest[other] = Some(waiting);
                return None;
            }
            // An older partner outside the slop pairs with nothing to come: dropped.
        }
        // Even when the other camera has been silent, give it one slop to answer: the first
        // cloud after a silence should still be paired.
        let since = self.newest[camera].as_ref().map_or(now, |w| w.since);
        self.newest[camera] = Some(Waiting { cloud, since });
        None
    }

    /// Called periodically: once a camera's clouds have waited longer than the slop (counted from
    /// the first of them; each newer one replaces the last) while its partner camera is silent
    /// (past the timeout), the newest is planned on alone.
    pub fn poll(&mut self, now: Instant) -> Option<Ready<T>> {
        if self.cameras == 1 {
            return None;
        }
        let slop = Duration::from_nanos(self.slop_ns.max(0) as u64);
        for camera in 0..2 {
            let waited = self.newest[camera]
                .as_ref()
                .is_some_and(|w| now.saturating_duration_since(w.since) > slop);
            if waited && self.silent(1 - camera, now) {
                let cloud = self.newest[camera].take().expect("checked").cloud;
                self.handed_out(now);
                return Some(Ready::Single {
                    camera,
                    cloud,
                    silent: Some(1 - camera),
                });
            }
        }
        None
    }

    /// Called periodically: once per stall, a [`Stall`] when both cameras have been heard within
    /// the timeout but nothing has been ready to plan on for longer than it. Their clouds keep
    /// arriving and keep failing to pair, most likely because their stamps differ by more than
    /// the slop (unsynchronised clocks); `gap` says by how much.
    pub fn stalled(&mut self, now: Instant) -> Option<Stall> {
        if self.cameras == 1 || self.stall_reported {
            return None;
        }
        let since = self.last_ready.or(self.first_arrival)?;
        let waited = now.saturating_duration_since(since);
        let both_streaming = (0..2).all(|c| self.last_seen[c].is_some() && !self.silent(c, now));
        if waited <= self.timeout || !both_streaming {
            return None;
        }
        self.stall_reported = true;
        Some(Stall {
            seconds: waited.as_secs_f64(),
            gap: self.last_gap_ns.unwrap_or(0) as f64 * 1e-9,
        })
    }

    /// Clouds were handed out to plan on at `now`: any stall is over.
    fn handed_out(&mut self, now: Instant) {
        self.last_ready = Some(now);
        self.stall_reported = false;
    }
}

/// A mailbox holding at most one item: a new item replaces an unread one, so a slow reader
/// always gets the newest and nothing queues.
#[derive(Debug)]
pub struct LatestSlot<T> {
    state: Mutex<SlotState<T>>,
    ready: Condvar,
}

#[derive(Debug)]
struct SlotState<T> {
    item: Option<T>,
    closed: bool,
    replaced: u64,
}

impl<T> Default for LatestSlot<T> {
    fn default() -> Self {
        LatestSlot {
            state: Mutex::new(SlotState {
                item: None,
                closed: false,
                replaced: 0,
            }),
            ready: Condvar::new(),
        }
    }
}

impl<T> LatestSlot<T> {
    /// Puts an item, dropping an unread one; returns whether one was dropped.
    pub fn put(&self, item: T) -> bool {
        let mut s = self.state.lock().unwrap_or_else(|e| e.into_inner());
        let dropped = s.item.replace(item).is_some();
        if dropped {
            s.replaced += 1;
        }
        self.ready.notify_one();
        dropped
    }

    /// Waits for an item; `None` once closed.
    pub fn take(&self) -> Option<T> {
        let mut s = self.state.lock().unwrap_or_else(|e| e.into_inner());
        loop {
            if s.closed {
                return None;
            }
            if let Some(item) = s.item.take() {
                return Some(item);
            }
            s = self.ready.wait(s).unwrap_or_else(|e| e.into_inner());
        }
    }

    /// Wakes the reader for good; later `take`s return `None`.
    pub fn close(&self) {
        self.state.lock().unwrap_or_else(|e| e.into_inner()).closed = true;
        self.ready.notify_all();
    }

    /// Items dropped unread so far.
    #[cfg(test)]
    fn replaced(&self) -> u64 {
        self.state.lock().unwrap_or_else(|e| e.into_inner()).replaced
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: i64 = 1_000_000;

    fn at(t0: Instant, ms: u64, stamp_ms: i64, id: u32) -> Stamped<u32> {
        Stamped {
            stamp: stamp_ms * MS,
            arrived: t0 + Duration::from_millis(ms),
            cloud: id,
        }
    }

    fn pairer() -> CloudPairer<u32> {
        CloudPairer::new(2, Duration::from_millis(30), Duration::from_millis(500))
    }

    #[test]
    fn clouds_within_the_slop_pair_in_camera_order() {
        let t0 = Instant::now();
        let mut p = pairer();
        assert!(p.offer(1, at(t0, 10, 100, 21)).is_none());
        match p.offer(0, at(t0, 12, 120, 11)) {
            Some(Ready::Pair([a, b])) => assert_eq!((a.cloud, b.cloud), (11, 21)),
            other => panic!("expected a pair, got {other:?}"),
        }
        // Both consumed: the next cloud waits again.
        assert!(p.offer(0, at(t0, 70, 180, 12)).is_none());
    }

    #[test]
    fn stale_clouds_are_replaced_by_newer_ones_not_queued() {
        let t0 = Instant::now();
        let mut p = pairer();
        assert!(p.offer(0, at(t0, 0, 0, 10)).is_none());
        assert!(p.offer(0, at(t0, 66, 66, 11)).is_none());
        assert!(p.offer(0, at(t0, 133, 133, 12)).is_none());
        // Camera 1's cloud at 60 is older than camera 0's newest and outside the slop: waits.
        assert!(p.offer(1, at(t0, 140, 60, 20)).is_none());
        match p.offer(1, at(t0, 150, 140, 21)) {
            Some(Ready::Pair([a, b])) => assert_eq!((a.cloud, b.cloud), (12, 21)),
            other => panic!("expected the newest pair, got {other:?}"),
        }
    }

    #[test]
    fn a_silent_camera_lets_the_other_plan_alone() {
        let t0 = Instant::now();
        let mut p = pairer();
        assert!(p.offer(0, at(t0, 100, 100, 10)).is_none());
        // Camera 1 has never spoken: silent from camera 0's first cloud, 100 ms in.
        assert!(p.poll(t0 + Duration::from_millis(550)).is_none());
        match p.poll(t0 + Duration::from_millis(650)) {
            Some(Ready::Single {
                camera: 0,
                cloud,
                silent: Some(1),
            }) => assert_eq!(cloud.cloud, 10),
            other => panic!("expected a single-camera plan, got {other:?}"),
        }
        // Still silent: a later cloud waits one slop for a partner, then goes alone.
        assert!(p.offer(0, at(t0, 700, 700, 11)).is_none());
        assert!(p.poll(t0 + Duration::from_millis(720)).is_none());
        assert!(matches!(
            p.poll(t0 + Duration::from_millis(740)),
            Some(Ready::Single { camera: 0, .. })
        ));
        // The first cloud after a silence still pairs when its partner comes within the slop.
        assert!(p.offer(0, at(t0, 2000, 2000, 13)).is_none());
        assert!(matches!(p.offer(1, at(t0, 2004, 2004, 22)), Some(Ready::Pair(_))));
        // Camera 1 speaks again: pairing resumes.
        assert!(p.offer(1, at(t0, 710, 710, 20)).is_none());
        assert!(matches!(p.offer(0, at(t0, 720, 715, 12)), Some(Ready::Pair(_))));
    }

    /// Both cameras stop together (a pause between bag replays, longer than the timeout) and
    /// come back with the second camera's cloud well past the slop: they still pair, because
    /// the paused partner gets the timeout from the first camera's return. A camera that
    /// stopped while the other streamed is still taken for dead after one slop.
    #[test]
    fn after_both_cameras_pause_the_first_cloud_waits_for_its_partner() {
        let t0 = Instant::now();
        let mut p = pairer();
        assert!(p.offer(0, at(t0, 100, 100, 10)).is_none());
        assert!(matches!(p.offer(1, at(t0, 104, 104, 20)), Some(Ready::Pair(_))));
        // Three timeouts of silence from both, then camera 0 first, camera 1 300 ms later.
        assert!(p.offer(0, at(t0, 2000, 2000, 11)).is_none());
        assert!(p.poll(t0 + Duration::from_millis(2100)).is_none(), "not dead yet");
        assert!(p.poll(t0 + Duration::from_millis(2250)).is_none());
        assert!(matches!(p.offer(1, at(t0, 2300, 2004, 21)), Some(Ready::Pair(_))));
        // Camera 1 stops; camera 0 streams on: after a timeout its clouds go alone again.
        assert!(p.offer(0, at(t0, 2400, 2400, 12)).is_none());
        assert!(p.offer(0, at(t0, 2800, 2800, 13)).is_none());
        assert!(matches!(
            p.poll(t0 + Duration::from_millis(2900)),
            Some(Ready::Single { silent: Some(1), .. })
        ));
        assert!(p.offer(0, at(t0, 3200, 3200, 14)).is_none());
        assert!(p.poll(t0 + Duration::from_millis(3240)).is_some());
        // Then camera 0 pauses alone, camera 1 long silent: no wait when it returns.
        assert!(p.offer(0, at(t0, 5000, 5000, 15)).is_none());
        assert!(matches!(
            p.poll(t0 + Duration::from_millis(5040)),
            Some(Ready::Single { silent: Some(1), .. })
        ));
    }

    /// The node started long before either driver (5 s, ten timeouts); the second camera's
    /// first cloud comes 200 ms after the first's, far past the slop in wall time (large clouds
    /// take that long to arrive and decode), but well within the timeout: they still pair.
    #[test]
    fn cameras_starting_after_the_node_pair_their_first_clouds() {
        let t0 = Instant::now();
        let mut p = pairer();
        assert!(p.poll(t0 + Duration::from_millis(5000)).is_none());
        assert!(p.offer(0, at(t0, 5000, 5000, 10)).is_none());
        assert!(p.poll(t0 + Duration::from_millis(5100)).is_none());
        assert!(matches!(p.offer(1, at(t0, 5200, 5004, 20)), Some(Ready::Pair(_))));
    }

    /// A 30 Hz camera whose partner is dead: each cloud is replaced 33 ms after it came, before
    /// it has waited the 50 ms slop itself, yet the camera must still be planned on alone once
    /// the partner has been silent past the timeout, and again after each plan.
    #[test]
    fn a_camera_streaming_faster_than_the_slop_plans_alone_when_its_partner_is_dead() {
        let t0 = Instant::now();
        let mut p = CloudPairer::new(2, Duration::from_millis(50), Duration::from_millis(500));
        let mut singles = Vec::new();
        for frame in 0..60u32 {
            let ms = 33 * frame as u64;
            assert!(p.offer(0, at(t0, ms, ms as i64, frame)).is_none());
            // Polled every 50 ms, as the node does, between frames.
            for tick in (ms..ms + 33).filter(|t| t % 50 == 0) {
                if let Some(Ready::Single { cloud, silent, .. }) = p.poll(t0 + Duration::from_millis(tick)) {
                    assert_eq!(silent, Some(1));
                    singles.push((tick, cloud.cloud));
                }
            }
        }
        // Silent from the first cloud (0 ms): nothing before 500 ms, then a plan about every
        // 100 ms (a slop of waiting, then the next poll) on the newest cloud.
        assert!(
            singles.first().is_some_and(|&(t, _)| (500..=600).contains(&t)),
            "{singles:?}"
        );
        assert!(singles.len() >= 12, "{singles:?}");
        for &(tick, frame) in &singles {
            assert!(tick - 33 * frame as u64 <= 33, "{singles:?}");
        }
    }

    /// Both cameras at 30 Hz, camera 1's stamps 200 ms behind camera 0's (clocks apart by more
    /// than the 30 ms slop): nothing pairs and neither is silent, so nothing is planned. The
    /// stall is reported once, with the gap, after the timeout; a pair ends it.
    #[test]
    fn cameras_whose_stamps_never_pair_are_reported_once() {
        let t0 = Instant::now();
        let mut p = pairer();
        let mut stalls = Vec::new();
        for frame in 0..60u32 {
            let ms = 33 * frame as u64;
            assert!(p.offer(0, at(t0, ms, ms as i64, frame)).is_none());
            assert!(p.offer(1, at(t0, ms + 2, ms as i64 - 200, 100 + frame)).is_none());
            let now = t0 + Duration::from_millis(ms + 10);
            assert!(p.poll(now).is_none());
            if let Some(stall) = p.stalled(now) {
                stalls.push((ms, stall));
            }
        }
        assert_eq!(stalls.len(), 1, "{stalls:?}");
        let (ms, stall) = stalls[0];
        assert!((480..=540).contains(&ms), "{stalls:?}");
        assert!((stall.gap + 0.2).abs() < 1e-9, "{stall:?}");
        // Clocks back in step: a pair, and the next stall would be reported again.
        assert!(p.offer(0, at(t0, 2000, 2000, 70)).is_none());
        assert!(matches!(
            p.offer(1, at(t0, 2002, 2001, 170)),
            Some(Ready::Pair(_))
        ));
        assert!(p.stalled(t0 + Duration::from_millis(2100)).is_none());
        assert!(!p.stall_reported);
    }

    #[test]
    fn one_camera_plans_every_cloud() {
        let t0 = Instant::now();
        let mut p = CloudPairer::new(1, Duration::ZERO, Duration::ZERO);
        assert!(matches!(
            p.offer(0, at(t0, 0, 0, 1)),
            Some(Ready::Single { silent: None, .. })
        ));
    }

    #[test]
    fn latest_slot_keeps_only_the_newest_and_closes() {
        let slot = std::sync::Arc::new(LatestSlot::default());
        assert!(!slot.put(1));
        assert!(slot.put(2));
        assert_eq!(slot.replaced(), 1);
        assert_eq!(slot.take(), Some(2));
        let reader = {
            let slot = slot.clone();
            std::thread::spawn(move || slot.take())
        };
        std::thread::sleep(Duration::from_millis(20));
        slot.close();
        assert_eq!(reader.join().unwrap(), None);
    }
}
