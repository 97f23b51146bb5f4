//! What a run reports while it trains: per-step JSONL, per-epoch JSONL, and a progress display
//! (a bar with ETA on a terminal, a few plain lines per epoch otherwise).

use std::fs::{self, File, OpenOptions};
use std::io::{BufRead, BufReader, IsTerminal, Write};
use std::path::{Path, PathBuf};
use std::time::Instant;

use indicatif::{ProgressBar, ProgressStyle};
use serde::{Deserialize, Serialize};

use crate::TrainError;
use crate::checkpoint::EpochSummary;

/// One optimizer step (a line of `steps.jsonl`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StepRecord {
    /// Epoch index (0-based).
    pub epoch: usize,
    /// Step within the epoch.
    pub step: usize,
    /// Steps taken before this one in the run.
    pub global_step: u64,
    /// Learning rate used.
    pub lr: f64,
    /// Weight decay used.
    pub weight_decay: f64,
    /// Global gradient norm (before clipping).
    pub grad_norm: f64,
    /// Valid people in the batch.
    pub people: usize,
    /// Weighted loss terms, `total` last.
    pub losses: Vec<(String, f64)>,
    /// Where the step's wall time went (absent in logs written before it was recorded).
    #[serde(default)]
    pub seconds: StepSeconds,
}

/// Wall time of one training step by phase, in seconds. The CPU backends run eagerly, so each
/// phase's time is its own work; on a GPU backend a phase may end before its kernels do, and
/// the wait shows up in the next phase that reads a result.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct StepSeconds {
    /// Waiting for the batch (the loader's crops) and its ground truth (computed on a
    /// second thread while the previous step ran).
    pub data: f64,
    /// The model's forward pass (backbone, relation head, body model) and the losses.
    pub forward: f64,
    /// The backward pass and collecting the gradients.
    pub backward: f64,
    /// Gradient clipping and the AdamW update.
    pub optimizer: f64,
}

impl StepSeconds {
    /// The four phases together.
    pub fn total(&self) -> f64 {
        self.data + self.forward + self.backward + self.optimizer
    }

    /// The mean of `steps` (zero without steps).
    pub fn mean<'a>(steps: impl IntoIterator<Item = &'a StepSeconds>) -> StepSeconds {
        let (mut sum, mut n) = (StepSeconds::default(), 0usize);
        for s in steps {
            sum.data += s.data;
            sum.forward += s.forward;
            sum.backward += s.backward;
            sum.optimizer += s.optimizer;
            n += 1;
        }
        let k = 1.0 / n.max(1) as f64;
        StepSeconds {
            data: sum.data * k,
            forward: sum.forward * k,
            backward: sum.backward * k,
            optimizer: sum.optimizer * k,
        }
    }
}

impl StepRecord {
    /// The total loss.
    pub fn total(&self) -> f64 {
        self.losses.iter().find(|(k, _)| k == "total").map_or(f64::NAN, |(_, v)| *v)
    }
}

/// `steps.jsonl` and `epochs.jsonl` of an output directory.
#[derive(Debug)]
pub struct RunLog {
    steps_path: PathBuf,
    epochs_path: PathBuf,
    steps: File,
    epochs: File,
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> TrainError + '_ {
    move |source| TrainError::Io { path: path.to_owned(), source }
}

/// Keeps the lines of a JSONL file for epochs `< epochs_done` (after a resume, steps logged
/// past the checkpoint belong to a run that no longer exists).
fn truncate_to(path: &Path, epochs_done: usize) -> Result<(), TrainError> {
    #[derive(Deserialize)]
    struct EpochOnly {
        epoch: usize,
    }
    let Ok(f) = File::open(path) else { return Ok(()) };
    let mut kept = String::new();
    for line in BufReader::new(f).lines() {
        let line = line.map_err(io(path))?;
        if serde_json::from_str::<EpochOnly>(&line).is_ok_and(|e| e.epoch < epochs_done) {
            kept.push_str(&line);
            kept.push('\n');
        }
    }
    grouprec_io::write_atomic(path, kept.as_bytes())
        .map_err(|e| TrainError::Checkpoint { path: path.to_owned(), message: e.to_string() })
}

impl RunLog {
    /// Opens the logs in `dir`: fresh files for a new run, or the existing ones cut back to
    /// `epochs_done` epochs for a resumed run.
    pub fn open(dir: &Path, resume_epochs: Option<usize>) -> Result<Self, TrainError> {
        fs::create_dir_all(dir).map_err(io(dir))?;
        let steps_path = dir.join("steps.jsonl");
        let epochs_path = dir.join("epochs.jsonl");
        let open = |p: &Path| -> Result<File, TrainError> {
            let mut o = OpenOptions::new();
            match resume_epochs {
                Some(_) => o.create(true).append(true),
                None => o.create(true).write(true).truncate(true),
            };
            o.open(p).map_err(io(p))
        };
        if let Some(n) = resume_epochs {
            truncate_to(&steps_path, n)?;
            truncate_to(&epochs_path, n)?;
        }
        Ok(Self { steps: open(&steps_path)?, epochs: open(&epochs_path)?, steps_path, epochs_path })
    }

    fn line(file: &mut File, path: &Path, value: &impl Serialize) -> Result<(), TrainError> {
        let mut s = serde_json::to_string(value).map_err(|e| TrainError::Checkpoint {
            path: path.to_owned(),
            message: e.to_string(),
        })?;
        s.push('\n');
        file.write_all(s.as_bytes()).map_err(io(path))
    }

    /// Appends a step.
    pub fn step(&mut self, r: &StepRecord) -> Result<(), TrainError> {
        Self::line(&mut self.steps, &self.steps_path, r)
    }

    /// Appends an epoch summary and flushes both files.
    pub fn epoch(&mut self, e: &EpochSummary) -> Result<(), TrainError> {
        Self::line(&mut self.epochs, &self.epochs_path, e)?;
        self.steps.flush().map_err(io(&self.steps_path))?;
        self.epochs.flush().map_err(io(&self.epochs_path))
    }

    /// Reads the step records of a `steps.jsonl` (for plots and tests).
    pub fn read_steps(path: &Path) -> Result<Vec<StepRecord>, TrainError> {
        let f = File::open(path).map_err(io(path))?;
        BufReader::new(f)
            .lines()
            .map(|l| {
                let l = l.map_err(io(path))?;
                serde_json::from_str(&l).map_err(|e| TrainError::Checkpoint {
                    path: path.to_owned(),
                    message: e.to_string(),
                })
            })
            .collect()
    }
}

/// The progress display of one epoch.
#[derive(Debug)]
pub struct Progress {
    bar: Option<ProgressBar>,
    label: String,
    total: usize,
    lines: usize,
    started: Instant,
    quiet: bool,
}

impl Progress {
    /// A display for `total` steps: an indicatif bar when stderr is a terminal, else
    /// `lines` plain lines; `quiet` shows nothing (tests).
    pub fn new(label: String, total: usize, lines: usize, quiet: bool) -> Self {
        let bar = (!quiet && std::io::stderr().is_terminal()).then(|| {
            let bar = ProgressBar::new(total as u64);
            let style = ProgressStyle::with_template(
                "{prefix} [{bar:30}] {pos}/{len} {msg} ({elapsed} elapsed, ETA {eta})",
            )
            .unwrap_or_else(|_| ProgressStyle::default_bar())
            .progress_chars("=> ");
            bar.set_style(style);
            bar.set_prefix(label.clone());
            bar
        });
        Self { bar, label, total, lines: lines.max(1), started: Instant::now(), quiet }
    }

    /// Step `done` (1-based) finished with `message`.
    pub fn update(&self, done: usize, message: &str) {
        if let Some(bar) = &self.bar {
            bar.set_position(done as u64);
            bar.set_message(message.to_owned());
            return;
        }
        if self.quiet || self.total == 0 {
            return;
        }
        let every = self.total.div_ceil(self.lines);
        if done.is_multiple_of(every) || done == self.total {
            let elapsed = self.started.elapsed().as_secs_f64();
            let eta = elapsed / done as f64 * (self.total - done) as f64;
            eprintln!(
                "{} step {done}/{} {message} ({elapsed:.0}s elapsed, ETA {eta:.0}s)",
                self.label, self.total
            );
        }
    }

    /// Ends the display.
    pub fn finish(&self) {
        if let Some(bar) = &self.bar {
            bar.finish_and_clear();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rec(epoch: usize, step: usize) -> StepRecord {
        StepRecord {
            epoch,
            step,
            global_step: (epoch * 10 + step) as u64,
            lr: 1e-4,
            weight_decay: 0.01,
            grad_norm: 1.5,
            people: 7,
            losses: vec![("pose".into(), 2.0), ("total".into(), 3.0)],
            seconds: StepSeconds { data: 0.5, forward: 1.0, backward: 2.0, optimizer: 0.25 },
        }
    }

    #[test]
    fn logs_append_and_resume_cuts_back() {
        let dir = std::env::temp_dir().join(format!("grouprec-log-{}", std::process::id()));
        let _ = fs::remove_dir_all(&dir);
        let mut log = RunLog::open(&dir, None).expect("open");
        for e in 0..3 {
            log.step(&rec(e, 0)).expect("step");
            log.step(&rec(e, 1)).expect("step");
        }
        drop(log);
        let all = RunLog::read_steps(&dir.join("steps.jsonl")).expect("read");
        assert_eq!(all.len(), 6);
        assert_eq!(all[5], rec(2, 1));
        assert_eq!(all[0].total(), 3.0);
        // resume after 2 epochs: epoch 2's lines are dropped, new ones appended
        let mut log = RunLog::open(&dir, Some(2)).expect("reopen");
        log.step(&rec(2, 0)).expect("step");
        drop(log);
        let back = RunLog::read_steps(&dir.join("steps.jsonl")).expect("read");
        assert_eq!(back.len(), 5);
        assert_eq!(back[4], rec(2, 0));
        let _ = fs::remove_dir_all(&dir);
    }
}
