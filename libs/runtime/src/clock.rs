//! The two clocks of a run, from `plumb-sdk` (an integrator's node stamps with the same ones).

pub use plumb_sdk::clock::*;
