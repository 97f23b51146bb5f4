//! Index maps from each dataset's skeleton to the sets GroupRec uses: Halpe-26 (the model's
//! 2D keypoints), and LSP-14 / BEV-14 for the native CMU Panoptic joints.
//!
//! Left and right are the *person's* left and right, as every format here names them; the
//! tests check each map joint by joint against the names of both sets, so a mirrored map
//! cannot slip in.

use crate::annotation::{JointLayout, Keypoints2d};
use crate::sample::NUM_KEYPOINTS;

/// CMU Panoptic `coco19` joint names in order (differs from OpenPose's order).
pub const PANOPTIC_COCO19: [&str; 19] = [
    "neck",
    "nose",
    "pelvis", // "BodyCenter", the hip centre
    "left_shoulder",
    "left_elbow",
    "left_wrist",
    "left_hip",
    "left_knee",
    "left_ankle",
    "right_shoulder",
    "right_elbow",
    "right_wrist",
    "right_hip",
    "right_knee",
    "right_ankle",
    "left_eye",
    "left_ear",
    "right_eye",
    "right_ear",
];

/// CrowdPose-14 joint names in order.
pub const CROWDPOSE_14: [&str; 14] = [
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
];

/// BEV-14 joint names in order ([`JointLayout::Bev14`]).
pub const BEV_14: [&str; 14] = [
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
    "pelvis",
];

/// Panoptic coco19 → LSP-14, as CRMH's `coco19 → J24` map followed by `J24[0..14]`: the
/// **nose** fills LSP's head-top slot (CRMH does the same; Panoptic has no head top).
pub const COCO19_TO_LSP14: [usize; 14] = [14, 13, 12, 6, 7, 8, 11, 10, 9, 3, 4, 5, 0, 1];

/// Panoptic coco19 → BEV-14 (`J24 → H36M → J14` of BEV's evaluation): LSP-14 with the body
/// centre (pelvis) in the last slot instead of the nose.
pub const COCO19_TO_BEV14: [usize; 14] = [14, 13, 12, 6, 7, 8, 11, 10, 9, 3, 4, 5, 0, 2];

/// Halpe-26 onto itself: joint `i` is slot `i` (its first 17 are COCO-17).
const HALPE_IDENTITY: [Option<usize>; 26] = {
    let mut slots = [None; 26];
    let mut i = 0;
    while i < 26 {
        slots[i] = Some(i);
        i += 1;
    }
    slots
};

/// For each joint of `layout`, its Halpe-26 index, or `None` where Halpe has no joint of that
/// meaning (JTA's spine, SMPL's collars, H36M's spine / thorax / head, …).
pub fn halpe_slots(layout: JointLayout) -> &'static [Option<usize>] {
    const N: Option<usize> = None;
    match layout {
        JointLayout::Halpe26 => &HALPE_IDENTITY,
        // Halpe's first 17 joints are COCO-17.
        JointLayout::Coco17 => &HALPE_IDENTITY[..17],
        JointLayout::CrowdPose14 => &[
            Some(5),
            Some(6),
            Some(7),
            Some(8),
            Some(9),
            Some(10),
            Some(11),
            Some(12),
            Some(13),
            Some(14),
            Some(15),
            Some(16),
            Some(17),
            Some(18),
        ],
        JointLayout::PanopticCoco19 => &[
            Some(18),
            Some(0),
            Some(19),
            Some(5),
            Some(7),
            Some(9),
            Some(11),
            Some(13),
            Some(15),
            Some(6),
            Some(8),
            Some(10),
            Some(12),
            Some(14),
            Some(16),
            Some(1),
            Some(3),
            Some(2),
            Some(4),
        ],
        JointLayout::H36m17 => &[
            Some(19),
            Some(12),
            Some(14),
            Some(16),
            Some(11),
            Some(13),
            Some(15),
            N,
            N,
            N,
            N,
            Some(5),
            Some(7),
            Some(9),
            Some(6),
            Some(8),
            Some(10),
        ],
        JointLayout::Lsp14 => &[
            Some(16),
            Some(14),
            Some(12),
            Some(11),
            Some(13),
            Some(15),
            Some(10),
            Some(8),
            Some(6),
            Some(5),
            Some(7),
            Some(9),
            Some(18),
            Some(17),
        ],
        JointLayout::Bev14 => &[
            Some(16),
            Some(14),
            Some(12),
            Some(11),
            Some(13),
            Some(15),
            Some(10),
            Some(8),
            Some(6),
            Some(5),
            Some(7),
            Some(9),
            Some(18),
            Some(19),
        ],
        JointLayout::Jta22 => &[
            Some(17),
            N,
            Some(18),
            N,
            Some(6),
            Some(8),
            Some(10),
            N,
            Some(5),
            Some(7),
            Some(9),
            N,
            N,
            N,
            N,
            N,
            Some(12),
            Some(14),
            Some(16),
            Some(11),
            Some(13),
            Some(15),
        ],
        JointLayout::Smpl24 => &[
            Some(19),
            Some(11),
            Some(12),
            N,
            Some(13),
            Some(14),
            N,
            Some(15),
            Some(16),
            N,
            N,
            N,
            Some(18),
            N,
            N,
            N,
            Some(5),
            Some(6),
            Some(7),
            Some(8),
            Some(9),
            Some(10),
            N,
            N,
        ],
    }
}

/// Joint names of `layout`, in order.
pub fn joint_names(layout: JointLayout) -> &'static [&'static str] {
    use grouprec_smpl::joints as j;
    match layout {
        JointLayout::Halpe26 => &j::HALPE_26,
        // Halpe's first 17 joints are COCO-17, in COCO order.
        JointLayout::Coco17 => &j::HALPE_26[..17],
        JointLayout::CrowdPose14 => &CROWDPOSE_14,
        JointLayout::PanopticCoco19 => &PANOPTIC_COCO19,
        JointLayout::H36m17 => &j::H36M_17,
        JointLayout::Lsp14 => &j::LSP_14,
        JointLayout::Jta22 => &j::JTA_22,
        JointLayout::Smpl24 => &j::SMPL_24,
        JointLayout::Bev14 => &BEV_14,
    }
}

/// Keypoints of any layout as Halpe-26 rows `[x, y, conf]`; Halpe joints the layout does not
/// have get `[0, 0, 0]` (not annotated), as the official loader's zero rows.
pub fn to_halpe26(keypoints: &Keypoints2d) -> Vec<[f64; 3]> {
    let mut out = vec![[0.0; 3]; NUM_KEYPOINTS];
    for (point, slot) in keypoints.points.iter().zip(halpe_slots(keypoints.layout)) {
        if let Some(h) = slot {
            out[*h] = *point;
        }
    }
    out
}

/// Picks the rows `map` names from `points` (e.g. [`COCO19_TO_BEV14`]).
pub fn select<T: Copy>(points: &[T], map: &[usize]) -> Vec<T> {
    map.iter().filter_map(|&i| points.get(i).copied()).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    const ALL: [JointLayout; 9] = [
        JointLayout::Halpe26,
        JointLayout::Coco17,
        JointLayout::CrowdPose14,
        JointLayout::PanopticCoco19,
        JointLayout::H36m17,
        JointLayout::Lsp14,
        JointLayout::Jta22,
        JointLayout::Smpl24,
        JointLayout::Bev14,
    ];

    /// Names that mean the same joint in two sets.
    fn same_joint(a: &str, b: &str) -> bool {
        a == b || matches!((a, b), ("neck_nose", "nose"))
    }

    #[test]
    fn every_halpe_map_joins_joints_of_the_same_name_and_side() {
        for layout in ALL {
            let slots = halpe_slots(layout);
            let names = joint_names(layout);
            assert_eq!(slots.len(), layout.len(), "{layout}");
            assert_eq!(names.len(), layout.len(), "{layout}");
            let mut used = [false; NUM_KEYPOINTS];
            for (name, slot) in names.iter().zip(slots) {
                if let Some(h) = slot {
                    let halpe = grouprec_smpl::joints::HALPE_26[*h];
                    assert!(same_joint(name, halpe), "{layout}: {name} → halpe {halpe}");
                    assert!(!used[*h], "{layout}: halpe {halpe} used twice");
                    used[*h] = true;
                }
            }
        }
    }

    #[test]
    fn panoptic_maps_keep_sides_and_match_crmh() {
        for (map, target) in
            [(COCO19_TO_LSP14, &grouprec_smpl::joints::LSP_14), (COCO19_TO_BEV14, &BEV_14)]
        {
            for (k, &i) in map.iter().enumerate() {
                let (src, dst) = (PANOPTIC_COCO19[i], target[k]);
                // CRMH puts the nose into LSP's head-top slot.
                assert!(src == dst || (src, dst) == ("nose", "head_top"), "{src} → {dst}");
            }
        }
        // CRMH's coco19 → J24 table `[12,13,14,9,10,11,3,4,5,8,7,6,2,1,0]`, inverted on J24 0..13.
        let crmh = [12, 13, 14, 9, 10, 11, 3, 4, 5, 8, 7, 6, 2, 1, 0];
        for (lsp, &coco) in COCO19_TO_LSP14.iter().enumerate() {
            assert_eq!(crmh[coco], lsp);
        }
    }

    #[test]
    fn to_halpe_places_points_and_zeros_the_rest() {
        let kp = Keypoints2d {
            layout: JointLayout::CrowdPose14,
            points: (0..14).map(|i| [i as f64, 10.0 * i as f64, 1.0]).collect(),
        };
        let halpe = to_halpe26(&kp);
        assert_eq!(halpe[5], [0.0, 0.0, 1.0]); // left shoulder
        assert_eq!(halpe[17], [12.0, 120.0, 1.0]); // head top
        assert_eq!(halpe[18], [13.0, 130.0, 1.0]); // neck
        assert_eq!(halpe[0], [0.0; 3]); // no nose in CrowdPose
        assert_eq!(select(&[10, 11, 12], &[2, 0]), [12, 10]);
    }
}
