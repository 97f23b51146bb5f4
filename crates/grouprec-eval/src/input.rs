//! A padded host [`Batch`] as the model's input tensors: the one conversion between the data
//! pipeline's batches and the network, used wherever a model runs over batches (validation,
//! `grouprec eval`, training, the goldens).

use burn::prelude::*;
use grouprec_data::sample::{Batch, host_tensor};
use grouprec_model::RelationHeadInput;
use grouprec_model::full::{Appearance, GroupRecInput};

/// [`Batch`] → model input on a device.
pub trait BatchInput {
    /// The relation head's input (feature batches).
    ///
    /// # Shapes
    /// features `[B, N, F]`, valid / scale / img_h / img_w / focal `[B, N]`, center `[B, N, 2]`.
    fn head_input(&self, device: &Device) -> RelationHeadInput;

    /// The full model's input: crops `[B, N, 3, H, W]` when the loader cut them, features
    /// otherwise.
    fn model_input(&self, device: &Device) -> GroupRecInput;
}

impl BatchInput for Batch {
    fn head_input(&self, device: &Device) -> RelationHeadInput {
        let (b, n) = (self.batch, self.slots);
        RelationHeadInput {
            features: host_tensor(&self.features, [b, n, self.feature_dim], device),
            slots: grouprec_model::Slots {
                valid: host_tensor(&self.valid, [b, n], device),
                center: host_tensor(&self.center, [b, n, 2], device),
                scale: host_tensor(&self.scale, [b, n], device),
                img_h: host_tensor(&self.img_h, [b, n], device),
                img_w: host_tensor(&self.img_w, [b, n], device),
                focal: host_tensor(&self.focal, [b, n], device),
            },
        }
    }

    fn model_input(&self, device: &Device) -> GroupRecInput {
        let head = self.head_input(device);
        let appearance = match &self.crops {
            Some(c) => Appearance::Crops(host_tensor(
                &c.data,
                [self.batch, self.slots, 3, c.height, c.width],
                device,
            )),
            None => Appearance::Features(head.features),
        };
        GroupRecInput { appearance, slots: head.slots }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use grouprec_data::annotation::JointLayout;
    use grouprec_data::sample::{
        GroupSample, NUM_BETAS, NUM_KEYPOINTS, POSE_DIM, PersonSample, SampleSource,
        collate_to_largest,
    };

    fn person(x: f32) -> PersonSample {
        PersonSample {
            feature: vec![x; 4],
            bbox: [0.0, 0.0, 10.0, 20.0],
            center: [5.0, 10.0],
            scale: 0.12,
            focal: 1000.0,
            keypoints_2d: vec![[x, -x, 1.0]; NUM_KEYPOINTS],
            pose: vec![0.0; POSE_DIM],
            betas: vec![x; NUM_BETAS],
            joints_3d: vec![[x, 0.0, 0.0, 1.0]; NUM_KEYPOINTS],
            cam_t: [0.0, 0.0, 5.0],
            has_smpl: true,
            has_3d: true,
            torso: None,
        }
    }

    #[test]
    fn a_batch_becomes_the_padded_head_and_model_input() {
        let sample = |people: Vec<PersonSample>| GroupSample {
            source: SampleSource::default(),
            image: None,
            img_w: 100.0,
            img_h: 50.0,
            joints_layout: JointLayout::Halpe26,
            people,
        };
        let b = collate_to_largest(&[
            sample(vec![person(1.0), person(2.0)]),
            sample(vec![person(3.0)]),
        ])
        .expect("collate");
        let device = Device::flex();
        let head = b.head_input(&device);
        assert_eq!(head.features.dims(), [2, 2, 4]);
        assert_eq!(head.valid_rows(), [0, 1, 2]);
        let focal: Vec<f32> = head.slots.focal.into_data().iter::<f32>().collect();
        assert_eq!(focal, [1000.0, 1000.0, 1000.0, 1.0], "padding keeps focal 1");
        let input = b.model_input(&device);
        assert!(matches!(input.appearance, Appearance::Features(ref f) if f.dims() == [2, 2, 4]));
        assert_eq!(input.batch_slots(), [2, 2]);
    }
}
