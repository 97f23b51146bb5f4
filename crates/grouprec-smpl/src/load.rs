//! Body-model files: the official `SMPL_NEUTRAL.pkl` (read natively, never executed), the
//! smplx-style `.npz`, the project's own safetensors layout, and `.npy` joint regressors.
//!
//! Every loader validates shapes and values and names the file and field in its errors.

use std::collections::HashMap;
use std::io::{Read, Seek};
use std::path::{Path, PathBuf};

use grouprec_pickle::Value;
use safetensors::{Dtype, SafeTensors};

use crate::data::{JointRegressor, NUM_POSE_BASIS, NUM_SMPL_JOINTS, SmplData};
use crate::error::SmplError;

/// A host array in row-major order, whatever layout it had on disk.
#[derive(Debug, Clone, PartialEq)]
pub struct HostArray {
    /// Dimensions.
    pub shape: Vec<usize>,
    /// Values, row-major.
    pub data: Vec<f64>,
}

/// The safetensors `format` metadata value of files written by [`save_safetensors`].
pub const SAFETENSORS_FORMAT: &str = "grouprec-smpl";

fn display(path: &Path) -> String {
    path.display().to_string()
}

fn io_error(path: &Path, source: std::io::Error) -> SmplError {
    SmplError::Io { path: path.to_owned(), source }
}

/// Reorders a column-major (Fortran) buffer into row-major order.
fn fortran_to_row_major<T: Copy>(data: &[T], shape: &[usize]) -> Vec<T> {
    if shape.len() < 2 {
        return data.to_vec();
    }
    // Column-major strides: the first index moves fastest.
    let mut strides = vec![1usize; shape.len()];
    for k in 1..shape.len() {
        strides[k] = strides[k - 1] * shape[k - 1];
    }
    let mut out = Vec::with_capacity(data.len());
    let mut index = vec![0usize; shape.len()];
    for _ in 0..data.len() {
        let offset: usize = index.iter().zip(&strides).map(|(i, s)| i * s).sum();
        out.push(data[offset]);
        // Advance the row-major multi-index (last index fastest).
        for k in (0..shape.len()).rev() {
            index[k] += 1;
            if index[k] < shape[k] {
                break;
            }
            index[k] = 0;
        }
    }
    out
}

/// Most bytes one `.npy` stream (a file, or an `.npz` member once inflated) may hold: 4 GiB,
/// far above any body model or dataset array (SMPL's `posedirs` is 34 MB), so that a hostile
/// stream cannot make the reader allocate without bound.
pub const NPY_MAX_BYTES: u64 = 4 << 30;

/// Reads one `.npy` stream (any numeric dtype, either byte order, either memory order) into
/// a row-major `f64` array. The stream may hold at most [`NPY_MAX_BYTES`].
pub fn read_npy(reader: impl Read, source: &str) -> Result<HostArray, SmplError> {
    read_npy_capped(reader, source, NPY_MAX_BYTES)
}

/// [`read_npy`] of a stream of at most `max_bytes`. The stream is read first (its real size
/// bounds the memory used), then the header's shape is checked against the data that follows
/// it, so a header declaring more elements than the file holds is an error, not an
/// allocation.
fn read_npy_capped(
    reader: impl Read,
    source: &str,
    max_bytes: u64,
) -> Result<HostArray, SmplError> {
    let format = |reason: String| SmplError::Format { file: source.to_owned(), reason };
    let mut bytes = Vec::new();
    reader
        .take(max_bytes.saturating_add(1))
        .read_to_end(&mut bytes)
        .map_err(|e| format(format!("unreadable: {e}")))?;
    if bytes.len() as u64 > max_bytes {
        return Err(format(format!(
            "more than {max_bytes} bytes (its declared size, or the limit of a .npy array)"
        )));
    }
    let data_start =
        check_npy_header(&bytes).map_err(|reason| format(format!("bad .npy header: {reason}")))?;
    let npy =
        npyz::NpyFile::new(&bytes[..]).map_err(|e| format(format!("bad .npy header: {e}")))?;
    let declared = npy.shape().iter().try_fold(1u64, |n, &d| n.checked_mul(d));
    let data_bytes = (bytes.len() - data_start) as u64;
    let item_bytes = npy.dtype().num_bytes().unwrap_or(usize::MAX) as u64;
    match declared.and_then(|n| n.checked_mul(item_bytes)) {
        Some(need) if need <= data_bytes => {}
        _ => {
            return Err(format(format!(
                "the header declares shape {:?} of {} ({} bytes of data), but the file holds \
                 {data_bytes} bytes after it (truncated or corrupt)",
                npy.shape(),
                npy.dtype().descr(),
                declared.map_or_else(
                    || "too many".to_owned(),
                    |n| (n as u128 * item_bytes as u128).to_string()
                ),
            )));
        }
    }
    let shape: Vec<usize> = npy.shape().iter().map(|&d| d as usize).collect();
    let fortran = npy.order() == npyz::Order::Fortran;
    let dtype = npy.dtype();
    let npyz::DType::Plain(ts) = &dtype else {
        return Err(format(format!("unsupported dtype {}", dtype.descr())));
    };
    let read_err = |e: std::io::Error| format(format!("truncated or unreadable data: {e}"));
    use npyz::TypeChar as C;
    let data: Vec<f64> = match (ts.type_char(), ts.size_field()) {
        (C::Float, 8) => npy.into_vec::<f64>().map_err(read_err)?,
        (C::Float, 4) => {
            npy.into_vec::<f32>().map_err(read_err)?.into_iter().map(f64::from).collect()
        }
        (C::Int, 8) => {
            npy.into_vec::<i64>().map_err(read_err)?.into_iter().map(|x| x as f64).collect()
        }
        (C::Int, 4) => {
            npy.into_vec::<i32>().map_err(read_err)?.into_iter().map(f64::from).collect()
        }
        (C::Uint, 8) => {
            npy.into_vec::<u64>().map_err(read_err)?.into_iter().map(|x| x as f64).collect()
        }
        (C::Uint, 4) => {
            npy.into_vec::<u32>().map_err(read_err)?.into_iter().map(f64::from).collect()
        }
        _ => return Err(format(format!("unsupported dtype {}", dtype.descr()))),
    };
    // `declared` fits (checked above), so the product cannot overflow.
    if data.len() as u64 != declared.unwrap_or(0) {
        return Err(format(format!("{} values for shape {shape:?}", data.len())));
    }
    let data = if fortran { fortran_to_row_major(&data, &shape) } else { data };
    Ok(HostArray { shape, data })
}

/// Validates a `.npy` header before npyz parses it and returns where the data starts. npyz
/// allocates the header length it reads (up to 4 GiB) before checking it against the file,
/// and multiplies the shape's dimensions unchecked (a panic in builds with overflow checks).
/// The header text is accepted only in the plain form numpy writes — `{'descr': '<f8',
/// 'fortran_order': False, 'shape': (2, 3), }`, decimal dimensions — so npyz reads exactly the
/// shape checked here.
fn check_npy_header(bytes: &[u8]) -> Result<usize, String> {
    let Some(rest) = bytes.strip_prefix(b"\x93NUMPY") else {
        return Err("no \\x93NUMPY magic (not a .npy file)".to_owned());
    };
    let (len, start): (Option<usize>, usize) = match rest.first() {
        Some(1) => (rest.get(2..4).map(|b| usize::from(u16::from_le_bytes([b[0], b[1]]))), 10),
        Some(2 | 3) => {
            (rest.get(2..6).map(|b| u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as usize), 12)
        }
        Some(v) => return Err(format!("unsupported format version {v}")),
        None => return Err("truncated".to_owned()),
    };
    let len = len.ok_or("truncated")?;
    let text = bytes
        .get(start..start.saturating_add(len))
        .ok_or_else(|| format!("header length {len} runs past the end of the file"))?;
    let text = std::str::from_utf8(text).map_err(|_| "header is not UTF-8".to_owned())?;
    let mut shape: Option<Vec<u64>> = None;
    let mut descr = false;
    let body = text
        .trim_end()
        .strip_prefix('{')
        .and_then(|t| t.strip_suffix('}'))
        .ok_or("header is not a dict")?;
    let mut rest = body.trim_start();
    while !rest.is_empty() {
        let (key, after) = quoted(rest).ok_or("a key is not a quoted string")?;
        let after = after.trim_start().strip_prefix(':').ok_or("a key has no value")?;
        let after = after.trim_start();
        let after = match key {
            "descr" => {
                // A type string; record dtypes (a list) are not numeric arrays.
                let (_, after) = quoted(after).ok_or("descr is not a type string")?;
                descr = true;
                after
            }
            "fortran_order" => ["True", "False"]
                .iter()
                .find_map(|b| after.strip_prefix(b))
                .ok_or("fortran_order is not True or False")?,
            "shape" => {
                let (dims, after) = after
                    .strip_prefix('(')
                    .and_then(|a| a.split_once(')'))
                    .ok_or("shape is not a tuple")?;
                let dims = dims
                    .split(',')
                    .map(str::trim)
                    .filter(|d| !d.is_empty())
                    .map(|d| {
                        d.bytes()
                            .all(|b| b.is_ascii_digit())
                            .then(|| d.parse::<u64>().ok())
                            .flatten()
                            .ok_or_else(|| format!("dimension {d:?} is not a 64-bit count"))
                    })
                    .collect::<Result<Vec<u64>, String>>()?;
                if shape.is_some() {
                    return Err("two shape entries".to_owned());
                }
                // Zero dimensions skipped: npyz's strides multiply the others even when one
                // dimension is 0 (found by fuzzing: `(0, 12318143054024161508, 2)`).
                let nonzero = dims.iter().filter(|&&d| d != 0);
                if nonzero.copied().try_fold(1u64, u64::checked_mul).is_none() {
                    return Err(format!("shape {dims:?} has more elements than 2^64"));
                }
                shape = Some(dims);
                after
            }
            _ => return Err(format!("unexpected entry {key:?}")),
        };
        let after = after.trim_start();
        rest = match after.strip_prefix(',') {
            Some(next) => next.trim_start(),
            None if after.is_empty() => after,
            None => return Err("entries are not separated by commas".to_owned()),
        };
    }
    if shape.is_none() || !descr {
        return Err("descr (a type string) and shape are required".to_owned());
    }
    Ok(start + len)
}

/// The text of a `'…'` or `"…"` string at the start of `s` (no escapes: numpy writes none)
/// and what follows it.
fn quoted(s: &str) -> Option<(&str, &str)> {
    let quote = s.chars().next().filter(|c| *c == '\'' || *c == '"')?;
    s[1..].split_once(quote)
}

/// Reads a `.npy` file.
pub fn read_npy_file(path: &Path) -> Result<HostArray, SmplError> {
    let file = std::fs::File::open(path).map_err(|e| io_error(path, e))?;
    read_npy(std::io::BufReader::new(file), &display(path))
}

/// Reads an extra joint regressor (e.g. `J_regressor_halpe.npy` 26×6890 float32,
/// `J_regressor_h36m.npy` 17×6890 float64 column-major).
pub fn load_regressor_npy(path: &Path, num_vertices: usize) -> Result<JointRegressor, SmplError> {
    let array = read_npy_file(path)?;
    let source = display(path);
    match array.shape[..] {
        [j, v] if v == num_vertices => JointRegressor::new(j, v, array.data, &source),
        _ => Err(SmplError::Shape {
            file: source,
            field: "regressor".to_owned(),
            expected: format!("[J, {num_vertices}]"),
            found: format!("{:?}", array.shape),
        }),
    }
}

/// The fields a body-model file must provide, as arrays, before assembly.
struct Fields {
    source: String,
    arrays: HashMap<&'static str, HostArray>,
}

impl Fields {
    fn take(&mut self, name: &'static str) -> Result<HostArray, SmplError> {
        self.arrays
            .remove(name)
            .ok_or_else(|| SmplError::Missing { file: self.source.clone(), field: name.to_owned() })
    }

    /// Assembles and validates [`SmplData`] from `v_template`, `shapedirs`, `posedirs`,
    /// `J_regressor`, `weights`, `kintree_table` (or `parents`) and `f`.
    fn into_smpl(mut self) -> Result<SmplData, SmplError> {
        let source = self.source.clone();
        let shape_err = |field: &str, expected: &str, found: &[usize]| SmplError::Shape {
            file: source.clone(),
            field: field.to_owned(),
            expected: expected.to_owned(),
            found: format!("{found:?}"),
        };
        let v_template = self.take("v_template")?;
        let [nv, 3] = v_template.shape[..] else {
            return Err(shape_err("v_template", "[V, 3]", &v_template.shape));
        };
        let shapedirs = self.take("shapedirs")?;
        let [v, 3, num_betas] = shapedirs.shape[..] else {
            return Err(shape_err("shapedirs", "[V, 3, S]", &shapedirs.shape));
        };
        if v != nv {
            return Err(shape_err("shapedirs", &format!("[{nv}, 3, S]"), &shapedirs.shape));
        }
        let posedirs = self.take("posedirs")?;
        if posedirs.shape != [nv, 3, NUM_POSE_BASIS] {
            return Err(shape_err("posedirs", &format!("[{nv}, 3, 207]"), &posedirs.shape));
        }
        let j_regressor = self.take("J_regressor")?;
        if j_regressor.shape != [NUM_SMPL_JOINTS, nv] {
            return Err(shape_err("J_regressor", &format!("[24, {nv}]"), &j_regressor.shape));
        }
        let weights = self.take("weights")?;
        if weights.shape != [nv, NUM_SMPL_JOINTS] {
            return Err(shape_err("weights", &format!("[{nv}, 24]"), &weights.shape));
        }
        let parents = match self.arrays.remove("parents") {
            Some(p) if p.shape == [NUM_SMPL_JOINTS] => p.data,
            Some(p) => return Err(shape_err("parents", "[24]", &p.shape)),
            None => {
                let kt = self.take("kintree_table")?;
                if kt.shape != [2, NUM_SMPL_JOINTS] {
                    return Err(shape_err("kintree_table", "[2, 24]", &kt.shape));
                }
                kt.data[..NUM_SMPL_JOINTS].to_vec()
            }
        };
        // The root's parent is stored as uint32 max (4294967295) in the official file.
        let parents: Vec<i64> = parents
            .iter()
            .map(|&p| if p >= u32::MAX as f64 || p < 0.0 { -1 } else { p as i64 })
            .collect();
        let f = self.take("f")?;
        let [_, 3] = f.shape[..] else {
            return Err(shape_err("f", "[F, 3]", &f.shape));
        };
        if f.data.iter().any(|&x| x < 0.0 || x.fract() != 0.0 || x >= nv as f64) {
            return Err(SmplError::Invalid {
                file: source.clone(),
                field: "f".to_owned(),
                reason: format!("face indices must be integers in 0..{nv}"),
            });
        }
        let faces =
            f.data.chunks_exact(3).map(|c| [c[0] as u32, c[1] as u32, c[2] as u32]).collect();
        let data = SmplData {
            v_template: v_template.data,
            shapedirs: shapedirs.data,
            posedirs: posedirs.data,
            j_regressor: j_regressor.data,
            weights: weights.data,
            parents,
            faces,
            num_vertices: nv,
            num_betas,
        };
        data.validate(&source)?;
        Ok(data)
    }
}

const MODEL_FIELDS: [&str; 7] =
    ["v_template", "shapedirs", "posedirs", "J_regressor", "weights", "kintree_table", "f"];

/// Converts one pickled field (ndarray, chumpy `Ch`, or scipy sparse matrix) to a host array.
fn pickle_field(value: &Value, field: &str, source: &str) -> Result<HostArray, SmplError> {
    if let Value::Sparse(sparse) = value {
        let data = sparse.to_dense_row_major().map_err(|e| SmplError::Invalid {
            file: source.to_owned(),
            field: field.to_owned(),
            reason: e.to_string(),
        })?;
        return Ok(HostArray { shape: sparse.shape.to_vec(), data });
    }
    let array = value.as_array().ok_or_else(|| SmplError::Invalid {
        file: source.to_owned(),
        field: field.to_owned(),
        reason: format!("expected an array, found {}", value.type_name()),
    })?;
    let data = array.to_f64_vec_row_major().map_err(|e| SmplError::Invalid {
        file: source.to_owned(),
        field: field.to_owned(),
        reason: e.to_string(),
    })?;
    Ok(HostArray { shape: array.shape.clone(), data })
}

/// Loads the official `SMPL_NEUTRAL.pkl` layout (Python-2 pickle with chumpy and scipy
/// objects) natively: the pickle is decoded by an allow-listed reader that never executes it.
pub fn load_pkl(path: &Path) -> Result<SmplData, SmplError> {
    let bytes = std::fs::read(path).map_err(|e| io_error(path, e))?;
    load_pkl_bytes(&bytes, &display(path))
}

/// [`load_pkl`] on bytes already in memory; `source` names them in errors.
pub fn load_pkl_bytes(bytes: &[u8], source: &str) -> Result<SmplData, SmplError> {
    let root = grouprec_pickle::from_bytes(bytes)
        .map_err(|e| SmplError::Format { file: source.to_owned(), reason: e.to_string() })?;
    if root.as_dict().is_none() {
        return Err(SmplError::Format {
            file: source.to_owned(),
            reason: format!("expected a dict at the top level, found {}", root.type_name()),
        });
    }
    let mut arrays = HashMap::new();
    for field in MODEL_FIELDS {
        if let Some(value) = root.get(field) {
            arrays.insert(field, pickle_field(value, field, source)?);
        }
    }
    Fields { source: source.to_owned(), arrays }.into_smpl()
}

fn npz_member<R: Read + Seek>(
    archive: &mut zip::ZipArchive<R>,
    name: &str,
    source: &str,
) -> Result<Option<HostArray>, SmplError> {
    let member = format!("{name}.npy");
    let file = match archive.by_name(&member) {
        Ok(f) => f,
        Err(zip::result::ZipError::FileNotFound) => return Ok(None),
        Err(e) => {
            return Err(SmplError::Format {
                file: source.to_owned(),
                reason: format!("{member}: {e}"),
            });
        }
    };
    // The member's declared uncompressed size bounds what is read (zip checks the CRC of what
    // it inflates, so a member cannot hold more than it declares), under the absolute cap.
    let declared = file.size();
    let source = format!("{source}:{member}");
    if declared > NPY_MAX_BYTES {
        return Err(SmplError::Format {
            file: source,
            reason: format!(
                "declares {declared} bytes uncompressed, over the {NPY_MAX_BYTES}-byte limit"
            ),
        });
    }
    read_npy_capped(file, &source, declared).map(Some)
}

/// Loads the smplx-style `.npz` layout (stored or deflated members; each member's dtype, shape
/// and `fortran_order` honoured).
pub fn load_npz(path: &Path) -> Result<SmplData, SmplError> {
    let file = std::fs::File::open(path).map_err(|e| io_error(path, e))?;
    let source = display(path);
    let mut archive = zip::ZipArchive::new(std::io::BufReader::new(file)).map_err(|e| {
        SmplError::Format { file: source.clone(), reason: format!("not a zip archive: {e}") }
    })?;
    let mut arrays = HashMap::new();
    for field in MODEL_FIELDS {
        if let Some(a) = npz_member(&mut archive, field, &source)? {
            arrays.insert(field, a);
        }
    }
    Fields { source, arrays }.into_smpl()
}

fn st_array(
    st: &SafeTensors<'_>,
    name: &'static str,
    source: &str,
) -> Result<Option<HostArray>, SmplError> {
    let view = match st.tensor(name) {
        Ok(v) => v,
        Err(safetensors::SafeTensorError::TensorNotFound(_)) => return Ok(None),
        Err(e) => {
            return Err(SmplError::Format {
                file: source.to_owned(),
                reason: format!("{name}: {e}"),
            });
        }
    };
    let bytes = view.data();
    let data: Vec<f64> = match view.dtype() {
        Dtype::F64 => bytes
            .chunks_exact(8)
            .map(|c| f64::from_le_bytes(c.try_into().unwrap_or([0; 8])))
            .collect(),
        Dtype::F32 => bytes
            .chunks_exact(4)
            .map(|c| f32::from_le_bytes(c.try_into().unwrap_or([0; 4])) as f64)
            .collect(),
        Dtype::I64 => bytes
            .chunks_exact(8)
            .map(|c| i64::from_le_bytes(c.try_into().unwrap_or([0; 8])) as f64)
            .collect(),
        Dtype::I32 => bytes
            .chunks_exact(4)
            .map(|c| i32::from_le_bytes(c.try_into().unwrap_or([0; 4])) as f64)
            .collect(),
        other => {
            return Err(SmplError::Invalid {
                file: source.to_owned(),
                field: name.to_owned(),
                reason: format!("unsupported dtype {other:?}"),
            });
        }
    };
    Ok(Some(HostArray { shape: view.shape().to_vec(), data }))
}

/// Loads the project's own safetensors layout (written by [`save_safetensors`]), with the
/// extra regressors stored in it, if any.
pub fn load_safetensors(path: &Path) -> Result<crate::BodyModel, SmplError> {
    let bytes = std::fs::read(path).map_err(|e| io_error(path, e))?;
    let source = display(path);
    let st = SafeTensors::deserialize(&bytes)
        .map_err(|e| SmplError::Format { file: source.clone(), reason: e.to_string() })?;
    let mut arrays = HashMap::new();
    for field in ["v_template", "shapedirs", "posedirs", "J_regressor", "weights", "parents", "f"] {
        if let Some(a) = st_array(&st, field, &source)? {
            arrays.insert(field, a);
        }
    }
    let data = Fields { source: source.clone(), arrays }.into_smpl()?;
    let nv = data.num_vertices;
    let regressor = |name: &'static str| -> Result<Option<JointRegressor>, SmplError> {
        match st_array(&st, name, &source)? {
            None => Ok(None),
            Some(HostArray { shape, data }) => match shape[..] {
                [j, v] if v == nv => JointRegressor::new(j, v, data, &source).map(Some),
                _ => Err(SmplError::Shape {
                    file: source.clone(),
                    field: name.to_owned(),
                    expected: format!("[J, {nv}]"),
                    found: format!("{shape:?}"),
                }),
            },
        }
    };
    Ok(crate::BodyModel {
        halpe: regressor("J_regressor_halpe")?,
        h36m: regressor("J_regressor_h36m")?,
        data,
    })
}

/// Writes a body model in the project's safetensors layout (f64 arrays, lossless), atomically:
/// the bytes go to a temporary file in the same directory, which is then renamed.
pub fn save_safetensors(model: &crate::BodyModel, path: &Path) -> Result<(), SmplError> {
    let d = &model.data;
    let (nv, ns) = (d.num_vertices, d.num_betas);
    let f64_bytes = |x: &[f64]| x.iter().flat_map(|v| v.to_le_bytes()).collect::<Vec<u8>>();
    let i64_bytes = |x: &[i64]| x.iter().flat_map(|v| v.to_le_bytes()).collect::<Vec<u8>>();
    let faces: Vec<i64> = d.faces.iter().flatten().map(|&i| i64::from(i)).collect();
    let mut entries: Vec<(String, Dtype, Vec<usize>, Vec<u8>)> = vec![
        ("v_template".into(), Dtype::F64, vec![nv, 3], f64_bytes(&d.v_template)),
        ("shapedirs".into(), Dtype::F64, vec![nv, 3, ns], f64_bytes(&d.shapedirs)),
        ("posedirs".into(), Dtype::F64, vec![nv, 3, NUM_POSE_BASIS], f64_bytes(&d.posedirs)),
        ("J_regressor".into(), Dtype::F64, vec![NUM_SMPL_JOINTS, nv], f64_bytes(&d.j_regressor)),
        ("weights".into(), Dtype::F64, vec![nv, NUM_SMPL_JOINTS], f64_bytes(&d.weights)),
        ("parents".into(), Dtype::I64, vec![NUM_SMPL_JOINTS], i64_bytes(&d.parents)),
        ("f".into(), Dtype::I64, vec![d.faces.len(), 3], i64_bytes(&faces)),
    ];
    for (name, r) in [("J_regressor_halpe", &model.halpe), ("J_regressor_h36m", &model.h36m)] {
        if let Some(r) = r {
            entries.push((
                name.into(),
                Dtype::F64,
                vec![r.num_joints, r.num_vertices],
                f64_bytes(&r.weights),
            ));
        }
    }
    let source = display(path);
    let views = entries
        .iter()
        .map(|(name, dtype, shape, bytes)| {
            safetensors::tensor::TensorView::new(*dtype, shape.clone(), bytes)
                .map(|v| (name.clone(), v))
                .map_err(|e| SmplError::Format { file: source.clone(), reason: e.to_string() })
        })
        .collect::<Result<Vec<_>, _>>()?;
    let metadata = HashMap::from([("format".to_owned(), SAFETENSORS_FORMAT.to_owned())]);
    let bytes = safetensors::serialize(views, Some(metadata))
        .map_err(|e| SmplError::Format { file: source.clone(), reason: e.to_string() })?;
    write_atomic(path, &bytes)
}

/// Writes `bytes` to `path` through a temporary sibling file and a rename, so a crash never
/// leaves a half-written file under the final name.
fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), SmplError> {
    grouprec_io::write_atomic(path, bytes).map_err(|e| io_error(&e.path, e.source))
}

/// Loads a body model by file extension: `.pkl`, `.npz` or `.safetensors`.
pub fn load_body_model(path: &Path) -> Result<crate::BodyModel, SmplError> {
    let ext = path.extension().and_then(|e| e.to_str()).unwrap_or("").to_ascii_lowercase();
    let data = match ext.as_str() {
        "pkl" => load_pkl(path)?,
        "npz" => load_npz(path)?,
        "safetensors" => return load_safetensors(path),
        _ => {
            return Err(SmplError::Format {
                file: display(path),
                reason: "unknown body-model format (expected .pkl, .npz or .safetensors)"
                    .to_owned(),
            });
        }
    };
    Ok(crate::BodyModel { data, halpe: None, h36m: None })
}

/// The name reports print for the bundled surrogate.
pub const SURROGATE_NAME: &str = "surrogate (licence-free; not SMPL)";

/// Where a body model comes from: a file (`.pkl` as distributed, `.npz`, `.safetensors`) with
/// optional extra regressors, or — no file — the bundled surrogate, which has its own.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct BodyModelSpec {
    /// The body-model file; `None` = the surrogate.
    pub body_model: Option<PathBuf>,
    /// `J_regressor_halpe.npy`, replacing the file's Halpe-26 regressor (or giving it one).
    pub halpe: Option<PathBuf>,
    /// `J_regressor_h36m.npy`, replacing the file's H36M-17 regressor (or giving it one).
    pub h36m: Option<PathBuf>,
}

impl BodyModelSpec {
    /// The name every report prints: the file, or [`SURROGATE_NAME`].
    pub fn name(&self) -> String {
        self.body_model.as_ref().map_or(SURROGATE_NAME.to_owned(), |p| display(p))
    }

    /// Loads the body model and its regressors. A regressor without a body-model file is
    /// refused rather than ignored: the surrogate's regressors belong to its own mesh.
    pub fn load(&self) -> Result<crate::BodyModel, SmplError> {
        let Some(path) = &self.body_model else {
            if self.halpe.is_some() || self.h36m.is_some() {
                return Err(SmplError::Options(
                    "a regressor was given without a body model file (the surrogate has its own)"
                        .to_owned(),
                ));
            }
            return Ok(crate::BodyModel::surrogate());
        };
        let mut body = load_body_model(path)?;
        let nv = body.data.num_vertices;
        if let Some(p) = &self.halpe {
            body.halpe = Some(load_regressor_npy(p, nv)?);
        }
        if let Some(p) = &self.h36m {
            body.h36m = Some(load_regressor_npy(p, nv)?);
        }
        Ok(body)
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    /// A version-1 `.npy` with `header` (padded as numpy pads it) and `data`.
    fn npy_bytes(header: &str, data: &[u8]) -> Vec<u8> {
        let mut text = header.to_owned();
        while !(10 + text.len() + 1).is_multiple_of(64) {
            text.push(' ');
        }
        text.push('\n');
        let mut out = b"\x93NUMPY\x01\x00".to_vec();
        out.extend((text.len() as u16).to_le_bytes());
        out.extend(text.as_bytes());
        out.extend(data);
        out
    }

    fn npy_error(bytes: &[u8]) -> String {
        match read_npy(bytes, "x.npy") {
            Ok(a) => panic!("read {a:?}"),
            Err(e) => e.to_string(),
        }
    }

    #[test]
    fn npy_in_numpy_form_reads_in_either_order() {
        let data: Vec<u8> =
            [1.0f64, 2.0, 3.0, 4.0, 5.0, 6.0].iter().flat_map(|v| v.to_le_bytes()).collect();
        let a = read_npy(
            &npy_bytes("{'descr': '<f8', 'fortran_order': True, 'shape': (2, 3), }", &data)[..],
            "x.npy",
        )
        .unwrap();
        assert_eq!(a.shape, [2, 3]);
        assert_eq!(a.data, [1.0, 3.0, 5.0, 2.0, 4.0, 6.0]);
        let scalar = read_npy(
            &npy_bytes(
                "{\"descr\": \"<f4\", \"shape\": (), \"fortran_order\": False}",
                &2.5f32.to_le_bytes(),
            )[..],
            "x.npy",
        )
        .unwrap();
        assert_eq!((scalar.shape, scalar.data), (vec![], vec![2.5]));
    }

    /// A 100-byte file whose header declares 8 TB of data is refused before anything is
    /// allocated, naming the file and both sizes.
    #[test]
    fn npy_declaring_more_data_than_it_holds_is_refused() {
        let bytes = npy_bytes(
            "{'descr': '<f8', 'fortran_order': False, 'shape': (1000000, 1000000), }",
            &[0; 16],
        );
        let e = npy_error(&bytes);
        assert!(
            e.contains("x.npy")
                && e.contains("8000000000000 bytes")
                && e.contains("holds 16 bytes"),
            "{e}"
        );
        // One element short.
        let e = npy_error(&npy_bytes(
            "{'descr': '<f8', 'fortran_order': False, 'shape': (3,), }",
            &[0; 16],
        ));
        assert!(e.contains("24 bytes") && e.contains("holds 16"), "{e}");
    }

    #[test]
    fn npy_header_overflows_and_lies_are_errors_not_panics() {
        // Dimensions whose product overflows 64 bits (npyz would multiply unchecked).
        let e = npy_error(&npy_bytes(
            "{'descr': '<f8', 'fortran_order': False, 'shape': (4294967296, 4294967296), }",
            &[],
        ));
        assert!(e.contains("more elements than 2^64"), "{e}");
        // ... even when another dimension is 0 (npyz's strides multiply them all).
        let e = npy_error(&npy_bytes(
            "{'descr': '>u2', 'fortran_order': False, 'shape': (0, 12318143054024161508, 2), }",
            &[],
        ));
        assert!(e.contains("more elements than 2^64"), "{e}");
        // A version-2 header length of 4 GiB in a 12-byte file (npyz would allocate it).
        let e = npy_error(b"\x93NUMPY\x02\x00\xff\xff\xff\xff");
        assert!(e.contains("header length 4294967295 runs past the end"), "{e}");
        for (header, reason) in [
            ("{'descr': '<f8', 'fortran_order': False, 'shape': (-1,), }", "is not a 64-bit count"),
            (
                "{'descr': '<f8', 'fortran_order': False, 'shape': (0x10,), }",
                "is not a 64-bit count",
            ),
            (
                "{'descr': [('a', '<f8')], 'fortran_order': False, 'shape': (1,), }",
                "not a type string",
            ),
            ("{'descr': '<f8', 'shape': (1,), 'shape': (2,)}", "two shape entries"),
            ("{'descr': '<f8', 'fortran_order': False}", "are required"),
            ("['descr']", "not a dict"),
        ] {
            let e = npy_error(&npy_bytes(header, &[0; 64]));
            assert!(e.contains(reason), "{header}: {e}");
        }
        assert!(npy_error(b"PK\x03\x04").contains("magic"));
    }

    #[test]
    fn fortran_reorder_matches_transpose() {
        // A 2×3 matrix [[1,2,3],[4,5,6]] stored column-major is 1,4,2,5,3,6.
        let col_major = [1.0, 4.0, 2.0, 5.0, 3.0, 6.0];
        assert_eq!(fortran_to_row_major(&col_major, &[2, 3]), vec![1.0, 2.0, 3.0, 4.0, 5.0, 6.0]);
        // 2×2×2: element (i,j,k) at i + 2j + 4k.
        let data: Vec<f64> = (0..8).map(f64::from).collect();
        let rm = fortran_to_row_major(&data, &[2, 2, 2]);
        assert_eq!(rm, vec![0.0, 4.0, 2.0, 6.0, 1.0, 5.0, 3.0, 7.0]);
    }

    #[test]
    fn a_body_model_spec_loads_the_file_with_its_regressors_or_the_surrogate() {
        let surrogate = BodyModelSpec::default();
        assert_eq!(surrogate.name(), SURROGATE_NAME);
        let body = surrogate.load().unwrap();
        assert!(body.halpe.is_some() && body.h36m.is_some());
        let stray = BodyModelSpec { halpe: Some("J_regressor_halpe.npy".into()), ..surrogate };
        let err = stray.load().unwrap_err().to_string();
        assert!(err.contains("without a body model file"), "{err}");
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tests/fixtures/reference");
        let spec = BodyModelSpec {
            body_model: Some(dir.join("smpl_synthetic.npz")),
            halpe: Some(dir.join("J_regressor_halpe.npy")),
            h36m: None,
        };
        let body = spec.load().unwrap();
        assert_eq!(body.data.num_vertices, 6890);
        assert_eq!(body.halpe.as_ref().map(|r| r.num_joints), Some(26));
        assert!(body.h36m.is_none());
        assert!(spec.name().ends_with("smpl_synthetic.npz"));
        // A missing file is named once, by the loader.
        let missing = BodyModelSpec { body_model: Some(dir.join("nope.npz")), ..spec };
        let err = missing.load().unwrap_err().to_string();
        assert_eq!(err.matches("nope.npz").count(), 1, "{err}");
    }
}
