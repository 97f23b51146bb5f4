//! Joint sets and the index maps between them (`constants.py` of the official code).
//!
//! Each map is "for each joint of the target set, the index in the source set", exactly the
//! arrays of the official code.

/// Halpe-26 joint names in order (the 26 joints of `J_regressor_halpe.npy`).
pub const HALPE_26: [&str; 26] = [
    "nose",
    "left_eye",
    "right_eye",
    "left_ear",
    "right_ear",
    "left_shoulder",
    "right_shoulder",
    "left_elbow",
    "right_elbow",
    "left_wrist",
    "right_wrist",
    "left_hip",
    "right_hip",
    "left_knee",
    "right_knee",
    "left_ankle",
    "right_ankle",
    "head_top",
    "neck",
    "pelvis",
    "left_big_toe",
    "right_big_toe",
    "left_small_toe",
    "right_small_toe",
    "left_heel",
    "right_heel",
];

/// H36M-17 joint names in order (the 17 joints of `J_regressor_h36m.npy`).
pub const H36M_17: [&str; 17] = [
    "pelvis",
    "right_hip",
    "right_knee",
    "right_ankle",
    "left_hip",
    "left_knee",
    "left_ankle",
    "spine",
    "thorax",
    "neck_nose",
    "head",
    "left_shoulder",
    "left_elbow",
    "left_wrist",
    "right_shoulder",
    "right_elbow",
    "right_wrist",
];

/// LSP-14 joint names in order.
pub const LSP_14: [&str; 14] = [
    "right_ankle",
    "right_knee",
    "right_hip",
    "left_hip",
    "left_knee",
    "left_ankle",
    "right_wrist",
    "right_elbow",
    "right_shoulder",
    "left_shoulder",
    "left_elbow",
    "left_wrist",
    "neck",
    "head_top",
];

/// SMPL-24 kinematic joint names in order.
pub const SMPL_24: [&str; 24] = [
    "pelvis",
    "left_hip",
    "right_hip",
    "spine1",
    "left_knee",
    "right_knee",
    "spine2",
    "left_ankle",
    "right_ankle",
    "spine3",
    "left_foot",
    "right_foot",
    "neck",
    "left_collar",
    "right_collar",
    "head",
    "left_shoulder",
    "right_shoulder",
    "left_elbow",
    "right_elbow",
    "left_wrist",
    "right_wrist",
    "left_hand",
    "right_hand",
];

/// JTA-22 joint names in order (JTA annotation columns 0..21).
pub const JTA_22: [&str; 22] = [
    "head_top",
    "head_center",
    "neck",
    "right_clavicle",
    "right_shoulder",
    "right_elbow",
    "right_wrist",
    "left_clavicle",
    "left_shoulder",
    "left_elbow",
    "left_wrist",
    "spine0",
    "spine1",
    "spine2",
    "spine3",
    "spine4",
    "right_hip",
    "right_knee",
    "right_ankle",
    "left_hip",
    "left_knee",
    "left_ankle",
];

/// Halpe-26 → LSP-14 (`halpe2lsp`). LSP's pelvis is the mean of LSP 2 and 3 (Halpe 12, 11).
pub const HALPE_TO_LSP: [usize; 14] = [16, 14, 12, 11, 13, 15, 10, 8, 6, 5, 7, 9, 18, 17];

/// Halpe-26 → H36M-17 (`halpe2h36m`); slots 7–10 (spine, thorax, neck, head) have no Halpe
/// counterpart and are overwritten by the H36M regressor in the hybrid Panoptic set.
pub const HALPE_TO_H36M: [usize; 17] =
    [19, 12, 14, 16, 11, 13, 15, 19, 19, 18, 17, 5, 7, 9, 6, 8, 10];

/// The H36M-17 slots that the hybrid Panoptic joint set takes from the H36M regressor
/// instead of from Halpe (`MPJPE_H36M` in `loss_func.py`).
pub const HYBRID_H36M_FROM_REGRESSOR: [usize; 4] = [7, 8, 9, 10];

/// Halpe-26 → the 14 JTA evaluation joints (`Halpe2JTA_useful`).
pub const HALPE_TO_JTA_14: [usize; 14] = [17, 18, 6, 8, 10, 5, 7, 9, 12, 14, 16, 11, 13, 15];

/// JTA-22 → the same 14 evaluation joints (`JTA_useful`), in the order of [`HALPE_TO_JTA_14`].
pub const JTA_22_TO_JTA_14: [usize; 14] = [0, 2, 4, 5, 6, 8, 9, 10, 16, 17, 18, 19, 20, 21];

/// The Halpe slots that the joint-regression model `relation_joint` fills (5..18 inclusive,
/// i.e. shoulders … neck), in output order.
pub const RELATION_JOINT_HALPE_SLOTS: std::ops::Range<usize> = 5..19;

/// Halpe indices used by the crowd constraint: ankles (15, 16), head top (17), hips (11, 12).
pub mod halpe {
    /// Left hip.
    pub const LEFT_HIP: usize = 11;
    /// Right hip.
    pub const RIGHT_HIP: usize = 12;
    /// Left ankle.
    pub const LEFT_ANKLE: usize = 15;
    /// Right ankle.
    pub const RIGHT_ANKLE: usize = 16;
    /// Head top.
    pub const HEAD_TOP: usize = 17;
    /// Neck.
    pub const NECK: usize = 18;
    /// Pelvis.
    pub const PELVIS: usize = 19;
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn maps_name_the_same_joints() {
        for (lsp, &h) in HALPE_TO_LSP.iter().enumerate() {
            assert_eq!(LSP_14[lsp], HALPE_26[h], "lsp {lsp}");
        }
        for (k, (&h, &j)) in HALPE_TO_JTA_14.iter().zip(&JTA_22_TO_JTA_14).enumerate() {
            let (hn, jn) = (HALPE_26[h], JTA_22[j]);
            assert!(hn == jn || (hn, jn) == ("neck", "neck"), "jta {k}: {hn} vs {jn}");
        }
        for (k, &h) in HALPE_TO_H36M.iter().enumerate() {
            if HYBRID_H36M_FROM_REGRESSOR.contains(&k) {
                continue;
            }
            let name = H36M_17[k];
            assert_eq!(name, HALPE_26[h], "h36m {k}");
        }
        assert_eq!(HALPE_26[halpe::HEAD_TOP], "head_top");
        assert_eq!(RELATION_JOINT_HALPE_SLOTS.len(), 14);
    }
}
