//! What every crate's `tests/fuzz.rs` shares (each includes this file with
//! `#[path = ".../common/tests/fuzz_support/mod.rs"] mod fuzz_support;`; it is no test
//! target of its own): the run of one fuzz target with its case count and seed from
//! the environment, the guard that turns a panic, a hang or a giant allocation into a
//! failed case, and structure-aware mutators of bytes, text and JSON trees.
//!
//! Environment: `FUZZ_CASES` (or proptest's `PROPTEST_CASES`) sets the inputs per
//! target, else each target's small default (the CI run); `PROPTEST_RNG_SEED` sets the
//! seed, else [`CI_SEED`], so the CI run is the same every time; `FUZZ_SECONDS` runs
//! rounds of that many inputs (seed, seed + 1, …) until the time is up;
//! `FUZZ_TIMEOUT_MS` bounds one input (default 10 000). No failure-persistence files
//! are written: each failure found becomes a named regression test in its crate's
//! `fuzz.rs`.

#![allow(dead_code)]

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::time::{Duration, Instant};

use proptest::prelude::*;
use proptest::sample::Index;
use proptest::test_runner::{Config, RngSeed, TestCaseError, TestRunner};
use serde_json::Value;

/// The seed of the fixed-seed run (CI), when `PROPTEST_RNG_SEED` is not set.
pub const CI_SEED: u64 = 0x4854_5749_4e5f_3339;

/// Largest single allocation one input may cause (bytes) unless a target says
/// otherwise: the fuzz inputs are at most a few hundred KiB, so a decoder that asks
/// for more believed a length field.
pub const MAX_ALLOC: usize = 64 << 20;

// ---- the allocator that sees each allocation's size ----------------------------------

/// The system allocator, noting the largest allocation of each thread.
pub struct PeakAlloc;

thread_local! {
    static PEAK: Cell<usize> = const { Cell::new(0) };
}

fn note(size: usize) {
    // `try_with`: no panic while a thread's locals are torn down
    let _ = PEAK.try_with(|p| {
        if size > p.get() {
            p.set(size);
        }
    });
}

// SAFETY: every call is passed on to `System` unchanged; only the size is noted.
unsafe impl GlobalAlloc for PeakAlloc {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        note(layout.size());
        unsafe { System.alloc(layout) }
    }

    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        note(layout.size());
        unsafe { System.alloc_zeroed(layout) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        note(new_size);
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static ALLOC: PeakAlloc = PeakAlloc;

// ---- one target's run -----------------------------------------------------------------

/// What a parser did with an input that it survived.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Verdict {
    /// It read the input.
    Accepted,
    /// It refused the input with a non-empty message.
    Refused,
}

fn env_u32(names: &[&str]) -> Option<u32> {
    names
        .iter()
        .find_map(|n| std::env::var(n).ok()?.trim().parse().ok())
}

/// Inputs per target: `FUZZ_CASES`, else `PROPTEST_CASES`, else `default`.
pub fn cases(default: u32) -> u32 {
    env_u32(&["FUZZ_CASES", "PROPTEST_CASES"]).unwrap_or(default)
}

/// The proptest configuration of a target: its case count, the fixed seed unless
/// `PROPTEST_RNG_SEED` is set, no persistence files, bounded shrinking.
pub fn config(default_cases: u32) -> Config {
    // `Config::default()` has read the PROPTEST_* variables
    let mut c = Config {
        cases: cases(default_cases),
        failure_persistence: None,
        ..Config::default()
    };
    if std::env::var_os("PROPTEST_RNG_SEED").is_none() {
        c.rng_seed = RngSeed::Fixed(CI_SEED);
    }
    if std::env::var_os("PROPTEST_MAX_SHRINK_ITERS").is_none() {
        c.max_shrink_iters = 2048;
    }
    if std::env::var_os("PROPTEST_MAX_SHRINK_TIME").is_none() {
        c.max_shrink_time = 120_000;
    }
    c
}

/// Set when an input hung: its thread still runs, so later inputs would be timed on
/// a busy machine and shrinking would report some other input; they fail at once.
static HUNG: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);

/// Runs fuzz target `name`: `test` on every input `strategy` draws, `cases` inputs,
/// or, with `FUZZ_SECONDS` set, rounds of them (each with the next seed) until that
/// many seconds have passed. Prints one line, `fuzz NAME: N inputs (A accepted, R
/// refused) in S s, seed X`, and panics with the first and the smallest failing input
/// when one failed (after a hang, with the input that hung: a hang is not shrunk).
pub fn run<S>(
    name: &str,
    default_cases: u32,
    strategy: S,
    test: impl Fn(S::Value) -> Result<Verdict, TestCaseError>,
) where
    S: Strategy,
    S::Value: Clone,
{
    let base = config(default_cases);
    let seed = match base.rng_seed {
        RngSeed::Fixed(s) => s,
        RngSeed::Random => CI_SEED,
    };
    let seconds: Option<f64> = std::env::var("FUZZ_SECONDS")
        .ok()
        .and_then(|v| v.trim().parse().ok());
    let (accepted, refused) = (Cell::new(0u64), Cell::new(0u64));
    let first = std::cell::RefCell::new(None::<String>);
    let check = |v: S::Value| {
        let kept = v.clone();
        let r = test(v);
        match &r {
            Ok(Verdict::Accepted) => accepted.set(accepted.get() + 1),
            Ok(Verdict::Refused) => refused.set(refused.get() + 1),
            Err(e) => {
                if first.borrow().is_none() {
                    *first.borrow_mut() = Some(format!("{kept:?}\n  ({e})"));
                }
            }
        }
        r.map(drop)
    };
    let start = Instant::now();
    let mut round = 0u64;
    let result = loop {
        let mut cfg = base.clone();
        cfg.rng_seed = RngSeed::Fixed(seed.wrapping_add(round));
        let r = TestRunner::new(cfg).run(&strategy, check);
        round += 1;
        if r.is_err() || seconds.is_none_or(|s| start.elapsed().as_secs_f64() >= s) {
            break r;
        }
    };
    let (a, r) = (accepted.get(), refused.get());
    eprintln!(
        "fuzz {name}: {} inputs ({a} accepted, {r} refused) in {:.1} s, seed {seed}{}{}",
        a + r,
        start.elapsed().as_secs_f64(),
        if round > 1 {
            format!(" (+0..{})", round - 1)
        } else {
            String::new()
        },
        if result.is_err() { ", FAILED" } else { "" }
    );
    if let Err(e) = result {
        let first = first.borrow().clone().unwrap_or_default();
        if HUNG.load(std::sync::atomic::Ordering::SeqCst) {
            panic!("fuzz {name}: an input hung: {first}");
        }
        panic!("fuzz {name}: {e}\nfirst failing input: {first}");
    }
}

/// A parser's result as a verdict: `Ok` is accepted, an error must have a message.
pub fn verdict<T, E: std::fmt::Display>(r: &Result<T, E>) -> Result<Verdict, TestCaseError> {
    match r {
        Ok(_) => Ok(Verdict::Accepted),
        Err(e) if e.to_string().trim().is_empty() => {
            Err(TestCaseError::fail("refused with an empty message"))
        }
        Err(_) => Ok(Verdict::Refused),
    }
}

/// The time one input may take (`FUZZ_TIMEOUT_MS`, default 10 s).
pub fn time_limit() -> Duration {
    Duration::from_millis(
        std::env::var("FUZZ_TIMEOUT_MS")
            .ok()
            .and_then(|v| v.trim().parse().ok())
            .unwrap_or(10_000),
    )
}

/// Runs `f` on its own thread and fails the case when it panics, takes longer than
/// [`time_limit`] (a hang: the thread is left behind) or makes one allocation over
/// `max_alloc` bytes.
pub fn guard<R: Send + 'static>(
    max_alloc: usize,
    f: impl FnOnce() -> R + Send + 'static,
) -> Result<R, TestCaseError> {
    if HUNG.load(std::sync::atomic::Ordering::SeqCst) {
        return Err(TestCaseError::fail("not run: an earlier input hung"));
    }
    let r = guard_within(time_limit(), max_alloc, f);
    if let Err(e) = &r
        && e.to_string().contains(HANG)
    {
        HUNG.store(true, std::sync::atomic::Ordering::SeqCst);
    }
    r
}

/// What a timed-out input's failure says.
const HANG: &str = "a hang (its thread is left running)";

/// [`guard`] with its own time limit.
pub fn guard_within<R: Send + 'static>(
    limit: Duration,
    max_alloc: usize,
    f: impl FnOnce() -> R + Send + 'static,
) -> Result<R, TestCaseError> {
    let (tx, rx) = std::sync::mpsc::channel();
    let thread = std::thread::Builder::new()
        .name("fuzz-input".into())
        .stack_size(8 << 20)
        .spawn(move || {
            PEAK.with(|p| p.set(0));
            let r = f();
            let peak = PEAK.with(Cell::get);
            let _ = tx.send((r, peak));
        })
        .map_err(|e| TestCaseError::fail(format!("cannot start a thread: {e}")))?;
    match rx.recv_timeout(limit) {
        Ok((r, peak)) => {
            let _ = thread.join();
            if peak > max_alloc {
                return Err(TestCaseError::fail(format!(
                    "one allocation of {peak} bytes (more than {max_alloc}): a length field believed"
                )));
            }
            Ok(r)
        }
        Err(std::sync::mpsc::RecvTimeoutError::Timeout) => Err(TestCaseError::fail(format!(
            "no answer within {limit:?}: {HANG}"
        ))),
        Err(std::sync::mpsc::RecvTimeoutError::Disconnected) => {
            let message = match thread.join() {
                Err(p) => p
                    .downcast_ref::<&str>()
                    .map(|s| s.to_string())
                    .or_else(|| p.downcast_ref::<String>().cloned())
                    .unwrap_or_else(|| "a panic".into()),
                Ok(()) => "the thread ended without an answer".into(),
            };
            Err(TestCaseError::fail(format!("panicked: {message}")))
        }
    }
}

/// [`guard`] and [`verdict`] in one: `f`'s result must be `Ok` or a clean error.
pub fn survives<T: Send + 'static, E: std::fmt::Display + Send + 'static>(
    max_alloc: usize,
    f: impl FnOnce() -> Result<T, E> + Send + 'static,
) -> Result<Verdict, TestCaseError> {
    verdict(&guard(max_alloc, f)?)
}

// ---- byte edits -----------------------------------------------------------------------

/// One edit of a byte string; positions are taken modulo its length.
#[derive(Debug, Clone)]
pub enum ByteEdit {
    /// Flip one bit.
    Flip(Index, u8),
    /// Overwrite one byte.
    Set(Index, u8),
    /// Overwrite with a boundary integer (`0`, `0x7f..`, `0x80..`, `0xff..`), LE or BE.
    Boundary(Index, usize, u8, bool),
    /// Delete up to `n` bytes.
    Delete(Index, usize),
    /// Insert bytes.
    Insert(Index, Vec<u8>),
    /// Insert a token of the target's dictionary.
    Token(Index, Index),
    /// Repeat a run of up to `n` bytes.
    Duplicate(Index, usize),
    /// Cut the rest off.
    Truncate(Index),
}

/// One byte edit; `Token` picks from the dictionary the edits are applied with.
pub fn byte_edit() -> impl Strategy<Value = ByteEdit> {
    prop_oneof![
        3 => (any::<Index>(), 0u8..8).prop_map(|(i, b)| ByteEdit::Flip(i, b)),
        2 => (any::<Index>(), any::<u8>()).prop_map(|(i, b)| ByteEdit::Set(i, b)),
        2 => (any::<Index>(), prop_oneof![Just(1usize), Just(2), Just(4), Just(8)], 0u8..4, any::<bool>())
            .prop_map(|(i, w, k, le)| ByteEdit::Boundary(i, w, k, le)),
        2 => (any::<Index>(), 1usize..16).prop_map(|(i, n)| ByteEdit::Delete(i, n)),
        1 => (any::<Index>(), prop::collection::vec(any::<u8>(), 1..16))
            .prop_map(|(i, b)| ByteEdit::Insert(i, b)),
        2 => (any::<Index>(), any::<Index>()).prop_map(|(i, t)| ByteEdit::Token(i, t)),
        1 => (any::<Index>(), 1usize..64).prop_map(|(i, n)| ByteEdit::Duplicate(i, n)),
        1 => any::<Index>().prop_map(ByteEdit::Truncate),
    ]
}

/// 1 to `max` byte edits.
pub fn byte_edits(max: usize) -> impl Strategy<Value = Vec<ByteEdit>> {
    prop::collection::vec(byte_edit(), 1..=max.max(1))
}

fn at(i: &Index, len: usize) -> usize {
    if len == 0 { 0 } else { i.index(len + 1) }
}

/// Applies `edits` to `data` (tokens from `dict`), keeping it at most `cap` bytes.
pub fn apply_bytes(data: &mut Vec<u8>, edits: &[ByteEdit], dict: &[&[u8]], cap: usize) {
    for e in edits {
        let len = data.len();
        match e {
            ByteEdit::Flip(i, b) if len > 0 => data[i.index(len)] ^= 1 << b,
            ByteEdit::Set(i, v) if len > 0 => data[i.index(len)] = *v,
            ByteEdit::Boundary(i, w, k, le) if len > 0 => {
                let v: u64 = match k {
                    0 => 0,
                    1 => u64::MAX >> (65 - 8 * *w as u32).min(63),
                    2 => 1 << (8 * *w as u32 - 1),
                    _ => u64::MAX,
                };
                let bytes = if *le {
                    v.to_le_bytes()[..*w].to_vec()
                } else {
                    v.to_be_bytes()[8 - *w..].to_vec()
                };
                let p = i.index(len);
                for (k, b) in bytes.into_iter().enumerate() {
                    if let Some(x) = data.get_mut(p + k) {
                        *x = b;
                    }
                }
            }
            ByteEdit::Delete(i, n) if len > 0 => {
                let p = i.index(len);
                data.drain(p..(p + n).min(len));
            }
            ByteEdit::Insert(i, b) => {
                let p = at(i, len);
                data.splice(p..p, b.iter().copied());
            }
            ByteEdit::Token(i, t) if !dict.is_empty() => {
                let p = at(i, len);
                data.splice(p..p, t.get(dict).iter().copied());
            }
            ByteEdit::Duplicate(i, n) if len > 0 => {
                let p = i.index(len);
                let run = data[p..(p + n).min(len)].to_vec();
                data.splice(p..p, run);
            }
            ByteEdit::Truncate(i) => data.truncate(at(i, len)),
            _ => {}
        }
        data.truncate(cap);
    }
}

// ---- text edits (TOML, JSON, command-line specs) ----------------------------------------

/// Values that break parsers and range checks, as TOML or JSON tokens.
pub const HOSTILE_TOKENS: &[&str] = &[
    "nan",
    "-nan",
    "inf",
    "-inf",
    "+inf",
    "NaN",
    "Infinity",
    "1e400",
    "-1e400",
    "1e308",
    "-1",
    "0",
    "-0.0",
    "5e-324",
    "9223372036854775807",
    "9223372036854775808",
    "-9223372036854775809",
    "18446744073709551615",
    "18446744073709551616",
    "4294967296",
    "0x7fffffff",
    "1979-05-27T07:32:00Z",
    "\"\"",
    "\"x\"",
    "\"\\u0000\"",
    "\"é☃\"",
    "''",
    "true",
    "null",
    "[]",
    "{}",
    "[[]]",
    "[1, \"a\"]",
    "{ a = 1 }",
    "{\"a\": 1}",
];

/// Fragments worth inserting into TOML or JSON text.
pub const TEXT_TOKENS: &[&str] = &[
    "=", "\"", "'", "[", "]", "{", "}", ",", ":", "\n", "#", "\\", "[[", "]]", "\"\"\"", "'''",
    ".", "-", "é", "☃", "\u{0}", "\u{feff}", "\r\n", "\t", "=\n", "[a]\n", "[[a]]\n",
];

/// One edit of a text; lines and value tokens are picked modulo their count.
#[derive(Debug, Clone)]
pub enum TextEdit {
    /// Drop a line (a key, a table header).
    DeleteLine(Index),
    /// Repeat a line (a duplicate key or table).
    DuplicateLine(Index),
    /// Swap two lines (a key into another table).
    SwapLines(Index, Index),
    /// Replace a value token (number, word or quoted string) by a hostile one.
    ReplaceValue(Index, Index),
    /// Insert a fragment of [`TEXT_TOKENS`] at a byte position.
    Insert(Index, Index),
    /// A byte-level edit (the text may stop being UTF-8).
    Bytes(ByteEdit),
}

/// One text edit.
pub fn text_edit() -> impl Strategy<Value = TextEdit> {
    prop_oneof![
        2 => any::<Index>().prop_map(TextEdit::DeleteLine),
        2 => any::<Index>().prop_map(TextEdit::DuplicateLine),
        1 => (any::<Index>(), any::<Index>()).prop_map(|(a, b)| TextEdit::SwapLines(a, b)),
        4 => (any::<Index>(), any::<Index>()).prop_map(|(a, b)| TextEdit::ReplaceValue(a, b)),
        2 => (any::<Index>(), any::<Index>()).prop_map(|(a, b)| TextEdit::Insert(a, b)),
        2 => byte_edit().prop_map(TextEdit::Bytes),
    ]
}

/// 0 to `max` text edits.
pub fn text_edits(max: usize) -> impl Strategy<Value = Vec<TextEdit>> {
    prop::collection::vec(text_edit(), 0..=max)
}

/// Byte spans of the value tokens of `text`: quoted strings, and runs of letters,
/// digits and `+-._` that follow `=`, `:`, `[`, `,`, `{` or a space.
pub fn value_spans(text: &[u8]) -> Vec<(usize, usize)> {
    let word = |c: u8| c.is_ascii_alphanumeric() || b"+-._".contains(&c);
    let mut spans = vec![];
    let mut i = 0;
    while i < text.len() {
        let c = text[i];
        if c == b'"' {
            let mut j = i + 1;
            while j < text.len() && text[j] != b'"' && text[j] != b'\n' {
                j += if text[j] == b'\\' { 2 } else { 1 };
            }
            let end = (j + 1).min(text.len());
            spans.push((i, end));
            i = end;
        } else if word(c) && (i == 0 || b"=:[,{ ".contains(&text[i - 1])) {
            let mut j = i;
            while j < text.len() && word(text[j]) {
                j += 1;
            }
            // a key (followed by ` =`) is no value
            let rest = &text[j..];
            let next = rest.iter().find(|b| **b != b' ');
            if next != Some(&b'=') {
                spans.push((i, j));
            }
            i = j;
        } else {
            i += 1;
        }
    }
    spans
}

/// Applies text edits to `text` (bytes: an edit may break UTF-8), at most `cap` bytes.
pub fn apply_text(text: &[u8], edits: &[TextEdit], cap: usize) -> Vec<u8> {
    let mut t = text.to_vec();
    for e in edits {
        match e {
            TextEdit::DeleteLine(i) | TextEdit::DuplicateLine(i) | TextEdit::SwapLines(i, _) => {
                let mut lines: Vec<Vec<u8>> =
                    t.split(|b| *b == b'\n').map(<[u8]>::to_vec).collect();
                let n = lines.len();
                let k = i.index(n);
                match e {
                    TextEdit::DeleteLine(_) => {
                        lines.remove(k);
                    }
                    TextEdit::DuplicateLine(_) => {
                        let l = lines[k].clone();
                        lines.insert(k, l);
                    }
                    TextEdit::SwapLines(_, j) => lines.swap(k, j.index(n)),
                    _ => {}
                }
                t = lines.join(&b'\n');
            }
            TextEdit::ReplaceValue(i, v) => {
                let spans = value_spans(&t);
                if !spans.is_empty() {
                    let (s, e) = spans[i.index(spans.len())];
                    t.splice(s..e, v.get(HOSTILE_TOKENS).bytes());
                }
            }
            TextEdit::Insert(i, f) => {
                let p = at(i, t.len());
                t.splice(p..p, f.get(TEXT_TOKENS).bytes());
            }
            TextEdit::Bytes(b) => {
                let dict: Vec<&[u8]> = TEXT_TOKENS.iter().map(|s| s.as_bytes()).collect();
                apply_bytes(&mut t, std::slice::from_ref(b), &dict, cap);
            }
        }
        t.truncate(cap);
    }
    t
}

// ---- JSON tree edits (JSON files, and TOML through serde) -------------------------------

/// A value that breaks range and type checks.
pub fn hostile_value() -> impl Strategy<Value = Value> {
    prop_oneof![
        Just(Value::Null),
        Just(Value::Bool(true)),
        Just(serde_json::json!(-1)),
        Just(serde_json::json!(0)),
        Just(serde_json::json!(1)),
        Just(serde_json::json!(u64::MAX)),
        Just(serde_json::json!(i64::MIN)),
        Just(serde_json::json!(1u64 << 32)),
        Just(serde_json::json!(1u64 << 53)),
        Just(serde_json::json!(1e308)),
        Just(serde_json::json!(-1e308)),
        Just(serde_json::json!(5e-324)),
        Just(serde_json::json!(0.5)),
        Just(serde_json::json!("")),
        Just(serde_json::json!("nan")),
        Just(serde_json::json!("é☃\u{0}")),
        Just(serde_json::json!([])),
        Just(serde_json::json!({})),
        Just(serde_json::json!([[[]]])),
        Just(serde_json::json!([1, "a", null])),
        any::<i64>().prop_map(|v| serde_json::json!(v)),
        (-1e6f64..1e6).prop_map(|v| serde_json::json!(v)),
        "[a-z_./=:]{0,12}".prop_map(Value::String),
    ]
}

/// One edit of a JSON tree; nodes are picked modulo their count (pre-order).
#[derive(Debug, Clone)]
pub enum TreeEdit {
    /// Replace a node by a hostile value.
    Replace(Index, Value),
    /// Remove a node from its map or array (a missing key).
    Remove(Index),
    /// Repeat a node in its array, or copy it under a new key of its map.
    Duplicate(Index),
    /// Put a node inside a one-element array (a wrong type).
    Wrap(Index),
    /// Rename a map entry (an unknown key, a typo).
    Rename(Index, String),
}

/// One tree edit.
pub fn tree_edit() -> impl Strategy<Value = TreeEdit> {
    prop_oneof![
        4 => (any::<Index>(), hostile_value()).prop_map(|(i, v)| TreeEdit::Replace(i, v)),
        2 => any::<Index>().prop_map(TreeEdit::Remove),
        1 => any::<Index>().prop_map(TreeEdit::Duplicate),
        1 => any::<Index>().prop_map(TreeEdit::Wrap),
        1 => (any::<Index>(), "[a-z_]{1,8}").prop_map(|(i, k)| TreeEdit::Rename(i, k)),
    ]
}

/// 0 to `max` tree edits.
pub fn tree_edits(max: usize) -> impl Strategy<Value = Vec<TreeEdit>> {
    prop::collection::vec(tree_edit(), 0..=max)
}

#[derive(Debug, Clone)]
enum Step {
    Key(String),
    At(usize),
}

fn paths(v: &Value, here: &mut Vec<Step>, out: &mut Vec<Vec<Step>>) {
    out.push(here.clone());
    match v {
        Value::Object(m) => {
            for (k, c) in m {
                here.push(Step::Key(k.clone()));
                paths(c, here, out);
                here.pop();
            }
        }
        Value::Array(a) => {
            for (i, c) in a.iter().enumerate() {
                here.push(Step::At(i));
                paths(c, here, out);
                here.pop();
            }
        }
        _ => {}
    }
}

fn node<'a>(v: &'a mut Value, path: &[Step]) -> Option<&'a mut Value> {
    path.iter().try_fold(v, |v, s| match s {
        Step::Key(k) => v.get_mut(k.as_str()),
        Step::At(i) => v.get_mut(*i),
    })
}

/// Applies tree edits to `v`.
pub fn apply_tree(v: &mut Value, edits: &[TreeEdit]) {
    for e in edits {
        let mut all = vec![];
        paths(v, &mut vec![], &mut all);
        let pick = |i: &Index| all[i.index(all.len())].clone();
        match e {
            TreeEdit::Replace(i, new) => {
                if let Some(n) = node(v, &pick(i)) {
                    *n = new.clone();
                }
            }
            TreeEdit::Wrap(i) => {
                if let Some(n) = node(v, &pick(i)) {
                    *n = Value::Array(vec![n.take()]);
                }
            }
            TreeEdit::Remove(i) | TreeEdit::Duplicate(i) | TreeEdit::Rename(i, _) => {
                let path = pick(i);
                let Some((last, parent)) = path.split_last() else {
                    continue;
                };
                let Some(p) = node(v, parent) else { continue };
                match (p, last, e) {
                    (Value::Object(m), Step::Key(k), TreeEdit::Remove(_)) => {
                        m.remove(k);
                    }
                    (Value::Array(a), Step::At(k), TreeEdit::Remove(_)) => {
                        a.remove(*k);
                    }
                    (Value::Object(m), Step::Key(k), TreeEdit::Duplicate(_)) => {
                        if let Some(c) = m.get(k).cloned() {
                            m.insert(format!("{k}_"), c);
                        }
                    }
                    (Value::Array(a), Step::At(k), TreeEdit::Duplicate(_)) => {
                        let c = a[*k].clone();
                        a.insert(*k, c);
                    }
                    (Value::Object(m), Step::Key(k), TreeEdit::Rename(_, new)) => {
                        if let Some(c) = m.remove(k) {
                            m.insert(new.clone(), c);
                        }
                    }
                    _ => {}
                }
            }
        }
    }
}

/// The bytes of one input, shown in failure reports as text (escaped bytes where
/// they are no UTF-8).
#[derive(Clone, PartialEq, Eq)]
pub struct Input(pub Vec<u8>);

impl std::fmt::Debug for Input {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match std::str::from_utf8(&self.0) {
            Ok(s) => write!(f, "{s:?}"),
            Err(_) => write!(f, "b\"{}\"", self.0.escape_ascii()),
        }
    }
}

/// A TOML text mutated at both levels: its tree through serde (the text as written
/// when the edited tree no longer serialises as TOML), then its text.
pub fn mutate_toml(seed: &str, tree: &[TreeEdit], text: &[TextEdit], cap: usize) -> Input {
    let mut base = seed.to_string();
    if !tree.is_empty()
        && let Ok(table) = seed.parse::<toml::Table>()
        && let Ok(mut v) = serde_json::to_value(&table)
    {
        apply_tree(&mut v, tree);
        if let Ok(s) = toml::to_string(&v) {
            base = s;
        }
    }
    Input(apply_text(base.as_bytes(), text, cap))
}

/// A JSON text mutated at both levels: its tree, then its text (pretty-printed
/// first, so that line edits drop and repeat single keys).
pub fn mutate_json(seed: &Value, tree: &[TreeEdit], text: &[TextEdit], cap: usize) -> Input {
    let mut v = seed.clone();
    apply_tree(&mut v, tree);
    let pretty = serde_json::to_vec_pretty(&v).unwrap_or_default();
    Input(apply_text(&pretty, text, cap))
}

/// `text` as a `&str` for parsers that take one: invalid UTF-8 replaced.
pub fn lossy(text: &[u8]) -> String {
    String::from_utf8_lossy(text).into_owned()
}

/// A scratch folder of this test process, removed when dropped.
pub struct Scratch(pub std::path::PathBuf);

impl Scratch {
    /// A new, empty folder named after `what`.
    pub fn new(what: &str) -> Self {
        let p = std::env::temp_dir().join(format!("haptic-fuzz-{}-{what}", std::process::id()));
        let _ = std::fs::remove_dir_all(&p);
        std::fs::create_dir_all(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
        Scratch(p)
    }

    /// The folder.
    pub fn path(&self) -> &std::path::Path {
        &self.0
    }
}

impl Drop for Scratch {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}
