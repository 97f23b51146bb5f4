//! `relation_head_weights.safetensors` from `relation_head_checkpoint.pkl`: the checkpoint's
//! network weights (its `model` dict without the `smpl.*` buffers the official code leaves in
//! every checkpoint), serialized without metadata as Python's `safetensors.torch.save_file`
//! does (the same Rust serializer: tensors by dtype alignment then name, header padded to 8).

use std::path::Path;

use grouprec_io::{CheckpointSpec, resolve};

use crate::ReferenceError;

/// Key, dtype (`None`: one safetensors has no name for), shape, bytes.
type Entry = (String, Option<safetensors::Dtype>, Vec<usize>, Vec<u8>);

/// The prefix of the body-model buffers the official checkpoints carry beside the weights.
const NOT_WEIGHTS: &str = "smpl.";

/// The bytes of `relation_head_weights.safetensors` rebuilt from the checkpoint at `checkpoint`.
pub fn relation_head_safetensors(checkpoint: &Path) -> Result<Vec<u8>, ReferenceError> {
    let error = |reason: String| ReferenceError::Source { path: checkpoint.to_owned(), reason };
    let resolved = resolve(&CheckpointSpec::new(checkpoint)).map_err(|e| error(e.to_string()))?;
    let mut tensors: Vec<Entry> = Vec::new();
    resolved
        .read_tensors(
            |_| true,
            |key, info, bytes| {
                if !key.starts_with(NOT_WEIGHTS) {
                    let entry =
                        (key.to_owned(), dtype(&info.dtype), info.shape.clone(), bytes.to_vec());
                    tensors.push(entry);
                }
                Ok(())
            },
        )
        .map_err(|e| error(e.to_string()))?;
    let views = tensors
        .iter()
        .map(|(key, dtype, shape, bytes)| {
            let dtype = dtype.ok_or_else(|| error(format!("`{key}`: unsupported dtype")))?;
            safetensors::tensor::TensorView::new(dtype, shape.clone(), bytes)
                .map(|view| (key.clone(), view))
                .map_err(|e| error(format!("`{key}`: {e}")))
        })
        .collect::<Result<Vec<_>, _>>()?;
    safetensors::serialize(views, None).map_err(|e| error(e.to_string()))
}

/// The safetensors dtype of a resolver dtype name (the same spelling).
fn dtype(name: &str) -> Option<safetensors::Dtype> {
    use safetensors::Dtype as D;
    Some(match name {
        "F64" => D::F64,
        "F32" => D::F32,
        "F16" => D::F16,
        "BF16" => D::BF16,
        "I64" => D::I64,
        "I32" => D::I32,
        "I16" => D::I16,
        "I8" => D::I8,
        "U8" => D::U8,
        "BOOL" => D::BOOL,
        _ => return None,
    })
}
