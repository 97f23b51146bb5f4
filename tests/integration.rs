//! One integration binary (one link, shared build) holding every fixture-based test.
#![allow(clippy::unwrap_used)]

mod backbones;
mod bytetrack;
mod checkpoints;
mod crops;
mod full_models;
mod fuzz_replay;
mod geometry;
mod gpu_check;
mod images;
mod losses;
mod metrics;
mod parity;
mod relation_head;
mod relation_joint;
mod sahi;
mod smpl_golden;
mod smpl_grad;
mod smpl_loaders;
mod training_golden;
mod wgpu_smoke;
mod whole_crowd;
mod yolox;
