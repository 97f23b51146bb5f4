//! The evaluation run from config text: strict parsing of the shipped configs, a backbone
//! model on crops cut from a dataset's images, the head on a dataset's features with weights
//! from a file, and what a run without the pieces it needs says.
#![allow(clippy::unwrap_used)]

use std::path::PathBuf;

use grouprec_io::CheckpointSpec;
use grouprec_model::{RelationHeadConfig, RelationMode};

use crate::run::{EvalConfig, EvalEvent, EvalRun};

fn configs() -> PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/eval")
}

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("grouprec-eval-run-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

#[test]
fn the_shipped_configs_parse_strictly() {
    for name in ["synthetic", "panoptic", "jta", "gigacrowd", "gigacrowd_whole_crowd", "demo"] {
        EvalConfig::from_file(&configs().join(format!("{name}.toml"))).unwrap();
    }
    // the two GigaCrowd configs differ in the relation mode (and the output) only
    let mode = |name: &str| EvalConfig::from_file(&configs().join(name)).unwrap().model.relation;
    assert_eq!(mode("gigacrowd.toml"), RelationMode::Chunks);
    assert_eq!(mode("gigacrowd_whole_crowd.toml"), RelationMode::Neighbourhoods);
    let synthetic = std::fs::read_to_string(configs().join("synthetic.toml")).unwrap();
    let err = EvalConfig::from_toml(&format!("{synthetic}\nbogus = 1\n")).unwrap_err();
    assert!(err.to_string().contains("bogus"), "{err}");
    let err = EvalConfig::from_toml(
        &synthetic.replace("preset = \"synthetic\"", "preset = \"synthetic\"\nbatch_sise = 3"),
    )
    .unwrap_err();
    assert!(err.to_string().contains("[protocol]") && err.to_string().contains("batch_sise"));
    // errors of a file name the file once
    let dir = scratch("files");
    let empty = dir.join("empty.toml");
    std::fs::write(&empty, "\n").unwrap();
    let err = EvalConfig::from_file(&empty).unwrap_err().to_string();
    assert_eq!(err, format!("{}: the config file is empty", empty.display()));
    let bad = dir.join("bad.toml");
    std::fs::write(&bad, format!("{synthetic}\nbogus = 1\n")).unwrap();
    let err = EvalConfig::from_file(&bad).unwrap_err().to_string();
    assert!(err.starts_with(&format!("parsing {}: ", bad.display())), "{err}");
    assert_eq!(err.matches("bad.toml").count(), 1, "{err}");
    // the default output and the surrogate
    let c = EvalConfig::from_toml(&synthetic).unwrap();
    assert_eq!(c.body_model_spec(), grouprec_smpl::load::BodyModelSpec::default());
    assert!(c.real_datasets().is_empty());
    // a synthetic split needs its maker
    let err = EvalRun::from_config(c).run(&grouprec_device::flex(), &mut |_| {}).unwrap_err();
    assert!(err.to_string().contains("synthetic split maker"), "{err}");
    std::fs::remove_dir_all(&dir).unwrap();
}

fn official_dataset_config(root: &std::path::Path, model: &str) -> String {
    format!(
        "batch_size = 4\n[model]\n{model}\n\
         [data]\nsource = \"dataset\"\n[data.dataset]\nname = \"COCO\"\n\
         format = \"official_pkl\"\nroot = \"{}\"\nsplit = \"test\"\n\
         [protocol]\npreset = \"synthetic\"\n",
        root.display()
    )
}

#[test]
fn a_backbone_model_runs_on_crops_cut_from_the_images() {
    // The full model (ResNet-50 + head, random weights) sees SPIN crops through the loader,
    // every person is scored.
    let dir = scratch("crops");
    let root = grouprec_data::fixtures::example_official(&dir, "COCO").unwrap();
    let model = "model = \"relation\"\nbackbone = \"resnet50\"\nscales = [1, 3]\nslots = 4\n\
                 appearance_dim = 32\nhidden_dim = 16";
    let config = EvalConfig::from_toml(&official_dataset_config(&root, model)).unwrap();
    assert_eq!(config.real_datasets(), ["COCO"]);
    let mut events = Vec::new();
    let report = EvalRun::from_config(config)
        .run(&grouprec_device::flex(), &mut |e| events.push(format!("{e:?}")))
        .unwrap();
    // 3 + 0 + 10 + 1 people in the fixture's four frames
    assert_eq!((report.counts.gt_people, report.counts.matched), (14, 14));
    assert!(report.value("mpjpe_lsp").is_some_and(f64::is_finite));
    assert!(report.to_markdown().contains("RANDOM INITIALISATION"));
    assert_eq!(events.first().map(String::as_str), Some("RandomWeights"), "{events:?}");
    assert!(events.last().is_some_and(|e| e.starts_with("Batch")), "{events:?}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn the_head_on_a_datasets_features_reads_its_weights_and_is_repeatable() {
    let dir = scratch("features");
    let root = grouprec_data::fixtures::example_official(&dir, "COCO").unwrap();
    let device = grouprec_device::flex();
    let weights = dir.join("head.safetensors");
    RelationHeadConfig::official().init(&device).save_safetensors(&weights).unwrap();
    let text = official_dataset_config(&root, "model = \"relation_head\"");
    let run = |weights: Option<CheckpointSpec>| {
        let mut run = EvalRun::from_config(EvalConfig::from_toml(&text).unwrap());
        run.weights = weights;
        run.device_label = "flex".into();
        let mut read = None;
        let report = run
            .run(&device, &mut |e| {
                if let EvalEvent::WeightsRead { file, report, head_only } = e {
                    read = Some((file.to_owned(), report.applied, head_only));
                }
            })
            .unwrap();
        (report, read)
    };
    let (a, read) = run(Some(CheckpointSpec::new(&weights)));
    assert_eq!(read, Some((weights.clone(), 216, false)));
    assert_eq!(a.run.weights.as_deref(), Some(weights.display().to_string().as_str()));
    assert_eq!(a.run.device, "flex");
    assert_eq!((a.counts.gt_people, a.counts.matched), (14, 14));
    let (b, _) = run(Some(CheckpointSpec::new(&weights)));
    assert_eq!(a.to_markdown(), b.to_markdown(), "same weights, same report");
    // A missing file is named, a directory means its model.safetensors.
    let mut missing = EvalRun::from_config(EvalConfig::from_toml(&text).unwrap());
    missing.weights = Some(CheckpointSpec::new(&dir));
    let err = missing.run(&device, &mut |_| {}).unwrap_err().to_string();
    assert!(err.contains("model.safetensors") && err.contains("no such file"), "{err}");
    std::fs::remove_dir_all(&dir).unwrap();
}
