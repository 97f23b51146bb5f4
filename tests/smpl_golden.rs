//! `smpl_golden.safetensors` from both loaders, on both CPU backends, per key.

use grouprec_parity::{Golden, ParityRow};
use grouprec_smpl::load::{load_npz, load_pkl, load_regressor_npy};
use grouprec_smpl::{BodyModel, Pose, Smpl, SmplInput};
use grouprec_tests::{devices, fixture};

#[test]
fn pkl_and_npz_loaders_give_identical_arrays() {
    let pkl = load_pkl(&fixture("smpl_synthetic.pkl")).unwrap();
    let npz = load_npz(&fixture("smpl_synthetic.npz")).unwrap();
    assert_eq!(pkl.num_vertices, 6890);
    assert_eq!(pkl.faces.len(), 13776);
    assert_eq!(pkl.num_betas, 10);
    assert_eq!(pkl.parents, grouprec_smpl::data::SMPL_PARENTS.to_vec());
    // Bit-identical: the npz's column-major J_regressor must be reordered, the pkl's sparse one
    // densified, chumpy's shapedirs unwrapped.
    assert_eq!(pkl, npz);
}

#[test]
fn smpl_forward_matches_golden_within_1e5() {
    let golden = Golden::open(&fixture("smpl_golden.safetensors")).unwrap();
    let data = load_pkl(&fixture("smpl_synthetic.pkl")).unwrap();
    let halpe = load_regressor_npy(&fixture("J_regressor_halpe.npy"), 6890).unwrap();
    let model = BodyModel { data, halpe: Some(halpe), h36m: None };
    for (name, device) in devices() {
        let smpl = Smpl::new(&model, &device);
        let out = smpl.forward(SmplInput {
            betas: golden.tensor::<2>("betas", &device).unwrap(),
            pose: Pose::AxisAngle(golden.tensor::<2>("thetas", &device).unwrap()),
            translation: Some(golden.tensor::<2>("trans", &device).unwrap()),
        });
        let rows = [
            ParityRow::compare("smpl", "verts", out.vertices, golden.get("verts").unwrap(), 1e-5),
            ParityRow::compare(
                "smpl",
                "joints_smpl",
                out.joints,
                golden.get("joints_smpl").unwrap(),
                1e-5,
            ),
            ParityRow::compare(
                "smpl",
                "joints_halpe",
                out.halpe.unwrap(),
                golden.get("joints_halpe").unwrap(),
                1e-5,
            ),
        ];
        for row in rows {
            println!("{name} {} {:.3e}", row.key, row.error);
            assert!(row.pass(), "{name} {}: {:.3e}", row.key, row.error);
        }
    }
}

#[test]
fn rotation_matrix_input_equals_axis_angle_input() {
    let golden = Golden::open(&fixture("smpl_golden.safetensors")).unwrap();
    let data = load_pkl(&fixture("smpl_synthetic.pkl")).unwrap();
    let (_, device) = devices().into_iter().next().unwrap();
    let smpl = Smpl::new(&BodyModel { data, halpe: None, h36m: None }, &device);
    let thetas = golden.tensor::<2>("thetas", &device).unwrap();
    let betas = golden.tensor::<2>("betas", &device).unwrap();
    let rotmats = grouprec_geometry::axis_angle_to_matrix_smpl(thetas.clone().reshape([5 * 24, 3]))
        .reshape([5, 24, 3, 3]);
    let a = smpl.forward(SmplInput {
        betas: betas.clone(),
        pose: Pose::AxisAngle(thetas),
        translation: None,
    });
    let b =
        smpl.forward(SmplInput { betas, pose: Pose::RotationMatrices(rotmats), translation: None });
    let diff: f32 = (a.vertices - b.vertices).abs().max().into_scalar();
    assert!(diff < 1e-6, "{diff}");
    assert!(a.halpe.is_none());
}
