//! The commands are their library pipelines with the options of the command line: `grouprec
//! eval` writes the report `grouprec_eval::run::EvalRun` returns for the same config and
//! weights.
#![allow(clippy::unwrap_used)]

use std::process::Command;

use grouprec_eval::run::{EvalConfig, EvalRun};
use grouprec_io::CheckpointSpec;
use grouprec_model::RelationHeadConfig;

const BIN: &str = env!("CARGO_BIN_EXE_grouprec");

#[test]
fn eval_writes_the_report_of_the_library_run() {
    let dir = std::env::temp_dir().join(format!("grouprec-pipelines-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let root = grouprec_data::fixtures::example_official(&dir, "COCO").unwrap();
    let device = grouprec_device::flex();
    let weights = dir.join("head.safetensors");
    RelationHeadConfig::official().init(&device).save_safetensors(&weights).unwrap();
    let config = dir.join("eval.toml");
    std::fs::write(
        &config,
        format!(
            "batch_size = 4\n[model]\nmodel = \"relation_head\"\n\
             [data]\nsource = \"dataset\"\n[data.dataset]\nname = \"COCO\"\n\
             format = \"official_pkl\"\nroot = \"{}\"\nsplit = \"test\"\n\
             [protocol]\npreset = \"synthetic\"\n",
            root.display()
        ),
    )
    .unwrap();
    let mut run = EvalRun::from_config(EvalConfig::from_file(&config).unwrap());
    run.weights = Some(CheckpointSpec::new(&weights));
    run.device_label = "flex".into();
    let report = run.run(&device, &mut |_| {}).unwrap();
    assert_eq!(report.counts.gt_people, 14);
    let out = dir.join("report");
    let cli = Command::new(BIN)
        .args(["eval", "--config", config.to_str().unwrap()])
        .args(["--weights", weights.to_str().unwrap(), "--device", "flex"])
        .args(["--output", out.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(cli.status.success(), "{}", String::from_utf8_lossy(&cli.stderr));
    // Compared as text: serde_json's default float parser may land one ulp off the shortest
    // representation it wrote (409.67716897524923 read back as 409.6771689752492), so a
    // parsed comparison can fail for equal reports.
    let written = std::fs::read_to_string(out.join("report.json")).unwrap();
    assert_eq!(written, serde_json::to_string_pretty(&report).unwrap());
    let markdown = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert_eq!(markdown, report.to_markdown());
    let stderr = String::from_utf8_lossy(&cli.stderr);
    assert!(stderr.contains(&format!("read {}: ", weights.display())), "{stderr}");
    std::fs::remove_dir_all(&dir).unwrap();
}
