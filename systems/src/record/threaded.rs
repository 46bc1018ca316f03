//! [`ThreadedSink`]: a sink on a thread of its own, fed through a bounded channel, so that
//! encoding, compressing and writing one tick overlaps the simulation of the next ones.
//!
//! The worker consumes the frames in the order they were sent, so a sink records exactly what
//! it would record on the simulation thread. Frames travel in batches ([`SinkQueue`]): waking a
//! parked thread costs both threads a few microseconds, which at 40 frames a second and two
//! sinks was a tenth of what recording cost. The channel holds at most `batches` batches:
//! memory stays bounded and a slow disk slows the simulation down rather than filling the memory.

use super::frame::{FrameSink, RecordError, RecordFrame};
use std::sync::Arc;
use std::sync::mpsc::{self, SyncSender};
use std::thread::JoinHandle;

/// What the worker thread returns: the sink, or the error that stopped it (the sink is dropped,
/// as `record_tick` drops a sink that fails).
type WorkerResult = Result<Box<dyn FrameSink>, RecordError>;

/// Frames sent to the worker at once.
type Batch = Vec<Arc<RecordFrame>>;

/// How frames travel to a [`ThreadedSink`]'s worker.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct SinkQueue {
    /// Frames sent together, in one wake-up of the worker (at least 1). The worker sees a frame
    /// this many frames late at most (a live view lags by as much). Default 8 (0.2 s at 40 Hz).
    pub batch_frames: usize,
    /// Batches that may wait for the worker before `record` blocks (at least 1). Default 8.
    pub batches: usize,
}

impl Default for SinkQueue {
    fn default() -> Self {
        Self {
            batch_frames: 8,
            batches: 8,
        }
    }
}

enum State {
    /// The worker runs; `frames` feeds it, `pending` is the batch being filled.
    Running {
        frames: SyncSender<Batch>,
        worker: JoinHandle<WorkerResult>,
        pending: Batch,
    },
    /// The worker stopped with this error (returned by every later call).
    Failed(RecordError),
}

/// A [`FrameSink`] that hands each frame (shared, or a copy) to another sink running on its own
/// thread.
///
/// `record` returns at once unless `queue.batches` batches are already waiting; it returns the
/// first error the inner sink reported so far (an error shows at a later `record` than the one
/// of the frame that failed, or at [`ThreadedSink::into_inner`]). A panic of the inner sink
/// becomes an error too. Dropping the wrapper waits for the worker to record what it was sent.
pub struct ThreadedSink {
    /// Names the sink in errors (the file it writes) and its thread.
    label: String,
    batch_frames: usize,
    state: Option<State>,
}

impl ThreadedSink {
    /// Starts a thread running `sink`, fed through a channel as `queue` says.
    /// `label` (the file the sink writes) names the errors of this wrapper, and its file name
    /// the thread (`rec run.mcap`: Linux shows 15 bytes of a thread's name).
    pub fn spawn(
        label: impl Into<String>,
        queue: SinkQueue,
        mut sink: Box<dyn FrameSink>,
    ) -> Result<Self, RecordError> {
        let label = label.into();
        let file_name = std::path::Path::new(&label)
            .file_name()
            .map_or(label.as_str(), |n| n.to_str().unwrap_or("sink"));
        let thread_name = format!("rec {file_name}");
        let (frames, inbox) = mpsc::sync_channel::<Batch>(queue.batches.max(1));
        let worker = std::thread::Builder::new()
            .name(thread_name)
            .spawn(move || {
                for batch in inbox {
                    for frame in batch {
                        sink.record(&frame)?;
                    }
                }
                Ok(sink)
            })
            .map_err(|e| RecordError {
                path: label.clone(),
                message: format!("cannot start the recording thread: {e}"),
            })?;
        let batch_frames = queue.batch_frames.max(1);
        Ok(Self {
            label,
            batch_frames,
            state: Some(State::Running {
                frames,
                worker,
                pending: Vec::with_capacity(batch_frames),
            }),
        })
    }

    /// Waits for the worker to record every frame sent so far, then hands the inner sink back
    /// (to finish its file), or the first error it reported.
    pub fn into_inner(mut self) -> Result<Box<dyn FrameSink>, RecordError> {
        match self.state.take() {
            Some(State::Running {
                frames,
                worker,
                pending,
            }) => {
                // The last batch; a worker that stopped reports why at the join.
                if !pending.is_empty() {
                    let _ = frames.send(pending);
                }
                // Closing the channel ends the worker's loop once it has drained it.
                drop(frames);
                self.join(worker)
            }
            Some(State::Failed(err)) => Err(err),
            None => unreachable!("the state is only taken by into_inner and drop"),
        }
    }

    /// Joins a worker that stopped (or is about to, its channel closed).
    fn join(&self, worker: JoinHandle<WorkerResult>) -> WorkerResult {
        worker.join().unwrap_or_else(|panic| {
            let what = panic
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| panic.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "no message".to_string());
            Err(RecordError {
                path: self.label.clone(),
                message: format!("the recording thread panicked: {what}"),
            })
        })
    }

    /// Joins the stopped worker and keeps its error.
    fn fail(&mut self, worker: JoinHandle<WorkerResult>) -> RecordError {
        let err = match self.join(worker) {
            Err(err) => err,
            // The worker only returns early with an error or a panic; never mind why else.
            Ok(_) => RecordError {
                path: self.label.clone(),
                message: "the recording thread stopped early".to_string(),
            },
        };
        self.state = Some(State::Failed(err.clone()));
        err
    }
}

impl FrameSink for ThreadedSink {
    fn record(&mut self, frame: &RecordFrame) -> Result<(), RecordError> {
        self.record_shared(&Arc::new(frame.clone()))
    }

    fn record_shared(&mut self, frame: &Arc<RecordFrame>) -> Result<(), RecordError> {
        match self.state.take() {
            Some(State::Running {
                frames,
                worker,
                mut pending,
            }) => {
                // A worker that finished has failed (its channel is still open): report it
                // now rather than after queueing frames it will never record.
                if worker.is_finished() {
                    return Err(self.fail(worker));
                }
                pending.push(frame.clone());
                if pending.len() >= self.batch_frames {
                    let full =
                        std::mem::replace(&mut pending, Vec::with_capacity(self.batch_frames));
                    // Blocks while `batches` batches wait; fails when the worker stopped meanwhile.
                    if frames.send(full).is_err() {
                        return Err(self.fail(worker));
                    }
                }
                self.state = Some(State::Running {
                    frames,
                    worker,
                    pending,
                });
                Ok(())
            }
            Some(State::Failed(err)) => {
                self.state = Some(State::Failed(err.clone()));
                Err(err)
            }
            None => unreachable!("the state is only taken by into_inner and drop"),
        }
    }
}

impl Drop for ThreadedSink {
    fn drop(&mut self) {
        if let Some(State::Running {
            frames,
            worker,
            pending,
        }) = self.state.take()
        {
            if !pending.is_empty() {
                let _ = frames.send(pending);
            }
            drop(frames);
            // Whatever it reports, the owner did not ask; the inner sink's own drop runs.
            let _ = worker.join();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::{Arc, Mutex};
    use std::time::Duration;

    /// Keeps the ticks it saw; fails or panics at a given tick; waits for `gate` (while the
    /// test holds it) and `delay` before each frame.
    struct Ticks {
        seen: Arc<Mutex<Vec<u64>>>,
        fail_at: Option<u64>,
        panic_at: Option<u64>,
        delay: Duration,
        gate: Arc<Mutex<()>>,
    }

    impl Ticks {
        fn new(seen: &Arc<Mutex<Vec<u64>>>) -> Self {
            Self {
                seen: seen.clone(),
                fail_at: None,
                panic_at: None,
                delay: Duration::ZERO,
                gate: Arc::new(Mutex::new(())),
            }
        }
    }

    impl FrameSink for Ticks {
        fn record(&mut self, frame: &RecordFrame) -> Result<(), RecordError> {
            drop(self.gate.lock().expect("test gate"));
            std::thread::sleep(self.delay);
            if self.panic_at == Some(frame.tick) {
                panic!("sink panics at tick {}", frame.tick);
            }
            if self.fail_at == Some(frame.tick) {
                return Err(RecordError {
                    path: "ticks.bin".into(),
                    message: format!("disk full at tick {}", frame.tick),
                });
            }
            self.seen.lock().expect("test mutex").push(frame.tick);
            Ok(())
        }
    }

    fn queue(batch_frames: usize, batches: usize) -> SinkQueue {
        SinkQueue {
            batch_frames,
            batches,
        }
    }

    fn frame(tick: u64) -> RecordFrame {
        RecordFrame {
            tick,
            ..Default::default()
        }
    }

    /// Records ticks `0..n` until one fails; returns the failing tick and its error.
    fn record_until_error(sink: &mut ThreadedSink, n: u64) -> Option<(u64, RecordError)> {
        (0..n).find_map(|t| sink.record(&frame(t)).err().map(|e| (t, e)))
    }

    #[test]
    fn frames_arrive_in_order_and_the_sink_comes_back() {
        let seen = Arc::new(Mutex::new(Vec::new()));
        let mut inner = Ticks::new(&seen);
        inner.delay = Duration::from_micros(200);
        // 200 frames in batches of 3: the last batch, of 2, is sent by into_inner.
        let mut sink =
            ThreadedSink::spawn("ticks.bin", queue(3, 2), Box::new(inner)).expect("spawns");
        for t in 0..200 {
            sink.record(&frame(t)).expect("records");
        }
        let inner = sink.into_inner().expect("no error");
        assert!(
            (inner as Box<dyn std::any::Any>)
                .downcast::<Ticks>()
                .is_ok(),
            "into_inner hands back the inner sink"
        );
        assert_eq!(
            *seen.lock().expect("test mutex"),
            (0..200).collect::<Vec<_>>(),
            "every frame, in order, before into_inner returns"
        );
    }

    #[test]
    fn an_error_shows_at_a_later_record_and_at_into_inner() {
        let seen = Arc::new(Mutex::new(Vec::new()));
        let mut inner = Ticks::new(&seen);
        inner.fail_at = Some(5);
        let mut sink =
            ThreadedSink::spawn("ticks.bin", queue(4, 2), Box::new(inner)).expect("spawns");
        let (tick, err) = record_until_error(&mut sink, 10_000).expect("the error is reported");
        assert!(
            tick > 5,
            "the error shows after the failing frame (at {tick})"
        );
        assert_eq!(err.to_string(), "ticks.bin: disk full at tick 5");
        let again = sink.record(&frame(tick + 1)).expect_err("still failed");
        assert_eq!(again.to_string(), err.to_string(), "the first error again");
        let at_end = sink.into_inner().err().expect("into_inner reports it");
        assert_eq!(at_end.to_string(), err.to_string());
        assert_eq!(
            *seen.lock().expect("test mutex"),
            (0..5).collect::<Vec<_>>(),
            "nothing recorded after the failure"
        );
    }

    #[test]
    fn an_error_after_the_last_record_shows_at_into_inner() {
        let seen = Arc::new(Mutex::new(Vec::new()));
        let mut inner = Ticks::new(&seen);
        inner.fail_at = Some(2);
        let gate = inner.gate.clone();
        let closed = gate.lock().expect("test gate");
        let mut sink =
            ThreadedSink::spawn("ticks.bin", queue(1, 4), Box::new(inner)).expect("spawns");
        for t in 0..3 {
            sink.record(&frame(t))
                .expect("queued while the worker waits");
        }
        drop(closed);
        let err = sink.into_inner().err().expect("into_inner reports it");
        assert_eq!(err.to_string(), "ticks.bin: disk full at tick 2");
    }

    #[test]
    fn a_panicking_sink_gives_an_error_not_a_hang() {
        let seen = Arc::new(Mutex::new(Vec::new()));
        let mut inner = Ticks::new(&seen);
        inner.panic_at = Some(3);
        let mut sink =
            ThreadedSink::spawn("ticks.bin", queue(1, 1), Box::new(inner)).expect("spawns");
        let (_, err) = record_until_error(&mut sink, 10_000).expect("the panic is reported");
        assert_eq!(
            err.to_string(),
            "ticks.bin: the recording thread panicked: sink panics at tick 3"
        );
        assert!(sink.into_inner().is_err(), "into_inner reports it too");

        // A panic while nothing more is sent shows at into_inner.
        let mut inner = Ticks::new(&seen);
        inner.panic_at = Some(0);
        let mut sink =
            ThreadedSink::spawn("ticks.bin", queue(1, 1), Box::new(inner)).expect("spawns");
        let _ = sink.record(&frame(0));
        let err = sink
            .into_inner()
            .err()
            .expect("into_inner reports the panic");
        assert!(err.to_string().contains("panicked"), "{err}");
    }

    #[test]
    fn dropping_the_wrapper_lets_the_worker_finish() {
        let seen = Arc::new(Mutex::new(Vec::new()));
        let inner = Ticks::new(&seen);
        let gate = inner.gate.clone();
        let closed = gate.lock().expect("test gate");
        // Five frames in a batch of 8: dropping the wrapper sends the partial batch.
        let mut sink =
            ThreadedSink::spawn("ticks.bin", queue(8, 4), Box::new(inner)).expect("spawns");
        for t in 0..5 {
            sink.record(&frame(t))
                .expect("queued while the worker waits");
        }
        drop(closed);
        drop(sink);
        assert_eq!(
            *seen.lock().expect("test mutex"),
            (0..5).collect::<Vec<_>>(),
            "the frames queued when the wrapper was dropped are recorded"
        );
    }
}
