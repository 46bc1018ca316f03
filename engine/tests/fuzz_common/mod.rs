//! Shared pieces of the fuzz tests (`engine/tests/fuzz_inputs.rs`, `systems/tests/fuzz_scripts.rs`):
//! the case count and runner, mutations of real inputs, awkward numbers, the checks every error
//! must pass, and an allocator that refuses any single allocation above [`MAX_ALLOCATION_BYTES`].
//!
//! Cases are deterministic for a given `ROVE_FUZZ_SEED` (default 0) so a CI failure reproduces;
//! `PROPTEST_CASES` sets how many inputs each property sees; `ROVE_FUZZ_VERBOSE=1` prints every
//! refusal's message.

#![allow(
    dead_code,
    reason = "each test binary uses a different part of this module"
)]

use proptest::prelude::*;
use proptest::sample::Index;
use proptest::test_runner::{Config, RngAlgorithm, TestCaseError, TestRng, TestRunner};
use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::{Duration, Instant};

/// The largest single allocation the fuzzed code may make: 1 GiB. A parser that believes a
/// header claiming 10^9 x 10^9 cells asks for more, and this allocator refuses it (the process
/// aborts with "memory allocation of N bytes failed", so the test fails loudly).
pub const MAX_ALLOCATION_BYTES: usize = 1 << 30;

/// The longest one input may take, release build: a bound that catches hangs without failing on
/// a loaded machine (the slowest input seen, a script filling a map to its size limit, takes 2 s).
pub const MAX_SECS_PER_INPUT: f64 = 30.0;

/// The system allocator with a cap on the size of one allocation.
pub struct CappedAllocator;

static LARGEST_ALLOCATION: AtomicUsize = AtomicUsize::new(0);

#[expect(
    unsafe_code,
    reason = "a global allocator is an unsafe trait; this one only forwards to System"
)]
// SAFETY: every call forwards to `System` with the same layout, or returns null (refusal),
// which `GlobalAlloc` allows.
unsafe impl GlobalAlloc for CappedAllocator {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        LARGEST_ALLOCATION.fetch_max(layout.size(), Ordering::Relaxed);
        if layout.size() > MAX_ALLOCATION_BYTES {
            return std::ptr::null_mut();
        }
        // SAFETY: forwarded unchanged.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: `ptr` came from `System.alloc` with this layout.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        LARGEST_ALLOCATION.fetch_max(new_size, Ordering::Relaxed);
        if new_size > MAX_ALLOCATION_BYTES {
            return std::ptr::null_mut();
        }
        // SAFETY: forwarded unchanged.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static ALLOCATOR: CappedAllocator = CappedAllocator;

/// The largest single allocation seen so far in this test binary, bytes.
pub fn largest_allocation_bytes() -> usize {
    LARGEST_ALLOCATION.load(Ordering::Relaxed)
}

/// How many inputs each property sees: `PROPTEST_CASES`, else `default`.
pub fn cases(default: u32) -> u32 {
    std::env::var("PROPTEST_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

/// What one input did: parsed, or refused with an error (both are fine; a panic is not).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Outcome {
    /// The input was accepted.
    Ok,
    /// The input was refused with an error that passed the checks.
    Refused,
}

/// Runs `property` on `cases` inputs from `strategy` (deterministic for `ROVE_FUZZ_SEED`),
/// times each, and prints how many inputs the property saw, accepted and refused.
pub fn fuzz<S: Strategy>(
    name: &str,
    default_cases: u32,
    strategy: S,
    property: impl FnMut(S::Value) -> Result<Outcome, TestCaseError>,
) where
    S::Value: std::fmt::Debug,
{
    let cases = cases(default_cases);
    let seed: u64 = std::env::var("ROVE_FUZZ_SEED")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(0);
    let mut seed_bytes = [0u8; 32];
    seed_bytes[..8].copy_from_slice(&seed.to_le_bytes());
    seed_bytes[8..16].copy_from_slice(&(name.len() as u64).to_le_bytes());
    for (i, b) in name.bytes().enumerate() {
        seed_bytes[16 + i % 16] ^= b;
    }
    let config = Config {
        cases,
        failure_persistence: None,
        max_shrink_iters: 256,
        ..Config::default()
    };
    let mut runner = TestRunner::new_with_rng(
        config,
        TestRng::from_seed(RngAlgorithm::ChaCha, &seed_bytes),
    );
    // `TestRunner::run` takes a `Fn`: the property and the tallies sit in cells.
    let property = std::cell::RefCell::new(property);
    let (seen, accepted, refused) = (Cell::new(0usize), Cell::new(0usize), Cell::new(0usize));
    let slowest = Cell::new(Duration::ZERO);
    let slowest_input = std::cell::RefCell::new(String::new());
    let started = Instant::now();
    let result = runner.run(&strategy, |input| {
        let shown = format!("{input:?}");
        let t = Instant::now();
        let outcome = (property.borrow_mut())(input)?;
        let took = t.elapsed();
        if took > slowest.get() {
            slowest.set(took);
            *slowest_input.borrow_mut() = shown;
        }
        seen.set(seen.get() + 1);
        match outcome {
            Outcome::Ok => accepted.set(accepted.get() + 1),
            Outcome::Refused => refused.set(refused.get() + 1),
        }
        prop_assert!(
            took.as_secs_f64() < MAX_SECS_PER_INPUT,
            "one input took {took:?} (a hang?)"
        );
        Ok(())
    });
    println!(
        "fuzz {name}: {} inputs ({} accepted, {} refused with an error), \
         slowest {:.1} ms, {:.2} s in all, largest allocation so far {} KiB",
        seen.get(),
        accepted.get(),
        refused.get(),
        slowest.get().as_secs_f64() * 1e3,
        started.elapsed().as_secs_f64(),
        largest_allocation_bytes() / 1024
    );
    if std::env::var_os("ROVE_FUZZ_VERBOSE").is_some() {
        let shown = slowest_input.borrow();
        println!(
            "fuzz {name}: slowest input: {}",
            &shown[..shown.len().min(2000)]
        );
    }
    if let Err(e) = result {
        panic!("fuzz {name}: {e}");
    }
}

/// Checks an error's message: it names `path` and, for a line-based format (`needs_line`),
/// a line right after it (`path:LINE`), with LINE at least 1.
pub fn check_error(message: &str, path: &Path, needs_line: bool) -> Result<Outcome, TestCaseError> {
    let shown = path.display().to_string();
    if std::env::var_os("ROVE_FUZZ_VERBOSE").is_some() {
        println!("refused: {message}");
    }
    prop_assert!(
        message.contains(&shown),
        "the error does not name the file {shown}: {message}"
    );
    if needs_line {
        prop_assert!(
            line_after(message, &shown).is_some_and(|line| line >= 1),
            "the error does not give a line after {shown}: {message}"
        );
    }
    Ok(Outcome::Refused)
}

/// The number after `path:` in `message`, if any.
pub fn line_after(message: &str, path: &str) -> Option<usize> {
    message.match_indices(path).find_map(|(at, _)| {
        let rest = message[at + path.len()..].strip_prefix(':')?;
        let digits: String = rest.chars().take_while(char::is_ascii_digit).collect();
        digits.parse().ok()
    })
}

/// Awkward numbers as text: NaN, infinities, huge, tiny, negative, integer overflows, junk.
pub fn awkward_number() -> impl Strategy<Value = String> {
    prop_oneof![
        3 => prop::sample::select(vec![
            "NaN", "nan", "inf", "-inf", "Infinity", "1e30", "-1e30", "1e309", "-1e309", "1e-40",
            "0", "-0", "-1", "0.0", "1", "2", "4294967295", "4294967296", "-4294967296",
            "18446744073709551615", "18446744073709551616", "999999999999999999999",
            "1000000000", "100000", "0x10", "1.5.5", "", " ", "+", "-", "1e", ".", "abc",
        ])
        .prop_map(str::to_string),
        2 => any::<f64>().prop_map(|v| format!("{v}")),
        2 => (-1e6f64..1e6).prop_map(|v| format!("{v}")),
        2 => any::<i64>().prop_map(|v| v.to_string()),
        2 => (0u32..300).prop_map(|v| v.to_string()),
    ]
}

/// One edit of a file's bytes.
#[derive(Clone, Debug)]
pub enum Mutation {
    /// Flip one bit of the byte at the index.
    FlipBit(Index, u8),
    /// Set the byte at the index.
    SetByte(Index, u8),
    /// Cut the file at the index.
    Truncate(Index),
    /// Insert bytes at the index.
    Insert(Index, Vec<u8>),
    /// Delete up to this many bytes at the index.
    DeleteBytes(Index, usize),
    /// Duplicate the line at the index (counted in lines).
    DuplicateLine(Index),
    /// Delete the line at the index.
    DeleteLine(Index),
    /// Swap two lines.
    SwapLines(Index, Index),
    /// Replace the number (run of digits, `.`, `-`, `e`) at or after the index with this text.
    ReplaceNumber(Index, String),
}

/// A mutation, weighted towards the ones that keep a text file mostly well-formed.
pub fn mutation() -> impl Strategy<Value = Mutation> {
    let token = prop_oneof![
        awkward_number().prop_map(String::into_bytes),
        prop::collection::vec(any::<u8>(), 1..8),
        prop::sample::select(vec![
            "\n", "\r\n", "\t", " ", "(", ")", "[", "]", "{", "}", ",", ":", "\"", "#", "//", "/*",
            "r#\"", "\u{0}", "\u{FEFF}", "é",
        ])
        .prop_map(|s| s.as_bytes().to_vec()),
    ];
    prop_oneof![
        2 => (any::<Index>(), 0u8..8).prop_map(|(i, b)| Mutation::FlipBit(i, b)),
        1 => (any::<Index>(), any::<u8>()).prop_map(|(i, b)| Mutation::SetByte(i, b)),
        1 => any::<Index>().prop_map(Mutation::Truncate),
        2 => (any::<Index>(), token).prop_map(|(i, t)| Mutation::Insert(i, t)),
        1 => (any::<Index>(), 1usize..32).prop_map(|(i, n)| Mutation::DeleteBytes(i, n)),
        1 => any::<Index>().prop_map(Mutation::DuplicateLine),
        1 => any::<Index>().prop_map(Mutation::DeleteLine),
        1 => (any::<Index>(), any::<Index>()).prop_map(|(a, b)| Mutation::SwapLines(a, b)),
        3 => (any::<Index>(), awkward_number()).prop_map(|(i, n)| Mutation::ReplaceNumber(i, n)),
    ]
}

/// One to `max` mutations.
pub fn mutations(max: usize) -> impl Strategy<Value = Vec<Mutation>> {
    prop::collection::vec(mutation(), 1..=max)
}

fn line_spans(bytes: &[u8]) -> Vec<(usize, usize)> {
    let mut spans = Vec::new();
    let mut start = 0;
    for (i, &b) in bytes.iter().enumerate() {
        if b == b'\n' {
            spans.push((start, i + 1));
            start = i + 1;
        }
    }
    if start < bytes.len() {
        spans.push((start, bytes.len()));
    }
    spans
}

/// `seed` with the mutations applied in order.
pub fn apply(seed: impl AsRef<[u8]>, mutations: &[Mutation]) -> Vec<u8> {
    let mut bytes = seed.as_ref().to_vec();
    for m in mutations {
        let n = bytes.len();
        match m {
            Mutation::FlipBit(i, bit) if n > 0 => bytes[i.index(n)] ^= 1 << bit,
            Mutation::SetByte(i, b) if n > 0 => bytes[i.index(n)] = *b,
            Mutation::Truncate(i) => bytes.truncate(i.index(n + 1)),
            Mutation::Insert(i, t) => {
                let at = i.index(n + 1);
                bytes.splice(at..at, t.iter().copied());
            }
            Mutation::DeleteBytes(i, k) if n > 0 => {
                let at = i.index(n);
                bytes.drain(at..(at + k).min(n));
            }
            Mutation::DuplicateLine(i) | Mutation::DeleteLine(i) => {
                let spans = line_spans(&bytes);
                if spans.is_empty() {
                    continue;
                }
                let (a, b) = spans[i.index(spans.len())];
                if matches!(m, Mutation::DuplicateLine(_)) {
                    let line = bytes[a..b].to_vec();
                    bytes.splice(b..b, line);
                } else {
                    bytes.drain(a..b);
                }
            }
            Mutation::SwapLines(i, j) => {
                let spans = line_spans(&bytes);
                if spans.len() < 2 {
                    continue;
                }
                let (mut p, mut q) = (i.index(spans.len()), j.index(spans.len()));
                if p == q {
                    continue;
                }
                if p > q {
                    std::mem::swap(&mut p, &mut q);
                }
                let (a0, a1) = spans[p];
                let (b0, b1) = spans[q];
                let mut out = bytes[..a0].to_vec();
                out.extend_from_slice(&bytes[b0..b1]);
                out.extend_from_slice(&bytes[a1..b0]);
                out.extend_from_slice(&bytes[a0..a1]);
                out.extend_from_slice(&bytes[b1..]);
                bytes = out;
            }
            Mutation::ReplaceNumber(i, text) if n > 0 => {
                let is_num = |b: u8| b.is_ascii_digit() || matches!(b, b'.' | b'-' | b'e' | b'+');
                let from = i.index(n);
                if let Some(start) = (from..n).find(|&k| bytes[k].is_ascii_digit()) {
                    let mut a = start;
                    while a > 0 && is_num(bytes[a - 1]) {
                        a -= 1;
                    }
                    let mut b = start;
                    while b < n && is_num(bytes[b]) {
                        b += 1;
                    }
                    bytes.splice(a..b, text.bytes());
                }
            }
            _ => {}
        }
    }
    bytes
}

/// A real input file read by path from `$ROVE_DATA` (else `<workspace>/../shared/data`), or
/// `None` (with the reason printed) when it is absent: the shared data folder is not on every
/// machine. Nothing is copied into the repository.
pub fn shared_data(relative: &str) -> Option<(PathBuf, Vec<u8>)> {
    let root = std::env::var_os("ROVE_DATA").map_or_else(
        || Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/data"),
        PathBuf::from,
    );
    let path = root.join(relative);
    match std::fs::read(&path) {
        Ok(bytes) => Some((path, bytes)),
        Err(e) => {
            println!("skipping seed {}: {e}", path.display());
            None
        }
    }
}

/// The first `lines` lines of `bytes`.
pub fn first_lines(bytes: &[u8], lines: usize) -> Vec<u8> {
    let end = line_spans(bytes)
        .get(lines.saturating_sub(1))
        .map_or(bytes.len(), |s| s.1);
    bytes[..end.min(bytes.len())].to_vec()
}

/// The scenes shipped in `scenes/`, as (path, text).
pub fn shipped_scenes() -> Vec<(PathBuf, Vec<u8>)> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenes");
    let mut scenes: Vec<(PathBuf, Vec<u8>)> = std::fs::read_dir(&dir)
        .expect("the scenes folder is in the repository")
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "ron"))
        .map(|p| {
            let bytes = std::fs::read(&p).expect("a shipped scene reads");
            (p, bytes)
        })
        .collect();
    scenes.sort();
    scenes
}

/// The seed an index picks.
pub fn pick<'a, T>(seeds: &'a [T], index: &Index) -> &'a T {
    &seeds[index.index(seeds.len())]
}
