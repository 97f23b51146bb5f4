//! Video files in and out through the system's FFmpeg, found on the `PATH` when a video is
//! asked for: decoding a clip into numbered PNG frames (`ffmpeg`), reading its frame rate
//! (`ffprobe`), and encoding a clip's overlays as an MP4. No video library is linked, so the
//! build needs none; without FFmpeg a video input is one clear error naming the fix, and a
//! folder of frames works everywhere.
//!
//! Why FFmpeg rather than a crate: no pure-Rust decoder covers the codecs phones and cameras
//! write (H.264 / HEVC in MP4 / MOV), and the wrappers of FFmpeg's libraries need them (and
//! their headers) at build time.

use std::path::{Path, PathBuf};
use std::process::Command;

use crate::InferError;

/// File extensions taken as video.
pub const VIDEO_EXTENSIONS: [&str; 8] = ["mp4", "mov", "avi", "mkv", "webm", "m4v", "mpg", "mpeg"];

/// Whether `path` names a video file (by its extension).
pub fn is_video(path: &Path) -> bool {
    path.extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| VIDEO_EXTENSIONS.iter().any(|v| v.eq_ignore_ascii_case(e)))
}

/// A program of FFmpeg's on the `PATH`: its path, or why not.
fn program(name: &str, video: &Path) -> Result<PathBuf, InferError> {
    let path = std::env::var_os("PATH").unwrap_or_default();
    std::env::split_paths(&path).map(|dir| dir.join(name)).find(|p| p.is_file()).ok_or_else(|| {
        InferError::Video {
            path: video.to_owned(),
            reason: format!(
                "`{name}` is not on the PATH: install FFmpeg (e.g. `apt install ffmpeg`, \
                 `brew install ffmpeg`), or give the clip's frames as a folder of images"
            ),
        }
    })
}

/// An image sequence named as FFmpeg names one, `img_%04d.png` (or `%d`): its files for the
/// numbers from 0 — or from 1 when there is no 0 — upwards, up to the first one missing.
/// `None` when the file name holds no such pattern; an error when no file matches.
pub fn sequence_frames(pattern: &Path) -> Option<Result<Vec<PathBuf>, InferError>> {
    let name = pattern.file_name()?.to_str()?;
    let start = name.find('%')?;
    let rest = &name[start + 1..];
    let digits = rest.find('d')?;
    let spec = &rest[..digits];
    if !spec.chars().all(|c| c.is_ascii_digit()) {
        return None;
    }
    let width: usize = spec.parse().unwrap_or(0);
    let (head, tail) = (&name[..start], &rest[digits + 1..]);
    let file = |n: usize| pattern.with_file_name(format!("{head}{n:0width$}{tail}"));
    let first = if file(0).is_file() { 0 } else { 1 };
    let frames: Vec<PathBuf> = (first..).map(file).take_while(|p| p.is_file()).collect();
    Some(if frames.is_empty() {
        Err(InferError::Video {
            path: pattern.to_owned(),
            reason: "no file of the image sequence exists (numbered from 0 or 1)".into(),
        })
    } else {
        Ok(frames)
    })
}

/// The frames of a decoded video.
#[derive(Debug, Clone, PartialEq)]
pub struct VideoFrames {
    /// The PNG frames, in order.
    pub frames: Vec<PathBuf>,
    /// The stream's frame rate, when `ffprobe` could read it.
    pub fps: Option<f64>,
}

/// Decodes every frame of `video` (`ffmpeg -i VIDEO -vsync passthrough DIR/frame_%06d.png`,
/// EXIF-free RGB PNGs) into `dir` (created), and reads its frame rate with `ffprobe` when that
/// is on the `PATH` too.
pub fn extract_frames(video: &Path, dir: &Path) -> Result<VideoFrames, InferError> {
    if !video.is_file() {
        return Err(InferError::Video { path: video.to_owned(), reason: "no such file".into() });
    }
    let ffmpeg = program("ffmpeg", video)?;
    std::fs::create_dir_all(dir).map_err(|e| InferError::io(dir, "creating", e))?;
    let pattern = dir.join("frame_%06d.png");
    let mut decode = Command::new(&ffmpeg);
    decode.args(["-nostdin", "-v", "error", "-y", "-i"]).arg(video);
    decode.args(["-vsync", "passthrough"]).arg(&pattern);
    run(&mut decode, video)?;
    let mut frames: Vec<PathBuf> = std::fs::read_dir(dir)
        .map_err(|e| InferError::io(dir, "reading", e))?
        .flatten()
        .map(|e| e.path())
        .filter(|p| {
            p.file_name()
                .and_then(|n| n.to_str())
                .is_some_and(|n| n.starts_with("frame_") && n.ends_with(".png"))
        })
        .collect();
    frames.sort();
    if frames.is_empty() {
        return Err(InferError::Video {
            path: video.to_owned(),
            reason: "ffmpeg wrote no frames".into(),
        });
    }
    Ok(VideoFrames { frames, fps: frame_rate(video) })
}

/// The first video stream's `r_frame_rate` (`ffprobe`), `None` without `ffprobe` or a
/// readable rate.
pub fn frame_rate(video: &Path) -> Option<f64> {
    let ffprobe = program("ffprobe", video).ok()?;
    let out = Command::new(ffprobe)
        .args(["-v", "error", "-select_streams", "v:0", "-show_entries", "stream=r_frame_rate"])
        .args(["-of", "default=noprint_wrappers=1:nokey=1"])
        .arg(video)
        .output()
        .ok()?;
    parse_rate(String::from_utf8_lossy(&out.stdout).trim())
}

/// `30000/1001` or `25` as frames per second; `None` for anything else or a rate ≤ 0.
pub fn parse_rate(text: &str) -> Option<f64> {
    let rate = match text.split_once('/') {
        Some((n, d)) => n.trim().parse::<f64>().ok()? / d.trim().parse::<f64>().ok()?,
        None => text.parse::<f64>().ok()?,
    };
    (rate.is_finite() && rate > 0.0).then_some(rate)
}

/// Encodes `pictures` (in order, all of one size) as an H.264 / MP4 video at `fps` with
/// FFmpeg's concat demuxer (`yuv420p`, sides cut to even). `Ok(false)` when `ffmpeg` is not on
/// the `PATH` (the pictures stay; the caller says so).
pub fn encode_mp4(pictures: &[PathBuf], fps: f64, output: &Path) -> Result<bool, InferError> {
    let Ok(ffmpeg) = program("ffmpeg", output) else { return Ok(false) };
    let list = output.with_extension("frames.txt");
    let duration = 1.0 / fps;
    let mut text = String::new();
    for p in pictures {
        let abs = std::fs::canonicalize(p).map_err(|e| InferError::io(p, "reading", e))?;
        text.push_str(&format!(
            "file '{}'\nduration {duration:.6}\n",
            abs.display().to_string().replace('\'', r"'\''")
        ));
    }
    // The concat demuxer ignores the last duration unless the last file is listed again.
    if let Some(last) = pictures.last() {
        let abs = std::fs::canonicalize(last).map_err(|e| InferError::io(last, "reading", e))?;
        text.push_str(&format!("file '{}'\n", abs.display().to_string().replace('\'', r"'\''")));
    }
    std::fs::write(&list, text).map_err(|e| InferError::io(&list, "writing", e))?;
    let mut encode = Command::new(&ffmpeg);
    encode.args(["-nostdin", "-v", "error", "-y", "-f", "concat", "-safe", "0", "-i"]).arg(&list);
    encode.args(["-vf", "scale=trunc(iw/2)*2:trunc(ih/2)*2", "-pix_fmt", "yuv420p"]);
    encode.args(["-r", &format!("{fps}")]).arg(output);
    let ran = run(&mut encode, output);
    let _ = std::fs::remove_file(&list);
    ran.map(|()| true)
}

/// Runs an FFmpeg command about `path`; its failure is an error naming `path` with FFmpeg's
/// last line.
fn run(command: &mut Command, path: &Path) -> Result<(), InferError> {
    let error = |reason: String| InferError::Video { path: path.to_owned(), reason };
    let out = command
        .output()
        .map_err(|e| error(format!("running {}: {e}", command.get_program().to_string_lossy())))?;
    if !out.status.success() {
        let stderr = String::from_utf8_lossy(&out.stderr);
        let last = stderr.lines().last().unwrap_or("no message");
        return Err(error(format!("ffmpeg failed ({}): {last}", out.status)));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]

    use super::*;

    #[test]
    fn rates_and_extensions_read_as_ffmpeg_writes_them() {
        assert_eq!(parse_rate("25"), Some(25.0));
        assert!((parse_rate("30000/1001").unwrap() - 29.97).abs() < 1e-3);
        assert_eq!(parse_rate("0/0"), None);
        assert_eq!(parse_rate("N/A"), None);
        assert!(is_video(Path::new("a/clip.MP4")) && is_video(Path::new("b.mkv")));
        assert!(!is_video(Path::new("frame.png")) && !is_video(Path::new("frames")));
    }

    #[test]
    fn an_image_sequence_pattern_lists_its_frames_in_order() {
        let dir = std::env::temp_dir().join(format!("grouprec-seq-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        for n in [1, 2, 3, 5] {
            std::fs::write(dir.join(format!("img_{n:04}.png")), b"").unwrap();
        }
        let frames = sequence_frames(&dir.join("img_%04d.png")).unwrap().unwrap();
        let names: Vec<String> =
            frames.iter().map(|p| p.file_name().unwrap().to_string_lossy().into_owned()).collect();
        assert_eq!(names, ["img_0001.png", "img_0002.png", "img_0003.png"], "up to the first gap");
        std::fs::write(dir.join("shot0.jpg"), b"").unwrap();
        assert_eq!(sequence_frames(&dir.join("shot%d.jpg")).unwrap().unwrap().len(), 1);
        assert!(sequence_frames(&dir.join("none_%03d.png")).unwrap().is_err());
        assert!(sequence_frames(&dir.join("plain.png")).is_none());
        assert!(sequence_frames(&dir.join("odd_%xd.png")).is_none());
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
