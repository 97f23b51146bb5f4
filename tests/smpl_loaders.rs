//! Body-model loaders: round trips and every malformed input the issue lists.

use std::collections::HashMap;

use grouprec_smpl::load::{
    load_body_model, load_npz, load_pkl, load_pkl_bytes, load_regressor_npy, load_safetensors,
    save_safetensors,
};
use grouprec_smpl::{BodyModel, SmplError};
use grouprec_tests::fixture;

fn tmp(name: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("grouprec-tests-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

#[test]
fn official_regressors_load_with_their_layouts() {
    let halpe = load_regressor_npy(&fixture("J_regressor_halpe.npy"), 6890).unwrap();
    assert_eq!((halpe.num_joints, halpe.num_vertices), (26, 6890));
    // Row 17 (head top) is exactly vertex 412.
    let row17 = &halpe.weights[17 * 6890..18 * 6890];
    assert_eq!(row17[412], 1.0);
    assert_eq!(row17.iter().filter(|&&w| w != 0.0).count(), 1);
    for j in 0..26 {
        let s: f64 = halpe.weights[j * 6890..(j + 1) * 6890].iter().sum();
        assert!((s - 1.0).abs() < 1e-5, "halpe row {j} sums to {s}");
    }
    // H36M is float64, column-major: a row-major reader would scramble the rows, whose sums
    // are then far from the 0.9996–1.0 of the SPIN regressor.
    let h36m = load_regressor_npy(&fixture("J_regressor_h36m.npy"), 6890).unwrap();
    assert_eq!(h36m.num_joints, 17);
    for j in 0..17 {
        let s: f64 = h36m.weights[j * 6890..(j + 1) * 6890].iter().sum();
        assert!((0.999..=1.0001).contains(&s), "h36m row {j} sums to {s}");
    }
    let err = load_regressor_npy(&fixture("J_regressor_halpe.npy"), 6000).unwrap_err();
    assert!(matches!(err, SmplError::Shape { .. }), "{err}");
}

#[test]
fn safetensors_conversion_round_trips_exactly() {
    let data = load_pkl(&fixture("smpl_synthetic.pkl")).unwrap();
    let halpe = load_regressor_npy(&fixture("J_regressor_halpe.npy"), 6890).unwrap();
    let model = BodyModel { data, halpe: Some(halpe), h36m: None };
    let path = tmp("smpl.safetensors");
    save_safetensors(&model, &path).unwrap();
    assert_eq!(load_safetensors(&path).unwrap(), model);
    assert_eq!(load_body_model(&path).unwrap(), model);
}

#[test]
fn truncated_pickles_are_errors_never_panics() {
    let bytes = std::fs::read(fixture("smpl_synthetic.pkl")).unwrap();
    let n = bytes.len();
    for cut in [0, 1, 2, 3, 100, n / 7, n / 3, n / 2, 2 * n / 3, n - 2, n - 1] {
        let err = load_pkl_bytes(&bytes[..cut], "cut.pkl").unwrap_err();
        assert!(err.to_string().starts_with("cut.pkl"), "cut {cut}: {err}");
    }
}

#[test]
fn forbidden_global_is_named_in_the_error() {
    // pickle.dumps of an object whose __reduce__ returns (os.system, ("ls",)), protocol 2.
    let evil = b"\x80\x02cos\nsystem\nq\x00X\x02\x00\x00\x00lsq\x01\x85q\x02Rq\x03.";
    let err = load_pkl_bytes(evil, "evil.pkl").unwrap_err().to_string();
    assert!(err.contains("os.system") && err.contains("evil.pkl"), "{err}");
    // A pickle that is not a dict.
    let list = b"\x80\x02]q\x00(K\x01K\x02e.";
    let err = load_pkl_bytes(list, "list.pkl").unwrap_err().to_string();
    assert!(err.contains("expected a dict"), "{err}");
}

/// Writes a safetensors file with the given f64 tensors.
fn write_st(path: &std::path::Path, tensors: &[(&str, Vec<usize>, Vec<f64>)]) {
    let bytes: Vec<(String, Vec<usize>, Vec<u8>)> = tensors
        .iter()
        .map(|(n, s, d)| {
            (n.to_string(), s.clone(), d.iter().flat_map(|x| x.to_le_bytes()).collect())
        })
        .collect();
    let views: Vec<(String, safetensors::tensor::TensorView<'_>)> = bytes
        .iter()
        .map(|(n, s, b)| {
            (
                n.clone(),
                safetensors::tensor::TensorView::new(safetensors::Dtype::F64, s.clone(), b)
                    .unwrap(),
            )
        })
        .collect();
    std::fs::write(path, safetensors::serialize(views, None::<HashMap<String, String>>).unwrap())
        .unwrap();
}

#[test]
fn wrong_shapes_and_missing_fields_are_named() {
    let v = 4;
    let full = |skip: &str, bad: &str| {
        let mut t: Vec<(&str, Vec<usize>, Vec<f64>)> = vec![
            ("v_template", vec![v, 3], vec![0.0; v * 3]),
            ("shapedirs", vec![v, 3, 2], vec![0.0; v * 6]),
            ("posedirs", vec![v, 3, 207], vec![0.0; v * 3 * 207]),
            ("J_regressor", vec![24, v], vec![0.25; 24 * v]),
            ("weights", vec![v, 24], vec![1.0 / 24.0; v * 24]),
            (
                "parents",
                vec![24],
                grouprec_smpl::data::SMPL_PARENTS.iter().map(|&p| p as f64).collect(),
            ),
            ("f", vec![2, 3], vec![0.0, 1.0, 2.0, 0.0, 2.0, 3.0]),
        ];
        t.retain(|(n, _, _)| *n != skip);
        for e in t.iter_mut() {
            if e.0 == bad {
                e.1 = vec![v + 1, 3];
                e.2 = vec![0.0; (v + 1) * 3];
            }
        }
        t
    };
    let ok = tmp("ok.safetensors");
    write_st(&ok, &full("", ""));
    assert_eq!(load_safetensors(&ok).unwrap().data.num_betas, 2);

    let missing = tmp("missing.safetensors");
    write_st(&missing, &full("weights", ""));
    let err = load_safetensors(&missing).unwrap_err();
    assert!(matches!(&err, SmplError::Missing { field, .. } if field == "weights"), "{err}");

    let bad = tmp("bad.safetensors");
    write_st(&bad, &full("", "weights"));
    let err = load_safetensors(&bad).unwrap_err().to_string();
    assert!(err.contains("weights") && err.contains("bad.safetensors"), "{err}");

    let mut nan = full("", "");
    nan[0].2[0] = f64::NAN;
    let nan_path = tmp("nan.safetensors");
    write_st(&nan_path, &nan);
    let err = load_safetensors(&nan_path).unwrap_err().to_string();
    assert!(err.contains("NaN"), "{err}");
}

#[test]
fn truncated_npz_and_unknown_extension_are_errors() {
    let bytes = std::fs::read(fixture("smpl_synthetic.npz")).unwrap();
    let path = tmp("cut.npz");
    std::fs::write(&path, &bytes[..bytes.len() / 2]).unwrap();
    let err = load_npz(&path).unwrap_err().to_string();
    assert!(err.contains("cut.npz"), "{err}");
    let err = load_body_model(std::path::Path::new("model.obj")).unwrap_err().to_string();
    assert!(err.contains("unknown body-model format"), "{err}");
}
