//! How the backbones' weights sit in the official files: under `backbone.` in a full model's
//! state dict, or alone in front of an ImageNet classifier.

use burn::module::Module;
use grouprec_store::{ImportReport, WeightSource, WeightsError, load_weights_dropping};

/// Prefix of the backbone's keys in a full official `relation` / `relation_joint` state dict.
pub const OFFICIAL_PREFIX: &str = "backbone.";

/// Key prefixes of the ImageNet classifiers in front of which the backbones stop: torchvision's
/// ResNet `fc.*`, HRNet-W48-C's `classifier.*`. A backbone-only load drops and reports them.
pub const CLASSIFIER_PREFIXES: [&str; 2] = ["fc.", "classifier."];

/// Strict import of an ImageNet-style checkpoint (torchvision ResNet-50, HRNet-W48-C) whose
/// classifier keys ([`CLASSIFIER_PREFIXES`] after `prefix`) are dropped and reported in
/// [`ImportReport::dropped`] — the official trainer's `pretrain_dir` start for end-to-end
/// training.
pub fn load_pretrained_backbone<M: Module>(
    model: &mut M,
    source: WeightSource,
    prefix: &str,
) -> Result<ImportReport, WeightsError> {
    load_weights_dropping(model, source, prefix, &CLASSIFIER_PREFIXES)
}
