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

/// `grouprec annotate` on two photos from an AlphaPose results file: the files, the summary
/// line, the resume at the next run, and a rejection applied without refitting.
#[test]
fn annotate_writes_labels_resumes_and_applies_rejections() {
    let dir = std::env::temp_dir().join(format!("grouprec-annotate-cli-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(dir.join("photos")).unwrap();
    for name in ["a.png", "b.png"] {
        grouprec_data::fixtures::write_png(&dir.join("photos").join(name), 96, 72).unwrap();
    }
    let person = |image: &str, x: f64| {
        let kp: Vec<String> = (0..26)
            .map(|j| format!("{}, {}, 0.9", x + 1.0 + (j % 5) as f64, 10.0 + 2.0 * j as f64))
            .collect();
        format!(
            r#"{{"image_id": "{image}", "category_id": 1, "keypoints": [{}], "box": [{x}, 8, 20, 56], "score": 0.9}}"#,
            kp.join(", ")
        )
    };
    let entries = [person("a.png", 10.0), person("a.png", 50.0), person("b.png", 30.0)];
    std::fs::write(dir.join("keypoints.json"), format!("[{}]", entries.join(", "))).unwrap();
    std::fs::write(
        dir.join("model.toml"),
        "[model]\nmodel = \"relation\"\nbackbone = \"resnet50\"\nscales = [1, 3]\nslots = 4\n\
         appearance_dim = 32\nhidden_dim = 16\n",
    )
    .unwrap();
    let annotate = |extra: &[&str]| {
        let mut args = vec![
            "annotate",
            "photos",
            "--keypoints",
            "keypoints.json",
            "--random-weights",
            "--model-config",
            "model.toml",
            "--first-iterations",
            "1",
            "--later-iterations",
            "1",
            "--max-iterations",
            "3",
            "--review-max-side",
            "128",
            "--output",
            "out",
        ];
        args.extend_from_slice(extra);
        let out = Command::new(BIN).args(&args).current_dir(&dir).output().unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
        assert!(out.status.success(), "{stderr}");
        String::from_utf8_lossy(&out.stdout).into_owned()
    };
    let first = annotate(&[]);
    assert!(first.starts_with("2 image(s) annotated"), "{first}");
    assert!(first.contains("3 people written"), "{first}");
    for f in
        ["a.json", "b.json", "labels/a.pkl", "review/a.png", "annot/train.pkl", "annotate.json"]
    {
        assert!(dir.join("out").join(f).is_file(), "{f} missing");
    }
    let result: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.join("out/a.json")).unwrap()).unwrap();
    assert_eq!(result["schema_version"], 3);
    assert_eq!(result["people"].as_array().map(Vec::len), Some(2));
    assert!(result["fit"]["iterations"].as_u64().is_some_and(|n| n >= 3), "{}", result["fit"]);
    let second = annotate(&[]);
    assert!(second.starts_with("0 image(s) annotated"), "{second}");
    assert!(second.contains("2 done before"), "{second}");
    std::fs::write(dir.join("reject.json"), r#"{"a.png": [1]}"#).unwrap();
    let third = annotate(&["--reject", "reject.json"]);
    assert!(third.contains("2 people written") && third.contains("(1 rejected)"), "{third}");
    let _ = std::fs::remove_dir_all(&dir);
}
