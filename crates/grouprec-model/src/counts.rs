//! Parameter counts of the presets beside the official PyTorch models' (what
//! `grouprec model info` tabulates): ours counted from the burn modules, theirs from the
//! official constructors.

use burn::module::Module;
use burn::prelude::*;

use crate::full::Backbone;
use crate::head::RelationHead;
use crate::model::{BackboneKind, ModelConfig, ModelConfigError, Preset};

/// The backbones' trainable parameters (BatchNorm running statistics excluded), counted from
/// the `grouprec-backbone` modules.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct BackboneCounts {
    /// ResNet-50 without `fc`.
    pub resnet50: usize,
    /// HRNet-W48-C without its classifier.
    pub hrnet_w48: usize,
    /// ResNet-18 without `fc` (not official).
    pub resnet18: usize,
}

impl BackboneCounts {
    /// Builds both backbones on `device` and counts them.
    pub fn count(device: &Device) -> Self {
        let n = |kind| Backbone::new(kind, device).trainable_params();
        Self {
            resnet50: n(BackboneKind::Resnet50),
            hrnet_w48: n(BackboneKind::HrnetW48),
            resnet18: n(BackboneKind::Resnet18),
        }
    }

    /// The count of `kind`.
    pub fn of(self, kind: BackboneKind) -> usize {
        match kind {
            BackboneKind::Resnet50 => self.resnet50,
            BackboneKind::HrnetW48 => self.hrnet_w48,
            BackboneKind::Resnet18 => self.resnet18,
        }
    }
}

/// One preset's counts: ours beside the official ones.
#[derive(Debug, Clone, PartialEq)]
pub struct PresetCounts {
    /// Our head's parameters.
    pub head: usize,
    /// The official head's, when the preset has a reference (a config file that equals no
    /// preset has none).
    pub official_head: Option<usize>,
    /// Our head plus each backbone.
    pub with_resnet50: usize,
    /// See [`Self::with_resnet50`].
    pub with_hrnet_w48: usize,
    /// The official full model's count and its backbone, with ours for the same backbone.
    pub official_total: Option<(BackboneKind, usize, usize)>,
}

impl PresetCounts {
    /// Counts `preset`'s head (built on `device`) against its reference numbers.
    pub fn of(
        preset: &Preset,
        backbones: BackboneCounts,
        device: &Device,
    ) -> Result<Self, ModelConfigError> {
        let head = preset.config.relation_head()?.init(device).num_params();
        Ok(Self {
            head,
            official_head: (preset.spec_head_params > 0).then_some(preset.spec_head_params),
            with_resnet50: head + backbones.resnet50,
            with_hrnet_w48: head + backbones.hrnet_w48,
            official_total: preset.spec_total.map(|(b, n)| (b, n, head + backbones.of(b))),
        })
    }

    /// Whether every count with a reference equals it.
    pub fn all_match(&self) -> bool {
        self.official_head.is_none_or(|n| n == self.head)
            && self.official_total.is_none_or(|(_, theirs, ours)| theirs == ours)
    }
}

/// A model config compared with the preset it equals, if any (else without reference counts),
/// named `(config file)`.
pub fn config_preset(config: ModelConfig, presets: &[Preset]) -> Preset {
    let reference = presets.iter().find(|p| p.config == config).cloned();
    Preset {
        name: "(config file)",
        description: "model config file",
        config,
        ..reference.unwrap_or(Preset {
            name: "",
            description: "",
            config: ModelConfig::default(),
            spec_head_params: 0,
            spec_total: None,
            paper_millions: None,
        })
    }
}

/// A head's parameters per module, in the official module order, ending with the total.
pub fn head_breakdown(head: &RelationHead) -> Vec<(String, usize)> {
    let mut out = vec![
        ("project".to_owned(), head.project.num_params()),
        ("project1".to_owned(), head.project1.num_params()),
    ];
    if let Some(m) = &head.past_encoder.interaction {
        out.push(("past_encoder.interaction (1)".to_owned(), m.num_params()));
    }
    for (i, m) in head.past_encoder.interaction_hyper.iter().enumerate() {
        let k = head.config.active_scales().get(i).copied().unwrap_or(0);
        let name = format!("past_encoder.{} (K = {k})", crate::weights::hyper_module_name(i));
        out.push((name, m.num_params()));
    }
    let [_, d_out] = head.head.fc.weight.dims();
    out.push((format!("head (-> {d_out})"), head.head.num_params()));
    if let Some(m) = &head.shape_head {
        out.push(("shape_head (-> 10)".to_owned(), m.num_params()));
    }
    out.push(("cam_head (-> 3)".to_owned(), head.cam_head.num_params()));
    out.push(("total".to_owned(), head.num_params()));
    out
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use crate::model::{HRNET_W48_PARAMS, RESNET50_PARAMS, presets};

    #[test]
    fn every_preset_matches_its_official_counts() {
        let device = grouprec_device::flex();
        let backbones = BackboneCounts::count(&device);
        assert_eq!((backbones.resnet50, backbones.hrnet_w48), (RESNET50_PARAMS, HRNET_W48_PARAMS));
        let all = presets();
        for p in &all {
            let counts = PresetCounts::of(p, backbones, &device).unwrap();
            assert!(counts.all_match(), "{}: {counts:?}", p.name);
        }
        // relation_head: the official head's 5,435,686 … per module, summing to the total.
        let head = crate::RelationHeadConfig::official().init(&device);
        let rows = head_breakdown(&head);
        let (last, modules) = rows.split_last().unwrap();
        assert_eq!(last, &("total".to_owned(), head.num_params()));
        assert_eq!(modules.iter().map(|(_, n)| n).sum::<usize>(), head.num_params());
        assert_eq!(rows[0], ("project".to_owned(), 529_414));
        // A config file equal to a preset takes its reference counts; another has none.
        let joint = config_preset(ModelConfig::official(crate::ModelKind::RelationJoint), &all);
        assert_eq!(joint.name, "(config file)");
        assert!(joint.spec_head_params > 0);
        let odd = ModelConfig { hidden_dim: 24, ..ModelConfig::default() };
        let odd = config_preset(odd, &all);
        let counts = PresetCounts::of(&odd, backbones, &device).unwrap();
        assert_eq!((counts.official_head, counts.official_total), (None, None));
    }
}
