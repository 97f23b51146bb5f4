//! Warnings for configurations that run but silently measure the wrong thing.

/// Where a config's model and data meet the body model.
#[derive(Debug, Clone, Copy)]
pub struct BodyModelUse<'a> {
    /// The non-synthetic datasets the run reads.
    pub real_datasets: &'a [&'a str],
    /// Whether the config names a body-model file.
    pub body_model_set: bool,
    /// Whether the model decodes through the body model (an SMPL head, not `relation_joint`).
    pub smpl_head: bool,
}

/// The warning for scoring or training on real data against the licence-free surrogate body
/// model, or `None` when that is not the case; `key` and `halpe_key` are the config keys that
/// would fix it.
///
/// An SMPL head's meshes and joints come out of the body model: on the surrogate they are
/// another body's, so losses, checkpoints and metrics against real annotations run without
/// error yet are not SMPL's. The embedded synthetic crowds are built on the surrogate, and a
/// joint head (`relation_joint`) predicts joints without one, so neither is warned about.
pub fn surrogate_warning(use_: BodyModelUse<'_>, key: &str, halpe_key: &str) -> Option<String> {
    let BodyModelUse { real_datasets, body_model_set, smpl_head } = use_;
    if body_model_set || !smpl_head || real_datasets.is_empty() {
        return None;
    }
    Some(format!(
        "warning: real datasets ({}) with the surrogate body model (licence-free, not SMPL): \
         predicted meshes and joints, and ground truth given as SMPL parameters, go through the \
         surrogate, so the numbers are not comparable to SMPL's or the paper's. Set `{key}` to \
         SMPL_NEUTRAL.pkl (and `{halpe_key}` to J_regressor_halpe.npy).",
        real_datasets.join(", ")
    ))
}

/// [`surrogate_warning`] for a training config (`[run] body_model`).
pub fn train_surrogate_warning(config: &grouprec_train::TrainConfig) -> Option<String> {
    use grouprec_data::config::DatasetFormat;
    use grouprec_train::config::DataSourceKind;
    let d = &config.data;
    let names: Vec<&str> = match d.source {
        // Rendered crowds are drawn with the config's own body model.
        DataSourceKind::Synthetic | DataSourceKind::Rendered => Vec::new(),
        DataSourceKind::Datasets => [&d.train, &d.val, &d.test]
            .into_iter()
            .flat_map(|split| &split.datasets)
            .filter(|ds| ds.format != DatasetFormat::Synthetic)
            .map(|ds| ds.name.as_str())
            .fold(Vec::new(), |mut v, n| {
                if !v.contains(&n) {
                    v.push(n);
                }
                v
            }),
    };
    let use_ = BodyModelUse {
        real_datasets: &names,
        body_model_set: config.run.body_model.is_some(),
        smpl_head: config.model.model.head_kind() == grouprec_model::HeadKind::Smpl,
    };
    surrogate_warning(use_, "[run] body_model", "[run] halpe")
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use std::path::{Path, PathBuf};

    fn config(name: &str) -> grouprec_train::TrainConfig {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs").join(name);
        grouprec_train::TrainConfig::from_file(&path).unwrap()
    }

    #[test]
    fn real_datasets_on_the_surrogate_name_the_key_to_set() {
        let official = config("official_relation_head.toml");
        let text = train_surrogate_warning(&official).expect("a warning");
        assert!(text.contains("`[run] body_model`") && text.contains("`[run] halpe`"), "{text}");
        assert!(
            text.contains("(Human36M_MOSH, MPII_CLIFF, COCO, CrowdPose, Panda, Panoptic)"),
            "{text}"
        );
        // a dataset used by two splits is named once
        let mut twice = official.clone();
        twice.data.test = twice.data.val.clone();
        let text = train_surrogate_warning(&twice).expect("a warning");
        assert_eq!(text.matches("Panoptic").count(), 1, "{text}");
        // with SMPL named, nothing to say
        let mut smpl = official;
        smpl.run.body_model = Some(PathBuf::from("SMPL_NEUTRAL.pkl"));
        assert_eq!(train_surrogate_warning(&smpl), None);
        // the synthetic demo is made on the surrogate: no warning
        assert_eq!(train_surrogate_warning(&config("demo.toml")), None);
        let real =
            BodyModelUse { real_datasets: &["Panoptic"], body_model_set: false, smpl_head: true };
        assert!(surrogate_warning(real, "k", "h").is_some_and(|t| t.contains("(Panoptic)")));
        assert_eq!(surrogate_warning(BodyModelUse { real_datasets: &[], ..real }, "k", "h"), None);
        // a joint head does not decode through the body model
        assert_eq!(surrogate_warning(BodyModelUse { smpl_head: false, ..real }, "k", "h"), None);
    }
}
