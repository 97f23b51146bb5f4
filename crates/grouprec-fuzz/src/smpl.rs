//! Body-model files and `.npy` arrays (grouprec-smpl).

use std::io::Cursor;

use crate::scratch;

/// One `.npy` stream, read as a joint regressor array would be.
pub fn npy(bytes: &[u8]) {
    let _ = grouprec_smpl::load::read_npy(Cursor::new(bytes), "fuzz.npy");
    let path = scratch::file("regressor.npy", bytes);
    let _ = grouprec_smpl::load::load_regressor_npy(&path, 6890);
}

/// A smplx-style `.npz` body model (a zip of `.npy` members, stored or deflated).
pub fn npz(bytes: &[u8]) {
    let path = scratch::file("model.npz", bytes);
    let _ = grouprec_smpl::load::load_npz(&path);
}

/// The project's safetensors body-model layout.
pub fn body_safetensors(bytes: &[u8]) {
    let path = scratch::file("model.safetensors", bytes);
    let _ = grouprec_smpl::load::load_safetensors(&path);
}

/// The official `SMPL_NEUTRAL.pkl` layout (chumpy arrays, scipy sparse regressor).
pub fn smpl_pkl(bytes: &[u8]) {
    let _ = grouprec_smpl::load::load_pkl_bytes(bytes, "fuzz.pkl");
}
