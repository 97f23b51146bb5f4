//! What follows a convolution in the backbones and the detector — bias, inference-mode
//! BatchNorm, an activation — applied to each block of outputs while it is still in cache.
//!
//! burn's `batch_norm` at inference is four elementwise passes over the activation (`x − μ`,
//! `÷ σ`, `· γ`, `+ β`), each into a fresh tensor, and the activation a fifth; folded here
//! into one multiply-add per output (`x · s + t`, `s = γ / √(σ² + ε)`, `t = β + (b − μ) · s`,
//! computed in f64) and the activation on the same values. The fold changes rounding only,
//! as does SiLU's branch-free `e^x`.

/// An activation applied after the affine map.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Activation {
    /// None (`x`).
    Identity,
    /// `max(x, 0)`.
    Relu,
    /// `x · sigmoid(x)` (YOLOX's `SiLU`).
    Silu,
}

impl Activation {
    /// Applies the activation to one value (burn's `relu` and `silu` formulas; `silu`'s
    /// `e^x` branch-free, within a few ulp of the C library's).
    #[inline(always)]
    pub fn apply(self, x: f32) -> f32 {
        match self {
            Activation::Identity => x,
            Activation::Relu => x.max(0.0),
            Activation::Silu => x / (1.0 + exp_branch_free(-x)),
        }
    }
}

/// `e^x` in f32 without branches or calls, so that a loop over it vectorizes: Cephes'
/// `expf` (range reduction by `ln 2` in two parts, degree-6 polynomial, `2ⁿ` built in the
/// exponent bits), arguments clamped to `[−87, 88]` where `2ⁿ` stays a normal number. A call
/// to the C library's `expf` per value would keep the epilogue scalar, and YOLOX applies
/// SiLU to every convolution's output.
#[inline(always)]
pub(crate) fn exp_branch_free(x: f32) -> f32 {
    const LN2_HI: f32 = 0.693_359_4;
    const LN2_LO: f32 = -2.121_944_4e-4;
    // Adding and subtracting 1.5·2²³ rounds to the nearest integer (|x·log₂e| < 2²²).
    const ROUND: f32 = 12_582_912.0;
    let x = x.clamp(-87.0, 88.0);
    let n = (x * std::f32::consts::LOG2_E + ROUND) - ROUND;
    let r = (x - n * LN2_HI) - n * LN2_LO;
    let p = 1.987_569_1e-4;
    let p = p * r + 1.398_199_9e-3;
    let p = p * r + 8.333_452e-3;
    let p = p * r + 4.166_579_6e-2;
    let p = p * r + 1.666_666_5e-1;
    let p = p * r + 0.5; // Cephes: 5.0000001201e-1, which rounds to 0.5 in f32
    let y = p * r * r + r + 1.0;
    // n ∈ [−126, 127]: a normal power of two.
    y * f32::from_bits(((n as i32 + 127) as u32) << 23)
}

/// Inference-mode BatchNorm statistics and parameters, each `[channels]`.
#[derive(Debug, Clone, Copy)]
pub struct BatchNormParams<'a> {
    /// Scale `γ`.
    pub gamma: &'a [f32],
    /// Shift `β`.
    pub beta: &'a [f32],
    /// Running mean `μ`.
    pub mean: &'a [f32],
    /// Running variance `σ²`.
    pub var: &'a [f32],
    /// `ε` under the square root.
    pub epsilon: f64,
}

/// `y = act(x · scale[k] + shift[k])` for output channel `k`.
#[derive(Debug, Clone, PartialEq)]
pub struct Epilogue {
    scale: Option<Vec<f32>>,
    shift: Option<Vec<f32>>,
    activation: Activation,
}

impl Epilogue {
    /// The convolution's own bias, nothing else.
    pub fn bias(bias: Option<&[f32]>) -> Self {
        Epilogue { scale: None, shift: bias.map(<[f32]>::to_vec), activation: Activation::Identity }
    }

    /// Bias, then BatchNorm with running statistics, then `activation`.
    ///
    /// # Panics
    /// When a parameter's length differs from the bias's or the others' (a caller bug: every
    /// vector is `[channels_out]`).
    pub fn batch_norm(bias: Option<&[f32]>, bn: &BatchNormParams, activation: Activation) -> Self {
        let k = bn.gamma.len();
        for (name, len) in [("beta", bn.beta.len()), ("mean", bn.mean.len()), ("var", bn.var.len())]
        {
            assert_eq!(len, k, "Epilogue::batch_norm: {name} has {len} channels, gamma {k}");
        }
        if let Some(b) = bias {
            assert_eq!(
                b.len(),
                k,
                "Epilogue::batch_norm: bias has {} channels, gamma {k}",
                b.len()
            );
        }
        let (scale, shift) = (0..k)
            .map(|c| {
                let s = bn.gamma[c] as f64 / (bn.var[c] as f64 + bn.epsilon).sqrt();
                let b = bias.map_or(0.0, |b| b[c] as f64);
                (s as f32, (bn.beta[c] as f64 + (b - bn.mean[c] as f64) * s) as f32)
            })
            .unzip();
        Epilogue { scale: Some(scale), shift: Some(shift), activation }
    }

    /// Whether the epilogue leaves the values as they are.
    pub fn is_identity(&self) -> bool {
        self.scale.is_none() && self.shift.is_none() && self.activation == Activation::Identity
    }

    /// The number of channels the epilogue is for (`None`: any, it holds no per-channel values).
    pub fn channels(&self) -> Option<usize> {
        self.scale.as_ref().or(self.shift.as_ref()).map(Vec::len)
    }

    /// Applies the epilogue of output channel `k` to `values` in place (nothing to do for
    /// the identity: a bias-free convolution without BatchNorm).
    #[inline(always)]
    pub fn apply(&self, k: usize, values: &mut [f32]) {
        if self.is_identity() {
            return;
        }
        let s = self.scale.as_ref().map_or(1.0, |s| s[k]);
        let t = self.shift.as_ref().map_or(0.0, |t| t[k]);
        // One loop per activation, so each compiles to straight vector code.
        match self.activation {
            Activation::Identity if self.scale.is_none() => values.iter_mut().for_each(|v| *v += t),
            Activation::Identity => values.iter_mut().for_each(|v| *v = *v * s + t),
            Activation::Relu => values.iter_mut().for_each(|v| *v = (*v * s + t).max(0.0)),
            Activation::Silu => {
                values.iter_mut().for_each(|v| *v = Activation::Silu.apply(*v * s + t))
            }
        }
    }
}
