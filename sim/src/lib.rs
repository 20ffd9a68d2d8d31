//! `haptic-sim`: the MuJoCo twin of the paper's bimanual SO-101 platform.
//!
//! Pipeline stage: scenario → **twin** → episode. This crate assembles the scene
//! (URDF arms, table, cameras, objects) into MJCF, compiles it with MuJoCo 3.17.0, steps
//! it, drives the STS3215 servo models, renders cameras headless and senses contact.
//! It knows nothing of tasks, policies or datasets.

pub mod camera;
pub mod damage;
pub mod error;
pub mod export;
pub mod kinematics;
pub mod probe;
pub mod robot;
pub mod scene;
pub mod servo;
pub mod squeeze;
pub mod tactile;
pub mod twin;
pub mod xml;

pub use error::{Result, SimError};
pub use scene::{FixtureSpec, ObjectSpec, SceneSpec, Shape};
pub use twin::{JOINT_NAMES, Side, Twin};

/// Re-export of the MuJoCo bindings, for callers that need raw access.
pub use mujoco_rs;
