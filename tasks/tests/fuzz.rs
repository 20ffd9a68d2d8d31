//! Fuzzing of the scenario files (`--scenario`): the shipped `scenarios/*.toml`,
//! mutated in their TOML tree (values replaced by NaN, huge, negative or wrongly typed
//! ones, keys and tables dropped, repeated or renamed) and then in their text (lines
//! dropped, repeated and swapped, value tokens replaced, bytes flipped). The reader
//! must answer with a scenario or an error naming the file, within the time limit.
//! `scripts/fuzz` runs it long; `docs/guide/fuzzing.md` says what it feeds.

#![allow(clippy::unwrap_used, clippy::expect_used)]

#[path = "../../common/tests/fuzz_support/mod.rs"]
mod fuzz_support;

use std::path::Path;

use fuzz_support::{MAX_ALLOC, lossy, mutate_toml, run, survives, text_edits, tree_edits};
use haptic_tasks::scenario::{Scenario, known_scenarios, scenarios_dir};
use proptest::prelude::*;
use proptest::test_runner::TestCaseError;

/// The shipped scenario files' text.
fn seeds() -> Vec<String> {
    let names = known_scenarios();
    assert!(names.len() >= 3, "the scenarios folder: {names:?}");
    names
        .iter()
        .map(|n| std::fs::read_to_string(scenarios_dir().join(format!("{n}.toml"))).unwrap())
        .collect()
}

/// Parses `text` as the scenario file `fuzz.toml`: a scenario or an error that names
/// the file.
fn parse(text: Vec<u8>) -> Result<fuzz_support::Verdict, TestCaseError> {
    fuzz_support::guard(MAX_ALLOC, move || {
        let r = Scenario::parse(&lossy(&text), Path::new("fuzz.toml"));
        if let Err(e) = &r {
            let m = e.to_string();
            assert!(
                m.contains("fuzz.toml"),
                "the error does not name the file: {m}"
            );
        }
        r.map(drop).map_err(|e| e.to_string())
    })
    .and_then(|r| fuzz_support::verdict(&r))
}

#[test]
fn fuzz_scenario_toml() {
    let seeds = seeds();
    let n = seeds.len();
    let case = (0..n, tree_edits(3), text_edits(4))
        .prop_map(move |(k, tree, text)| mutate_toml(&seeds[k], &tree, &text, 256 << 10));
    run("tasks/scenario_toml", 300, case, |t| parse(t.0));
}

#[test]
fn the_shipped_scenarios_parse_and_a_deep_nesting_is_refused() {
    for s in seeds() {
        assert_eq!(
            parse(s.into_bytes()).unwrap(),
            fuzz_support::Verdict::Accepted
        );
    }
    // 100 000 nested arrays: refused by the TOML reader's nesting limit, no stack
    // overflow
    let deep = format!("name = {}", "[".repeat(100_000));
    assert_eq!(
        survives(MAX_ALLOC, move || Scenario::parse(
            &deep,
            Path::new("deep.toml")
        ))
        .unwrap(),
        fuzz_support::Verdict::Refused
    );
}

// ---- regression tests: each failure the fuzzing found, as its smallest input -------------

/// `fuzz_scenario_toml` (seed 21, input 17 785): a waffle-looking box 4e9 m long. The
/// look draws a ridge every 11 mm, so the scene spec built 2^31 geoms and never
/// finished; object sizes are now bounded (at most 2.4 m).
#[test]
fn regression_a_huge_waffle_box_is_refused_not_built() {
    let text = "name = \"w\"\ninstruction = \"i\"\ntime_limit_s = 10\n\
        [task]\nobject = \"b\"\ntarget_centre = [0.2, 0.0]\ntarget_half = [0.05, 0.05]\n\
        [expert]\ngrasp_height_m = 0.03\ngrip_force_n = 5\nlift_m = 0.05\n\
        [[objects]]\nname = \"b\"\nlook = \"waffle\"\nmass = 0.1\npos = [0.2, 0, 0.02]\n\
        shape = { type = \"box\", size = [4294967296, 0.055, 0.025] }\n";
    let e = fuzz_support::guard(MAX_ALLOC, move || {
        Scenario::parse(text, Path::new("huge.toml")).map(drop)
    })
    .unwrap()
    .unwrap_err()
    .to_string();
    assert!(
        e.contains("huge.toml") && e.contains("at most 2.4 m"),
        "{e}"
    );
}
