//! Host kernels that compute what burn's operations compute, for tensors that no gradient
//! flows through: [`conv2d`] (`Conv2d::forward`) and [`conv_bn_act`]
//! (`activation(bn.forward(conv.forward(x)))`) through Winograd F(4×4, 3×3) (3×3, stride 1)
//! or im2col + GEMM per image (strided kernels; 1×1 as a plain GEMM) with bias, BatchNorm and
//! activation folded into the output as it is written; [`max_pool2d`], [`upsample_nearest`]
//! and the linear-blend skinning [`skin`]; and the optimizer's [`adamw`] update, in place.
//! Each runs under one rule ([`host_eligible`]): no
//! operand tracked by autodiff, float32 burn-flex tensors (with or without autodiff), host
//! kernels on in the [`Kernels`] selection; everything else is burn's operations unchanged,
//! the reason given as a [`Fallback`].
//!
//! One kernel has a backward: [`skin_tracked`] records the skinning of a training step on
//! burn-flex's autodiff as one graph node whose gradients [`skin_backward_host`] computes
//! (tested against the gradients of burn's operations), because burn's version moves four
//! `[n, 12, V]` buffers per step through memory.
//!
//! Why outside burn: burn-flex lowers every 3×3 convolution to im2col + GEMM, 9 multiplies
//! per weight and output; Winograd F(4×4, 3×3) needs 2.25 (36 per 16 outputs instead of 144),
//! and the 3×3 convolutions are most of the backbones' and the detector's work. burn's
//! pooling records arg-maxes for a backward, its nearest upsampling and skinning materialise
//! broadcast intermediates; none of that is needed without a gradient.
//!
//! The selection is [`kernels`] of the calling thread: `GROUPREC_KERNELS=burn|winograd|
//! unfused|all` for the process ([`default_kernels`]), [`with_kernels`] for a scope. The
//! per-thread scratch buffers the convolutions reuse are freed by [`release_scratch`] and
//! [`release_scratch_in_pool`].
#![warn(missing_docs)]

mod adamw;
mod conv;
mod epilogue;
mod host;
mod im2col;
mod pool;
mod scratch;
mod select;
mod sgemm;
mod skinning;
mod skinning_grad;
mod winograd;

#[cfg(test)]
mod tests;

pub use adamw::{
    AdamWMoments, AdamWStep, AdamWUpdate, adamw, adamw_burn, adamw_route, adamw_slices,
    adamw_slices_into, sum_of_squares,
};
pub use conv::{MIN_CHANNELS, Route, conv_bn_act, conv2d, route, route_fused};
pub use epilogue::{Activation, BatchNormParams, Epilogue};
pub use im2col::{ConvShape, conv_gemm};
pub use pool::{max_pool2d, pool_route, upsample_nearest, upsample_route};
pub use scratch::{release_scratch, release_scratch_in_pool, scratch_bytes};
pub use select::{
    ENV_VAR, Fallback, Kernels, Operand, default_kernels, host_eligible, kernels, with_kernels,
};
pub use skinning::{skin, skin_host, skin_route};
pub use skinning_grad::{skin_backward_host, skin_tracked, skin_tracked_route};
pub use winograd::{Conv3x3Shape, conv3x3};
