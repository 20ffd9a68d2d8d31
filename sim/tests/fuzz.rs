//! Fuzzing of the tactile sensor tables: `assets/sensors/tactile_pad.toml` read whole
//! ([`TactileConfig::from_toml`]) and a table of changes put over it
//! ([`TactileConfig::over_shipped`], what `eval --sensor FILE` reads). The shipped table
//! is mutated in its TOML tree (values replaced by NaN, huge, negative or wrongly typed
//! ones, keys dropped, repeated or renamed) and then in its text; the change tables
//! are single keys of it, mutated alike. Every input must give a valid configuration
//! or an error, within the time limit; a configuration read back from its own TOML is
//! the same. `scripts/fuzz` runs these long; `docs/guide/fuzzing.md` says what each
//! feeds.

#![allow(clippy::unwrap_used, clippy::expect_used)]

#[path = "../../common/tests/fuzz_support/mod.rs"]
mod fuzz_support;

use fuzz_support::{MAX_ALLOC, Verdict, guard, lossy, mutate_toml, run, text_edits, tree_edits};
use haptic_sim::tactile::{SENSOR_TABLE, TactileConfig};
use proptest::prelude::*;
use proptest::test_runner::TestCaseError;

/// Reads `text` with `read`; a configuration must be valid and read back from its own
/// TOML unchanged.
fn check(
    text: Vec<u8>,
    read: fn(&str, &str) -> haptic_sim::Result<TactileConfig>,
) -> Result<Verdict, TestCaseError> {
    let r = guard(MAX_ALLOC, move || read(&lossy(&text), "fuzz.toml"))?;
    if let Ok(cfg) = &r {
        prop_assert!(cfg.validate().is_ok(), "accepted an invalid table: {cfg:?}");
        let again = toml::to_string(cfg).map_err(|e| TestCaseError::fail(e.to_string()))?;
        let back = TactileConfig::from_toml(&again, "again")
            .map_err(|e| TestCaseError::fail(format!("its own TOML refused: {e}")))?;
        prop_assert_eq!(&back, cfg);
    }
    fuzz_support::verdict(&r)
}

#[test]
fn fuzz_sensor_table() {
    let case = (tree_edits(3), text_edits(4))
        .prop_map(|(tree, text)| mutate_toml(SENSOR_TABLE, &tree, &text, 64 << 10));
    run("sim/sensor_table", 400, case, |t| {
        check(t.0, TactileConfig::from_toml)
    });
}

/// Tables of changes: a few of the shipped table's lines (keys with their values).
fn change_table() -> impl Strategy<Value = String> {
    let keys: Vec<String> = SENSOR_TABLE
        .lines()
        .filter(|l| l.contains('=') && !l.trim_start().starts_with('#'))
        .map(|l| l.split('#').next().unwrap_or("").trim().to_string())
        .collect();
    prop::collection::vec(prop::sample::select(keys), 0..4).prop_map(|l| l.join("\n"))
}

#[test]
fn fuzz_sensor_changes() {
    let case = (change_table(), tree_edits(2), text_edits(3))
        .prop_map(|(seed, tree, text)| mutate_toml(&seed, &tree, &text, 16 << 10));
    run("sim/sensor_changes", 400, case, |t| {
        check(t.0, TactileConfig::over_shipped)
    });
}
