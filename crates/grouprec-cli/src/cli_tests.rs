//! The command line's one vocabulary: `--output` where a command writes, `--body-model` where
//! it reads a body model, `--arch` for an architecture, examples in every `--help`, and the
//! former spellings still parsing (hidden) for one release.

#![allow(clippy::unwrap_used, clippy::panic)]

use std::path::{Path, PathBuf};

use clap::{CommandFactory, Parser};

use super::{Cli, Command};
use crate::bench::BenchCommand;
use crate::data_cmd::DataCommand;
use crate::model_cmd::{WeightsCommand, WeightsModel};
use crate::smpl_cmd::SmplCommand;

fn parse(line: &str) -> Command {
    match Cli::try_parse_from(line.split_whitespace()) {
        Ok(cli) => cli.command,
        Err(e) => panic!("{line}: {e}"),
    }
}

fn rejects(line: &str) {
    assert!(Cli::try_parse_from(line.split_whitespace()).is_err(), "{line} parsed");
}

#[test]
fn the_command_line_is_consistent() {
    // clap's own checks: no clashing names, every reference to an argument resolves
    Cli::command().debug_assert();
}

/// Every shown leaf command with its full path (`["smpl", "convert"]`); hidden former
/// spellings are left out.
fn leaves(cmd: &clap::Command, path: Vec<String>, out: &mut Vec<(Vec<String>, clap::Command)>) {
    let subs: Vec<&clap::Command> =
        cmd.get_subcommands().filter(|c| c.get_name() != "help" && !c.is_hide_set()).collect();
    if subs.is_empty() {
        out.push((path, cmd.clone()));
        return;
    }
    for sub in subs {
        let mut p = path.clone();
        p.push(sub.get_name().to_owned());
        leaves(sub, p, out);
    }
}

fn long_flags(cmd: &clap::Command) -> Vec<String> {
    cmd.get_arguments()
        .filter(|a| !a.is_hide_set())
        .filter_map(|a| a.get_long().map(str::to_owned))
        .collect()
}

#[test]
fn every_command_shows_examples_and_one_vocabulary() {
    let mut all = Vec::new();
    leaves(&Cli::command(), Vec::new(), &mut all);
    let names: Vec<String> = all.iter().map(|(p, _)| p.join(" ")).collect();
    for expected in ["smpl convert", "data cache-features", "import-weights", "bench model"] {
        assert!(names.iter().any(|n| n == expected), "{expected} missing from {names:?}");
    }
    for (path, cmd) in &all {
        let name = path.join(" ");
        let mut cmd = cmd.clone();
        let help = cmd.render_long_help().to_string();
        assert!(help.contains("Examples:\n  grouprec "), "`grouprec {name} --help`:\n{help}");
        // the examples are invocations of this command
        assert!(help.contains(&format!("  grouprec {name} ")), "`{name}` examples:\n{help}");
        let flags = long_flags(&cmd);
        for old in ["out", "model", "smpl"] {
            assert!(!flags.iter().any(|f| f == old), "`grouprec {name}` shows --{old}");
        }
        for cited in ["spec §", "§", "issue #", "the mission", "reference-spec"] {
            assert!(!help.contains(cited), "`grouprec {name} --help` cites {cited:?}:\n{help}");
        }
    }
}

#[test]
fn commands_that_write_take_output() {
    let writers = [
        "smpl convert",
        "smpl export-obj",
        "import-weights",
        "export-weights",
        "train",
        "eval",
        "infer",
        "data cache-features",
    ];
    let mut all = Vec::new();
    leaves(&Cli::command(), Vec::new(), &mut all);
    for (path, cmd) in &all {
        let name = path.join(" ");
        let flags = long_flags(cmd);
        assert_eq!(
            flags.iter().any(|f| f == "output"),
            writers.contains(&name.as_str()),
            "`grouprec {name}`: --output where (and only where) it writes: {flags:?}"
        );
    }
    match parse("grouprec smpl convert --body-model b.pkl --output o.safetensors") {
        Command::Smpl { command: SmplCommand::Convert { body_model, output, .. } } => {
            assert_eq!(
                (body_model.unwrap(), output.unwrap()),
                ("b.pkl".into(), "o.safetensors".into())
            );
        }
        other => panic!("{other:?}"),
    }
    match parse("grouprec data cache-features --config c.toml --output cache") {
        Command::Data { command: DataCommand::CacheFeatures(a) } => {
            assert_eq!(a.output, Some(PathBuf::from("cache")));
        }
        other => panic!("{other:?}"),
    }
}

#[test]
fn commands_that_read_a_body_model_take_body_model() {
    let readers =
        ["smpl convert", "smpl info", "smpl export-obj", "bench smpl", "bench model", "infer"];
    let mut all = Vec::new();
    leaves(&Cli::command(), Vec::new(), &mut all);
    for (path, cmd) in &all {
        let name = path.join(" ");
        let flags = long_flags(cmd);
        assert_eq!(
            flags.iter().any(|f| f == "body-model"),
            readers.contains(&name.as_str()),
            "`grouprec {name}`: --body-model where (and only where) it reads one: {flags:?}"
        );
    }
    match parse("grouprec bench model --body-model b.npz") {
        Command::Bench { command: BenchCommand::Model { body_model, .. } } => {
            assert_eq!(body_model, Some(PathBuf::from("b.npz")));
        }
        other => panic!("{other:?}"),
    }
}

#[test]
fn the_former_spellings_still_parse() {
    // import-weights IN --out OUT --model M
    match parse("grouprec import-weights in.pkl --out out.bpk --model relation_joint") {
        Command::ImportWeights(a) => {
            assert_eq!(a.output_path(WeightsCommand::Import), Path::new("out.bpk"));
            assert!(
                matches!(a.arch.arch, WeightsModel::GroupRec(k) if k.name() == "relation_joint")
            );
        }
        other => panic!("{other:?}"),
    }
    match parse("grouprec export-weights in.bpk --out out.safetensors") {
        Command::ExportWeights(a) => {
            assert_eq!(a.output_path(WeightsCommand::Export), Path::new("out.safetensors"));
        }
        other => panic!("{other:?}"),
    }
    // smpl convert IN OUT (positional)
    match parse("grouprec smpl convert in.pkl out.safetensors --halpe h.npy") {
        Command::Smpl {
            command: SmplCommand::Convert { body_model, legacy_input, legacy_output, halpe, .. },
        } => {
            assert_eq!(body_model, None);
            assert_eq!(legacy_input, Some("in.pkl".into()));
            assert_eq!(legacy_output, Some("out.safetensors".into()));
            assert_eq!(halpe, Some("h.npy".into()));
        }
        other => panic!("{other:?}"),
    }
    // smpl info / export-obj --model, bench smpl --model, bench model --smpl
    for line in [
        "grouprec smpl info --model b.pkl",
        "grouprec smpl export-obj --model b.pkl",
        "grouprec bench smpl --model b.pkl",
        "grouprec bench model --smpl b.pkl",
    ] {
        let body = match parse(line) {
            Command::Smpl { command: SmplCommand::Info { body_model } }
            | Command::Smpl { command: SmplCommand::ExportObj { body_model, .. } }
            | Command::Bench { command: BenchCommand::Smpl { body_model, .. } }
            | Command::Bench { command: BenchCommand::Model { body_model, .. } } => body_model,
            other => panic!("{line}: {other:?}"),
        };
        assert_eq!(body, Some(PathBuf::from("b.pkl")), "{line}");
    }
    // infer --model
    match parse("grouprec infer a.jpg --random-weights --boxes b.json --model relation_joint") {
        Command::Infer(a) => assert_eq!(a.arch.name(), "relation_joint"),
        other => panic!("{other:?}"),
    }
    // top-level cache-features, hidden but working
    match parse("grouprec cache-features --config c.toml") {
        Command::CacheFeatures(a) => assert_eq!(a.config, PathBuf::from("c.toml")),
        other => panic!("{other:?}"),
    }
    let top = Cli::command().render_long_help().to_string();
    assert!(!top.contains("cache-features"), "the old spelling is hidden:\n{top}");
    // the old and new spellings of one argument cannot both be given
    rejects("grouprec smpl convert in.pkl --body-model b.pkl");
    rejects("grouprec smpl convert in.pkl out.st --output o.st");
    rejects("grouprec smpl convert");
}

#[test]
fn default_outputs_share_one_root() {
    let import = |line: &str, command| match parse(line) {
        Command::ImportWeights(a) | Command::ExportWeights(a) => a.output_path(command),
        other => panic!("{other:?}"),
    };
    assert_eq!(
        import("grouprec import-weights data/relation_head_checkpoint.pkl", WeightsCommand::Import),
        Path::new("output/weights/relation_head_checkpoint.bpk")
    );
    assert_eq!(
        import("grouprec export-weights output/weights/head.bpk", WeightsCommand::Export),
        Path::new("output/weights/head.safetensors")
    );
    assert_eq!(
        import(
            "grouprec import-weights bytetrack_x_mot17.pth.tar --arch yolox_x",
            WeightsCommand::Import
        ),
        Path::new("output/weights/bytetrack_x_mot17.safetensors")
    );
    match parse("grouprec infer a.jpg --random-weights --boxes b.json") {
        Command::Infer(a) => assert_eq!(a.output, Path::new("output/infer")),
        other => panic!("{other:?}"),
    }
}

#[test]
fn commands_that_decode_images_take_image_max_bytes() {
    // `data stats` counts annotations and decodes no image, so it has no decoder limit
    let decoders = ["train", "eval", "infer", "data cache-features"];
    let mut all = Vec::new();
    leaves(&Cli::command(), Vec::new(), &mut all);
    for (path, cmd) in &all {
        let name = path.join(" ");
        assert_eq!(
            long_flags(cmd).iter().any(|f| f == "image-max-bytes"),
            decoders.contains(&name.as_str()),
            "`grouprec {name}`: --image-max-bytes where (and only where) it decodes images"
        );
    }
    let gib8 = 8u64 << 30;
    for line in [
        "grouprec train --config c.toml",
        "grouprec eval --config c.toml",
        "grouprec infer a.jpg --random-weights --boxes b.json",
        "grouprec data cache-features --config c.toml",
        "grouprec cache-features --config c.toml",
    ] {
        let limit = |command: Command| match command {
            Command::Train(a) => a.image_limit,
            Command::Eval(a) => a.image_limit,
            Command::Infer(a) => a.image_limit,
            Command::Data { command: DataCommand::CacheFeatures(a) }
            | Command::CacheFeatures(a) => a.image_limit,
            other => panic!("{line}: {other:?}"),
        };
        assert_eq!(limit(parse(line)).image_max_bytes, None, "{line}");
        let given = limit(parse(&format!("{line} --image-max-bytes {gib8}")));
        assert_eq!(given.image_max_bytes, Some(gib8), "{line}");
        assert_eq!(given.read_options().max_alloc, gib8);
        // a byte count: not zero (no image would decode), not negative, no unit suffix
        for bad in ["0", "-1", "4GiB", "1.5e9"] {
            rejects(&format!("{line} --image-max-bytes {bad}"));
        }
    }
    // without the flag the datasets keep their own key; with it every dataset takes the flag's
    let mut data = grouprec_data::config::DataConfig::from_toml(
        "[[data.datasets]]\nname = \"a\"\nformat = \"coco\"\nroot = \"a.json\"\n\
         [[data.datasets]]\nname = \"b\"\nformat = \"coco\"\nroot = \"b.json\"\nimage_max_bytes = 1000\n",
        Path::new("data.toml"),
    )
    .unwrap();
    let keys = |d: &grouprec_data::config::DataConfig| -> Vec<u64> {
        d.datasets.iter().map(|d| d.image_max_bytes).collect()
    };
    crate::data_cmd::ImageLimitArgs::default().apply(&mut data.datasets);
    assert_eq!(keys(&data), [grouprec_image::DECODE_MAX_ALLOC, 1000]);
    assert_eq!(
        crate::data_cmd::ImageLimitArgs::default().read_options(),
        grouprec_image::decode::ReadOptions::default()
    );
    crate::data_cmd::ImageLimitArgs { image_max_bytes: Some(gib8) }.apply(&mut data.datasets);
    assert_eq!(keys(&data), [gib8, gib8]);
}
