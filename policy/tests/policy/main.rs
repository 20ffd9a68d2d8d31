//! Integration tests of `haptic-policy`, one binary (one link) for all of them.

// Test code may panic: a failed unwrap is a failed test. clippy.toml allows
// unwrap/expect in `#[test]` functions only, not in these files' helpers.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

mod algorithm1;
mod checkpoint;
mod determinism;
mod distill;
mod flow_learns;
mod flow_policy;
mod fuzz;
mod kernels;
mod overfit;
mod recipe;
mod sharding;
