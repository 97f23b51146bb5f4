//! The synthetic crowds as an evaluation split: what an evaluation config's
//! `[data] source = "synthetic"` evaluates on ([`grouprec_eval::run::SyntheticSplit`]).

use burn::prelude::*;
use grouprec_data::sample::GroupSample;
use grouprec_eval::EvalError;
use grouprec_eval::run::{SyntheticSpec, SyntheticSplit};
use grouprec_model::ModelConfig;
use grouprec_smpl::BodyModel;

use crate::{CrowdGenerator, HostRng, SyntheticConfig};

/// Scenes of [`CrowdGenerator`]: one frame per scene, chunks of ≤ `slots` people (or the
/// whole scene in the neighbourhood mode), scenes without people skipped (a sample needs
/// one). The generator's feature width is the model's.
#[derive(Debug, Clone, Copy, Default)]
pub struct SyntheticEvalSplit;

impl SyntheticSplit for SyntheticEvalSplit {
    fn samples(
        &self,
        spec: SyntheticSpec<'_>,
        model: &ModelConfig,
        body: &BodyModel,
        device: &Device,
    ) -> Result<Vec<GroupSample>, EvalError> {
        let config = synthetic_config(spec.generator, model.feature_dim)?;
        let whole = model.relation.whole_frames();
        let generator = CrowdGenerator::new(config, body, device)
            .map_err(|e| EvalError::Synthetic(e.to_string()))?;
        let mut rng = HostRng::seeded(spec.seed);
        let mut out = Vec::new();
        for s in 0..spec.scenes {
            let scene = generator.scene(&mut rng);
            let per = if whole { scene.people.len().max(1) } else { model.slots };
            out.extend(scene.to_samples(per, spec.name, &format!("{s:06}")));
        }
        Ok(out)
    }
}

/// `SyntheticConfig::default()` (its feature width = the model's) with the `[data.generator]`
/// keys replaced; unknown keys are errors naming the key.
pub fn synthetic_config(
    overrides: Option<&serde_json::Value>,
    feature_dim: usize,
) -> Result<SyntheticConfig, EvalError> {
    let config = |e: String| EvalError::Config(format!("[data.generator]: {e}"));
    let base = serde_json::to_value(SyntheticConfig { feature_dim, ..SyntheticConfig::default() })?;
    let (serde_json::Value::Object(mut map), Some(over)) = (base.clone(), overrides) else {
        return Ok(serde_json::from_value(base)?);
    };
    let serde_json::Value::Object(over) = over else {
        return Err(config("must be a table".into()));
    };
    for (k, v) in over {
        if !map.contains_key(k) {
            let known: Vec<&String> = map.keys().collect();
            return Err(config(format!("unknown key `{k}` (known: {known:?})")));
        }
        map.insert(k.clone(), v.clone());
    }
    serde_json::from_value(serde_json::Value::Object(map)).map_err(|e| config(e.to_string()))
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use grouprec_eval::run::{EvalConfig, EvalRun};
    use grouprec_model::{GroupRec, RelationMode};

    const SYNTHETIC: &str = include_str!("../../../configs/eval/synthetic.toml");

    #[test]
    fn generator_overrides_are_strict() {
        let err = synthetic_config(Some(&serde_json::json!({"grops": [1, 2]})), 2048).unwrap_err();
        assert!(err.to_string().contains("grops"), "{err}");
        let c = synthetic_config(Some(&serde_json::json!({"groups": [1, 2]})), 64).unwrap();
        assert_eq!((c.groups, c.feature_dim), ((1, 2), 64));
    }

    #[test]
    fn the_synthetic_split_evaluates_in_chunks_and_whole_frames() {
        // Its models draw from the generator the training tests share.
        let _run = crate::e2e_tests::run_lock();
        // Tiny split, random weights: the run completes, counts add up, numbers are finite.
        let text = SYNTHETIC
            .replace("scenes = 16", "scenes = 2")
            .replace("batch_size = 8", "batch_size = 2");
        let device = grouprec_device::flex();
        let config = EvalConfig::from_toml(&text).unwrap();
        let mut run = EvalRun::from_config(config.clone());
        run.synthetic = Some(&SyntheticEvalSplit);
        let report = run.run(&device, &mut |_| {}).unwrap();
        assert_eq!(report.counts.frames_without_people, 0);
        assert!(report.counts.gt_people > 0);
        assert_eq!(report.counts.matched, report.counts.gt_people);
        for k in ["mpjpe_lsp", "pa_mpjpe_lsp", "pve"] {
            assert!(report.value(k).is_some_and(f64::is_finite), "{k}");
        }
        assert!(report.to_markdown().contains("RANDOM INITIALISATION"));
        // The whole-crowd mode: one sample per scene, the same people scored, the mode named.
        let mut whole = EvalRun::from_config(config.clone());
        whole.config.model.relation = RelationMode::Neighbourhoods;
        whole.synthetic = Some(&SyntheticEvalSplit);
        let w = whole.run(&device, &mut |_| {}).unwrap();
        assert_eq!(
            (w.counts.gt_people, w.counts.matched),
            (report.counts.gt_people, report.counts.gt_people)
        );
        assert!(w.value("mpjpe_lsp").is_some_and(f64::is_finite));
        assert!(
            w.to_markdown().contains("whole frames, neighbourhoods of 8"),
            "{}",
            w.to_markdown()
        );
        // A training checkpoint directory: its model.safetensors is read strictly.
        let dir = std::env::temp_dir().join(format!("grouprec-eval-ckpt-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let model = GroupRec::new(&config.model, &device).unwrap();
        model.save_safetensors(&dir.join(crate::checkpoint::MODEL_FILE)).unwrap();
        let mut from_dir = EvalRun::from_config(config);
        from_dir.synthetic = Some(&SyntheticEvalSplit);
        from_dir.weights = Some(grouprec_io::CheckpointSpec::new(&dir));
        let r = from_dir.run(&device, &mut |_| {}).unwrap();
        assert!(r.run.weights.is_some_and(|w| w.ends_with("model.safetensors")));
        let _ = std::fs::remove_dir_all(&dir);
    }
}
