//! Tensor values in and out of the host kernels.

use burn::backend::Flex;
use burn::backend::flex::FlexTensor;
use burn::prelude::*;
use burn::tensor::TensorData;

/// A tensor's values on the host: burn-flex's own buffer, borrowed, where the tensor lives
/// there contiguously (with or without autodiff); else a copy out of burn (a strided view).
/// Borrowing matters because the module keeps its own handle on every weight and a residual
/// branch on many inputs: a copy of each would be ≈ 300 MB per HRNet-W48 forward.
#[derive(Debug)]
pub(crate) enum HostData {
    Flex(FlexTensor),
    Copied(TensorData),
}

impl HostData {
    pub(crate) fn of<const D: usize>(tensor: &Tensor<D>) -> Self {
        // A tensor clone is a reference-count increment; `inner` drops the autodiff wrapper of
        // an untracked tensor, which is all the host kernels are given.
        match tensor.clone().inner().try_into_primitive::<Flex>() {
            Ok(flex) if flex.as_slice::<f32>().is_some() => HostData::Flex(flex),
            _ => HostData::Copied(tensor.clone().into_data()),
        }
    }

    pub(crate) fn as_f32(&self) -> Option<&[f32]> {
        match self {
            HostData::Flex(flex) => flex.as_slice::<f32>(),
            HostData::Copied(data) => data.as_slice::<f32>().ok(),
        }
    }
}

/// A host kernel's output as a tensor on `device`: on an autodiff device an untracked
/// constant, as burn's operations give for untracked operands.
pub(crate) fn output<const D: usize>(
    values: Vec<f32>,
    dims: [usize; D],
    device: &Device,
) -> Tensor<D> {
    Tensor::from_data(TensorData::new(values, dims), device)
}

/// A parameter vector as f32 values (`None` for another dtype).
pub(crate) fn values(t: Tensor<1>) -> Option<Vec<f32>> {
    t.into_data().try_into_vec::<f32>().ok()
}
