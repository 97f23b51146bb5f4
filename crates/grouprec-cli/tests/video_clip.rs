//! `grouprec infer VIDEO --track` through the system's FFmpeg — here a stand-in `ffmpeg` /
//! `ffprobe` on the test's own `PATH` (the real one is not needed to check the plumbing):
//! frames decoded into the output, the video's rate read, the clip tracked, its overlays
//! handed to the encoder; without FFmpeg one line naming the fix.
#![cfg(unix)] // the stand-ins are shell scripts
#![allow(clippy::unwrap_used)]

use std::os::unix::fs::PermissionsExt;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use grouprec_image::{Rgb, RgbImage};

const BIN: &str = env!("CARGO_BIN_EXE_grouprec");

fn scratch(test: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("grouprec-video-{test}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn script(path: &Path, body: &str) {
    std::fs::write(path, format!("#!/bin/sh\n{body}\n")).unwrap();
    std::fs::set_permissions(path, std::fs::Permissions::from_mode(0o755)).unwrap();
}

fn run(dir: &Path, path_var: &str, args: &[&str]) -> Output {
    Command::new(BIN).args(args).current_dir(dir).env("PATH", path_var).output().unwrap()
}

/// A detections file with two people moving right through `frames` frames.
fn detections(path: &Path, frames: usize) {
    let images: Vec<serde_json::Value> = (1..=frames)
        .map(|i| serde_json::json!({"id": i, "file_name": format!("frame_{i:06}.png"), "width": 320, "height": 240}))
        .collect();
    let boxes: Vec<serde_json::Value> = (1..=frames)
        .flat_map(|i| {
            let x = 10.0 + 6.0 * i as f64;
            [
                serde_json::json!({"image_id": i, "category_id": 1, "bbox": [x, 40.0, 50.0, 160.0], "score": 0.9}),
                serde_json::json!({"image_id": i, "category_id": 1, "bbox": [260.0 - x, 30.0, 50.0, 160.0], "score": 0.8}),
            ]
        })
        .collect();
    let doc = serde_json::json!({"images": images, "annotations": boxes});
    std::fs::write(path, serde_json::to_vec(&doc).unwrap()).unwrap();
}

#[test]
fn a_video_is_decoded_tracked_and_its_overlays_encoded() {
    let dir = scratch("clip");
    let bin = dir.join("bin");
    std::fs::create_dir_all(&bin).unwrap();
    RgbImage::from_fn(320, 240, |x, y| Rgb([(x % 250) as u8, (y % 200) as u8, 60]))
        .save(dir.join("still.png"))
        .unwrap();
    // ffmpeg: six copies of the still for a decode, a stub file for an encode
    script(
        &bin.join("ffmpeg"),
        &format!(
            "for last; do :; done\ncase \"$last\" in\n  *%06d.png) d=$(dirname \"$last\"); \
             for i in 1 2 3 4 5 6; do cp {} \"$d/frame_00000$i.png\"; done;;\n  *.mp4) echo \
             stub > \"$last\";;\nesac",
            dir.join("still.png").display()
        ),
    );
    script(&bin.join("ffprobe"), "echo 25/1");
    std::fs::write(dir.join("clip.mp4"), b"not decoded by the stand-in").unwrap();
    detections(&dir.join("boxes.json"), 6);
    let path_var = format!("{}:/usr/bin:/bin", bin.display());
    let args = [
        "infer",
        "clip.mp4",
        "--track",
        "--random-weights",
        "--arch",
        "relation_joint",
        "--boxes",
        "boxes.json",
        "--output",
        "out",
    ];
    let out = run(&dir, &path_var, &args);
    let stderr = String::from_utf8_lossy(&out.stderr);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{stderr}\n{stdout}");
    assert!(stdout.contains("6 frame(s) written to out (2 tracks"), "{stdout}");
    assert!(dir.join("out/frames/frame_000006.png").is_file());
    let clip: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.join("out/clip.json")).unwrap()).unwrap();
    assert_eq!(clip["fps"].as_f64(), Some(25.0), "the video's rate, read by ffprobe");
    assert_eq!(clip["frames"][3]["track_ids"], serde_json::json!([1, 2]));
    assert!(dir.join("out/tracks/1.npz").is_file());
    assert_eq!(std::fs::read(dir.join("out/clip_overlay.mp4")).unwrap(), b"stub\n");
    // --fps wins over the video's rate
    let mut with_fps: Vec<&str> =
        args.iter().map(|a| if *a == "out" { "out12" } else { a }).collect();
    with_fps.extend(["--fps", "12"]);
    let out = run(&dir, &path_var, &with_fps);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let clip: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.join("out12/clip.json")).unwrap()).unwrap();
    assert_eq!(clip["fps"].as_f64(), Some(12.0));
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn without_ffmpeg_or_without_track_a_video_is_one_clear_line() {
    let dir = scratch("missing");
    std::fs::write(dir.join("clip.mp4"), b"x").unwrap();
    let no_ffmpeg = dir.join("empty");
    std::fs::create_dir_all(&no_ffmpeg).unwrap();
    let out = run(
        &dir,
        &no_ffmpeg.display().to_string(),
        &["infer", "clip.mp4", "--track", "--random-weights", "--boxes", "b.json"],
    );
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(
        stderr.contains("video clip.mp4: `ffmpeg` is not on the PATH: install FFmpeg"),
        "{stderr}"
    );
    assert_eq!(stderr.trim().lines().filter(|l| l.starts_with("error")).count(), 1, "{stderr}");
    let out =
        run(&dir, "/usr/bin:/bin", &["infer", "clip.mp4", "--random-weights", "--boxes", "b.json"]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("clip.mp4 is a video: add --track"), "{stderr}");
    std::fs::remove_dir_all(&dir).unwrap();
}
