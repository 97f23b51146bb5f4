//! The synthetic SMPL model file, which has the exact on-disk layout of the official
//! `SMPL_NEUTRAL.pkl` (protocol 2, chumpy `Ch` shapedirs, scipy CSC regressors, numpy arrays
//! through `_reconstruct` with latin-1 `_codecs.encode` data).
//!
//! Expected numbers were computed in Python 3.11 / numpy 2.4 by loading the file with an
//! `Unpickler` whose `find_class` stubs the scipy/chumpy classes (their `__setstate__` keeps
//! the state dict), with `encoding='latin1'`:
//! `float(a.ravel()[i])` for elements (printed with `repr`, so exact), `math.fsum(a.ravel())`
//! for sums.

mod common;

use std::sync::OnceLock;

use grouprec_pickle::{ArrayData, Dtype, NdArray, PickleError, SparseFormat, Value};

const FIXTURE: &str = "smpl_synthetic.pkl";

fn model() -> &'static Value {
    static MODEL: OnceLock<Value> = OnceLock::new();
    MODEL.get_or_init(|| {
        let path = common::fixture_path(FIXTURE);
        grouprec_pickle::from_file(&path).unwrap_or_else(|e| panic!("{e}"))
    })
}

fn array(key: &str) -> &'static NdArray {
    let value = model().get(key).unwrap_or_else(|| panic!("no key {key}"));
    value.as_array().unwrap_or_else(|| panic!("{key} is a {}", value.type_name()))
}

fn assert_close(actual: f64, expected: f64, what: &str) {
    let tolerance = 1e-12 * expected.abs().max(1.0);
    assert!((actual - expected).abs() <= tolerance, "{what}: {actual} vs {expected}");
}

#[test]
fn top_level_keys_in_pickle_order() {
    let keys: Vec<&str> = model()
        .as_dict()
        .expect("a dict")
        .iter()
        .map(|(k, _)| k.as_str().expect("str keys"))
        .collect();
    // list(d.keys()) in Python.
    let expected = [
        "J_regressor_prior",
        "f",
        "J_regressor",
        "kintree_table",
        "J",
        "weights_prior",
        "weights",
        "posedirs",
        "bs_style",
        "v_template",
        "shapedirs",
        "bs_type",
    ];
    assert_eq!(keys, expected);
}

#[test]
fn every_key_has_its_type_shape_and_dtype() {
    let model = model();
    let dense = [
        ("v_template", Dtype::F64, vec![6890, 3]),
        ("posedirs", Dtype::F64, vec![6890, 3, 207]),
        ("weights", Dtype::F64, vec![6890, 24]),
        ("weights_prior", Dtype::F64, vec![6890, 24]),
        ("J", Dtype::F64, vec![24, 3]),
        ("f", Dtype::U32, vec![13776, 3]),
        ("kintree_table", Dtype::I64, vec![2, 24]),
    ];
    for (key, dtype, shape) in dense {
        let value = model.get(key).expect(key);
        let Value::Array(a) = value else { panic!("{key} is a {}", value.type_name()) };
        assert_eq!((a.dtype, a.shape()), (dtype, shape.as_slice()), "{key}");
        assert!(!a.fortran_order, "{key}");
        a.check().expect(key);
    }
    let shapedirs = model.get("shapedirs").expect("shapedirs");
    let Value::Chumpy(x) = shapedirs else { panic!("shapedirs is a {}", shapedirs.type_name()) };
    assert_eq!((x.dtype, x.shape()), (Dtype::F64, &[6890, 3, 10][..]));
    assert_eq!(shapedirs.type_name(), "chumpy Ch ndarray float64 (6890, 3, 10)");
    for key in ["J_regressor", "J_regressor_prior"] {
        let m = model.get(key).and_then(Value::as_sparse).expect(key);
        assert_eq!(m.format, SparseFormat::Csc);
        assert_eq!(m.shape, [24, 6890]);
        assert_eq!(m.nnz(), 480);
        assert_eq!(m.indptr.len(), 6891);
        assert_eq!(m.data.dtype, Dtype::F64);
        assert_eq!(m.type_name(), "scipy csc_matrix float64 (24, 6890)");
    }
    assert_eq!(model.get("bs_style").and_then(Value::as_str), Some("lbs"));
    assert_eq!(model.get("bs_type").and_then(Value::as_str), Some("lrotmin"));
    assert_eq!(array("v_template").type_name(), "ndarray float64 (6890, 3)");
}

#[test]
fn float_arrays_hold_the_python_values() {
    // From Python: a.ravel()[0], a.ravel()[-1], math.fsum(a.ravel()), a.ravel()[index].
    struct Expected {
        key: &'static str,
        first: f64,
        last: f64,
        sum: f64,
        index: usize,
        value: f64,
    }
    let cases = [
        Expected {
            key: "v_template",
            first: 0.03293605143087184,
            last: 0.0026240770852538264,
            sum: 410.26672916074097,
            index: 300,
            value: -0.4881453870273527,
        },
        Expected {
            key: "shapedirs",
            first: 0.011741438495576881,
            last: 0.016778218866857153,
            sum: -4.493251040040055,
            index: 206_690,
            value: 0.0010492950374924113,
        },
        Expected {
            key: "posedirs",
            first: 0.0,
            last: 0.0,
            sum: 18.622380429602767,
            index: 1_186_329,
            value: 0.10105230778806154,
        },
        Expected {
            key: "weights",
            first: 0.0,
            last: 0.0,
            sum: 6890.0,
            index: 1,
            value: 0.038677912301456785,
        },
        Expected {
            key: "J",
            first: 0.003955983358668714,
            last: -0.009197338646044067,
            sum: 1.6425183945023236,
            index: 36,
            value: 0.0044106321283899266,
        },
    ];
    for Expected { key, first, last, sum, index, value } in cases {
        let a = array(key);
        let values = a.to_f64_vec_row_major().expect(key);
        assert_eq!(values.len(), a.len());
        assert_eq!(values[0], first, "{key}[0]");
        assert_eq!(values[values.len() - 1], last, "{key}[-1]");
        assert_eq!(values[index], value, "{key}[{index}]");
        assert_close(values.iter().sum(), sum, key);
        // Row-major f64 storage is exposed without copying.
        assert_eq!(a.as_f64_row_major().map(<[f64]>::len), Some(a.len()));
    }
    // v_template[100] and weights rows 0 / 6889 (two non-zero skinning weights each).
    let v = array("v_template").to_f64_vec_row_major().expect("v_template");
    assert_eq!(&v[300..303], &[-0.4881453870273527, 0.4603372988501709, -0.045892368497546895]);
    let w = array("weights").to_f64_vec_row_major().expect("weights");
    assert_eq!((w[1], w[4]), (0.038677912301456785, 0.9613220876985432));
    assert_eq!((w[6889 * 24], w[6889 * 24 + 2]), (0.22481690981007418, 0.7751830901899258));
    // `weights` is the memoized `weights_prior` object (BINGET): equal contents.
    assert_eq!(array("weights"), array("weights_prior"));
    // The f32 view rounds the same values.
    let f32s = array("J").to_f32_vec_row_major().expect("J");
    assert_eq!(f32s[0], 0.003955983358668714_f64 as f32);
}

#[test]
fn integer_arrays_hold_the_python_values() {
    let f = array("f");
    let ArrayData::U32(faces) = &f.data else { panic!("f is a {}", f.type_name()) };
    assert_eq!(&faces[..6], &[2375, 4821, 6374, 4565, 6872, 3084]);
    assert_eq!(faces[faces.len() - 1], 5105);
    assert_eq!(faces.iter().map(|&x| u64::from(x)).sum::<u64>(), 142_551_432);
    assert_eq!(faces.iter().max(), Some(&6889));

    let kintree = array("kintree_table").to_i64_vec_row_major().expect("kintree");
    // Row 0 = parents (root parent stored as uint32 -1 = 4294967295), row 1 = joint ids.
    let parents = [
        4_294_967_295,
        0,
        0,
        0,
        1,
        2,
        3,
        4,
        5,
        6,
        7,
        8,
        9,
        9,
        9,
        12,
        13,
        14,
        16,
        17,
        18,
        19,
        20,
        21,
    ];
    assert_eq!(&kintree[..24], &parents);
    assert_eq!(kintree[24..].to_vec(), (0..24).collect::<Vec<i64>>());
}

#[test]
fn sparse_regressor_densifies_to_the_npz_dense_matrix() {
    let m = model().get("J_regressor").and_then(Value::as_sparse).expect("J_regressor");
    assert_eq!(&m.indices[..3], &[5, 4, 21]);
    assert_eq!(m.indptr[0], 0);
    assert_eq!(m.indptr[6890], 480);
    let dense = m.to_dense_row_major().expect("densify");
    assert_eq!(dense.len(), 24 * 6890);
    // Each row of a joint regressor sums to 1 (Python: math.fsum(row) == 1.0 for all rows).
    for (row, values) in dense.chunks(6890).enumerate() {
        assert_close(values.iter().sum(), 1.0, &format!("row {row}"));
    }
    // First and last non-zero entries in row-major order (np.nonzero(dense)).
    let nonzero: Vec<usize> = (0..dense.len()).filter(|&i| dense[i] != 0.0).collect();
    assert_eq!(nonzero.len(), 480);
    assert_eq!(nonzero[0], 314);
    assert_eq!(dense[314], 0.06222367263264975);
    assert_eq!(nonzero[479], 23 * 6890 + 6836);
    assert_eq!(dense[23 * 6890 + 6836], 0.062174833546695965);
    // math.fsum(dense * np.arange(dense.size).reshape(dense.shape)), where dense was built
    // from the CSC state and checked equal (np.array_equal) to the npz's dense J_regressor.
    let checksum: f64 = dense.iter().enumerate().map(|(i, &x)| x * i as f64).sum();
    assert_close(checksum, 1986386.6965925575, "checksum");
    let prior = model().get("J_regressor_prior").and_then(Value::as_sparse).expect("prior");
    assert_eq!(prior, m);
}

/// Every prefix of the real file is an error, never a panic.
#[test]
fn truncated_fixture_is_always_an_error() {
    let bytes = common::fixture_bytes(FIXTURE);
    let len = bytes.len();
    let mut cuts: Vec<usize> = vec![0, 1, 2, len - 1];
    cuts.extend((1..=10).map(|k| k * len / 11));
    for cut in cuts {
        match grouprec_pickle::from_bytes(&bytes[..cut]) {
            Err(PickleError::Truncated { .. } | PickleError::MissingStop { .. }) => {}
            other => panic!("cut at {cut}: expected a truncation error, got {other:?}"),
        }
    }
    // Inside the first BINUNICODE key: the error names the opcode and its offset.
    let err = grouprec_pickle::from_bytes(&bytes[..20]).expect_err("truncated");
    assert!(matches!(err, PickleError::Truncated { offset: 6, opcode: "BINUNICODE", .. }), "{err}");
    assert_eq!(
        err.to_string(),
        "pickle truncated: BINUNICODE at byte 6 needs 17 more byte(s), only 9 left"
    );
}

#[test]
fn file_errors_name_the_path() {
    let missing = grouprec_reference::reference_dir().join("no_such_model.pkl");
    let err = grouprec_pickle::from_file(&missing).expect_err("missing file");
    assert!(matches!(err, PickleError::Io { .. }));
    assert!(err.to_string().contains("no_such_model.pkl"), "{err}");
    // A non-pickle file: the decode error is wrapped with the path.
    let readme = common::fixture_path("README.md");
    let err = grouprec_pickle::from_file(&readme).expect_err("not a pickle");
    let PickleError::InFile { path, error } = &err else { panic!("{err:?}") };
    assert_eq!(path, &readme);
    assert!(matches!(**error, PickleError::UnknownOpcode { opcode: b'#', offset: 0 }), "{error}");
    assert!(err.to_string().contains("README.md"), "{err}");
}
