//! The loader: one or more datasets → seeded epochs of sample references → padded
//! [`Batch`]es, built on worker threads (frame decoding, SMPL ground truth, image decoding and
//! crops) and delivered in order.
//!
//! ```text
//! Loader::new(sources, options, body)      // indexes every (dataset, frame, chunk) once
//!   .plan_epoch(&mut rng)                  // or plan_seeded(seed, epoch), or your own order
//!   → Loader::batches(plan)                // iterator of Result<Batch>, prefetched
//! ```
//!
//! **Order.** Without weights an epoch is the official `ConcatDataset` + `shuffle=True`: every
//! sample once, in a random permutation (or in index order with `shuffle = false`). With
//! weights, an epoch draws `epoch_size` samples (default: the total count), dataset `d`
//! contributing `round(epoch_size · w_d / Σw)` (largest remainders), each dataset cycling
//! through its own fresh permutations; the draws are then shuffled together. All randomness
//! comes from the caller's [`RandomSource`], so the order is a pure function of it:
//! the trainer passes its serialisable RNG, tests a seed ([`SplitMix64`]).
//!
//! **Threads.** Batch `k` of a plan is built by worker `k mod W` and handed over through that
//! worker's bounded channel (`prefetch` batches deep), so the output order never depends on
//! thread timing and memory stays bounded. `workers = 0` builds batches on the caller's
//! thread. Dropping the iterator stops the workers after their current batch.

use std::sync::Arc;
use std::sync::mpsc::{Receiver, SyncSender, sync_channel};
use std::thread::JoinHandle;

use crate::DataError;
use crate::annotation::Dataset;
use crate::groups::{SampleOptions, SmplJoints, build_chunk};
use crate::sample::{Batch, BatchCrops, Padding, collate_padded};
use grouprec_image::crops::CropKind;
use grouprec_image::decode::read_rgb_with;

/// A source of random 64-bit words (the trainer's RNG, a seeded generator, or any closure).
pub trait RandomSource {
    /// The next random word.
    fn next_u64(&mut self) -> u64;

    /// A uniform index in `0..n` (`n > 0`), by Lemire's multiply-shift (bias below 2⁻⁶⁴·n).
    fn below(&mut self, n: usize) -> usize {
        ((u128::from(self.next_u64()) * n as u128) >> 64) as usize
    }
}

impl<F: FnMut() -> u64> RandomSource for F {
    fn next_u64(&mut self) -> u64 {
        self()
    }
}

/// SplitMix64 (`grouprec-rng`'s): a tiny seeded generator for [`Loader::plan_seeded`] and
/// tests.
pub use grouprec_rng::SplitMix64;

impl RandomSource for SplitMix64 {
    fn next_u64(&mut self) -> u64 {
        SplitMix64::next_u64(self)
    }
}

/// Fisher–Yates shuffle driven by `rng`.
pub fn shuffle<T>(items: &mut [T], rng: &mut dyn RandomSource) {
    for i in (1..items.len()).rev() {
        let j = rng.below(i + 1);
        items.swap(i, j);
    }
}

/// One sample: chunk `chunk` of frame `frame` of source `source` (the whole frame, chunk 0,
/// with [`LoaderOptions::whole_frames`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct SampleRef {
    /// Index into the loader's sources.
    pub source: usize,
    /// Frame index in that dataset.
    pub frame: usize,
    /// Chunk of ≤ N people within the frame.
    pub chunk: usize,
}

/// One dataset of a loader and how its samples are built.
#[derive(Debug, Clone)]
pub struct Source {
    /// The dataset.
    pub dataset: Arc<dyn Dataset>,
    /// Sample construction (branch, crop style, features); `slots` is overridden by the
    /// loader's.
    pub sample: SampleOptions,
    /// Mixing proportion; `None` everywhere = official concatenation.
    pub weight: Option<f64>,
}

/// What the loader puts into [`Batch::crops`].
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Hash, Default, serde::Serialize, serde::Deserialize,
)]
#[serde(rename_all = "snake_case")]
pub enum CropMode {
    /// No crops (feature batches).
    #[default]
    None,
    /// CLIFF 256×192 crops of each person's box (`relation`).
    Cliff,
    /// SPIN 224×224 crops of each person's box (`relation_joint`; no pixel noise).
    Spin,
    /// SPIN's window at 64×64 (the ResNet-18 departure; no pixel noise).
    SpinSmall,
}

impl CropMode {
    /// The crop cut for this mode (`None`: no crops).
    pub fn kind(self) -> Option<CropKind> {
        match self {
            Self::None => None,
            Self::Cliff => Some(CropKind::Cliff),
            Self::Spin => Some(CropKind::Spin),
            Self::SpinSmall => Some(CropKind::SpinSmall),
        }
    }
}

/// Loader options.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LoaderOptions {
    /// Samples per batch `B` (official 32).
    pub batch_size: usize,
    /// People per sample `N` (official 8); with `whole_frames`, unused for cutting.
    pub slots: usize,
    /// A sample is a whole frame with all its people and a batch pads to its largest frame
    /// (the whole-crowd relation mode); default `false` = chunks of `slots` (official).
    pub whole_frames: bool,
    /// Shuffle each epoch (official training: true).
    pub shuffle: bool,
    /// Drop a last, smaller batch.
    pub drop_last: bool,
    /// Samples per epoch with weights (default: the total number of samples).
    pub epoch_size: Option<usize>,
    /// Worker threads (0 = build on the caller's thread).
    pub workers: usize,
    /// Batches each worker may have ready ahead of the consumer.
    pub prefetch: usize,
    /// Crops to cut.
    pub crops: CropMode,
}

impl Default for LoaderOptions {
    fn default() -> Self {
        Self {
            batch_size: 32,
            slots: 8,
            whole_frames: false,
            shuffle: true,
            drop_last: false,
            epoch_size: None,
            workers: 2,
            prefetch: 2,
            crops: CropMode::None,
        }
    }
}

/// Everything a worker needs, shared read-only.
#[derive(Debug)]
struct Shared {
    sources: Vec<Source>,
    options: LoaderOptions,
    body: Option<Arc<dyn SmplJoints>>,
}

/// Datasets indexed into samples, ready to plan epochs and build batches.
#[derive(Debug, Clone)]
pub struct Loader {
    shared: Arc<Shared>,
    /// Every sample of each source, in index order.
    index: Vec<Vec<SampleRef>>,
}

impl Loader {
    /// Indexes every frame of every source (reading each frame once to count its people).
    /// `body` computes the SMPL-branch ground truth; without it only joint and 2D datasets
    /// build.
    pub fn new(
        sources: Vec<Source>,
        options: LoaderOptions,
        body: Option<Arc<dyn SmplJoints>>,
    ) -> Result<Self, DataError> {
        if options.batch_size == 0 || options.slots == 0 {
            return Err(DataError::Config("batch_size and slots must be at least 1".into()));
        }
        let weighted = sources.iter().filter(|s| s.weight.is_some()).count();
        if weighted != 0 && weighted != sources.len() {
            return Err(DataError::Config(
                "either every dataset has a mixing weight or none has".into(),
            ));
        }
        if let Some(s) =
            sources.iter().find(|s| s.weight.is_some_and(|w| !(w >= 0.0 && w.is_finite())))
        {
            return Err(DataError::Config(format!(
                "{}: weight must be finite and ≥ 0",
                s.dataset.name()
            )));
        }
        let sources: Vec<Source> = sources
            .into_iter()
            .map(|mut s| {
                s.sample.slots = options.slots;
                s.sample.whole_frames = options.whole_frames;
                s
            })
            .collect();
        let mut index = Vec::with_capacity(sources.len());
        for (si, s) in sources.iter().enumerate() {
            let mut refs = Vec::new();
            for fi in 0..s.dataset.len() {
                let people = s.dataset.frame(fi)?.people.len();
                refs.extend((0..s.sample.num_samples(people)).map(|chunk| SampleRef {
                    source: si,
                    frame: fi,
                    chunk,
                }));
            }
            index.push(refs);
        }
        Ok(Self { shared: Arc::new(Shared { sources, options, body }), index })
    }

    /// The options.
    pub fn options(&self) -> &LoaderOptions {
        &self.shared.options
    }

    /// The sources.
    pub fn sources(&self) -> &[Source] {
        &self.shared.sources
    }

    /// Samples of each source, in index order.
    pub fn samples(&self, source: usize) -> &[SampleRef] {
        self.index.get(source).map_or(&[], Vec::as_slice)
    }

    /// Total number of samples (the official scheduler's `epoch_size`).
    pub fn num_samples(&self) -> usize {
        self.index.iter().map(Vec::len).sum()
    }

    /// Samples of one epoch (see the module docs for the rule).
    pub fn plan_epoch(&self, rng: &mut dyn RandomSource) -> Vec<SampleRef> {
        let opts = &self.shared.options;
        let weights: Option<Vec<f64>> = self.shared.sources.iter().map(|s| s.weight).collect();
        let Some(weights) = weights.filter(|_| !self.shared.sources.is_empty()) else {
            let mut all: Vec<SampleRef> = self.index.iter().flatten().copied().collect();
            if opts.shuffle {
                shuffle(&mut all, rng);
            }
            return all;
        };
        let total = opts.epoch_size.unwrap_or_else(|| self.num_samples());
        let counts = apportion(total, &weights, &self.index);
        let mut plan = Vec::with_capacity(total);
        for (refs, &count) in self.index.iter().zip(&counts) {
            let mut drawn = 0;
            while drawn < count {
                let mut cycle = refs.clone();
                if opts.shuffle {
                    shuffle(&mut cycle, rng);
                }
                let take = (count - drawn).min(cycle.len());
                plan.extend_from_slice(&cycle[..take]);
                drawn += take;
            }
        }
        if opts.shuffle {
            shuffle(&mut plan, rng);
        }
        plan
    }

    /// [`Self::plan_epoch`] with a generator seeded from `(seed, epoch)`.
    pub fn plan_seeded(&self, seed: u64, epoch: u64) -> Vec<SampleRef> {
        let mut rng = SplitMix64(seed ^ epoch.wrapping_mul(0xD1B5_4A32_D192_ED03));
        self.plan_epoch(&mut rng)
    }

    /// Number of batches a plan of `samples` samples gives.
    pub fn num_batches(&self, samples: usize) -> usize {
        let b = self.shared.options.batch_size;
        if self.shared.options.drop_last { samples / b } else { samples.div_ceil(b) }
    }

    /// Builds one batch from sample references (on the caller's thread).
    pub fn batch(&self, refs: &[SampleRef]) -> Result<Batch, DataError> {
        build_batch(&self.shared, refs)
    }

    /// The batches of `plan`, built on the worker threads, in plan order.
    pub fn batches(&self, plan: Vec<SampleRef>) -> Batches {
        let b = self.shared.options.batch_size.max(1);
        let bounds = (0..self.num_batches(plan.len()))
            .map(|k| (k * b, ((k + 1) * b).min(plan.len())))
            .collect();
        self.batches_in(plan, bounds)
    }

    /// The batches of `plan` cut into exactly `parts` batches of near-equal size (the first
    /// `len % parts` one sample larger; fewer when the plan has fewer samples) instead of
    /// `batch_size` each — equal optimizer steps for runs whose samples differ in size.
    pub fn batches_split(&self, plan: Vec<SampleRef>, parts: usize) -> Batches {
        let bounds = split_bounds(plan.len(), parts);
        self.batches_in(plan, bounds)
    }

    fn batches_in(&self, plan: Vec<SampleRef>, bounds: Vec<(usize, usize)>) -> Batches {
        let total = bounds.len();
        let plan = Arc::new(plan);
        let bounds = Arc::new(bounds);
        let workers = self.shared.options.workers.min(total);
        let mut receivers = Vec::with_capacity(workers);
        let mut handles = Vec::with_capacity(workers);
        for w in 0..workers {
            let (tx, rx): (SyncSender<Result<Batch, DataError>>, Receiver<_>) =
                sync_channel(self.shared.options.prefetch.max(1));
            let (shared, plan, bounds) =
                (Arc::clone(&self.shared), Arc::clone(&plan), Arc::clone(&bounds));
            handles.push(std::thread::spawn(move || {
                for k in (w..total).step_by(workers) {
                    let (a, z) = bounds[k];
                    if tx.send(build_batch(&shared, &plan[a..z])).is_err() {
                        return; // the consumer is gone
                    }
                }
            }));
            receivers.push(rx);
        }
        Batches {
            shared: Arc::clone(&self.shared),
            plan,
            bounds,
            receivers,
            handles,
            next: 0,
            total,
        }
    }
}

/// `len` items cut into `parts` consecutive ranges of near-equal size (the first `len % parts`
/// one larger), as `(start, end)`; `min(parts, len)` ranges, none for `parts = 0`.
pub fn split_bounds(len: usize, parts: usize) -> Vec<(usize, usize)> {
    let parts = parts.min(len);
    if parts == 0 {
        return Vec::new();
    }
    let (q, r) = (len / parts, len % parts);
    let mut start = 0;
    (0..parts)
        .map(|k| {
            let end = start + q + usize::from(k < r);
            let range = (start, end);
            start = end;
            range
        })
        .collect()
}

/// Largest-remainder split of `total` draws by `weights` (datasets without samples get none).
fn apportion(total: usize, weights: &[f64], index: &[Vec<SampleRef>]) -> Vec<usize> {
    let w: Vec<f64> =
        weights.iter().zip(index).map(|(&w, r)| if r.is_empty() { 0.0 } else { w }).collect();
    let sum: f64 = w.iter().sum();
    if sum <= 0.0 {
        return vec![0; w.len()];
    }
    let exact: Vec<f64> = w.iter().map(|&x| total as f64 * x / sum).collect();
    let mut counts: Vec<usize> = exact.iter().map(|&x| x.floor() as usize).collect();
    let mut order: Vec<usize> = (0..w.len()).collect();
    order.sort_by(|&a, &b| {
        (exact[b] - exact[b].floor()).total_cmp(&(exact[a] - exact[a].floor())).then(a.cmp(&b))
    });
    let mut left = total.saturating_sub(counts.iter().sum());
    for i in order.into_iter().cycle().take(w.len() * 2) {
        if left == 0 {
            break;
        }
        if w[i] > 0.0 {
            counts[i] += 1;
            left -= 1;
        }
    }
    counts
}

fn build_batch(shared: &Shared, refs: &[SampleRef]) -> Result<Batch, DataError> {
    let opts = &shared.options;
    let mut samples = Vec::with_capacity(refs.len());
    for r in refs {
        let source = shared
            .sources
            .get(r.source)
            .ok_or_else(|| DataError::Batch(format!("no source {}", r.source)))?;
        let frame = source.dataset.frame(r.frame)?;
        samples.push(build_chunk(&frame, &source.sample, shared.body.as_deref(), r.chunk)?);
    }
    let mut batch = collate_padded(&samples, Padding::for_samples(opts.whole_frames, opts.slots))?;
    let slots = batch.slots;
    let Some(kind) = opts.crops.kind() else { return Ok(batch) };
    let (rows, cols) = kind.size();
    let per = 3 * rows * cols;
    let mut data = vec![0.0f32; samples.len() * slots * per];
    for ((si, s), r) in samples.iter().enumerate().zip(refs) {
        let path = s.image.as_deref().ok_or_else(|| {
            DataError::Batch(format!(
                "{} {} frame {}: crops need an image",
                s.source.dataset, s.source.sequence, s.source.frame
            ))
        })?;
        let read = shared.sources.get(r.source).map(|src| src.sample.image).unwrap_or_default();
        let img = read_rgb_with(path, &read)?;
        for (k, p) in s.people.iter().enumerate() {
            let bbox = p.bbox.map(f64::from);
            let crop = kind.cut(&img, bbox)?;
            let o = (si * slots + k) * per;
            data[o..o + per].copy_from_slice(&crop.data);
        }
    }
    batch.crops = Some(BatchCrops { height: rows, width: cols, data });
    Ok(batch)
}

/// Prefetched batches of one plan, in order (see [`Loader::batches`]).
#[derive(Debug)]
pub struct Batches {
    shared: Arc<Shared>,
    plan: Arc<Vec<SampleRef>>,
    bounds: Arc<Vec<(usize, usize)>>,
    receivers: Vec<Receiver<Result<Batch, DataError>>>,
    handles: Vec<JoinHandle<()>>,
    next: usize,
    total: usize,
}

impl Batches {
    /// Number of batches in the plan.
    pub fn len(&self) -> usize {
        self.total
    }

    /// Whether the plan has no batch.
    pub fn is_empty(&self) -> bool {
        self.total == 0
    }
}

impl Iterator for Batches {
    type Item = Result<Batch, DataError>;

    fn next(&mut self) -> Option<Self::Item> {
        if self.next >= self.total {
            return None;
        }
        let k = self.next;
        self.next += 1;
        if self.receivers.is_empty() {
            let (a, z) = self.bounds[k];
            return Some(build_batch(&self.shared, &self.plan[a..z]));
        }
        let rx = &self.receivers[k % self.receivers.len()];
        Some(rx.recv().unwrap_or_else(|_| {
            Err(DataError::Batch(format!("loader worker for batch {k} stopped")))
        }))
    }

    fn size_hint(&self) -> (usize, Option<usize>) {
        let left = self.total - self.next;
        (left, Some(left))
    }
}

impl Drop for Batches {
    fn drop(&mut self) {
        // Closing the channels makes every worker's next send fail, so each stops after the
        // batch it is building.
        self.receivers.clear();
        for h in self.handles.drain(..) {
            let _ = h.join();
        }
    }
}

#[cfg(test)]
mod tests;
