//! Small shared decoders: numbers out of pickle values, JSON documents and `.npy` arrays, each
//! failing with a [`DataError`] that names the file, the record and the field.

use std::path::Path;

use grouprec_pickle::Value;

use crate::DataError;

/// A row-major array of numbers with its shape.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Numbers {
    pub shape: Vec<usize>,
    pub data: Vec<f64>,
}

/// The numbers of a pickle value: an ndarray, a numpy scalar, an int or float, or (nested,
/// rectangular) lists and tuples of those. `None` for anything else.
pub(crate) fn pickle_numbers(value: &Value) -> Option<Numbers> {
    if let Some(x) = value.as_f64() {
        return Some(Numbers { shape: vec![], data: vec![x] });
    }
    if let Some(a) = value.as_array() {
        return Some(Numbers { shape: a.shape().to_vec(), data: a.to_f64_vec_row_major().ok()? });
    }
    let items = value.as_list()?;
    let mut data = Vec::new();
    let mut inner: Option<Vec<usize>> = None;
    for item in items {
        let n = pickle_numbers(item)?;
        match &inner {
            Some(shape) if *shape != n.shape => return None,
            Some(_) => {}
            None => inner = Some(n.shape.clone()),
        }
        data.extend(n.data);
    }
    let mut shape = vec![items.len()];
    shape.extend(inner.unwrap_or_default());
    Some(Numbers { shape, data })
}

/// Reads and parses a JSON file.
pub(crate) fn read_json(path: &Path) -> Result<serde_json::Value, DataError> {
    let bytes = std::fs::read(path).map_err(|e| DataError::io(path, e))?;
    serde_json::from_slice(&bytes)
        .map_err(|source| DataError::Json { path: path.to_owned(), source })
}

/// The numbers of a JSON value: a number, or (nested) arrays of numbers, flattened row-major.
/// `null` inside is refused (`None`).
pub(crate) fn json_numbers(value: &serde_json::Value) -> Option<Vec<f64>> {
    match value {
        serde_json::Value::Number(n) => Some(vec![n.as_f64()?]),
        serde_json::Value::Array(items) => {
            let mut out = Vec::with_capacity(items.len());
            for item in items {
                out.extend(json_numbers(item)?);
            }
            Some(out)
        }
        _ => None,
    }
}

/// A JSON object's field as exactly `n` numbers.
pub(crate) fn json_fixed<const N: usize>(
    file: &Path,
    record: &dyn std::fmt::Display,
    object: &serde_json::Value,
    field: &str,
) -> Result<[f64; N], DataError> {
    let value =
        object.get(field).ok_or_else(|| DataError::field(file, record, field, "missing"))?;
    let numbers = json_numbers(value).ok_or_else(|| {
        DataError::field(file, record, field, format!("expected numbers, found {value}"))
    })?;
    numbers.try_into().map_err(|v: Vec<f64>| {
        DataError::field(file, record, field, format!("expected {N} numbers, found {}", v.len()))
    })
}

/// A JSON object's optional field as exactly `N` numbers: `None` when missing or `null`.
pub(crate) fn json_fixed_opt<const N: usize>(
    file: &Path,
    record: &dyn std::fmt::Display,
    object: &serde_json::Value,
    field: &str,
) -> Result<Option<[f64; N]>, DataError> {
    match object.get(field) {
        None | Some(serde_json::Value::Null) => Ok(None),
        Some(_) => json_fixed::<N>(file, record, object, field).map(Some),
    }
}

/// Reads a `.npy` file (any numeric dtype, either byte or memory order) into row-major `f64`.
pub(crate) fn read_npy(path: &Path) -> Result<Numbers, DataError> {
    let array = grouprec_smpl::load::read_npy_file(path)
        .map_err(|e| DataError::field(path, "array", "npy", e))?;
    Ok(Numbers { shape: array.shape, data: array.data })
}

/// `path` relative to `root` unless it is absolute.
pub(crate) fn join(root: &Path, path: &str) -> std::path::PathBuf {
    let p = Path::new(path);
    if p.is_absolute() { p.to_owned() } else { root.join(p) }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nested_lists_and_scalars_become_numbers() {
        let v = Value::List(vec![
            Value::Tuple(vec![Value::Int(1), Value::Float(2.5)]),
            Value::List(vec![Value::Float(-1.0), Value::Int(4)]),
        ]);
        let n = pickle_numbers(&v).expect("numbers");
        assert_eq!(n.shape, [2, 2]);
        assert_eq!(n.data, [1.0, 2.5, -1.0, 4.0]);
        // Ragged lists and strings are not numbers.
        let ragged = Value::List(vec![
            Value::List(vec![Value::Int(1)]),
            Value::List(vec![Value::Int(1), Value::Int(2)]),
        ]);
        assert!(pickle_numbers(&ragged).is_none());
        assert!(pickle_numbers(&Value::Str("x".into())).is_none());
        let json: serde_json::Value = serde_json::from_str("[[1, 2.0], [3, null]]").expect("json");
        assert_eq!(json_numbers(&json), None);
        let json: serde_json::Value = serde_json::from_str("[[1, 2.0], [3, 4]]").expect("json");
        assert_eq!(json_numbers(&json), Some(vec![1.0, 2.0, 3.0, 4.0]));
    }
}
