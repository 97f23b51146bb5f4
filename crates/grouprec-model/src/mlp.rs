//! The official `MLP` of the graph modules: Linear layers with ReLU **between** them and none
//! after the last (`dropout = -1`, so no dropout).

use burn::nn::{Linear, LinearConfig};
use burn::prelude::*;
use burn::tensor::activation::relu;

/// Configuration of [`Mlp`]: the layer widths `dims[0] → dims[1] → … → dims[last]`.
#[derive(Config, Debug)]
pub struct MlpConfig {
    /// Layer widths, at least two.
    pub dims: Vec<usize>,
}

impl MlpConfig {
    /// Builds the MLP.
    ///
    /// # Panics
    /// If fewer than two widths are given.
    pub fn init(&self, device: &Device) -> Mlp {
        assert!(self.dims.len() >= 2, "an MLP needs at least two widths, got {:?}", self.dims);
        let layers =
            self.dims.windows(2).map(|w| LinearConfig::new(w[0], w[1]).init(device)).collect();
        Mlp { layers }
    }
}

/// Linear layers with ReLU between them. Keys: `layers.{i}.{weight,bias}` as upstream.
#[derive(Module, Debug)]
pub struct Mlp {
    /// The Linear layers in order.
    pub layers: Vec<Linear>,
}

impl Mlp {
    /// Applies the layers to the last axis.
    ///
    /// # Shapes
    /// - `x`: `[..., dims[0]]`
    /// - returns `[..., dims[last]]`
    pub fn forward<const D: usize>(&self, x: Tensor<D>) -> Tensor<D> {
        let last = self.layers.len().saturating_sub(1);
        self.layers.iter().enumerate().fold(x, |x, (i, layer)| {
            let y = layer.forward(x);
            if i < last { relu(y) } else { y }
        })
    }
}
