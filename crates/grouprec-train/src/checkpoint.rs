//! Checkpoints: one directory per epoch holding everything a bit-for-bit resume needs, written
//! atomically (a temporary sibling directory renamed into place).
//!
//! ```text
//! <output>/checkpoints/epoch_0003/
//!     model.safetensors      official key names and layouts (loadable by `grouprec eval`)
//!     optimizer.safetensors  AdamW moments by parameter path + step counts
//!     state.toml             epoch, global step, schedule, host RNG, best record, history
//!                            (TOML: its floats round-trip exactly, serde_json's parser may
//!                            be 1 ulp off, and a resumed schedule must be bit-identical)
//!     config.toml            the config the run was started with (for the record)
//! <output>/checkpoints/best/ the same for the best validation epoch
//! ```

use std::fs;
use std::io::Write;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::TrainError;
use crate::rng::HostRngState;
use crate::schedule::{CyclicLrWithRestarts, ScheduleError, StepParams};

/// Version of [`TrainState`]'s layout.
pub const STATE_FORMAT: u32 = 1;
/// File names inside a checkpoint directory.
pub const MODEL_FILE: &str = grouprec_io::CHECKPOINT_WEIGHTS;
/// See [`MODEL_FILE`].
pub const OPTIMIZER_FILE: &str = "optimizer.safetensors";
/// See [`MODEL_FILE`].
pub const STATE_FILE: &str = "state.toml";
/// See [`MODEL_FILE`].
pub const CONFIG_FILE: &str = "config.toml";

/// The learning-rate / weight-decay schedule of a run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Schedule {
    /// The official cosine schedule with warm restarts.
    Sgdr(CyclicLrWithRestarts),
    /// Fixed values.
    Constant(StepParams),
}

impl Schedule {
    /// Call at the start of each epoch; returns the first batch's values.
    pub fn start_epoch(&mut self) -> StepParams {
        match self {
            Self::Sgdr(s) => s.start_epoch(),
            Self::Constant(p) => *p,
        }
    }

    /// The values for the next optimizer step.
    pub fn current(&self) -> Option<StepParams> {
        match self {
            Self::Sgdr(s) => s.current(),
            Self::Constant(p) => Some(*p),
        }
    }

    /// Call after each optimizer step.
    pub fn batch_step(&mut self) -> Result<(), ScheduleError> {
        match self {
            Self::Sgdr(s) => s.batch_step().map(|_| ()),
            Self::Constant(_) => Ok(()),
        }
    }
}

/// One epoch's summary (also a line of `epochs.jsonl`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EpochSummary {
    /// Epoch index (0-based).
    pub epoch: usize,
    /// Optimizer steps in the epoch.
    pub steps: usize,
    /// Mean over the epoch's steps of each weighted loss term (`total` last).
    pub losses: Vec<(String, f64)>,
    /// Learning rate of the epoch's last step.
    pub lr: f64,
    /// Validation numbers (absent without a validation split).
    pub val: Option<crate::step::EvalSummary>,
    /// Wall time of the epoch in seconds (training + validation).
    pub seconds: f64,
    /// The mean training step's time by phase (absent in states written before it was
    /// recorded).
    #[serde(default)]
    pub step_seconds: crate::log::StepSeconds,
}

impl EpochSummary {
    /// The mean total loss.
    pub fn total(&self) -> f64 {
        self.losses.iter().find(|(k, _)| k == "total").map_or(f64::NAN, |(_, v)| *v)
    }
}

/// The best epoch so far.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct BestRecord {
    /// Epoch index.
    pub epoch: usize,
    /// Its metric value (lower is better).
    pub value: f64,
}

/// Everything of a run that is not a tensor.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrainState {
    /// [`STATE_FORMAT`].
    pub format: u32,
    /// Epochs completed.
    pub epoch: usize,
    /// Optimizer steps taken.
    pub global_step: u64,
    /// Schedule state.
    pub schedule: Schedule,
    /// Host RNG state (shuffling, Gumbel noise).
    pub rng: HostRngState,
    /// Best validation epoch.
    pub best: Option<BestRecord>,
    /// Every epoch's summary.
    pub history: Vec<EpochSummary>,
}

/// The files of one checkpoint, in memory.
#[derive(Debug, Clone)]
pub struct CheckpointFiles {
    /// `model.safetensors` bytes.
    pub model: Vec<u8>,
    /// `optimizer.safetensors` bytes.
    pub optimizer: Vec<u8>,
    /// The state.
    pub state: TrainState,
    /// The run's config as TOML.
    pub config_toml: String,
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> TrainError + '_ {
    move |source| TrainError::Io { path: path.to_owned(), source }
}

fn write_synced(path: &Path, bytes: &[u8]) -> Result<(), TrainError> {
    let mut f = fs::File::create(path).map_err(io(path))?;
    f.write_all(bytes).map_err(io(path))?;
    f.sync_all().map_err(io(path))
}

/// The test hook of [`write`]: with this variable set to a checkpoint directory's name
/// (`epoch_0002`, `best`), writing that checkpoint stops the process between the temporary
/// directory and its rename — what a crash or a kill there leaves behind, on demand, for the
/// interruption tests. Unset in normal runs.
pub const INTERRUPT_ENV: &str = "GROUPREC_TEST_INTERRUPT_CHECKPOINT";

/// Exit code of a process stopped by [`INTERRUPT_ENV`].
pub const INTERRUPT_EXIT_CODE: i32 = 75;

/// Writes `files` as the directory `dir`, atomically: into `.<name>.tmp`, synced, then renamed
/// over `dir` (an existing `dir` is moved aside to `.<name>.old` first and removed after).
/// Leftovers of an earlier, interrupted write in the same directory are cleaned up first
/// ([`clean_interrupted`]).
pub fn write(dir: &Path, files: &CheckpointFiles) -> Result<(), TrainError> {
    let parent = dir.parent().unwrap_or(Path::new("."));
    fs::create_dir_all(parent).map_err(io(parent))?;
    clean_interrupted(parent)?;
    let name = dir.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    let tmp = parent.join(format!(".{name}.tmp"));
    fs::create_dir_all(&tmp).map_err(io(&tmp))?;
    write_synced(&tmp.join(MODEL_FILE), &files.model)?;
    write_synced(&tmp.join(OPTIMIZER_FILE), &files.optimizer)?;
    let state = toml::to_string(&files.state)
        .map_err(|e| TrainError::Checkpoint { path: dir.to_owned(), message: e.to_string() })?;
    write_synced(&tmp.join(STATE_FILE), state.as_bytes())?;
    write_synced(&tmp.join(CONFIG_FILE), files.config_toml.as_bytes())?;
    if std::env::var_os(INTERRUPT_ENV).is_some_and(|v| v == name.as_str()) {
        eprintln!(
            "error: checkpoint {} interrupted before its rename ({INTERRUPT_ENV})",
            dir.display()
        );
        std::process::exit(INTERRUPT_EXIT_CODE);
    }
    let old = parent.join(format!(".{name}.old"));
    if dir.exists() {
        if old.exists() {
            fs::remove_dir_all(&old).map_err(io(&old))?;
        }
        fs::rename(dir, &old).map_err(io(dir))?;
    }
    fs::rename(&tmp, dir).map_err(io(dir))?;
    if old.exists() {
        fs::remove_dir_all(&old).map_err(io(&old))?;
    }
    // Make the renames durable.
    if let Ok(d) = fs::File::open(parent) {
        let _ = d.sync_all();
    }
    Ok(())
}

/// Cleans up after [`write`]s of `checkpoints` that were interrupted (a crash, a kill, a full
/// disk): every `.<name>.tmp` is removed (a checkpoint that never reached its rename), and a
/// `.<name>.old` is renamed back to `<name>` when `<name>` is missing (the interruption fell
/// between moving the previous checkpoint aside and renaming the new one in), removed
/// otherwise. One run writes into an output directory at a time, so every leftover is stale.
pub fn clean_interrupted(checkpoints: &Path) -> Result<(), TrainError> {
    let Ok(entries) = fs::read_dir(checkpoints) else { return Ok(()) };
    for entry in entries.flatten() {
        let file_name = entry.file_name().to_string_lossy().into_owned();
        let Some(hidden) = file_name.strip_prefix('.') else { continue };
        let path = entry.path();
        if hidden.ends_with(".tmp") && path.is_dir() {
            fs::remove_dir_all(&path).map_err(io(&path))?;
        } else if let Some(name) = hidden.strip_suffix(".old").filter(|_| path.is_dir()) {
            let target = checkpoints.join(name);
            if target.exists() {
                fs::remove_dir_all(&path).map_err(io(&path))?;
            } else {
                fs::rename(&path, &target).map_err(io(&path))?;
            }
        }
    }
    Ok(())
}

/// Reads a checkpoint directory written by [`write`].
pub fn read(dir: &Path) -> Result<CheckpointFiles, TrainError> {
    let bad = |message: String| TrainError::Checkpoint { path: dir.to_owned(), message };
    if !dir.is_dir() {
        return Err(bad("not a checkpoint directory (expected epoch_NNNN/ or best/)".into()));
    }
    let read = |name: &str| {
        let p = dir.join(name);
        fs::read(&p).map_err(|source| TrainError::Io { path: p, source })
    };
    let text =
        String::from_utf8(read(STATE_FILE)?).map_err(|e| bad(format!("{STATE_FILE}: {e}")))?;
    let state: TrainState = toml::from_str(&text).map_err(|e| bad(format!("{STATE_FILE}: {e}")))?;
    if state.format != STATE_FORMAT {
        return Err(bad(format!(
            "{STATE_FILE}: format {} (this build reads {STATE_FORMAT})",
            state.format
        )));
    }
    let config_toml =
        String::from_utf8(read(CONFIG_FILE)?).map_err(|e| bad(format!("{CONFIG_FILE}: {e}")))?;
    let model = read(MODEL_FILE)?;
    let optimizer = read(OPTIMIZER_FILE)?;
    for (name, bytes) in [(MODEL_FILE, &model), (OPTIMIZER_FILE, &optimizer)] {
        check_tensors(bytes).map_err(|message| bad(format!("{name}: {message}")))?;
    }
    Ok(CheckpointFiles { model, optimizer, state, config_toml })
}

/// Parses safetensors bytes and refuses a float tensor holding NaN or ±inf, naming it: a
/// resumed run would otherwise train on (or stop at) the first non-finite loss, epochs later,
/// without saying where it came from.
fn check_tensors(bytes: &[u8]) -> Result<(), String> {
    let tensors = safetensors::SafeTensors::deserialize(bytes).map_err(|e| e.to_string())?;
    let mut names = tensors.names();
    names.sort();
    for name in names {
        let view = tensors.tensor(name).map_err(|e| e.to_string())?;
        let data = view.data();
        let bad = match view.dtype() {
            safetensors::Dtype::F32 => data
                .chunks_exact(4)
                .filter(|c| !f32::from_le_bytes([c[0], c[1], c[2], c[3]]).is_finite())
                .count(),
            safetensors::Dtype::F64 => data
                .chunks_exact(8)
                .filter(|c| {
                    !f64::from_le_bytes([c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7]])
                        .is_finite()
                })
                .count(),
            // Exponent bits all ones: inf or NaN.
            safetensors::Dtype::F16 => data
                .chunks_exact(2)
                .filter(|c| u16::from_le_bytes([c[0], c[1]]) & 0x7c00 == 0x7c00)
                .count(),
            safetensors::Dtype::BF16 => data
                .chunks_exact(2)
                .filter(|c| u16::from_le_bytes([c[0], c[1]]) & 0x7f80 == 0x7f80)
                .count(),
            _ => 0,
        };
        if bad > 0 {
            return Err(format!("tensor `{name}` holds {bad} non-finite values (NaN or ±inf)"));
        }
    }
    Ok(())
}

/// `<output>/checkpoints`.
pub fn checkpoints_dir(output: &Path) -> PathBuf {
    output.join("checkpoints")
}

/// The directory of epoch `epoch` (0-based; named by the count of completed epochs).
pub fn epoch_dir(output: &Path, epochs_done: usize) -> PathBuf {
    checkpoints_dir(output).join(format!("epoch_{epochs_done:04}"))
}

/// The epoch checkpoints under `output`, oldest first.
pub fn list_epochs(output: &Path) -> Vec<(usize, PathBuf)> {
    let mut out: Vec<(usize, PathBuf)> = fs::read_dir(checkpoints_dir(output))
        .into_iter()
        .flatten()
        .flatten()
        .filter_map(|e| {
            let name = e.file_name().to_string_lossy().into_owned();
            let n = name.strip_prefix("epoch_")?.parse().ok()?;
            e.path().is_dir().then(|| (n, e.path()))
        })
        .collect();
    out.sort();
    out
}

/// Removes all but the newest `keep` epoch checkpoints (`keep = 0` keeps all).
pub fn prune(output: &Path, keep: usize) -> Result<(), TrainError> {
    if keep == 0 {
        return Ok(());
    }
    let all = list_epochs(output);
    for (_, p) in all.iter().take(all.len().saturating_sub(keep)) {
        fs::remove_dir_all(p).map_err(io(p))?;
    }
    Ok(())
}

/// A `--resume` argument: a checkpoint directory, or an output directory (its newest epoch).
pub fn resolve(path: &Path) -> Result<PathBuf, TrainError> {
    // Resuming is the next start after an interruption: its leftovers go first.
    let checkpoints = if path.join(STATE_FILE).is_file() {
        path.parent().map(Path::to_owned)
    } else {
        Some(checkpoints_dir(path))
    };
    if let Some(dir) = checkpoints {
        clean_interrupted(&dir)?;
    }
    if path.join(STATE_FILE).is_file() {
        return Ok(path.to_owned());
    }
    list_epochs(path).pop().map(|(_, p)| p).ok_or_else(|| TrainError::Checkpoint {
        path: path.to_owned(),
        message: "neither a checkpoint directory nor an output directory with checkpoints".into(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::HostRng;

    /// Safetensors bytes of F32 tensors.
    fn model_bytes(tensors: &[(&str, &[f32])]) -> Vec<u8> {
        let raw: Vec<(String, Vec<usize>, Vec<u8>)> = tensors
            .iter()
            .map(|(name, v)| {
                (
                    (*name).to_owned(),
                    vec![v.len()],
                    v.iter().flat_map(|x| x.to_le_bytes()).collect(),
                )
            })
            .collect();
        let views = raw.iter().map(|(name, shape, bytes)| {
            let view =
                safetensors::tensor::TensorView::new(safetensors::Dtype::F32, shape.clone(), bytes)
                    .expect("view");
            (name.clone(), view)
        });
        safetensors::serialize(views, None).expect("serialize")
    }

    fn files(tag: u8) -> CheckpointFiles {
        CheckpointFiles {
            model: model_bytes(&[("w", &[f32::from(tag); 2])]),
            optimizer: model_bytes(&[("m", &[f32::from(tag) + 1.0])]),
            state: TrainState {
                format: STATE_FORMAT,
                epoch: usize::from(tag),
                global_step: 10,
                schedule: Schedule::Constant(StepParams { lr: 1e-3, weight_decay: 0.0 }),
                rng: HostRng::seeded(3).state(),
                best: Some(BestRecord { epoch: 1, value: 50.0 }),
                history: vec![EpochSummary {
                    epoch: 0,
                    steps: 3,
                    // 17 significant digits: serde_json's default parser gets this 1 ulp off
                    losses: vec![("total".into(), 4.4019338161077204e-5)],
                    lr: 0.1 + 0.2,
                    val: None,
                    seconds: 1.5,
                    step_seconds: crate::log::StepSeconds {
                        data: 0.1,
                        forward: 0.2,
                        backward: 0.3,
                        optimizer: 0.4,
                    },
                }],
            },
            config_toml: "[run]\n".into(),
        }
    }

    #[test]
    fn leftovers_of_interrupted_writes_are_cleaned_up_on_the_next_start() {
        let out = std::env::temp_dir().join(format!("grouprec-ckpt-stale-{}", std::process::id()));
        let _ = fs::remove_dir_all(&out);
        write(&epoch_dir(&out, 1), &files(1)).expect("write");
        let dir = checkpoints_dir(&out);
        // A write of epoch 2 stopped before its rename; `best` moved aside and never replaced;
        // epoch 1 moved aside while its replacement already landed.
        fs::create_dir_all(dir.join(".epoch_0002.tmp")).expect("tmp");
        fs::write(dir.join(".epoch_0002.tmp").join(MODEL_FILE), b"half").expect("half");
        write(&dir.join("best"), &files(7)).expect("best");
        fs::rename(dir.join("best"), dir.join(".best.old")).expect("aside");
        fs::create_dir_all(dir.join(".epoch_0001.old")).expect("old");
        assert_eq!(resolve(&out).expect("resolve"), epoch_dir(&out, 1));
        let mut names: Vec<String> = fs::read_dir(&dir)
            .expect("ls")
            .flatten()
            .map(|e| e.file_name().to_string_lossy().into_owned())
            .collect();
        names.sort();
        assert_eq!(names, ["best", "epoch_0001"]);
        assert_eq!(read(&dir.join("best")).expect("best back").model, files(7).model);
        assert_eq!(read(&epoch_dir(&out, 1)).expect("epoch 1").model, files(1).model);
        // The next write cleans up too (a fresh run into the same directory).
        fs::create_dir_all(dir.join(".epoch_0009.tmp")).expect("tmp");
        write(&epoch_dir(&out, 2), &files(2)).expect("write 2");
        assert!(!dir.join(".epoch_0009.tmp").exists());
        let _ = fs::remove_dir_all(&out);
    }

    #[test]
    fn write_read_replace_prune_and_resolve() {
        let out = std::env::temp_dir().join(format!("grouprec-ckpt-{}", std::process::id()));
        let _ = fs::remove_dir_all(&out);
        for e in 1..=4u8 {
            write(&epoch_dir(&out, usize::from(e)), &files(e)).expect("write");
        }
        let best = checkpoints_dir(&out).join("best");
        write(&best, &files(1)).expect("best");
        write(&best, &files(3)).expect("replace best");
        let back = read(&best).expect("read");
        assert_eq!(back.model, files(3).model);
        assert_eq!(back.state, files(3).state);
        prune(&out, 2).expect("prune");
        let left: Vec<usize> = list_epochs(&out).into_iter().map(|(n, _)| n).collect();
        assert_eq!(left, [3, 4]);
        assert_eq!(resolve(&out).expect("resolve"), epoch_dir(&out, 4));
        assert_eq!(resolve(&best).expect("resolve dir"), best);
        // nothing temporary is left behind
        let names: Vec<String> = fs::read_dir(checkpoints_dir(&out))
            .expect("ls")
            .flatten()
            .map(|e| e.file_name().to_string_lossy().into_owned())
            .collect();
        assert!(names.iter().all(|n| !n.starts_with('.')), "{names:?}");
        // a non-finite tensor is refused by name
        let mut nan = files(5);
        nan.model = model_bytes(&[("head.bias", &[1.0, f32::NAN]), ("head.weight", &[0.5])]);
        write(&best, &nan).expect("write nan");
        let e = read(&best).expect_err("nan").to_string();
        assert!(e.contains("model.safetensors: tensor `head.bias` holds 1 non-finite"), "{e}");
        nan.model = model_bytes(&[("w", &[f32::INFINITY, f32::NEG_INFINITY])]);
        write(&best, &nan).expect("write inf");
        let e = read(&best).expect_err("inf").to_string();
        assert!(e.contains("tensor `w` holds 2 non-finite"), "{e}");
        // damaged checkpoints are errors naming the file
        fs::write(best.join(STATE_FILE), b"epoch = [").expect("corrupt");
        let e = read(&best).expect_err("corrupt").to_string();
        assert!(e.contains("state.toml"), "{e}");
        let e = resolve(&out.join("nothing")).expect_err("missing").to_string();
        assert!(e.contains("nothing"), "{e}");
        let _ = fs::remove_dir_all(&out);
    }
}
