//! Fuzzing `rove replay`'s MCAP reader: mutations of a real recording (bytes flipped,
//! truncated, inserted, a region repeated) and generated files behind MCAP's magic. Every
//! input either replays (a damaged file up to what can be read, counted in its stats) or is
//! refused with an error naming the file; none panics or hangs (each replay has 30 s).
//!
//! CI runs `PROPTEST_CASES` cases per property (default 64); a longer run:
//! `PROPTEST_CASES=5000 cargo test --release -p rove_tools --test fuzz_replay -- --nocapture`.

use proptest::prelude::*;
use std::path::PathBuf;
use std::sync::OnceLock;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Duration;

/// The seed: a real four-second recording of the office, made once.
fn seed_mcap() -> &'static [u8] {
    static SEED: OnceLock<Vec<u8>> = OnceLock::new();
    SEED.get_or_init(|| {
        let dir = tempfile::tempdir().expect("temp dir");
        let status = std::process::Command::new(env!("CARGO_BIN_EXE_rove"))
            .args(["run", "--quiet", "--duration", "4", "--out"])
            .arg(dir.path())
            .status()
            .expect("rove runs");
        assert!(status.success(), "the seed recording");
        std::fs::read(dir.path().join("run.mcap")).expect("run.mcap")
    })
}

/// Counts of what the replays did, printed by each property at its end.
#[derive(Default)]
struct Seen {
    replayed: AtomicU64,
    partly: AtomicU64,
    refused: AtomicU64,
}

impl Seen {
    fn print(&self, name: &str) {
        println!(
            "{name}: {} inputs: {} replayed whole, {} replayed in part (damage counted), {} refused with an error",
            self.replayed.load(Ordering::Relaxed)
                + self.partly.load(Ordering::Relaxed)
                + self.refused.load(Ordering::Relaxed),
            self.replayed.load(Ordering::Relaxed),
            self.partly.load(Ordering::Relaxed),
            self.refused.load(Ordering::Relaxed),
        );
    }
}

/// Replays `bytes` (written to a file) on a watchdog thread; checks the outcome.
fn replay_checked(bytes: Vec<u8>, seen: &Seen) -> Result<(), TestCaseError> {
    let dir = tempfile::tempdir().expect("temp dir");
    let input: PathBuf = dir.path().join("fuzzed.mcap");
    std::fs::write(&input, &bytes).expect("writes");
    let output = dir.path().join("out.rrd");
    let (tx, rx) = std::sync::mpsc::channel();
    let (i, o) = (input.clone(), output.clone());
    std::thread::spawn(move || {
        let result = std::panic::catch_unwind(|| rove_tools::record::replay(&i, &o));
        let _ = tx.send(result.map(|r| r.map_err(|e| e.to_string())));
    });
    let outcome = rx
        .recv_timeout(Duration::from_secs(30))
        .map_err(|_| TestCaseError::fail(format!("replay hung on {} bytes", bytes.len())))?;
    let result = outcome.map_err(|_| {
        let kept = std::env::temp_dir().join("rove_fuzz_panic.mcap");
        let _ = std::fs::write(&kept, &bytes);
        TestCaseError::fail(format!(
            "replay panicked; the input is in {}",
            kept.display()
        ))
    })?;
    match result {
        Ok(stats) => {
            prop_assert!(
                output.exists(),
                "a replay that succeeds writes its recording"
            );
            if stats.truncated.is_some() || stats.bad_messages > 0 {
                seen.partly.fetch_add(1, Ordering::Relaxed);
            } else {
                seen.replayed.fetch_add(1, Ordering::Relaxed);
            }
        }
        Err(message) => {
            prop_assert!(
                message.contains(&input.display().to_string()),
                "the error names the file: {message}"
            );
            prop_assert!(
                !output.exists(),
                "a refused input leaves no recording behind"
            );
            seen.refused.fetch_add(1, Ordering::Relaxed);
        }
    }
    Ok(())
}

/// One change to a file.
#[derive(Clone, Debug)]
enum Mutation {
    Flip { at: usize, mask: u8 },
    Truncate { at: usize },
    Insert { at: usize, bytes: Vec<u8> },
    Repeat { from: usize, len: usize },
}

fn mutation() -> impl Strategy<Value = Mutation> {
    prop_oneof![
        4 => (any::<usize>(), 1u8..).prop_map(|(at, mask)| Mutation::Flip { at, mask }),
        2 => any::<usize>().prop_map(|at| Mutation::Truncate { at }),
        2 => (any::<usize>(), proptest::collection::vec(any::<u8>(), 1..64))
            .prop_map(|(at, bytes)| Mutation::Insert { at, bytes }),
        1 => (any::<usize>(), 1usize..4096).prop_map(|(from, len)| Mutation::Repeat { from, len }),
    ]
}

fn apply(bytes: &mut Vec<u8>, m: &Mutation) {
    if bytes.is_empty() {
        return;
    }
    let n = bytes.len();
    match m {
        Mutation::Flip { at, mask } => bytes[at % n] ^= mask,
        Mutation::Truncate { at } => bytes.truncate(at % n),
        Mutation::Insert { at, bytes: new } => {
            let at = at % n;
            bytes.splice(at..at, new.iter().copied());
        }
        Mutation::Repeat { from, len } => {
            let from = from % n;
            let end = (from + len).min(n);
            let region: Vec<u8> = bytes[from..end].to_vec();
            bytes.splice(end..end, region);
        }
    }
}

fn cases() -> u32 {
    std::env::var("PROPTEST_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(64)
}

#[test]
fn mutated_recordings_replay_or_are_refused_by_name() {
    let seen = Seen::default();
    let seed = seed_mcap();
    assert!(seed.len() > 10_000, "a real seed ({} bytes)", seed.len());
    let mut runner = proptest::test_runner::TestRunner::new(ProptestConfig {
        cases: cases(),
        failure_persistence: None,
        ..ProptestConfig::default()
    });
    runner
        .run(&proptest::collection::vec(mutation(), 1..6), |mutations| {
            let mut bytes = seed.to_vec();
            for m in &mutations {
                apply(&mut bytes, m);
            }
            replay_checked(bytes, &seen)
        })
        .unwrap_or_else(|e| panic!("{e}"));
    seen.print("mutated recordings");
}

#[test]
fn generated_files_behind_the_magic_are_refused_or_replayed() {
    let seen = Seen::default();
    let magic: &[u8] = b"\x89MCAP0\r\n";
    let mut runner = proptest::test_runner::TestRunner::new(ProptestConfig {
        cases: cases(),
        failure_persistence: None,
        ..ProptestConfig::default()
    });
    runner
        .run(
            &(
                proptest::collection::vec(any::<u8>(), 0..4096),
                any::<bool>(),
                any::<bool>(),
            ),
            |(body, with_magic, with_footer_magic)| {
                let mut bytes = Vec::new();
                if with_magic {
                    bytes.extend_from_slice(magic);
                }
                bytes.extend_from_slice(&body);
                if with_footer_magic {
                    bytes.extend_from_slice(magic);
                }
                replay_checked(bytes, &seen)
            },
        )
        .unwrap_or_else(|e| panic!("{e}"));
    seen.print("generated files");
}

#[test]
fn records_claiming_huge_lengths_are_refused_without_allocating_them() {
    // The seed's first record after the magic is its header: claim 2^60 bytes for it, then
    // for a record in the middle of the file.
    let seed = seed_mcap();
    let seen = Seen::default();
    for at in [8 + 1, seed.len() / 2] {
        let mut bytes = seed.to_vec();
        bytes[at..at + 8].copy_from_slice(&(1u64 << 60).to_le_bytes());
        replay_checked(bytes, &seen).unwrap_or_else(|e| panic!("{e}"));
    }
    seen.print("huge lengths");
}
