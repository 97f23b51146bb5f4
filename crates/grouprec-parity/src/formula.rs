//! Formula weights (fixtures README, "Formula weights"): the deterministic stand-in for the
//! official full-model checkpoints, a function of each key's name and shape only.
//!
//! [`formula_state_dict`] writes them as a PyTorch-layout safetensors container under the
//! official keys, so tests and parity checks import them through exactly the path a real
//! checkpoint takes.

use std::path::Path;

use safetensors::Dtype;
use safetensors::tensor::TensorView;

use crate::ParityError;

/// One entry of a `*_keys.json` manifest: an official state-dict key.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ManifestEntry {
    /// Official key, e.g. `backbone.layer1.0.conv1.weight`.
    pub key: String,
    /// PyTorch shape.
    pub shape: Vec<usize>,
    /// PyTorch dtype name (`float32`, `int64`).
    pub dtype: String,
}

/// Reads a key manifest: a list `[{key, shape, dtype}, …]` (the GroupRec models') or an
/// object `{key: {shape, dtype}, …}` (YOLOX's; entries then come sorted by key).
pub fn read_manifest(path: &Path) -> Result<Vec<ManifestEntry>, ParityError> {
    let file = path.display().to_string();
    let bad = |reason: String| ParityError::Golden { file: file.clone(), reason };
    let text = std::fs::read_to_string(path)
        .map_err(|source| ParityError::Io { path: path.to_owned(), source })?;
    let json: serde_json::Value = serde_json::from_str(&text).map_err(|e| bad(e.to_string()))?;
    let entry = |key: &str, item: &serde_json::Value| -> Result<ManifestEntry, ParityError> {
        let shape = item["shape"]
            .as_array()
            .and_then(|dims| dims.iter().map(|d| d.as_u64().map(|d| d as usize)).collect())
            .ok_or_else(|| bad(format!("{key}: bad shape")))?;
        let dtype = item["dtype"].as_str().ok_or_else(|| bad(format!("{key}: no dtype")))?;
        Ok(ManifestEntry { key: key.to_owned(), shape, dtype: dtype.to_owned() })
    };
    match &json {
        serde_json::Value::Array(items) => items
            .iter()
            .map(|item| {
                let key = item["key"]
                    .as_str()
                    .ok_or_else(|| bad(format!("entry without key: {item}")))?;
                entry(key, item)
            })
            .collect(),
        serde_json::Value::Object(map) => map.iter().map(|(key, item)| entry(key, item)).collect(),
        _ => Err(bad("manifest is neither a JSON array nor an object".into())),
    }
}

/// FNV-1a, 32 bit.
pub fn fnv1a32(bytes: &[u8]) -> u32 {
    bytes.iter().fold(0x811C_9DC5u32, |h, &b| (h ^ u32::from(b)).wrapping_mul(0x0100_0193))
}

/// The uniform `u ∈ [0, 1)` of flat index `k` of a tensor whose key hashes to `h`:
/// splitmix64 of `(h << 32) ^ k`, top 24 bits.
pub fn formula_uniform(h: u32, k: u64) -> f64 {
    let mut z = (u64::from(h) << 32) ^ k;
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^= z >> 31;
    (z >> 40) as f64 / (1u64 << 24) as f64
}

/// The formula values of a float tensor, row-major in PyTorch layout.
pub fn formula_values(key: &str, shape: &[usize]) -> Vec<f32> {
    let h = fnv1a32(key.as_bytes());
    let n: usize = shape.iter().product();
    let value: Box<dyn Fn(f64) -> f64> = if key.ends_with("running_mean") {
        Box::new(|u| 0.1 * (2.0 * u - 1.0))
    } else if key.ends_with("running_var") {
        Box::new(|u| 0.5 + u)
    } else if shape.len() >= 2 {
        let fan_in: usize = shape[1..].iter().product();
        let bound = (3.0 / fan_in as f64).sqrt();
        Box::new(move |u| (2.0 * u - 1.0) * bound)
    } else if key.ends_with("weight") {
        Box::new(|u| 1.0 + 0.1 * (2.0 * u - 1.0))
    } else {
        Box::new(|u| 0.1 * (2.0 * u - 1.0))
    };
    (0..n as u64).map(|k| value(formula_uniform(h, k)) as f32).collect()
}

/// A safetensors container with the formula weights of `entries` under their official keys.
///
/// Int64 entries (BatchNorm's `num_batches_tracked`) are written as zeros, as a real
/// checkpoint carries them: the importer must accept and ignore them.
pub fn formula_state_dict<'a>(
    entries: impl IntoIterator<Item = &'a ManifestEntry>,
) -> Result<Vec<u8>, ParityError> {
    let bad = |reason: String| ParityError::Golden { file: "formula weights".into(), reason };
    let mut blobs: Vec<(String, Dtype, Vec<usize>, Vec<u8>)> = Vec::new();
    for e in entries {
        let n: usize = e.shape.iter().product();
        let (dtype, bytes) = match e.dtype.as_str() {
            "float32" => (
                Dtype::F32,
                formula_values(&e.key, &e.shape).iter().flat_map(|v| v.to_le_bytes()).collect(),
            ),
            "int64" => (Dtype::I64, vec![0u8; 8 * n]),
            other => return Err(bad(format!("{}: unsupported dtype {other}", e.key))),
        };
        blobs.push((e.key.clone(), dtype, e.shape.clone(), bytes));
    }
    let views = blobs
        .iter()
        .map(|(key, dtype, shape, bytes)| {
            TensorView::new(*dtype, shape.clone(), bytes)
                .map(|v| (key.clone(), v))
                .map_err(|e| bad(format!("{key}: {e}")))
        })
        .collect::<Result<Vec<_>, _>>()?;
    safetensors::serialize(views, None).map_err(|e| bad(e.to_string()))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Values from an independent Python re-implementation of the README formula.
    #[test]
    fn formula_matches_python() {
        assert_eq!(fnv1a32(b""), 0x811C_9DC5);
        assert_eq!(fnv1a32(b"a"), 0xE40C_292C);
        PYTHON_VALUES.iter().for_each(|(key, shape, k, expected)| {
            let v = formula_values(key, shape);
            assert_eq!(v[*k], *expected, "{key}[{k}]");
        });
    }

    #[rustfmt::skip]
    const PYTHON_VALUES: &[(&str, &[usize], usize, f32)] = &[
        ("backbone.conv1.weight", &[64, 3, 3, 3], 0, f32::from_bits(0x3b665b55)), // np.float32(0.0035149653)
        ("backbone.conv1.weight", &[64, 3, 3, 3], 1727, f32::from_bits(0xbdd2d040)), // np.float32(-0.10293627)
        ("backbone.bn1.weight", &[64], 5, f32::from_bits(0x3f804cd0)), // np.float32(1.0023441)
        ("backbone.bn1.bias", &[64], 63, f32::from_bits(0x3d310f76)), // np.float32(0.043227635)
        ("backbone.bn1.running_mean", &[64], 7, f32::from_bits(0x3dcc7cab)), // np.float32(0.09984716)
        ("backbone.bn1.running_var", &[64], 11, f32::from_bits(0x3f3f6681)), // np.float32(0.74765784)
        ("backbone.final_layer.0.bias", &[2048], 2047, f32::from_bits(0x3d05102a)), // np.float32(0.03248612)
        ("backbone.transition2.2.0.0.weight", &[192, 96, 3, 3], 123456, f32::from_bits(0xbd4a3463)), // np.float32(-0.049366366)
    ];
}
