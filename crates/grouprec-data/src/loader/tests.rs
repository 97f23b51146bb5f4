use super::*;
use crate::annotation::{FrameAnnotation, JointLayout, Keypoints2d, PersonAnnotation, Split};
use crate::groups::GtBranch;
use crate::memory::InMemory;
use grouprec_image::crops::cliff_crop;

fn person(id: usize) -> PersonAnnotation {
    PersonAnnotation {
        id: id.to_string(),
        bbox: Some([4.0 + id as f64, 6.0, 30.0 + id as f64, 50.0]),
        keypoints_2d: Some(Keypoints2d {
            layout: JointLayout::Coco17,
            points: vec![[10.0, 20.0, 1.0]; 17],
        }),
        feature: Some(vec![id as f32; 3]),
        ..Default::default()
    }
}

/// Frames with `counts[i]` people each.
fn dataset(name: &str, counts: &[usize], image: Option<std::path::PathBuf>) -> Arc<dyn Dataset> {
    let frames = counts
        .iter()
        .enumerate()
        .map(|(i, &n)| FrameAnnotation {
            dataset: name.into(),
            sequence: "s".into(),
            frame: i.to_string(),
            image: image.clone(),
            width: 64,
            height: 48,
            people: (0..n).map(person).collect(),
            ..Default::default()
        })
        .collect();
    Arc::new(InMemory::new(name, Split::Train, frames))
}

fn source(ds: Arc<dyn Dataset>, weight: Option<f64>) -> Source {
    Source {
        dataset: ds,
        sample: SampleOptions { branch: GtBranch::Auto, ..Default::default() },
        weight,
    }
}

fn options(batch_size: usize, slots: usize, workers: usize) -> LoaderOptions {
    LoaderOptions { batch_size, slots, workers, ..Default::default() }
}

#[test]
fn index_chunks_frames_and_skips_empty_ones() {
    let loader =
        Loader::new(vec![source(dataset("a", &[0, 3, 10, 4], None), None)], options(2, 4, 0), None)
            .expect("loader");
    let refs: Vec<(usize, usize)> = loader.samples(0).iter().map(|r| (r.frame, r.chunk)).collect();
    assert_eq!(refs, [(1, 0), (2, 0), (2, 1), (2, 2), (3, 0)]);
    assert_eq!(loader.num_samples(), 5);
    assert_eq!(loader.num_batches(5), 3);
}

#[test]
fn plans_are_a_pure_function_of_the_seed() {
    let loader =
        Loader::new(vec![source(dataset("a", &[1; 50], None), None)], options(4, 8, 0), None)
            .expect("loader");
    let a = loader.plan_seeded(7, 0);
    assert_eq!(a, loader.plan_seeded(7, 0));
    assert_ne!(a, loader.plan_seeded(7, 1));
    assert_ne!(a, loader.plan_seeded(8, 0));
    let mut sorted = a.clone();
    sorted.sort();
    assert_eq!(sorted, loader.samples(0), "every sample exactly once");
    // A closure is a random source too: a constant 0 makes Fisher–Yates a fixed rotation.
    let mut zero = || 0u64;
    let p = loader.plan_epoch(&mut zero);
    assert_eq!(p[0].frame, 1);
    assert_eq!(p[49].frame, 0);
    // Without shuffling the plan is the index order.
    let seq = Loader::new(
        vec![source(dataset("a", &[1; 5], None), None)],
        LoaderOptions { shuffle: false, ..options(4, 8, 0) },
        None,
    )
    .expect("loader");
    assert_eq!(seq.plan_seeded(1, 1).iter().map(|r| r.frame).collect::<Vec<_>>(), [0, 1, 2, 3, 4]);
}

/// Seeded epochs must keep their order across versions (checkpointed runs replay them): the
/// shuffle and the index draw below were printed before the generator moved to `grouprec-rng`.
#[test]
fn seeded_shuffle_is_pinned() {
    let mut rng = SplitMix64(7);
    let mut items: Vec<usize> = (0..10).collect();
    shuffle(&mut items, &mut rng);
    assert_eq!(items, [9, 5, 8, 6, 1, 2, 4, 7, 0, 3]);
    assert_eq!(rng.below(1000), 413);
}

#[test]
fn weights_set_each_dataset_share_of_an_epoch() {
    let sources = vec![
        source(dataset("a", &[1; 7], None), Some(3.0)),
        source(dataset("b", &[1; 100], None), Some(1.0)),
    ];
    let loader =
        Loader::new(sources, LoaderOptions { epoch_size: Some(41), ..options(8, 8, 0) }, None)
            .expect("loader");
    let plan = loader.plan_seeded(3, 0);
    assert_eq!(plan.len(), 41);
    let from_a = plan.iter().filter(|r| r.source == 0).count();
    // 41 · 3/4 = 30.75 → 31 (largest remainder), 41 · 1/4 = 10.25 → 10.
    assert_eq!((from_a, plan.len() - from_a), (31, 10));
    // Dataset a (7 samples) is cycled: each of its samples appears 4 or 5 times.
    for f in 0..7 {
        let n = plan.iter().filter(|r| r.source == 0 && r.frame == f).count();
        assert!((4..=5).contains(&n), "frame {f}: {n}");
    }
    assert_eq!(
        apportion(
            10,
            &[1.0, 1.0, 1.0],
            &vec![vec![SampleRef { source: 0, frame: 0, chunk: 0 }]; 3]
        ),
        [4, 3, 3]
    );
    let mixed =
        vec![source(dataset("a", &[1], None), Some(1.0)), source(dataset("b", &[1], None), None)];
    assert!(Loader::new(mixed, options(1, 8, 0), None).is_err());
}

#[test]
fn threaded_batches_equal_single_threaded_ones_in_plan_order() {
    let sources = vec![source(dataset("a", &[2, 9, 1, 3, 5, 8, 1], None), None)];
    let serial = Loader::new(sources.clone(), options(3, 4, 0), None).expect("loader");
    let threaded = Loader::new(sources, LoaderOptions { prefetch: 1, ..options(3, 4, 3) }, None)
        .expect("loader");
    let plan = serial.plan_seeded(11, 2);
    let a: Vec<Batch> = serial.batches(plan.clone()).collect::<Result<_, _>>().expect("serial");
    let b: Vec<Batch> = threaded.batches(plan.clone()).collect::<Result<_, _>>().expect("threaded");
    assert_eq!(a, b);
    assert_eq!(a.len(), plan.len().div_ceil(3));
    assert_eq!(a[0].sources[0].frame, plan[0].frame.to_string());
    assert_eq!(a[0].slots, 4);
    // Dropping a half-consumed iterator stops the workers.
    let mut it = threaded.batches(plan);
    assert!(it.next().is_some());
    drop(it);
}

#[test]
fn crop_batches_hold_cliff_crops_of_each_box_and_zero_padding() {
    let dir = std::env::temp_dir().join(format!("grouprec-loader-crops-{}", std::process::id()));
    let png = dir.join("img.png");
    crate::fixtures::write_png(&png, 64, 48).expect("png");
    let sources = vec![source(dataset("a", &[2], Some(png.clone())), None)];
    let opts = LoaderOptions { crops: CropMode::Cliff, ..options(1, 3, 1) };
    let loader = Loader::new(sources, opts, None).expect("loader");
    let batch = loader.batches(loader.plan_seeded(0, 0)).next().expect("one batch").expect("ok");
    let crops = batch.crops.as_ref().expect("crops");
    let per = 3 * 256 * 192;
    assert_eq!((crops.height, crops.width, crops.data.len()), (256, 192, 3 * per));
    let img = grouprec_image::read_rgb(&png).expect("read");
    let expected = cliff_crop(&img, [5.0, 6.0, 31.0, 50.0]).expect("crop");
    assert_eq!(&crops.data[per..2 * per], expected.data.as_slice());
    assert!(crops.data[2 * per..].iter().all(|&x| x == 0.0), "padding slot");
    // SPIN crops for the joint model.
    let sources = vec![source(dataset("a", &[1], Some(png)), None)];
    let loader =
        Loader::new(sources, LoaderOptions { crops: CropMode::Spin, ..options(1, 2, 0) }, None)
            .expect("loader");
    let batch = loader.batch(loader.samples(0)).expect("batch");
    assert_eq!(batch.crops.map(|c| (c.height, c.width)), Some((224, 224)));
    // An image-less dataset cannot give crops.
    let loader =
        Loader::new(vec![source(dataset("a", &[1], None), None)], opts, None).expect("loader");
    assert!(loader.batch(loader.samples(0)).is_err());
}

#[test]
fn whole_frame_loaders_give_one_sample_per_frame_padded_to_the_batchs_largest() {
    let sources = vec![source(dataset("a", &[0, 3, 10, 1, 4], None), None)];
    let opts = LoaderOptions { whole_frames: true, shuffle: false, ..options(2, 8, 0) };
    let loader = Loader::new(sources.clone(), opts, None).expect("loader");
    let refs: Vec<(usize, usize)> = loader.samples(0).iter().map(|r| (r.frame, r.chunk)).collect();
    assert_eq!(refs, [(1, 0), (2, 0), (3, 0), (4, 0)], "the empty frame gives no sample");
    let batches: Vec<Batch> =
        loader.batches(loader.plan_seeded(0, 0)).collect::<Result<_, _>>().expect("batches");
    assert_eq!(batches.iter().map(|b| (b.batch, b.slots)).collect::<Vec<_>>(), [(2, 10), (2, 4)]);
    assert_eq!(batches[0].num_people(), 13);
    // person k of a frame sits in slot k: feature = its id
    assert_eq!(batches[0].features[(10 + 9) * 3], 9.0);
    assert_eq!(batches[1].valid, [1.0, 0.0, 0.0, 0.0, 1.0, 1.0, 1.0, 1.0]);
    // threads give the same batches
    let threaded =
        Loader::new(sources, LoaderOptions { workers: 2, ..opts }, None).expect("loader");
    let again: Vec<Batch> =
        threaded.batches(threaded.plan_seeded(0, 0)).collect::<Result<_, _>>().expect("threaded");
    assert_eq!(again, batches);
}

#[test]
fn split_plans_give_exactly_the_asked_number_of_batches() {
    assert_eq!(split_bounds(10, 4), [(0, 3), (3, 6), (6, 8), (8, 10)]);
    assert_eq!(split_bounds(3, 5), [(0, 1), (1, 2), (2, 3)]);
    assert!(split_bounds(4, 0).is_empty());
    let loader =
        Loader::new(vec![source(dataset("a", &[2; 10], None), None)], options(32, 8, 2), None)
            .expect("loader");
    let batches: Vec<Batch> = loader
        .batches_split(loader.plan_seeded(1, 0), 4)
        .collect::<Result<_, _>>()
        .expect("batches");
    assert_eq!(batches.iter().map(|b| b.batch).collect::<Vec<_>>(), [3, 3, 2, 2]);
}
