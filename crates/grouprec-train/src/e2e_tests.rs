//! The whole loop on tiny synthetic crowds: the loss falls, a resumed run is the straight run
//! bit for bit (logs, weights, optimizer), and a non-finite loss stops training with the last
//! good checkpoint kept.

use std::path::{Path, PathBuf};

use crate::checkpoint::{self, MODEL_FILE, OPTIMIZER_FILE};
use crate::config::TrainConfig;
use crate::log::RunLog;
use crate::trainer::{TrainData, Trainer, body_model};
use crate::{Overrides, TrainError};

const TINY: &str = r#"
[run]
name = "tiny"
epochs = 4
batch_size = 3
seed = 5
progress_lines = 1

[model]
scales = [1, 3]
slots = 4
feature_dim = 32
appearance_dim = 32
hidden_dim = 16

[optimizer]
lr = 3e-4

[schedule]
restart_period = 2

[data.synthetic]
train_scenes = 4
val_scenes = 1
test_scenes = 1

[data.synthetic.generator]
feature_dim = 32
groups = [1, 2]
group_size = [2, 3]
"#;

fn out_dir(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("grouprec-e2e-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

fn config(out: &Path, epochs: usize) -> TrainConfig {
    let mut c = TrainConfig::from_toml(TINY, Path::new("tiny.toml")).expect("config");
    c.apply(&Overrides {
        output: Some(out.to_owned()),
        epochs: Some(epochs),
        ..Default::default()
    })
    .expect("overrides");
    c
}

fn data(c: &TrainConfig) -> TrainData {
    let device = grouprec_device::flex();
    TrainData::synthetic(c, &body_model(c).expect("body"), &device).expect("data")
}

/// Held by every test of this binary that draws from burn's device generator — each that
/// trains or initialises a model: burn initialises parameters lazily, at their first use, from
/// a generator the whole process shares, so a draw of another test during a run's first step
/// gives that run other initial weights. Landing between the first forward pass and the first
/// optimizer step, it changes only the parameters no loss reaches (the optimizer is their
/// first use): the resume test's final tensors then differ while every logged loss agrees.
static RUNS: std::sync::Mutex<()> = std::sync::Mutex::new(());

pub(crate) fn run_lock() -> std::sync::MutexGuard<'static, ()> {
    RUNS.lock().unwrap_or_else(std::sync::PoisonError::into_inner)
}

fn fit(
    c: TrainConfig,
    d: &TrainData,
    resume: Option<&Path>,
) -> Result<crate::FitReport, TrainError> {
    let _run = run_lock();
    let device = grouprec_device::flex();
    let mut t = match resume {
        Some(dir) => Trainer::resume(c, dir, &device)?,
        None => Trainer::new(c, &device, d.train.len())?,
    };
    t.quiet = true;
    t.fit(d)
}

/// Epoch summaries without their wall times (the only fields that may differ).
fn untimed(h: &[crate::checkpoint::EpochSummary]) -> Vec<crate::checkpoint::EpochSummary> {
    h.iter()
        .map(|e| crate::checkpoint::EpochSummary {
            seconds: 0.0,
            step_seconds: Default::default(),
            ..e.clone()
        })
        .collect()
}

/// Every tensor of a safetensors file (name → dtype, shape, bytes); the header's key order is
/// the writer's hash order and may differ between identical files.
fn tensors(p: &Path) -> std::collections::BTreeMap<String, (String, Vec<usize>, Vec<u8>)> {
    let b = bytes(p.to_owned());
    let st = safetensors::SafeTensors::deserialize(&b).expect("safetensors");
    st.tensors()
        .into_iter()
        .map(|(k, v)| (k, (format!("{:?}", v.dtype()), v.shape().to_vec(), v.data().to_vec())))
        .collect()
}

fn bytes(p: PathBuf) -> Vec<u8> {
    std::fs::read(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

#[test]
fn training_lowers_the_loss_and_resume_is_bit_for_bit() {
    let straight = out_dir("straight");
    let c4 = config(&straight, 4);
    let d = data(&c4);
    assert!(d.train.len() >= 4 && !d.val.is_empty() && !d.test.is_empty());
    let r = fit(c4.clone(), &d, None).expect("straight run");
    let totals: Vec<f64> = r.history.iter().map(|e| e.total()).collect();
    eprintln!("epoch losses {totals:?}");
    assert_eq!(totals.len(), 4);
    assert!(totals[3] < totals[0], "loss did not fall: {totals:?}");
    // Every step's time is split into its phases, and each epoch holds their mean.
    let steps = RunLog::read_steps(&straight.join("steps.jsonl")).expect("steps");
    for s in &steps {
        let t = s.seconds;
        assert!(t.forward > 0.0 && t.backward > 0.0 && t.optimizer > 0.0 && t.data >= 0.0, "{t:?}");
    }
    let first: Vec<_> = steps.iter().filter(|s| s.epoch == 0).map(|s| &s.seconds).collect();
    let mean = crate::log::StepSeconds::mean(first.iter().copied());
    assert!((r.history[0].step_seconds.backward - mean.backward).abs() < 1e-12);
    assert!(r.test_last.and_then(|t| t.mpjpe).is_some_and(f64::is_finite));
    assert!(straight.join("loss_curves.png").is_file());
    assert!(checkpoint::checkpoints_dir(&straight).join("best").is_dir());

    // 2 epochs, stop, resume for 2 more.
    let split = out_dir("split");
    fit(config(&split, 2), &d, None).expect("first half");
    let dir = checkpoint::resolve(&split).expect("checkpoint");
    assert!(dir.ends_with("epoch_0002"));
    let r2 = fit(config(&split, 4), &d, Some(&dir)).expect("resumed half");

    // Step records without their wall times (the only field that may differ).
    let read = |dir: &Path| -> Vec<_> {
        RunLog::read_steps(&dir.join("steps.jsonl"))
            .expect("steps")
            .into_iter()
            .map(|s| crate::log::StepRecord { seconds: Default::default(), ..s })
            .collect()
    };
    assert_eq!(read(&straight), read(&split), "resumed step logs differ");
    assert_eq!(untimed(&r.history), untimed(&r2.history), "epoch summaries differ");
    let last_a = checkpoint::epoch_dir(&straight, 4);
    let last_b = checkpoint::epoch_dir(&split, 4);
    for file in [MODEL_FILE, OPTIMIZER_FILE] {
        let (ta, tb) = (tensors(&last_a.join(file)), tensors(&last_b.join(file)));
        assert!(ta.len() > 10, "{file}: {} tensors", ta.len());
        let differ: Vec<String> = ta
            .iter()
            .filter(|(k, a)| tb.get(*k) != Some(*a))
            .map(|(k, (_, shape, a))| {
                let f = |b: &[u8]| -> Vec<f32> {
                    b.chunks_exact(4)
                        .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
                        .collect()
                };
                let (x, y) = (f(a), tb.get(k).map(|t| f(&t.2)).unwrap_or_default());
                let n = x.iter().zip(&y).filter(|(p, q)| p != q).count();
                let d = x.iter().zip(&y).map(|(p, q)| (p - q).abs()).fold(0.0f32, f32::max);
                format!("{k} {shape:?}: {n} elements differ, max |d| {d:e}")
            })
            .collect();
        assert!(ta == tb, "{file}: resumed tensors differ: {differ:#?}");
    }
    assert_eq!(r.test_last, r2.test_last);
    let _ = std::fs::remove_dir_all(&straight);
    let _ = std::fs::remove_dir_all(&split);
}

#[test]
fn a_non_finite_loss_stops_and_keeps_the_last_good_checkpoint() {
    let out = out_dir("nan");
    let mut d = data(&config(&out, 1));
    fit(config(&out, 1), &d, None).expect("one good epoch");
    let good = checkpoint::epoch_dir(&out, 1);
    let before = bytes(good.join(MODEL_FILE));
    // Absurd ground truth: the GT mesh and the losses overflow to infinity.
    for s in d.train.memory_mut().expect("synthetic samples") {
        for p in &mut s.people {
            p.betas.iter_mut().for_each(|b| *b = 1e30);
        }
    }
    let dir = checkpoint::resolve(&out).expect("checkpoint");
    let err = fit(config(&out, 2), &d, Some(&dir)).expect_err("must stop");
    let msg = err.to_string();
    assert!(matches!(err, TrainError::NonFinite { .. }), "{msg}");
    assert!(msg.contains("non-finite") && msg.contains("epoch_0001"), "{msg}");
    assert!(!checkpoint::epoch_dir(&out, 2).exists());
    assert_eq!(bytes(good.join(MODEL_FILE)), before, "the good checkpoint was touched");
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn resume_refuses_a_different_model() {
    let out = out_dir("mismatch");
    let c = config(&out, 1);
    let d = data(&c);
    fit(c, &d, None).expect("run");
    let mut other = config(&out, 2);
    other.model.hidden_dim = 8;
    let dir = checkpoint::resolve(&out).expect("checkpoint");
    let err = fit(other, &d, Some(&dir)).expect_err("mismatch").to_string();
    assert!(err.contains("[model] differs"), "{err}");
    let _ = std::fs::remove_dir_all(&out);
}

fn dataset_config(out: &Path, root: &Path, end_to_end: bool) -> TrainConfig {
    let model = if end_to_end {
        "model = \"relation\"\nbackbone = \"resnet50\"\n"
    } else {
        "model = \"relation_head\"\n"
    };
    let text = format!(
        r#"
[run]
epochs = 1
batch_size = 5
output = "{out}"
mode = "{mode}"
progress_lines = 1

[model]
{model}scales = [1, 3]
slots = 4
appearance_dim = 32
hidden_dim = 16

[schedule]
kind = "constant"

[checkpoint]
best_metric = "train_loss"

[data]
source = "datasets"

[data.train]
slots = 4
workers = 1

[[data.train.datasets]]
name = "COCO"
format = "official_pkl"
root = "{root}"
split = "train"

[data.val]
slots = 4
workers = 0

[[data.val.datasets]]
name = "COCO"
format = "official_pkl"
root = "{root}"
split = "test"
"#,
        out = out.display(),
        root = root.display(),
        mode = if end_to_end { "end_to_end" } else { "head_only" },
    );
    TrainConfig::from_toml(&text, Path::new("datasets.toml")).expect("config")
}

fn tensor_named(bytes: &[u8], name: &str) -> Vec<u8> {
    let st = safetensors::SafeTensors::deserialize(bytes).expect("safetensors");
    st.tensor(name).map(|t| t.data().to_vec()).unwrap_or_else(|e| panic!("{name}: {e}"))
}

#[test]
fn official_annotation_files_train_head_only_and_end_to_end() {
    let out = out_dir("datasets");
    let root = grouprec_data::fixtures::example_official(&out, "COCO").expect("fixture");
    let device = grouprec_device::flex();
    for end_to_end in [false, true] {
        let c = dataset_config(&out.join(format!("run-{end_to_end}")), &root, end_to_end);
        let body = body_model(&c).expect("body");
        let d = TrainData::from_config(&c, &body, &device).expect("loaders");
        // 4 frames with 3, 0, 10 and 1 people in chunks of ≤ 4: 1 + 0 + 3 + 1 samples.
        assert_eq!(d.train.len(), 5);
        let _run = run_lock();
        let mut t = Trainer::new(c, &device, d.train.len()).expect("trainer");
        t.quiet = true;
        let before = t.checkpoint_files().expect("files").model;
        let r = t.fit(&d).expect("fit");
        let after = t.checkpoint_files().expect("files").model;
        assert!(r.history[0].total().is_finite());
        assert!(r.history[0].val.and_then(|v| v.mpjpe).is_some_and(f64::is_finite));
        assert_ne!(tensor_named(&before, "head.0.weight"), tensor_named(&after, "head.0.weight"));
        if end_to_end {
            // the backbone trains too
            let k = "backbone.conv1.weight";
            assert_ne!(tensor_named(&before, k), tensor_named(&after, k), "{k} did not move");
        }
    }
    let _ = std::fs::remove_dir_all(&out);
}

/// Training steps on wgpu (only with `--features wgpu`; skipped with the reason when no
/// Vulkan device, real or software, is present): the loss of a repeated batch is finite and
/// falls. (Kept to a few steps: on Mesa's software rasteriser every kernel is compiled on
/// first use.)
#[cfg(feature = "wgpu")]
#[test]
fn training_steps_run_on_wgpu() {
    if grouprec_device::skip_or_fail_wgpu("the wgpu training smoke test") {
        return;
    }
    let device = grouprec_device::device(grouprec_device::DeviceName::Wgpu).expect("wgpu");
    let out = out_dir("wgpu");
    // The no-graph model: the loop, the decode, the losses and the optimizer on wgpu with the
    // fewest distinct kernels (the relational modules are covered on the CPU backends).
    let mut c = config(&out, 1);
    c.apply(&Overrides { individual: true, ..Default::default() }).expect("individual");
    let d = data(&c);
    let (_, mut batches) = d.train.batches(None, c.run.batch_size, crate::trainer::padding(&c));
    let batch = batches.next().expect("a batch").expect("collate");
    let _run = run_lock();
    let mut t = Trainer::new(c, &device, 2 * batch.batch).expect("trainer");
    t.start_epoch();
    let losses: Vec<f64> = (0..2).map(|_| t.step(&batch).expect("step").total()).collect();
    eprintln!("wgpu losses {losses:?}");
    assert!(losses.iter().all(|l| l.is_finite()), "{losses:?}");
    assert!(losses[1] < losses[0], "loss did not fall on wgpu: {losses:?}");
    let _ = std::fs::remove_dir_all(&out);
}

/// The whole-crowd relation mode (`[model] relation = "neighbourhoods"`): every sample is a
/// whole scene (more people than the 4 slots, listed left to right), batches pad to their
/// largest scene, `steps_per_epoch` fixes the optimizer steps, and the loss falls.
#[test]
fn whole_crowd_training_lowers_the_loss() {
    use crate::synthetic::PersonOrder;
    let out = out_dir("neighbourhoods");
    let mut c = config(&out, 4);
    c.model.relation = grouprec_model::RelationMode::Neighbourhoods;
    c.run.steps_per_epoch = Some(2);
    c.run.scene_pictures = 1;
    let g = &mut c.data.synthetic.generator;
    (g.people, g.group_size, g.order) = (Some((5, 9)), (2, 4), PersonOrder::Boxes);
    c.validate(Path::new("tiny.toml")).expect("valid");
    let d = data(&c);
    let crate::trainer::SampleSet::Memory(train) = &d.train else { panic!("synthetic") };
    assert_eq!(train.len(), 4, "one sample per scene");
    assert!(train.iter().all(|s| s.source.chunk == 0 && (5..=9).contains(&s.people.len())));
    let (n, mut batches) = d.train.batches(None, 3, crate::trainer::padding(&c));
    let first = batches.next().expect("batch").expect("collate");
    assert_eq!(n, 2);
    assert_eq!(first.slots, train[..3].iter().map(|s| s.people.len()).max().expect("3"));
    let r = fit(c, &d, None).expect("whole-crowd run");
    let totals: Vec<f64> = r.history.iter().map(|e| e.total()).collect();
    eprintln!("whole-crowd epoch losses {totals:?}");
    assert!(r.history.iter().all(|e| e.steps == 2), "steps_per_epoch");
    assert!(totals[3] < totals[0], "loss did not fall: {totals:?}");
    assert!(r.test_last.and_then(|t| t.mpjpe).is_some_and(f64::is_finite));
    let _ = std::fs::remove_dir_all(&out);
}
