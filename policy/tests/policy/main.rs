//! Integration tests of `haptic-policy`, one binary (one link) for all of them.

mod common;

mod algorithm1;
mod checkpoint;
mod determinism;
mod distill;
mod flow_learns;
mod flow_policy;
mod overfit;
mod recipe;
