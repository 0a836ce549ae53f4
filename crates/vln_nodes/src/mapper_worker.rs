//! The mapper node's threads, without ROS: the image callbacks feed the core and integrate
//! geometry under one lock; the encoder thread sleeps until a frame waits for it, encodes it
//! outside the lock and fuses it with that frame's own depth and pose; the publisher sleeps until
//! its period is over or a frame came after a finished motion, builds the layers under the lock and
//! sends them outside it. Everything wakes on work (condition variables), nothing polls, and
//! [`SharedMapper::stop`] ends every loop. The node wires ROS to these; tests drive them directly.

use std::sync::{Condvar, Mutex, MutexGuard};
use std::time::{Duration, Instant};

use tracing::{trace, warn};
use vln_core::Stamp;
use vln_mapper::FrameOutcome;

use crate::mapper_node::{fuse_encoded, label_names_from_json, Encoders, FrameTiming, FrameWork, MapperCore};

/// What the lock guards: the core, the processing-time window, and the hand-offs between threads.
pub struct MapperState {
    /// The pipeline and its map.
    pub core: MapperCore,
    /// Processing time per frame, logged every `timing_log_period_s`.
    pub timing: FrameTiming,
    label_names: Option<String>,
    /// A finished motion's request for fresh layers.
    publish_request: Option<PublishRequest>,
    stopping: bool,
}

impl MapperState {
    fn frames_used(&self) -> u64 {
        self.core.pipeline.stats().frames_used
    }

    /// The layers a request asked for can be built: a frame taken at or after the motion's end
    /// is in the map (one taken during the motion, still in the camera's or the lock's queue,
    /// would give the controller a map, and with correction a `map -> odom`, of where the robot
    /// was, not of where it stopped). Without the completion's stamp: any frame integrated since
    /// the request.
    fn request_met(&self) -> bool {
        match self.publish_request {
            Some(PublishRequest { done_at: Some(done_at), .. }) => {
                self.core.pipeline.newest_integrated().is_some_and(|s| s >= done_at)
            }
            Some(PublishRequest { frames_used, done_at: None }) => self.frames_used() > frames_used,
            None => false,
        }
    }
}

/// A finished motion's request for the layers right after it.
#[derive(Debug, Clone, Copy)]
struct PublishRequest {
    /// `frames_used` when the request came.
    frames_used: u64,
    /// When the motion ended (the completion's stamp), when it says.
    done_at: Option<Stamp>,
}

/// The mapper's state shared by the node's threads.
pub struct SharedMapper {
    state: Mutex<MapperState>,
    encoder_wake: Condvar,
    publisher_wake: Condvar,
    stop_wake: Condvar,
}

impl SharedMapper {
    /// Shares `core`, timing frames from `now`.
    pub fn new(core: MapperCore, timing_log_period_s: f64, now: Instant) -> Self {
        Self {
            state: Mutex::new(MapperState {
                core,
                timing: FrameTiming::new(timing_log_period_s, now),
                label_names: None,
                publish_request: None,
                stopping: false,
            }),
            encoder_wake: Condvar::new(),
            publisher_wake: Condvar::new(),
            stop_wake: Condvar::new(),
        }
    }

    /// The state, locked; `None` once a thread panicked holding it.
    pub fn lock(&self) -> Option<MutexGuard<'_, MapperState>> {
        self.state.lock().ok()
    }

    /// Runs `f` on the core (a callback's message), integrates whatever is ready (timed: geometry
    /// per integrated frame), and wakes the encoder when a frame waits for it and the publisher
    /// when a requested frame came.
    pub fn feed(&self, f: impl FnOnce(&mut MapperCore)) {
        let Some(mut guard) = self.lock() else { return };
        let state = &mut *guard;
        f(&mut state.core);
        let start = Instant::now();
        let integrated = state
            .core
            .pipeline
            .process()
            .iter()
            .filter(|o| matches!(o, FrameOutcome::Integrated { .. }))
            .count();
        if integrated > 0 {
            state.timing.record(FrameWork::Geometry, integrated as u64, start.elapsed());
        }
        state.timing.log_if_due(Instant::now());
        if state.core.pipeline.queued_jobs() > 0 {
            self.encoder_wake.notify_one();
        }
        if state.request_met() {
            self.publisher_wake.notify_one();
        }
    }

    /// The simulator's label names (JSON), for the encoder thread to build its encoder from.
    pub fn set_label_names(&self, json: String) {
        if let Some(mut state) = self.lock() {
            state.label_names = Some(json);
            self.encoder_wake.notify_one();
        }
    }

    /// A motion finished at `done_at` (its completion's stamp; `None` when it has none): publish
    /// the layers as soon as a frame taken at or after it is integrated (without a stamp, right
    /// after the next integrated frame).
    pub fn request_publish(&self, done_at: Option<Stamp>) {
        if let Some(mut state) = self.lock() {
            let frames_used = state.frames_used();
            state.publish_request = Some(PublishRequest { frames_used, done_at });
            if state.request_met() {
                self.publisher_wake.notify_one();
            }
        }
    }

    /// Ends every loop (the node is shutting down).
    pub fn stop(&self) {
        if let Some(mut state) = self.lock() {
            state.stopping = true;
        }
        self.encoder_wake.notify_all();
        self.publisher_wake.notify_all();
        self.stop_wake.notify_all();
    }

    /// Sleeps `period` or until [`SharedMapper::stop`]; false once stopping.
    pub fn sleep_unless_stopped(&self, period: Duration) -> bool {
        let Some(guard) = self.lock() else { return false };
        match self.stop_wake.wait_timeout_while(guard, period, |s| !s.stopping) {
            Ok((state, _)) => !state.stopping,
            Err(_) => false,
        }
    }

    /// The encoder thread: waits for a frame (or label names), encodes it outside the lock and
    /// fuses the features with the frame's own depth and pose; returns when stopped.
    pub fn run_encoder(&self, encoders: &mut Encoders) {
        loop {
            let (job, names) = {
                let Some(guard) = self.lock() else { return };
                let Ok(mut state) = self.encoder_wake.wait_while(guard, |s| {
                    !s.stopping && s.label_names.is_none() && s.core.pipeline.queued_jobs() == 0
                }) else {
                    return;
                };
                if state.stopping {
                    return;
                }
                (state.core.pipeline.take_job(), state.label_names.take())
            };
            if let Some(text) = names {
                if let Err(e) =
                    label_names_from_json(&text).and_then(|names| encoders.set_label_names(&names))
                {
                    warn!(error = %format!("{e:#}"), "label names refused");
                }
            }
            let Some(job) = job else { continue };
            let encode_start = Instant::now();
            let encoded = encoders.encode(&job);
            let encode_time = encode_start.elapsed();
            {
                let Some(mut guard) = self.lock() else { return };
                let state = &mut *guard;
                let fuse_start = Instant::now();
                let fused = fuse_encoded(&mut state.core.pipeline, &job, &encoded);
                state.timing.record(FrameWork::Fusion, u64::from(fused), fuse_start.elapsed());
                state.timing.record(FrameWork::Encoder, 1, encode_time);
                trace!(
                    stamp_ns = job.stamp.nanos,
                    encode_ms = encode_time.as_secs_f64() * 1e3,
                    fused,
                    "frame encoded"
                );
                state.timing.log_if_due(Instant::now());
            }
            // Outside the lock: the buffer goes back to the encoder for the next frame.
            encoders.recycle(encoded);
        }
    }

    /// The publisher thread: every `period`, and right after the first frame integrated after a
    /// finished motion, `build` makes the messages under the lock and `send` sends them outside
    /// it; returns when stopped.
    pub fn run_publisher<T>(
        &self,
        period: Duration,
        mut build: impl FnMut(&MapperCore) -> T,
        mut send: impl FnMut(T),
    ) {
        let mut last: Option<Instant> = None;
        loop {
            let Some(guard) = self.lock() else { return };
            let wait = last.map_or(Duration::ZERO, |t| period.saturating_sub(t.elapsed()));
            let Ok((mut state, _)) =
                self.publisher_wake.wait_timeout_while(guard, wait, |s| !s.stopping && !s.request_met())
            else {
                return;
            };
            if state.stopping {
                return;
            }
            let requested = state.request_met();
            if !requested && last.is_some_and(|t| t.elapsed() < period) {
                continue; // woken early by a request not met yet
            }
            let start = Instant::now();
            let messages = build(&state.core);
            state.publish_request = None;
            drop(state);
            trace!(ms = start.elapsed().as_secs_f64() * 1e3, requested, "layers built");
            last = Some(Instant::now());
            send(messages);
        }
    }
}
