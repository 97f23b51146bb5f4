//! Files at the edges: a checkpoint is found wherever its state dict sits and is written as
//! PyTorch writes it; every write is atomic.
//!
//! * [`checkpoint`]: the one resolver every command reads weights through ([`resolve`]: torch
//!   zip / legacy / safetensors; bare state dicts, `model` / `state_dict` /
//!   `model_state_dict` wrappers or a named key; `module.` and other prefixes; key checks that
//!   explain a mismatch before any data is read; NaN/inf refused by tensor name).
//! * [`torch_save`]: `torch.save` of state dicts and their wrappers, zip and legacy, without
//!   Python (exports PyTorch loads with `weights_only=True`; the tests' checkpoint layouts).
//! * [`atomic`]: [`write_atomic`], the temporary-sibling-and-rename write behind every file
//!   the project produces.
//!
//! No tensor library here: the model crates turn a [`Resolved`] into a burn-store import.
#![warn(missing_docs)]

pub mod atomic;
pub mod checkpoint;
pub mod torch_save;

pub use atomic::{AtomicWriteError, write_atomic, write_atomic_with};
pub use checkpoint::{
    CHECKPOINT_WEIGHTS, CheckpointError, CheckpointSpec, Container, Expected, KeyCheck, Location,
    Mismatch, Resolved, resolve, weights_file,
};

#[cfg(test)]
mod tests;
