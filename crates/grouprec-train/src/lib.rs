//! Training machinery — schedule, optimizer step, host RNG, synthetic crowds — owning every source of randomness so runs are reproducible and resumable.
//!
//! - [`schedule`]: the official `CyclicLRWithRestarts` (cosine SGDR with per-batch weight-decay
//!   rescaling), serialisable.
//! - [`adamw`]: the project's AdamW step with per-step lr and weight decay, optional gradient
//!   clipping, host snapshots of its moments.
//! - [`rng`]: the serialisable host RNG (xoshiro256**) every random draw comes from.
//! - [`synthetic`]: seeded synthetic crowds (groups sharing pose and yaw on a ground plane) and
//!   their padded `(B, N)` batches for the relation head and the losses.

pub mod adamw;
pub mod rng;
pub mod schedule;
pub mod synthetic;

#[cfg(test)]
mod e2e_tests;

pub use adamw::{AdamW, AdamWConfig, AdamWError, AdamWSnapshot, StepReport};
pub use rng::{HostRng, HostRngState};
pub use schedule::{CyclicLrWithRestarts, ScheduleConfig, ScheduleError, StepParams};
pub use synthetic::{
    CrowdGenerator, GtTargets, LossPredictions, SyntheticBatch, SyntheticConfig, SyntheticError,
    SyntheticPerson, SyntheticScene, collate,
};
