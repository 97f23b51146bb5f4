//! The explicit training loop: epochs of shuffled batches → model → losses → AdamW under the
//! schedule, validation, atomic checkpoints (every epoch and best), logs and plot — resumable
//! bit for bit because every piece of state is in the checkpoint.

use grouprec_eval::BatchInput;
use std::path::{Path, PathBuf};
use std::time::Instant;

use std::sync::Arc;

use burn::optim::GradientsParams;
use burn::prelude::*;
use grouprec_data::DataError;
use grouprec_data::config::{DataConfig, open_source};
use grouprec_data::groups::{SmplHalpe, SmplJoints};
use grouprec_data::loader::split_bounds;
use grouprec_data::loader::{CropMode, Loader, LoaderOptions};
use grouprec_data::sample::{Batch, GroupSample, GtTargets, Padding, collate_padded};
use grouprec_losses::{LossWeights, compute};
use grouprec_model::BackboneKind;
use grouprec_model::GumbelNoise;
use grouprec_model::full::GroupRec;
use grouprec_smpl::{BodyModel, Smpl};

use crate::TrainError;
use crate::adamw::{AdamW, AdamWConfig, AdamWSnapshot};
use crate::checkpoint::{
    self, BestRecord, CheckpointFiles, EpochSummary, STATE_FORMAT, Schedule, TrainState,
};
use crate::config::{BestMetric, DataSourceKind, NoiseMode, ScheduleKind, TrainConfig, TrainMode};
use crate::log::{Progress, RunLog, StepRecord, StepSeconds};
use crate::rng::HostRng;
use crate::schedule::{CyclicLrWithRestarts, ScheduleConfig, StepParams};
use crate::step::{EvalBody, EvalSummary, evaluate, loss_input};
use crate::synthetic::{CrowdGenerator, SyntheticScene};

/// One split's samples: in memory (synthetic crowds) or behind a dataset loader.
#[derive(Debug, Clone)]
pub enum SampleSet {
    /// Samples held in memory.
    Memory(Vec<GroupSample>),
    /// A loader over configured datasets (prefetching, mixing by weight).
    Loader(Loader),
}

impl Default for SampleSet {
    fn default() -> Self {
        Self::Memory(Vec::new())
    }
}

/// Batches of an epoch and how many there are.
pub type BatchIter<'a> = (usize, Box<dyn Iterator<Item = Result<Batch, DataError>> + 'a>);

impl SampleSet {
    /// Samples per epoch.
    pub fn len(&self) -> usize {
        match self {
            Self::Memory(v) => v.len(),
            Self::Loader(l) => l.num_samples(),
        }
    }

    /// True without samples.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The image files of the first `n` samples in the order [`Self::batches`] gives them
    /// without a generator (`None` for a sample without one: synthetic crowds).
    pub fn first_images(&self, n: usize) -> Result<Vec<Option<std::path::PathBuf>>, TrainError> {
        match self {
            Self::Memory(v) => Ok(v.iter().take(n).map(|s| s.image.clone()).collect()),
            Self::Loader(l) => plan_without_generator(l)
                .iter()
                .take(n)
                .map(|r| {
                    let source = l.sources().get(r.source).ok_or_else(|| {
                        TrainError::Data(DataError::Batch(format!("no source {}", r.source)))
                    })?;
                    Ok(source.dataset.frame(r.frame)?.image)
                })
                .collect(),
        }
    }

    /// The in-memory samples (for tests that edit them).
    pub fn memory_mut(&mut self) -> Option<&mut Vec<GroupSample>> {
        match self {
            Self::Memory(v) => Some(v),
            Self::Loader(_) => None,
        }
    }

    /// One epoch's batches of `batch_size` samples, shuffled by `rng` when given, in order
    /// otherwise, padded as `padding` says (a loader pads as its options say).
    pub fn batches(
        &self,
        rng: Option<&mut HostRng>,
        batch_size: usize,
        padding: Padding,
    ) -> BatchIter<'_> {
        self.cut(rng, Cut::Size(batch_size), padding)
    }

    /// One epoch cut into exactly `parts` batches of near-equal size (fewer only when there
    /// are fewer samples): `[run] steps_per_epoch`, equal optimizer steps for runs whose
    /// samples differ in size (chunks of 8 people vs whole crowds).
    pub fn batches_split(
        &self,
        rng: Option<&mut HostRng>,
        parts: usize,
        padding: Padding,
    ) -> BatchIter<'_> {
        self.cut(rng, Cut::Parts(parts), padding)
    }

    fn cut(&self, rng: Option<&mut HostRng>, cut: Cut, padding: Padding) -> BatchIter<'_> {
        match self {
            Self::Memory(v) => {
                let order: Vec<Vec<usize>> = match (rng, cut) {
                    (Some(r), Cut::Size(b)) => r.epoch_batches(v.len(), b),
                    (Some(r), Cut::Parts(p)) => {
                        let perm = r.permutation(v.len());
                        split_bounds(perm.len(), p)
                            .into_iter()
                            .map(|(a, z)| perm[a..z].to_vec())
                            .collect()
                    }
                    (None, Cut::Size(b)) => (0..v.len())
                        .collect::<Vec<_>>()
                        .chunks(b.max(1))
                        .map(<[usize]>::to_vec)
                        .collect(),
                    (None, Cut::Parts(p)) => split_bounds(v.len(), p)
                        .into_iter()
                        .map(|(a, z)| (a..z).collect())
                        .collect(),
                };
                let n = order.len();
                let it = order.into_iter().map(move |idx| {
                    let samples: Vec<GroupSample> = idx.iter().map(|&k| v[k].clone()).collect();
                    collate_padded(&samples, padding)
                });
                (n, Box::new(it))
            }
            Self::Loader(l) => {
                let plan = match rng {
                    Some(r) => l.plan_epoch(r),
                    None => plan_without_generator(l),
                };
                match cut {
                    Cut::Size(_) => (l.num_batches(plan.len()), Box::new(l.batches(plan))),
                    Cut::Parts(p) => {
                        let n = split_bounds(plan.len(), p).len();
                        (n, Box::new(l.batches_split(plan, p)))
                    }
                }
            }
        }
    }
}

/// The plan of a loader's epoch when no generator is given ([`SampleSet::batches`] with
/// `None`; [`SampleSet::first_images`] names the same samples): a fixed seed, so evaluation
/// and pictures see the same order every time.
fn plan_without_generator(l: &Loader) -> Vec<grouprec_data::loader::SampleRef> {
    l.plan_epoch(&mut grouprec_data::loader::SplitMix64(0))
}

/// How an epoch is cut into batches.
#[derive(Debug, Clone, Copy)]
enum Cut {
    /// `batch_size` samples each (the official loader; a loader uses its own batch size).
    Size(usize),
    /// Exactly this many batches.
    Parts(usize),
}

/// The samples of a run.
#[derive(Debug, Clone, Default)]
pub struct TrainData {
    /// Training samples.
    pub train: SampleSet,
    /// Validation samples (best checkpoint); may be empty.
    pub val: SampleSet,
    /// Held-out test samples (final table); may be empty.
    pub test: SampleSet,
}

impl TrainData {
    /// The splits `config` names: synthetic crowds or dataset loaders.
    pub fn from_config(
        config: &TrainConfig,
        body: &BodyModel,
        device: &Device,
    ) -> Result<Self, TrainError> {
        match config.data.source {
            DataSourceKind::Synthetic => Self::synthetic(config, body, device),
            DataSourceKind::Rendered => {
                Self::from_config(&rendered_datasets(config, body, device)?, body, device)
            }
            DataSourceKind::Datasets => {
                let smpl: Arc<dyn SmplJoints> = Arc::new(SmplHalpe::new(body, device)?);
                let open = |d: &DataConfig, shuffle: bool| -> Result<SampleSet, TrainError> {
                    if d.datasets.is_empty() {
                        return Ok(SampleSet::default());
                    }
                    let features = config.run.mode == TrainMode::HeadOnly;
                    let sources = d
                        .datasets
                        .iter()
                        .map(|ds| open_source(ds, d.slots, features))
                        .collect::<Result<Vec<_>, _>>()?;
                    let crops = match (config.run.mode, config.model.backbone()?) {
                        (TrainMode::EndToEnd, Some(BackboneKind::HrnetW48)) => CropMode::Cliff,
                        (TrainMode::EndToEnd, Some(BackboneKind::Resnet50)) => CropMode::Spin,
                        (TrainMode::EndToEnd, Some(BackboneKind::Resnet18)) => CropMode::SpinSmall,
                        _ => CropMode::None,
                    };
                    let options = LoaderOptions {
                        batch_size: config.run.batch_size,
                        slots: d.slots,
                        whole_frames: config.model.relation.whole_frames(),
                        shuffle,
                        drop_last: false,
                        epoch_size: None,
                        workers: d.workers,
                        prefetch: d.prefetch,
                        crops,
                    };
                    Ok(SampleSet::Loader(Loader::new(sources, options, Some(Arc::clone(&smpl)))?))
                };
                Ok(Self {
                    train: open(&config.data.train, true)?,
                    val: open(&config.data.val, false)?,
                    test: open(&config.data.test, false)?,
                })
            }
        }
    }

    /// The synthetic splits of `config` (generated from `data.synthetic.seed` on `device`):
    /// chunks of `[model] slots` people, or whole scenes in the whole-crowd relation mode.
    pub fn synthetic(
        config: &TrainConfig,
        body: &BodyModel,
        device: &Device,
    ) -> Result<Self, TrainError> {
        let slots = config.model.slots;
        let whole = config.model.relation.whole_frames();
        let [train, val, test] = synthetic_scenes(config, body, device)?.map(|(name, scenes)| {
            SampleSet::Memory(
                scenes
                    .iter()
                    .enumerate()
                    .flat_map(|(i, sc)| {
                        let per = if whole { sc.people.len().max(1) } else { slots };
                        sc.to_samples(per, name, &i.to_string())
                    })
                    .collect(),
            )
        });
        Ok(Self { train, val, test })
    }
}

/// The scenes of the three synthetic splits of `config`, named `synthetic-train`, `-val` and
/// `-test`. Each split draws from its own child stream of `data.synthetic.seed`, so the test
/// scenes do not depend on the number of training scenes.
pub fn synthetic_scenes(
    config: &TrainConfig,
    body: &BodyModel,
    device: &Device,
) -> Result<[(&'static str, Vec<SyntheticScene>); 3], TrainError> {
    let d = &config.data.synthetic;
    let generator = CrowdGenerator::new(d.generator.clone(), body, device)?;
    let mut rng = HostRng::seeded(d.seed);
    let mut split = |scenes: usize| -> Vec<SyntheticScene> {
        let mut r = rng.fork();
        (0..scenes).map(|_| generator.scene(&mut r)).collect()
    };
    Ok([
        ("synthetic-train", split(d.train_scenes)),
        ("synthetic-val", split(d.val_scenes)),
        ("synthetic-test", split(d.test_scenes)),
    ])
}

/// `config` with `source = "rendered"` as the datasets it stands for: the rendered set
/// (rendered into `[data.rendered] cache` unless it is there already) as three official
/// annotation datasets, train / val / test.
pub fn rendered_datasets(
    config: &TrainConfig,
    body: &BodyModel,
    device: &Device,
) -> Result<TrainConfig, TrainError> {
    use grouprec_data::annotation::Split;
    use grouprec_data::config::{DatasetConfig, DatasetFormat};
    let d = &config.data;
    let quiet = !std::io::IsTerminal::is_terminal(&std::io::stderr());
    let summary = crate::rendered::write_rendered(
        &d.synthetic,
        &d.rendered,
        body,
        device,
        &mut |done, total| {
            if !quiet && (done % 25 == 0 || done == total) {
                eprint!("\rrendering scenes {done}/{total}");
                if done == total {
                    eprintln!();
                }
            }
        },
    )?;
    // Every other key at its default, as a config file that names only these would have.
    let dataset = |root: &Path, split: Split| -> Result<DatasetConfig, TrainError> {
        serde_json::from_value(serde_json::json!({
            "name": crate::rendered::DATASET,
            "format": DatasetFormat::OfficialPkl,
            "root": root,
            "split": split,
        }))
        .map_err(|e| TrainError::File { path: root.to_owned(), message: e.to_string() })
    };
    let mut out = config.clone();
    out.data.source = DataSourceKind::Datasets;
    let [train, val, test] = &summary.splits;
    let slots = config.model.slots;
    for (section, root, split, n) in [
        (&mut out.data.train, train, Split::Train, d.synthetic.train_scenes),
        (&mut out.data.val, val, Split::Test, d.synthetic.val_scenes),
        (&mut out.data.test, test, Split::Test, d.synthetic.test_scenes),
    ] {
        section.slots = slots;
        section.datasets = if n == 0 { Vec::new() } else { vec![dataset(root, split)?] };
    }
    Ok(out)
}

/// `scenes` further scenes of `config`'s generator, from the stream after the three splits
/// of [`synthetic_scenes`] (named `synthetic-unlabelled`): crowds no model of the config was
/// trained, validated or tested on, as a new image collection is (the pseudo-ground-truth
/// study annotates them).
pub fn synthetic_unlabelled(
    config: &TrainConfig,
    body: &BodyModel,
    device: &Device,
    scenes: usize,
) -> Result<Vec<GroupSample>, TrainError> {
    let d = &config.data.synthetic;
    let generator = CrowdGenerator::new(d.generator.clone(), body, device)?;
    let mut rng = HostRng::seeded(d.seed);
    // The train, val and test streams, in synthetic_scenes' order.
    for _ in 0..3 {
        rng.fork();
    }
    let mut r = rng.fork();
    let slots = config.model.slots;
    let whole = config.model.relation.whole_frames();
    Ok((0..scenes)
        .flat_map(|i| {
            let sc = generator.scene(&mut r);
            let per = if whole { sc.people.len().max(1) } else { slots };
            sc.to_samples(per, "synthetic-unlabelled", &i.to_string())
        })
        .collect())
}

/// The body model of a config: the file it names with the `[run] halpe` / `h36m` regressors
/// added, or the bundled surrogate.
pub fn body_model(config: &TrainConfig) -> Result<BodyModel, TrainError> {
    // A config's regressors apply to its body-model file; with none they are left unused and
    // the surrogate keeps its own.
    if config.run.body_model.is_none() {
        return Ok(BodyModel::surrogate());
    }
    let spec = grouprec_smpl::load::BodyModelSpec {
        body_model: config.run.body_model.clone(),
        halpe: config.run.halpe.clone(),
        h36m: config.run.h36m.clone(),
    };
    Ok(spec.load()?)
}

/// What [`Trainer::fit`] ends with.
#[derive(Debug, Clone, PartialEq)]
pub struct FitReport {
    /// Every epoch's summary (resumed runs include the epochs before the resume).
    pub history: Vec<EpochSummary>,
    /// The best validation epoch.
    pub best: Option<BestRecord>,
    /// Test-split numbers of the final model.
    pub test_last: Option<EvalSummary>,
    /// Test-split numbers of the best checkpoint's weights.
    pub test_best: Option<EvalSummary>,
    /// Scene pictures written (`scenes/scene_NN.png`).
    pub scenes: Vec<PathBuf>,
    /// The output directory.
    pub output: PathBuf,
}

/// A training run.
#[derive(Debug)]
pub struct Trainer {
    config: TrainConfig,
    /// Autodiff device of the training step.
    device: Device,
    /// Plain device of validation.
    eval_device: Device,
    model: GroupRec,
    smpl: Smpl,
    eval_body: EvalBody,
    opt: AdamW,
    schedule: Schedule,
    rng: HostRng,
    weights: LossWeights,
    epoch: usize,
    global_step: u64,
    best: Option<BestRecord>,
    history: Vec<EpochSummary>,
    /// Silence the progress display (tests).
    pub quiet: bool,
    /// What `[model.init]` loaded (see [`Trainer::init_report`]).
    init_report: Option<String>,
}

fn schedule_for(config: &TrainConfig, epoch_size: usize) -> Schedule {
    let o = &config.optimizer;
    // `[run] steps_per_epoch`: the schedule counts batches, one per "sample" (its weight-decay
    // normalisation √(batch_size / (epoch_size · period)) is then √(1 / (steps · period)), as
    // with `batch_size` when `epoch_size / batch_size` = steps).
    let (batch_size, epoch_size) = match config.run.steps_per_epoch {
        Some(steps) => (1, steps.min(epoch_size).max(1)),
        None => (config.run.batch_size, epoch_size.max(1)),
    };
    match config.schedule.kind {
        ScheduleKind::Sgdr => Schedule::Sgdr(CyclicLrWithRestarts::new(ScheduleConfig {
            base_lr: o.lr,
            base_weight_decay: o.weight_decay,
            min_lr: config.schedule.min_lr,
            batch_size,
            epoch_size,
            restart_period: config.schedule.restart_period,
            t_mult: config.schedule.t_mult,
        })),
        ScheduleKind::Constant => {
            Schedule::Constant(StepParams { lr: o.lr, weight_decay: o.weight_decay })
        }
    }
}

impl Trainer {
    /// A fresh run of `config` on the plain device `device` with `epoch_size` training
    /// samples. Parameters are initialised from `run.seed`, then from `[model.init]` when the
    /// config names one (fine-tuning: strict import through the checkpoint resolver, optimizer
    /// and schedule fresh; `into = "backbone"` loads the backbone alone).
    pub fn new(
        config: TrainConfig,
        device: &Device,
        epoch_size: usize,
    ) -> Result<Self, TrainError> {
        let mut t = Self::fresh(config, device, epoch_size)?;
        if let Some(spec) = t.config.model.init.clone() {
            let report = t.init_from(&spec)?;
            t.init_report = Some(report);
        }
        Ok(t)
    }

    /// What `[model.init]` loaded (the import report line), if anything.
    pub fn init_report(&self) -> Option<&str> {
        self.init_report.as_deref()
    }

    /// Sets the network's weights from `spec` (a checkpoint file in any layout the resolver
    /// reads, or a training checkpoint / output directory: its newest model), strictly.
    fn init_from(&mut self, spec: &grouprec_io::CheckpointSpec) -> Result<String, TrainError> {
        let mut spec = spec.clone();
        if spec.path.is_dir() {
            spec.path = checkpoint::resolve(&spec.path)?.join(checkpoint::MODEL_FILE);
        }
        let (model, report) = match spec.into.as_deref() {
            None => self.model.import_checkpoint(&spec)?,
            Some("backbone") => self.model.import_backbone_checkpoint(&spec)?,
            Some(other) => {
                return Err(TrainError::Checkpoint {
                    path: spec.path.clone(),
                    message: format!(
                        "[model.init] into = {other:?}: the only part that loads alone is \"backbone\""
                    ),
                });
            }
        };
        self.model = model;
        Ok(format!("{}: {report}", spec.path.display()))
    }

    /// [`Self::new`] without `[model.init]` (a resume restores the weights itself).
    fn fresh(config: TrainConfig, device: &Device, epoch_size: usize) -> Result<Self, TrainError> {
        let body = body_model(&config)?;
        let ad = device.clone().autodiff();
        // burn's initialisers draw from the device generator: seed it from the run's seed.
        // (They draw lazily, at a parameter's first use, from a generator the whole process
        // shares: two runs starting at once in one process interleave their draws.)
        ad.seed(config.run.seed);
        let model = GroupRec::new(&config.model, &ad)?;
        let o = &config.optimizer;
        let opt = AdamW::new(AdamWConfig {
            beta_1: o.beta_1,
            beta_2: o.beta_2,
            epsilon: o.epsilon,
            clip_grad_norm: o.clip_grad_norm,
        });
        Ok(Self {
            schedule: schedule_for(&config, epoch_size),
            // A stream distinct from the parameter initialisation's.
            rng: HostRng::seeded(config.run.seed ^ 0x005E_ED0F_7AC0_u64),
            weights: config.losses.weights(),
            smpl: Smpl::new(&body, &ad),
            eval_body: EvalBody::new(&body, device),
            model,
            opt,
            device: ad,
            eval_device: device.clone(),
            epoch: 0,
            global_step: 0,
            best: None,
            history: Vec::new(),
            quiet: false,
            init_report: None,
            config,
        })
    }

    /// Continues the run saved in `dir` (a checkpoint directory) under `config`, which must
    /// describe the same model; `run.epochs` may be larger than the original run's.
    pub fn resume(config: TrainConfig, dir: &Path, device: &Device) -> Result<Self, TrainError> {
        let files = checkpoint::read(dir)?;
        let saved = TrainConfig::from_toml(&files.config_toml, &dir.join(checkpoint::CONFIG_FILE))?;
        if saved.model != config.model {
            return Err(TrainError::Checkpoint {
                path: dir.to_owned(),
                message: format!(
                    "the checkpoint's [model] differs from the config's: {:?} vs {:?}",
                    saved.model, config.model
                ),
            });
        }
        let mut t = Self::fresh(config, device, 1)?;
        let model_path = dir.join(checkpoint::MODEL_FILE);
        let (model, _) = t.model.import(&model_path)?;
        t.model = model;
        let snap = AdamWSnapshot::from_safetensors(&files.optimizer).map_err(|e| {
            TrainError::Checkpoint {
                path: dir.join(checkpoint::OPTIMIZER_FILE),
                message: e.to_string(),
            }
        })?;
        t.opt = AdamW::from_snapshot(&snap, &t.device)?;
        let s = files.state;
        t.schedule = s.schedule;
        t.rng = HostRng::from_state(s.rng);
        t.epoch = s.epoch;
        t.global_step = s.global_step;
        t.best = s.best;
        t.history = s.history;
        Ok(t)
    }

    /// The config.
    pub fn config(&self) -> &TrainConfig {
        &self.config
    }

    /// The model being trained.
    pub fn model(&self) -> &GroupRec {
        &self.model
    }

    /// Optimizer steps taken (0 for a fresh or `[model.init]` run).
    pub fn optimizer_steps(&self) -> u64 {
        self.opt.steps()
    }

    /// Epochs completed.
    pub fn epochs_done(&self) -> usize {
        self.epoch
    }

    /// Starts an epoch of the schedule ([`Self::fit`] does; call it before stepping by hand).
    pub fn start_epoch(&mut self) -> StepParams {
        self.schedule.start_epoch()
    }

    /// One optimizer step on `batch`; the model and optimizer change only when the loss and
    /// the gradients are finite.
    pub fn step(&mut self, batch: &Batch) -> Result<StepRecord, TrainError> {
        self.step_inspect(batch, |_, _| {})
    }

    /// [`Self::step`] with the batch's ground truth already computed by [`TargetMaker`]
    /// (on another thread, while the previous step ran).
    pub fn step_with_targets(
        &mut self,
        batch: &Batch,
        targets: GtTargets,
    ) -> Result<StepRecord, TrainError> {
        self.step_full(batch, Some(targets), |_, _| {})
    }

    /// What computes a batch's ground truth off the training thread: the body model on the
    /// plain device, the result moved onto the training device.
    pub fn target_maker(&self) -> TargetMaker {
        TargetMaker { body: self.eval_body.smpl.clone(), device: self.eval_device.clone() }
    }

    /// [`Self::step`] that first shows `inspect` the model and the step's gradients (before
    /// clipping and before the update): the training golden reads the first step's gradients
    /// through it.
    pub fn step_inspect(
        &mut self,
        batch: &Batch,
        inspect: impl FnOnce(&GroupRec, &GradientsParams),
    ) -> Result<StepRecord, TrainError> {
        self.step_full(batch, None, inspect)
    }

    fn step_full(
        &mut self,
        batch: &Batch,
        targets: Option<GtTargets>,
        inspect: impl FnOnce(&GroupRec, &GradientsParams),
    ) -> Result<StepRecord, TrainError> {
        let params = self
            .schedule
            .current()
            .ok_or(TrainError::Schedule(crate::schedule::ScheduleError::NotStarted))?;
        let started = Instant::now();
        let input = batch.model_input(&self.device);
        let mut gumbel = self.rng.gumbel_rng();
        let noise = match self.config.run.noise {
            NoiseMode::Sampled => GumbelNoise::Sampled(&mut gumbel),
            NoiseMode::Off => GumbelNoise::Off,
        };
        let pred = self.model.predict(&input, noise, &self.smpl)?;
        let targets = targets.unwrap_or_else(|| batch.targets(&self.device, &self.smpl));
        let terms = compute(&loss_input(targets, &pred), &self.weights);
        let losses: Vec<(String, f64)> =
            terms.scalars().into_iter().map(|(k, v)| (k.to_owned(), v)).collect();
        let mut record = StepRecord {
            epoch: self.epoch,
            step: 0,
            global_step: self.global_step,
            lr: params.lr,
            weight_decay: params.weight_decay,
            grad_norm: f64::NAN,
            people: batch.num_people(),
            losses,
            seconds: StepSeconds::default(),
        };
        if let Some((k, v)) = record.losses.iter().find(|(_, v)| !v.is_finite()) {
            return Err(self.non_finite(format!("loss term {k} = {v}")));
        }
        // The loss values above were read back from the device: the forward pass is done.
        let forward_done = Instant::now();
        let grads = GradientsParams::from_grads(terms.total.backward(), &self.model);
        let backward_done = Instant::now();
        inspect(&self.model, &grads);
        let inspected = Instant::now();
        let (next, report) = self.opt.step(params, self.model.clone(), grads);
        record.seconds = StepSeconds {
            data: 0.0,
            forward: (forward_done - started).as_secs_f64(),
            backward: (backward_done - forward_done).as_secs_f64(),
            optimizer: inspected.elapsed().as_secs_f64(),
        };
        record.grad_norm = report.grad_norm;
        if !report.grad_norm.is_finite() {
            return Err(self.non_finite(format!("gradient norm = {}", report.grad_norm)));
        }
        self.model = next;
        self.schedule.batch_step()?;
        self.global_step += 1;
        Ok(record)
    }

    fn non_finite(&self, what: String) -> TrainError {
        let output = self.config.output_dir();
        TrainError::NonFinite {
            epoch: self.epoch,
            step: self.global_step,
            what,
            last_good: checkpoint::list_epochs(&output).pop().map(|(_, p)| p),
        }
    }

    /// The plain (non-autodiff) device validation runs on.
    pub fn eval_device(&self) -> &Device {
        &self.eval_device
    }

    /// The body model on [`Self::eval_device`].
    pub fn eval_body(&self) -> &EvalBody {
        &self.eval_body
    }

    /// How in-memory batches pad their people: to `[model] slots` (chunks), or to the
    /// batch's largest frame (the whole-crowd relation mode).
    pub fn padding(&self) -> Padding {
        padding(&self.config)
    }

    /// Validation / test numbers of the current weights on `samples` (in order).
    pub fn evaluate(&self, samples: &SampleSet) -> Result<EvalSummary, TrainError> {
        let model = self.model.valid();
        let (_, batches) = samples.batches(None, self.config.run.batch_size, self.padding());
        evaluate(&model, &self.eval_body, batches, &self.eval_device)
    }

    /// The checkpoint of the current state.
    pub fn checkpoint_files(&self) -> Result<CheckpointFiles, TrainError> {
        Ok(CheckpointFiles {
            model: self.model.to_safetensors_bytes()?,
            optimizer: self.opt.snapshot().to_safetensors()?,
            state: TrainState {
                format: STATE_FORMAT,
                epoch: self.epoch,
                global_step: self.global_step,
                schedule: self.schedule.clone(),
                rng: self.rng.state(),
                best: self.best,
                history: self.history.clone(),
            },
            config_toml: self.config.to_toml(),
        })
    }

    /// Trains from the current epoch to `run.epochs`, logging, plotting and checkpointing in
    /// the output directory; ends with the test split on the last and the best weights.
    pub fn fit(&mut self, data: &TrainData) -> Result<FitReport, TrainError> {
        let output = self.config.output_dir();
        let resumed = (self.epoch > 0).then_some(self.epoch);
        let mut log = RunLog::open(&output, resumed)?;
        let epochs = self.config.run.epochs;
        let bs = self.config.run.batch_size;
        let padding = self.padding();
        while self.epoch < epochs {
            let started = Instant::now();
            let first = self.start_epoch();
            let (steps, batches) = match self.config.run.steps_per_epoch {
                Some(parts) => data.train.batches_split(Some(&mut self.rng), parts, padding),
                None => data.train.batches(Some(&mut self.rng), bs, padding),
            };
            let progress = Progress::new(
                format!("epoch {}/{epochs}", self.epoch + 1),
                steps,
                self.config.run.progress_lines,
                self.quiet,
            );
            let mut sums: Vec<(String, f64)> = Vec::new();
            let mut lr = first.lr;
            // The next batch's ground truth (a SMPL forward pass, ≈ 12 % of a demo step) is
            // computed on a second thread while this one steps: the step alone keeps about one
            // of two cores busy. Same values as computing it in the step.
            let maker = self.target_maker();
            let mut batches = batches.map(|b| b.map(|b| (maker.begin(&b), b)));
            // A step's data time is the wall time outside the step: drawing the next batch
            // (waiting for the loader's workers; it starts that batch's ground truth) and
            // waiting for this batch's ground truth.
            let fetched = Instant::now();
            let mut next = batches.next();
            let mut waiting = fetched.elapsed().as_secs_f64();
            let mut i = 0;
            let mut times = Vec::with_capacity(steps);
            while let Some(item) = next {
                let waited = Instant::now();
                let (pending, batch) = item?;
                next = batches.next();
                let targets = pending.finish()?;
                waiting += waited.elapsed().as_secs_f64();
                let mut rec = self.step_with_targets(&batch, targets)?;
                rec.seconds.data = std::mem::take(&mut waiting);
                times.push(rec.seconds);
                rec.step = i;
                lr = rec.lr;
                log.step(&rec)?;
                if sums.is_empty() {
                    sums = rec.losses.iter().map(|(k, _)| (k.clone(), 0.0)).collect();
                }
                for ((_, s), (_, v)) in sums.iter_mut().zip(&rec.losses) {
                    *s += v;
                }
                i += 1;
                progress.update(i, &format!("loss {:.3} lr {:.2e}", rec.total(), rec.lr));
            }
            progress.finish();
            let losses = sums.into_iter().map(|(k, s)| (k, s / steps.max(1) as f64)).collect();
            let val = if data.val.is_empty() { None } else { Some(self.evaluate(&data.val)?) };
            let summary = EpochSummary {
                epoch: self.epoch,
                steps,
                losses,
                lr,
                val,
                seconds: started.elapsed().as_secs_f64(),
                step_seconds: StepSeconds::mean(&times),
            };
            self.epoch += 1;
            let metric = match self.config.checkpoint.best_metric {
                BestMetric::Mpjpe => val.and_then(|v| v.mpjpe),
                BestMetric::PaMpjpe => val.and_then(|v| v.pa_mpjpe),
                BestMetric::TrainLoss => Some(summary.total()),
            };
            let improved = metric.is_some_and(|m| self.best.is_none_or(|b| m < b.value));
            if improved {
                self.best = metric.map(|value| BestRecord { epoch: summary.epoch, value });
            }
            if !self.quiet {
                eprintln!("{}", epoch_line(&summary, improved));
            }
            log.epoch(&summary)?;
            self.history.push(summary);
            let periodic =
                self.epoch.is_multiple_of(self.config.checkpoint.every) || self.epoch == epochs;
            // Serialising the model and the optimizer moments costs a host copy of every
            // tensor: only for an epoch that writes a checkpoint.
            if periodic || improved {
                let files = self.checkpoint_files()?;
                if periodic {
                    checkpoint::write(&checkpoint::epoch_dir(&output, self.epoch), &files)?;
                    checkpoint::prune(&output, self.config.checkpoint.keep)?;
                }
                if improved {
                    checkpoint::write(&checkpoint::checkpoints_dir(&output).join("best"), &files)?;
                }
            }
            crate::plot::write_png(&output.join("loss_curves.png"), &self.history)?;
        }
        let test_last = if data.test.is_empty() { None } else { Some(self.evaluate(&data.test)?) };
        let best_dir = checkpoint::checkpoints_dir(&output).join("best");
        let test_best = match (&self.best, data.test.is_empty()) {
            (Some(_), false) if best_dir.is_dir() => {
                let (m, _) = self.model.import(&best_dir.join(checkpoint::MODEL_FILE))?;
                let model = m.valid();
                let (_, batches) = data.test.batches(None, bs, padding);
                Some(evaluate(&model, &self.eval_body, batches, &self.eval_device)?)
            }
            _ => None,
        };
        let shown = if data.test.is_empty() { &data.val } else { &data.test };
        let scenes = self.write_scene_pictures(
            shown,
            &output.join("scenes"),
            self.config.run.scene_pictures,
        )?;
        Ok(FitReport {
            history: self.history.clone(),
            best: self.best,
            test_last,
            test_best,
            scenes,
            output,
        })
    }
}

/// Computes batches' ground truth on a thread of its own ([`Trainer::target_maker`]).
#[derive(Debug, Clone)]
pub struct TargetMaker {
    body: Smpl,
    device: Device,
}

/// A batch's ground truth being computed ([`TargetMaker::begin`]).
#[derive(Debug)]
pub struct PendingTargets(std::thread::JoinHandle<GtTargets>);

impl TargetMaker {
    /// Starts computing `batch`'s ground truth on a new thread.
    pub fn begin(&self, batch: &Batch) -> PendingTargets {
        let (maker, batch) = (self.clone(), batch.clone());
        PendingTargets(std::thread::spawn(move || maker.targets(&batch)))
    }

    /// `batch`'s ground truth on the training (autodiff) device.
    pub fn targets(&self, batch: &Batch) -> GtTargets {
        let t = batch.targets(&self.device, &self.body);
        GtTargets {
            gt_pose: Tensor::from_inner(t.gt_pose),
            gt_betas: Tensor::from_inner(t.gt_betas),
            gt_keypoints_2d: Tensor::from_inner(t.gt_keypoints_2d),
            gt_vertices: Tensor::from_inner(t.gt_vertices),
            gt_joints: Tensor::from_inner(t.gt_joints),
            gt_cam_t: Tensor::from_inner(t.gt_cam_t),
            has_smpl: Tensor::from_inner(t.has_smpl),
            has_3d: Tensor::from_inner(t.has_3d),
            valid: Tensor::from_inner(t.valid),
        }
    }
}

impl PendingTargets {
    /// The ground truth, once computed.
    pub fn finish(self) -> Result<GtTargets, TrainError> {
        self.0.join().map_err(|_| {
            TrainError::Data(grouprec_data::DataError::Batch(
                "the thread computing a batch's ground truth panicked".into(),
            ))
        })
    }
}

/// [`Trainer::padding`] of a config.
pub fn padding(config: &TrainConfig) -> Padding {
    Padding::for_samples(config.model.relation.whole_frames(), config.model.slots)
}

fn mm(v: Option<f64>) -> String {
    v.map_or_else(|| "n/a".to_owned(), |v| format!("{v:.1}"))
}

/// The one-line epoch report.
pub fn epoch_line(s: &EpochSummary, best: bool) -> String {
    let val = s.val.map_or(String::new(), |v| {
        format!(" | val MPJPE {} PA-MPJPE {} mm", mm(v.mpjpe), mm(v.pa_mpjpe))
    });
    format!(
        "epoch {:>3}: loss {:.4} lr {:.2e}{val} ({:.1}s){}",
        s.epoch + 1,
        s.total(),
        s.lr,
        s.seconds,
        if best { " *best*" } else { "" }
    )
}

/// The final Markdown table of a report; `extra` rows (label, test numbers) go under the
/// model's — the feature probes, the floor a trained model is measured against.
pub fn report_table(name: &str, r: &FitReport, extra: &[(&str, EvalSummary)]) -> String {
    let mut out = String::from(
        "| model | split | people | MPJPE (mm) | PA-MPJPE (mm) | PVE (mm) | translation (mm) |\n\
         |---|---|---:|---:|---:|---:|---:|\n",
    );
    let row = |model: &str, label: &str, e: &EvalSummary| {
        format!(
            "| {model} | {label} | {} | {} | {} | {} | {} |\n",
            e.people,
            mm(e.mpjpe),
            mm(e.pa_mpjpe),
            mm(e.pve),
            mm(e.translation)
        )
    };
    if let Some(e) = &r.test_last {
        out.push_str(&row(name, "test (last epoch)", e));
    }
    if let (Some(e), Some(b)) = (&r.test_best, &r.best) {
        out.push_str(&row(name, &format!("test (best: epoch {})", b.epoch + 1), e));
    }
    for (label, e) in extra {
        out.push_str(&row(label, "test", e));
    }
    out
}
