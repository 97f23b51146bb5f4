//! `smpl_synthetic.pkl` from `smpl_synthetic.npz`: the synthetic model in the layout of the
//! distributed `SMPL_NEUTRAL.pkl`, in the exact bytes Python 3 wrote for it (protocol 2, C
//! `_pickle` memo, numpy's shared dtype objects, one object for the regressor and its prior
//! and for the weights and theirs).

use std::io::Read;
use std::path::Path;

use grouprec_pickle::write::{DtypeFlags, Memo, Numpy, Py, Reduce, to_bytes};

use crate::ReferenceError;

/// One `.npy` member: shape, Fortran order, raw little-endian bytes in file order.
struct Member {
    shape: Vec<usize>,
    fortran: bool,
    bytes: Vec<u8>,
}

impl Member {
    fn f64s(&self) -> Vec<f64> {
        self.bytes
            .chunks_exact(8)
            .map(|c| f64::from_le_bytes([c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7]]))
            .collect()
    }

    fn i64s(&self) -> Vec<i64> {
        self.bytes
            .chunks_exact(8)
            .map(|c| i64::from_le_bytes([c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7]]))
            .collect()
    }
}

fn source_error(path: &Path, reason: impl std::fmt::Display) -> ReferenceError {
    ReferenceError::Source { path: path.to_owned(), reason: reason.to_string() }
}

fn read_member(
    archive: &mut zip::ZipArchive<std::fs::File>,
    path: &Path,
    name: &str,
    typestr: &str,
) -> Result<Member, ReferenceError> {
    let mut bytes = Vec::new();
    archive
        .by_name(&format!("{name}.npy"))
        .map_err(|e| source_error(path, format!("{name}.npy: {e}")))?
        .read_to_end(&mut bytes)
        .map_err(|e| source_error(path, format!("{name}.npy: {e}")))?;
    let npy = npyz::NpyFile::new(&bytes[..]).map_err(|e| source_error(path, e))?;
    let npyz::DType::Plain(ts) = npy.dtype() else {
        return Err(source_error(path, format!("{name}: not a plain dtype")));
    };
    if ts.to_string() != format!("<{typestr}") {
        return Err(source_error(path, format!("{name}: dtype {ts}, expected <{typestr}")));
    }
    let shape: Vec<usize> = npy.shape().iter().map(|&d| d as usize).collect();
    let fortran = npy.order() == npyz::Order::Fortran;
    let len = shape.iter().product::<usize>() * 8;
    let data = bytes.get(bytes.len().saturating_sub(len)..).unwrap_or_default().to_vec();
    if data.len() != len {
        return Err(source_error(path, format!("{name}: shorter than its shape {shape:?}")));
    }
    Ok(Member { shape, fortran, bytes: data })
}

/// The bytes of `smpl_synthetic.pkl` rebuilt from the `.npz` at `npz`.
///
/// What the `.npz` lacks is what the pickle derives or fixes: `J` (the regressor applied to
/// the template, summed in CSC order as scipy's sparse product does), the CSC form of the
/// dense column-major `J_regressor`, `f` as uint32, the strings and chumpy's bookkeeping.
pub fn smpl_pkl(npz: &Path) -> Result<Vec<u8>, ReferenceError> {
    let file = std::fs::File::open(npz)
        .map_err(|source| ReferenceError::Io { path: npz.to_owned(), source })?;
    let mut archive = zip::ZipArchive::new(file).map_err(|e| source_error(npz, e))?;
    let mut member = |name: &str, typestr: &str| read_member(&mut archive, npz, name, typestr);
    let v_template = member("v_template", "f8")?;
    let shapedirs = member("shapedirs", "f8")?;
    let posedirs = member("posedirs", "f8")?;
    let regressor = member("J_regressor", "f8")?;
    let weights = member("weights", "f8")?;
    let kintree = member("kintree_table", "i8")?;
    let faces = member("f", "i8")?;
    for (m, name) in [(&v_template, "v_template"), (&shapedirs, "shapedirs")]
        .into_iter()
        .chain([(&posedirs, "posedirs"), (&weights, "weights"), (&kintree, "kintree_table")])
        .chain([(&faces, "f")])
    {
        if m.fortran {
            return Err(source_error(npz, format!("{name}: expected C order")));
        }
    }
    let [joints, vertices] = regressor.shape[..] else {
        return Err(source_error(npz, "J_regressor is not 2-D"));
    };
    if !regressor.fortran || v_template.shape != [vertices, 3] {
        return Err(source_error(npz, "J_regressor must be column-major (joints, vertices)"));
    }

    // Dense column-major → CSC: each column's non-zeros, rows ascending.
    let dense = regressor.f64s();
    let (mut data, mut indices, mut indptr) = (Vec::new(), Vec::new(), vec![0i32]);
    for column in dense.chunks_exact(joints) {
        for (row, &value) in column.iter().enumerate() {
            if value != 0.0 {
                data.push(value);
                indices.push(row as i32);
            }
        }
        indptr.push(data.len() as i32);
    }
    // J = J_regressor · v_template, accumulated column by column as scipy's CSC product does.
    let template = v_template.f64s();
    let mut joint_positions = vec![0.0f64; joints * 3];
    for column in 0..vertices {
        for k in indptr[column] as usize..indptr[column + 1] as usize {
            let row = indices[k] as usize;
            for axis in 0..3 {
                joint_positions[row * 3 + axis] += data[k] * template[column * 3 + axis];
            }
        }
    }
    let faces: Vec<u32> = faces
        .i64s()
        .into_iter()
        .map(u32::try_from)
        .collect::<Result<_, _>>()
        .map_err(|_| source_error(npz, "f: a vertex index outside uint32"))?;

    let mut np = Numpy::new(DtypeFlags::Bools);
    let le = |values: &[i32]| values.iter().flat_map(|v| v.to_le_bytes()).collect::<Vec<u8>>();
    let csc_state = vec![
        (Py::str("_shape"), Py::Tuple(vec![Py::Int(joints as i64), Py::Int(vertices as i64)])),
        (Py::str("maxprint"), Py::Int(50)),
        (Py::str("indptr"), np.array("i4", &[indptr.len()], false, le(&indptr))),
        (Py::str("indices"), np.array("i4", &[indices.len()], false, le(&indices))),
        (Py::str("data"), np.f64_array(&[data.len()], &data)),
        (Py::str("_has_canonical_format"), Py::Bool(true)),
        (Py::str("_has_sorted_indices"), Py::Bool(true)),
    ];
    let regressor = Py::shared(
        Reduce::new_object(Py::global("scipy.sparse.csc", "csc_matrix"), vec![])
            .with_state(Py::Dict(csc_state))
            .into_py(),
    );
    let faces = np.array(
        "u4",
        &[faces.len() / 3, 3],
        false,
        faces.iter().flat_map(|v| v.to_le_bytes()).collect(),
    );
    let kintree = np.array("i8", &kintree.shape, false, kintree.bytes);
    let joint_positions = np.f64_array(&[joints, 3], &joint_positions);
    let weights = Py::shared(np.array("f8", &weights.shape, false, weights.bytes));
    let posedirs = np.array("f8", &posedirs.shape, false, posedirs.bytes);
    let v_template = np.array("f8", &v_template.shape, false, v_template.bytes);
    let chumpy_state = vec![
        (Py::str("x"), np.array("f8", &shapedirs.shape, false, shapedirs.bytes)),
        (
            Py::str("_dirty_vars"),
            Reduce::call(Py::global("__builtin__", "set"), vec![Py::List(vec![])]).into_py(),
        ),
        (Py::str("_itr"), Py::None),
        (Py::str("_depends_on_deps"), Py::Dict(vec![])),
        (Py::str("_make_dense"), Py::Bool(false)),
        (Py::str("_make_sparse"), Py::Bool(false)),
    ];
    let shapedirs = Reduce::new_object(Py::global("chumpy.ch", "Ch"), vec![])
        .with_state(Py::Dict(chumpy_state))
        .into_py();
    let model = Py::Dict(vec![
        (Py::str("J_regressor_prior"), regressor.clone()),
        (Py::str("f"), faces),
        (Py::str("J_regressor"), regressor),
        (Py::str("kintree_table"), kintree),
        (Py::str("J"), joint_positions),
        (Py::str("weights_prior"), weights.clone()),
        (Py::str("weights"), weights),
        (Py::str("posedirs"), posedirs),
        (Py::str("bs_style"), Py::str("lbs")),
        (Py::str("v_template"), v_template),
        (Py::str("shapedirs"), shapedirs),
        (Py::str("bs_type"), Py::str("lrotmin")),
    ]);
    to_bytes(&model, Memo::Python).map_err(|e| source_error(npz, e))
}
