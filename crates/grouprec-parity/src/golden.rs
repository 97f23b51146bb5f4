//! Reading golden safetensors files into host tensors.

use std::collections::BTreeMap;
use std::path::Path;

use burn::prelude::*;
use safetensors::{Dtype, SafeTensors};

use crate::ParityError;

/// One golden tensor on the host.
#[derive(Debug, Clone, PartialEq)]
pub struct GoldenTensor {
    /// Dimensions.
    pub shape: Vec<usize>,
    /// Values (row-major), converted to `f32`.
    pub data: Vec<f32>,
}

/// A golden file: its name and its tensors by key.
#[derive(Debug, Clone)]
pub struct Golden {
    /// File stem, e.g. `smpl_golden`.
    pub name: String,
    tensors: BTreeMap<String, GoldenTensor>,
}

impl Golden {
    /// Reads every tensor of a safetensors file (f32, f64, i64, i32 or u8).
    pub fn open(path: &Path) -> Result<Self, ParityError> {
        let file = path.display().to_string();
        let bytes = std::fs::read(path)
            .map_err(|source| ParityError::Io { path: path.to_owned(), source })?;
        let st = SafeTensors::deserialize(&bytes)
            .map_err(|e| ParityError::Golden { file: file.clone(), reason: e.to_string() })?;
        let mut tensors = BTreeMap::new();
        for (key, view) in st.tensors() {
            let b = view.data();
            let data: Vec<f32> = match view.dtype() {
                Dtype::F32 => b
                    .chunks_exact(4)
                    .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
                    .collect(),
                Dtype::F64 => b
                    .chunks_exact(8)
                    .map(|c| {
                        f64::from_le_bytes([c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7]]) as f32
                    })
                    .collect(),
                Dtype::I64 => b
                    .chunks_exact(8)
                    .map(|c| {
                        i64::from_le_bytes([c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7]]) as f32
                    })
                    .collect(),
                Dtype::I32 => b
                    .chunks_exact(4)
                    .map(|c| i32::from_le_bytes([c[0], c[1], c[2], c[3]]) as f32)
                    .collect(),
                Dtype::U8 => b.iter().map(|&v| f32::from(v)).collect(),
                other => {
                    return Err(ParityError::Golden {
                        file,
                        reason: format!("{key}: unsupported dtype {other:?}"),
                    });
                }
            };
            tensors.insert(key, GoldenTensor { shape: view.shape().to_vec(), data });
        }
        let name = path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
        Ok(Self { name, tensors })
    }

    /// The tensor under `key`.
    pub fn get(&self, key: &str) -> Result<&GoldenTensor, ParityError> {
        self.tensors.get(key).ok_or_else(|| ParityError::Golden {
            file: self.name.clone(),
            reason: format!("missing key `{key}`"),
        })
    }

    /// All keys, sorted.
    pub fn keys(&self) -> impl Iterator<Item = &str> {
        self.tensors.keys().map(String::as_str)
    }

    /// The tensor under `key` on `device`, checked to have rank `D`.
    pub fn tensor<const D: usize>(
        &self,
        key: &str,
        device: &Device,
    ) -> Result<Tensor<D>, ParityError> {
        let t = self.get(key)?;
        let shape: [usize; D] = t.shape.clone().try_into().map_err(|_| ParityError::Golden {
            file: self.name.clone(),
            reason: format!("`{key}` has shape {:?}, expected rank {D}", t.shape),
        })?;
        Ok(Tensor::<1>::from_floats(t.data.as_slice(), device).reshape(shape))
    }
}
