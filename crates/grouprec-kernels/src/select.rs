//! Which kernels run: the [`Kernels`] selection (process default from `GROUPREC_KERNELS`,
//! overridable per scope), the one eligibility rule every host kernel applies
//! ([`host_eligible`]), and the [`Fallback`] reasons for burn's operations.

use std::cell::Cell;
use std::fmt;
use std::sync::OnceLock;

use burn::prelude::*;
use burn::tensor::DType;

/// Which host kernels are on, one lever more at each step: [`Kernels::BurnOnly`] → none;
/// [`Kernels::WinogradOnly`] → the Winograd convolution; [`Kernels::Unfused`] → Winograd and
/// the GEMM for strided kernels, BatchNorm and activation as burn's separate passes;
/// [`Kernels::All`] → all of it, BatchNorm and activation folded into the convolution's
/// output. Pooling, upsampling and skinning are on under every selection but `BurnOnly`.
/// For A/B timing of each lever and for bisecting a numeric difference.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Kernels {
    /// Every kernel, BatchNorm and activation fused (the default).
    All,
    /// Winograd and the strided GEMM; BatchNorm and activation unfused.
    Unfused,
    /// Winograd only among the convolutions.
    WinogradOnly,
    /// burn's operations everywhere.
    BurnOnly,
}

impl Kernels {
    /// Every selection, from all kernels on to none.
    pub const SETTINGS: [Kernels; 4] =
        [Kernels::All, Kernels::Unfused, Kernels::WinogradOnly, Kernels::BurnOnly];

    /// The spelling of `GROUPREC_KERNELS`: `all`, `unfused`, `winograd`, `burn`.
    pub fn as_str(self) -> &'static str {
        match self {
            Kernels::All => "all",
            Kernels::Unfused => "unfused",
            Kernels::WinogradOnly => "winograd",
            Kernels::BurnOnly => "burn",
        }
    }

    /// The selection a `GROUPREC_KERNELS` value names (surrounding whitespace ignored).
    pub fn parse(value: &str) -> Option<Kernels> {
        let value = value.trim();
        Kernels::SETTINGS.into_iter().find(|k| k.as_str() == value)
    }
}

impl fmt::Display for Kernels {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

/// The environment variable of the process default.
pub const ENV_VAR: &str = "GROUPREC_KERNELS";

/// The process default: `GROUPREC_KERNELS` as the process started (read once, so that every
/// layer of a run sees the same value), [`Kernels::All`] when unset or not one of its
/// spellings.
pub fn default_kernels() -> Kernels {
    static DEFAULT: OnceLock<Kernels> = OnceLock::new();
    *DEFAULT.get_or_init(|| {
        std::env::var(ENV_VAR).ok().as_deref().and_then(Kernels::parse).unwrap_or(Kernels::All)
    })
}

thread_local! {
    /// The selection of the innermost [`with_kernels`] scope on this thread.
    static SCOPED: Cell<Option<Kernels>> = const { Cell::new(None) };
}

/// The selection in force on the calling thread: the innermost [`with_kernels`] scope's,
/// else [`default_kernels`].
pub fn kernels() -> Kernels {
    SCOPED.with(Cell::get).unwrap_or_else(default_kernels)
}

/// Runs `f` with `kernels` as the selection of the calling thread (restored when `f` returns
/// or unwinds; scopes nest).
///
/// Every public kernel reads the selection once, on the thread that calls it, and hands the
/// decision to the rayon workers that compute it, so a scope covers all the work of the
/// kernels called inside it. A thread the closure hands work to itself (a `std::thread`, a
/// rayon task of its own) has its own selection: wrap that work in `with_kernels` as well.
/// On a rayon worker, a job the thread steals while the scope waits also runs under it.
pub fn with_kernels<R>(kernels: Kernels, f: impl FnOnce() -> R) -> R {
    struct Restore(Option<Kernels>);
    impl Drop for Restore {
        fn drop(&mut self) {
            SCOPED.with(|s| s.set(self.0));
        }
    }
    let _restore = Restore(SCOPED.with(|s| s.replace(Some(kernels))));
    f()
}

/// Why an operation runs as burn's operations instead of a host kernel.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Fallback {
    /// The [`Kernels`] selection turns this kernel off.
    Disabled(Kernels),
    /// An operand is in a recorded autodiff graph: burn's operations record the backward.
    Tracked,
    /// BatchNorm trains here (autodiff device, training flag on): batch statistics, and the
    /// running ones updated.
    BatchNormTraining,
    /// An operand does not live on burn-flex (ndarray, wgpu): the host kernels read
    /// burn-flex's buffers.
    NotFlex,
    /// An operand is not float32.
    NotF32,
    /// A grouped convolution.
    Grouped,
    /// A dilated convolution or pooling.
    Dilated,
    /// `Same` padding, whose amounts burn derives from the input.
    SamePadding,
    /// A pooling window in ceil mode.
    CeilMode,
    /// A stride-1 kernel other than 3×3 under [`crate::conv2d`] (1×1 and larger): burn-flex's
    /// own GEMM paths are as fast, and there is no epilogue to fold.
    Stride1Kernel,
    /// A padded 1×1 kernel.
    PaddedPointwise,
    /// Fewer input channels than [`crate::MIN_CHANNELS`].
    FewChannels,
    /// An output smaller than one 4×4 Winograd tile.
    BelowOneTile,
    /// Shapes the host kernel does not take (operands that disagree, an empty output, a zero
    /// stride): burn's operation computes or reports them as for every other input.
    Shape,
}

impl fmt::Display for Fallback {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Fallback::Disabled(k) => write!(f, "host kernel off under the `{k}` kernel selection"),
            Fallback::Tracked => f.write_str("an operand is tracked by autodiff"),
            Fallback::BatchNormTraining => f.write_str("BatchNorm trains on this device"),
            Fallback::NotFlex => f.write_str("not a burn-flex tensor"),
            Fallback::NotF32 => f.write_str("not float32"),
            Fallback::Grouped => f.write_str("grouped convolution"),
            Fallback::Dilated => f.write_str("dilated window"),
            Fallback::SamePadding => f.write_str("padding not explicit"),
            Fallback::CeilMode => f.write_str("ceil mode"),
            Fallback::Stride1Kernel => f.write_str("stride-1 kernel other than 3×3"),
            Fallback::PaddedPointwise => f.write_str("padded 1×1 kernel"),
            Fallback::FewChannels => f.write_str("fewer than MIN_CHANNELS input channels"),
            Fallback::BelowOneTile => f.write_str("output smaller than one 4×4 tile"),
            Fallback::Shape => f.write_str("shape left to burn"),
        }
    }
}

/// What [`host_eligible`] reads of one operand.
#[derive(Debug, Clone)]
pub struct Operand {
    tracked: bool,
    device: Device,
    dtype: DType,
}

impl Operand {
    /// The operand `tensor`.
    pub fn of<const D: usize>(tensor: &Tensor<D>) -> Self {
        Operand { tracked: tensor.is_tracked(), device: tensor.device(), dtype: tensor.dtype() }
    }
}

/// The eligibility rule of every host kernel: a host kernel computes values without a
/// backward, so it may run for operands none of which is tracked by autodiff — on an autodiff
/// device too, its result then an untracked constant there, which is what burn's operations
/// give for untracked operands — where they are float32 burn-flex tensors (with or without
/// autodiff), whose buffers it reads, and the selection leaves host kernels on. Everything
/// else keeps burn's operations, so a tracked tensor's gradients flow exactly as before.
pub fn host_eligible(kernels: Kernels, operands: &[Operand]) -> Result<(), Fallback> {
    if kernels == Kernels::BurnOnly {
        return Err(Fallback::Disabled(kernels));
    }
    if operands.iter().any(|op| op.tracked) {
        return Err(Fallback::Tracked);
    }
    let flex = grouprec_device::flex();
    if operands.iter().any(|op| op.device.clone().inner() != flex) {
        return Err(Fallback::NotFlex);
    }
    if operands.iter().any(|op| op.dtype != DType::F32) {
        return Err(Fallback::NotF32);
    }
    Ok(())
}
