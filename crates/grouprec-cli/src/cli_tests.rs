//! The command line's one vocabulary: `--output` where a command writes, `--body-model` where
//! it reads a body model, `--arch` for an architecture, examples in every `--help`, the
//! developer tools apart from the user commands, and no second spelling of anything.

#![allow(clippy::unwrap_used, clippy::panic)]

use std::path::{Path, PathBuf};

use clap::{CommandFactory, Parser};

use super::{Cli, Command};
use crate::data_cmd::DataCommand;
use crate::smpl_cmd::SmplCommand;
use crate::weights_cmd::{WeightsCommand, WeightsModel};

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

/// Every leaf command with its full path (`["smpl", "convert"]`), the developer tools
/// included.
fn leaves(cmd: &clap::Command, path: Vec<String>, out: &mut Vec<(Vec<String>, clap::Command)>) {
    let subs: Vec<&clap::Command> =
        cmd.get_subcommands().filter(|c| c.get_name() != "help").collect();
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
    cmd.get_arguments().filter_map(|a| a.get_long().map(str::to_owned)).collect()
}

#[test]
fn nothing_is_hidden_but_the_developer_tools_and_nothing_has_two_names() {
    fn walk(cmd: &clap::Command, path: &str) {
        for a in cmd.get_arguments() {
            assert!(!a.is_hide_set(), "`{path}` hides --{:?}", a.get_long());
            let aliases: Vec<&str> = a.get_all_aliases().unwrap_or_default();
            assert!(aliases.is_empty(), "`{path}` --{:?} has aliases {aliases:?}", a.get_long());
        }
        for sub in cmd.get_subcommands() {
            let name = format!("{path} {}", sub.get_name());
            let developer = path == "grouprec" && super::DEVELOPER_TOOLS.contains(&sub.get_name());
            assert_eq!(sub.is_hide_set(), developer, "`{name}`");
            assert_eq!(sub.get_all_aliases().count(), 0, "`{name}` has aliases");
            walk(sub, &name);
        }
    }
    walk(&Cli::command(), "grouprec");
}

#[test]
fn the_top_level_help_lists_the_developer_tools_apart() {
    let help = super::command().render_help().to_string();
    let commands = help.find("Commands:").unwrap();
    let tools = help.find("Developer tools:").unwrap();
    let options = help.find("Options:").unwrap();
    assert!(commands < tools && tools < options, "{help}");
    let (users, developers) = (&help[commands..tools], &help[tools..options]);
    for user in ["train", "eval", "infer", "annotate", "weights", "smpl", "model", "data"] {
        assert!(users.contains(&format!("\n  {user} ")), "{user} under Commands:\n{help}");
    }
    // (The column width follows the longest command name.)
    let parity = developers.lines().find(|l| l.starts_with("  parity ")).unwrap_or_default();
    assert!(
        parity["  parity ".len()..]
            .trim_start()
            .starts_with("Compare against the golden outputs of the official"),
        "{help}"
    );
    assert!(!users.contains("parity"), "{help}");
    for gone in ["bench", "import-weights", "export-weights", "cache-features"] {
        assert!(!help.contains(gone), "{gone} in\n{help}");
        rejects(&format!("grouprec {gone}"));
    }
}

#[test]
fn every_command_shows_examples_and_one_vocabulary() {
    let mut all = Vec::new();
    leaves(&Cli::command(), Vec::new(), &mut all);
    let names: Vec<String> = all.iter().map(|(p, _)| p.join(" ")).collect();
    for expected in ["smpl convert", "data cache-features", "weights convert", "parity"] {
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
        "weights convert",
        "train",
        "eval",
        "infer",
        "annotate",
        "data cache-features",
        "data render",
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
            assert_eq!((body_model, output.unwrap()), ("b.pkl".into(), "o.safetensors".into()));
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
    let readers = ["smpl convert", "smpl info", "smpl export-obj", "infer", "annotate"];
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
    match parse("grouprec smpl info --body-model b.npz") {
        Command::Smpl { command: SmplCommand::Info { body_model } } => {
            assert_eq!(body_model, Some(PathBuf::from("b.npz")));
        }
        other => panic!("{other:?}"),
    }
}

#[test]
fn the_former_spellings_are_gone() {
    for line in [
        "grouprec weights convert in.pkl --out out.bpk",
        "grouprec weights convert in.pkl --model relation_joint",
        "grouprec smpl convert in.pkl out.safetensors",
        "grouprec smpl info --model b.pkl",
        "grouprec smpl export-obj --model b.pkl",
        "grouprec infer a.jpg --random-weights --boxes b.json --model relation_joint",
        "grouprec cache-features --config c.toml",
        "grouprec import-weights in.pkl",
        "grouprec export-weights in.bpk",
        "grouprec bench all",
    ] {
        rejects(line);
    }
}

#[test]
fn weights_convert_and_inspect_take_one_set_of_options_for_every_family() {
    for arch in ["relation_head", "relation_joint", "yolox_x"] {
        let line = format!(
            "grouprec weights convert in.pth --arch {arch} --format safetensors --key ema \
             --output o.safetensors"
        );
        match parse(&line) {
            Command::Weights { command: WeightsCommand::Convert(a) } => {
                assert_eq!(a.arch.arch, arch.parse::<WeightsModel>().unwrap());
                assert_eq!(a.layout.key.as_deref(), Some("ema"));
                assert_eq!(
                    a.output().unwrap(),
                    (grouprec_store::WeightFileFormat::Safetensors, "o.safetensors".into())
                );
            }
            other => panic!("{other:?}"),
        }
        match parse(&format!("grouprec weights inspect in.pth --arch {arch}")) {
            Command::Weights { command: WeightsCommand::Inspect(a) } => {
                assert_eq!(a.arch, Some(arch.parse().unwrap()));
            }
            other => panic!("{other:?}"),
        }
    }
    rejects("grouprec weights convert in.pth --format npz");
    rejects("grouprec weights convert in.pth --arch yolox_q");
}

#[test]
fn default_outputs_share_one_root() {
    let convert = |line: &str| match parse(line) {
        Command::Weights { command: WeightsCommand::Convert(a) } => a.output().unwrap().1,
        other => panic!("{other:?}"),
    };
    assert_eq!(
        convert("grouprec weights convert data/relation_head_checkpoint.pkl"),
        Path::new("output/weights/relation_head_checkpoint.bpk")
    );
    assert_eq!(
        convert("grouprec weights convert output/weights/head.bpk"),
        Path::new("output/weights/head.safetensors")
    );
    // a detector takes the same rule: the other format than the input's
    assert_eq!(
        convert("grouprec weights convert bytetrack_x_mot17.pth.tar --arch yolox_x"),
        Path::new("output/weights/bytetrack_x_mot17.bpk")
    );
    assert_eq!(
        convert("grouprec weights convert yolox_x.bpk --arch yolox_x"),
        Path::new("output/weights/yolox_x.safetensors")
    );
    match parse("grouprec infer a.jpg --random-weights --boxes b.json") {
        Command::Infer(a) => assert_eq!(a.output, Path::new("output/infer")),
        other => panic!("{other:?}"),
    }
}

#[test]
fn commands_that_decode_images_take_image_max_bytes() {
    // `data stats` counts annotations and decodes no image, so it has no decoder limit
    let decoders = ["train", "eval", "infer", "annotate", "data cache-features"];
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
    ] {
        let limit = |command: Command| match command {
            Command::Train(a) => a.image_limit,
            Command::Eval(a) => a.image_limit,
            Command::Infer(a) => a.image_limit,
            Command::Data { command: DataCommand::CacheFeatures(a) } => a.image_limit,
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
    crate::args::ImageLimitArgs::default().apply(&mut data.datasets);
    assert_eq!(keys(&data), [grouprec_image::DECODE_MAX_ALLOC, 1000]);
    assert_eq!(
        crate::args::ImageLimitArgs::default().read_options(),
        grouprec_image::decode::ReadOptions::default()
    );
    crate::args::ImageLimitArgs { image_max_bytes: Some(gib8) }.apply(&mut data.datasets);
    assert_eq!(keys(&data), [gib8, gib8]);
}

#[test]
fn infer_takes_tiled_detection_and_refuses_it_with_given_boxes() {
    use grouprec_detect::tiles::{
        DEFAULT_TILE_BATCH, MatchMetric, MergeKind, MergeSpec, SliceSize, TileOptions,
    };
    let infer = |line: &str| match parse(line) {
        Command::Infer(a) => a,
        other => panic!("{other:?}"),
    };
    let base = "grouprec infer a.jpg --random-weights --detector-weights d.pth";
    assert_eq!(infer(base).detector.tiles().unwrap(), None);
    let tiled = infer(&format!(
        "{base} --tiles 640x800 --tile-overlap 0.3 --tile-merge nms --tile-metric iou \
         --tile-threshold 0.6 --no-full-image-pass"
    ));
    assert_eq!(
        tiled.detector.tiles().unwrap(),
        Some(TileOptions {
            slice: SliceSize::Fixed([640, 800]),
            overlap_h: 0.3,
            overlap_w: 0.3,
            merge: MergeSpec { kind: MergeKind::Nms, metric: MatchMetric::Iou, threshold: 0.6 },
            full_image_pass: false,
            batch: DEFAULT_TILE_BATCH,
        })
    );
    // `auto` and a side alone take SAHI's defaults for the rest
    let auto = infer(&format!("{base} --tiles auto")).detector.tiles().unwrap().unwrap();
    assert_eq!(auto, TileOptions { slice: SliceSize::Auto, ..TileOptions::default() });
    let side = infer(&format!("{base} --tiles 512")).detector.tiles().unwrap().unwrap();
    assert_eq!(side, TileOptions::default());
    // the tile flags only with --tiles; sizes and names checked when parsing
    for flags in [
        "--tile-overlap 0.3",
        "--tile-merge nms",
        "--tile-metric iou",
        "--tile-threshold 0.6",
        "--no-full-image-pass",
        "--tiles",
        "--tiles 0",
        "--tiles 64x0",
        "--tiles big",
        "--tiles 512 --tile-merge lsnms",
        "--tiles 512 --tile-metric giou",
    ] {
        rejects(&format!("{base} {flags}"));
    }
    // values out of range: one error naming the value, before anything is loaded
    for (flags, says) in [
        ("--tiles 512 --tile-overlap 1", "overlap height ratio 1: must be at least 0"),
        ("--tiles 512 --tile-overlap=-0.2", "ratio -0.2"),
        ("--tiles auto --tile-threshold 1.5", "match threshold 1.5"),
    ] {
        let err = infer(&format!("{base} {flags}")).detector.tiles().unwrap_err().to_string();
        assert!(err.contains(says), "{flags}: {err}");
    }
    // given boxes mean no detector: --tiles with --boxes is one clear line, before the boxes
    // file is read
    let given = infer("grouprec infer a.jpg --random-weights --boxes missing.json --tiles auto");
    let err = crate::error_line::one_line(given.options().unwrap_err().as_ref());
    assert!(!err.contains('\n') && err.contains("--tiles") && err.contains("--boxes"), "{err}");
    assert!(!err.contains("missing.json"), "{err}");
}

#[test]
fn infer_tracks_a_clip_with_the_flags_of_bytetrack_and_the_smoothing() {
    use grouprec_infer::{ClipOptions, Smoothing};
    let infer = |line: &str| match parse(line) {
        Command::Infer(a) => a,
        other => panic!("{other:?}"),
    };
    let base = "grouprec infer frames/ --random-weights --boxes d.json";
    let plain = infer(base);
    assert!(!plain.clip.track);
    assert_eq!(infer(&format!("{base} --track")).clip.options(None), ClipOptions::default());
    let set = infer(&format!(
        "{base} --track --fps 25 --track-thresh 0.6 --track-buffer 60 --match-thresh 0.9 \
         --smooth-min-cutoff 2 --smooth-beta 0.1 --min-track-frames 8"
    ))
    .clip
    .options(Some(50.0));
    assert_eq!(
        (set.tracker.frame_rate, set.tracker.track_thresh, set.tracker.track_buffer),
        (25.0, 0.6, 60)
    );
    assert_eq!((set.tracker.match_thresh, set.min_track_frames), (0.9, 8));
    let Smoothing::OneEuro(p) = set.smoothing else { panic!("{set:?}") };
    assert_eq!((p.min_cutoff, p.beta), (2.0, 0.1));
    let off = infer(&format!("{base} --track --smooth off --no-mp4")).clip.options(None);
    assert!(!off.mp4);
    // a video's own rate unless --fps is given
    assert_eq!(infer(&format!("{base} --track")).clip.options(Some(25.0)).tracker.frame_rate, 25.0);
    assert_eq!(off.smoothing, Smoothing::Off);
    // the clip flags only with --track
    for flags in ["--fps 25", "--smooth off", "--track-buffer 3", "--min-track-frames 2"] {
        rejects(&format!("{base} {flags}"));
    }
    // values out of range: one error naming the flag
    let bad = infer(&format!("{base} --track --fps 0")).clip.options(None);
    assert!(bad.validate().unwrap_err().to_string().contains("--fps 0"));
}

#[test]
fn infer_notes_the_neighbourhoods_for_crowds_beyond_a_sample() {
    use grouprec_model::RelationMode;
    let note = crate::infer_cmd::crowd_note(RelationMode::Chunks, 8, 2).unwrap();
    assert!(note.starts_with("note: 2 image(s) have more than 8 people"), "{note}");
    assert!(note.contains("--relation neighbourhoods"), "{note}");
    assert_eq!(crate::infer_cmd::crowd_note(RelationMode::Chunks, 8, 0), None);
    assert_eq!(crate::infer_cmd::crowd_note(RelationMode::Neighbourhoods, 8, 3), None);
}
