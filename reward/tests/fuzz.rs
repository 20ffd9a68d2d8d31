//! Fuzzing of `reward.toml` ([`RewardConfig::from_toml_str`], what `haptic-twin reward
//! --config FILE` reads): the commented default file and the configuration's own TOML,
//! mutated in their TOML tree (values replaced by NaN, huge, negative or wrongly typed
//! ones, keys dropped, repeated or renamed) and then in their text (lines dropped,
//! repeated and swapped, value tokens replaced, bytes flipped). Every input must give a
//! valid configuration or an error naming the key, within the time limit; a
//! configuration read back from its own TOML is the same. `scripts/fuzz` runs it
//! long; `docs/guide/fuzzing.md` says what it feeds.

#![allow(clippy::unwrap_used, clippy::expect_used)]

#[path = "../../common/tests/fuzz_support/mod.rs"]
mod fuzz_support;

use fuzz_support::{MAX_ALLOC, guard, lossy, mutate_toml, run, text_edits, tree_edits};
use haptic_reward::RewardConfig;
use proptest::prelude::*;
use proptest::test_runner::TestCaseError;

#[test]
fn fuzz_reward_toml() {
    let seeds = [
        RewardConfig::default_toml().to_string(),
        RewardConfig::default().to_toml().unwrap(),
    ];
    let case = (0..seeds.len(), tree_edits(3), text_edits(4))
        .prop_map(move |(k, tree, text)| mutate_toml(&seeds[k], &tree, &text, 64 << 10));
    run("reward/reward_toml", 400, case, |text| {
        let r = guard(MAX_ALLOC, move || {
            RewardConfig::from_toml_str(&lossy(&text.0))
        })?;
        if let Ok(cfg) = &r {
            prop_assert!(
                cfg.validate().is_ok(),
                "accepted an invalid config: {cfg:?}"
            );
            let again = cfg
                .to_toml()
                .map_err(|e| TestCaseError::fail(e.to_string()))?;
            let back = RewardConfig::from_toml_str(&again)
                .map_err(|e| TestCaseError::fail(format!("its own TOML refused: {e}")))?;
            prop_assert_eq!(&back, cfg);
        }
        fuzz_support::verdict(&r)
    });
}
