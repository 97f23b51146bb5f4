//! Gumbel-softmax over edge types (the official `gumbel_softmax`, τ = 0.5) and the three ways
//! of choosing its noise.
//!
//! The official code never checks `self.training`, so noise is drawn at inference too; the
//! three modes let callers reproduce it ([`GumbelNoise::Sampled`]), replay recorded samples
//! ([`GumbelNoise::Injected`], exact parity) or switch it off ([`GumbelNoise::Off`]).

use burn::prelude::*;
use burn::tensor::activation::softmax;

/// ε of the official `sample_gumbel`: `g = −log(ε − log(U + ε))`.
pub const GUMBEL_EPS: f64 = 1e-10;

/// A small seeded PRNG (splitmix64, from `grouprec-rng`) whose whole state is one `u64`, so a run can be saved and
/// resumed bit-exactly. Not the PyTorch generator: sampled noise matches the official
/// *distribution*, not its numbers (use [`GumbelNoise::Injected`] for that).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct GumbelRng {
    state: u64,
}

impl GumbelRng {
    /// A generator seeded with `seed`.
    pub fn seeded(seed: u64) -> Self {
        Self { state: seed }
    }

    /// The current state; `GumbelRng::seeded(rng.state())` continues the same stream.
    pub fn state(&self) -> u64 {
        self.state
    }

    /// Next 64 random bits ([`grouprec_rng::splitmix64`]).
    pub fn next_u64(&mut self) -> u64 {
        grouprec_rng::splitmix64(&mut self.state)
    }

    /// Uniform `U ∈ [0, 1)` with 24 random bits, like `torch.rand`'s float32.
    pub fn uniform_f32(&mut self) -> f32 {
        grouprec_rng::unit_f32(self.next_u64())
    }

    /// One already-transformed Gumbel sample `g = −log(ε − log(U + ε))`.
    pub fn gumbel(&mut self) -> f32 {
        let u = f64::from(self.uniform_f32());
        (-(GUMBEL_EPS - (u + GUMBEL_EPS).ln()).ln()) as f32
    }

    /// A tensor of Gumbel samples, filled in row-major order.
    pub fn gumbel_tensor(&mut self, shape: [usize; 3], device: &Device) -> Tensor<3> {
        let n = shape.iter().product::<usize>();
        let values: Vec<f32> = (0..n).map(|_| self.gumbel()).collect();
        Tensor::<1>::from_floats(values.as_slice(), device).reshape(shape)
    }
}

/// Where the Gumbel noise of one forward pass comes from.
#[derive(Debug)]
pub enum GumbelNoise<'a> {
    /// `g = 0`: deterministic; the default for evaluation and inference here.
    Off,
    /// Recorded, already-transformed samples, one per graph module in call order: pairwise
    /// `(B, N², 6)`, then each hyper module `(B, N, 10)` (the golden `gumbel.0/1/2`).
    Injected(Vec<Tensor<3>>),
    /// Fresh samples from a seeded generator (the official stochastic behaviour).
    Sampled(&'a mut GumbelRng),
}

impl GumbelNoise<'_> {
    /// The noise for the next module, of `shape`; `index` is its position in call order.
    pub(crate) fn next(
        &mut self,
        index: usize,
        shape: [usize; 3],
        device: &Device,
    ) -> Result<Option<Tensor<3>>, crate::config::ConfigError> {
        match self {
            Self::Off => Ok(None),
            Self::Sampled(rng) => Ok(Some(rng.gumbel_tensor(shape, device))),
            Self::Injected(list) => {
                let g = list.get(index).ok_or_else(|| {
                    crate::config::ConfigError::Noise(format!(
                        "{} noise tensors given, module {index} needs one",
                        list.len()
                    ))
                })?;
                if g.dims() != shape {
                    return Err(crate::config::ConfigError::Noise(format!(
                        "module {index}: noise has shape {:?}, expected {shape:?}",
                        g.dims()
                    )));
                }
                Ok(Some(g.clone()))
            }
        }
    }
}

/// `softmax((logits + g) / τ)` over the last axis (edge types), `hard = False`.
///
/// # Shapes
/// - `logits`, `noise`: `[B, E, T]`
/// - returns `[B, E, T]`
pub fn gumbel_softmax(logits: Tensor<3>, noise: Option<Tensor<3>>, tau: f64) -> Tensor<3> {
    let y = match noise {
        Some(g) => logits + g,
        None => logits,
    };
    softmax(y / tau, 2)
}
