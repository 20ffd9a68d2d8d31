//! The flow-matching action expert: encoders, state projection, velocity network.

pub mod flow_model;
pub mod kernels;
pub mod layers;
pub mod obs_encoder;
pub mod state_proj;
pub mod tactile_encoder;
pub mod token_head;
pub mod velocity_net;

pub use flow_model::{
    FlowModel, REWARD_PREFIX, STATE_PROJ_BIAS, STATE_PROJ_WEIGHT, TACTILE_PREFIX, TOKEN_PREFIX,
};
pub use velocity_net::PreparedContext;
