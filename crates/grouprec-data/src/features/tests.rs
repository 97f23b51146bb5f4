use super::*;
use crate::annotation::{FrameAnnotation, PersonAnnotation};
use crate::memory::InMemory;

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("grouprec-features-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("scratch");
    dir
}

fn dataset(png: &Path) -> InMemory {
    let frames = [2usize, 0, 1, 3, 1]
        .iter()
        .enumerate()
        .map(|(i, &n)| FrameAnnotation {
            dataset: "toy".into(),
            sequence: "s".into(),
            frame: i.to_string(),
            image: Some(png.to_owned()),
            width: 40,
            height: 30,
            people: (0..n)
                .map(|k| PersonAnnotation {
                    id: format!("p{k}"),
                    bbox: Some([k as f64, 2.0, 20.0 + k as f64, 28.0]),
                    ..Default::default()
                })
                .collect(),
            ..Default::default()
        })
        .collect();
    InMemory::new("toy", Split::Train, frames)
}

/// Stand-in backbone: per crop, the mean of each channel and the crop's row count.
fn channel_means(crops: &[Crop]) -> Result<Vec<Vec<f32>>, DataError> {
    Ok(crops
        .iter()
        .map(|c| {
            let hw = c.rows * c.cols;
            let mut v: Vec<f32> = (0..3)
                .map(|ch| c.data[ch * hw..(ch + 1) * hw].iter().sum::<f32>() / hw as f32)
                .collect();
            v.push(c.rows as f32);
            v
        })
        .collect())
}

#[test]
fn shards_are_written_once_resumed_and_read_back_by_key() {
    let dir = scratch("roundtrip");
    let png = dir.join("img.png");
    crate::fixtures::write_png(&png, 40, 30).expect("png");
    let ds = dataset(&png);
    let job = CacheJob {
        cache_dir: dir.join("cache"),
        shard_frames: 2,
        batch: 2,
        crop: CropStyle::Cliff,
        backbone: "means".into(),
        image: Default::default(),
    };
    let mut calls = 0usize;
    let mut extract = |crops: &[Crop]| {
        calls += 1;
        channel_means(crops)
    };
    let mut seen = Vec::new();
    let report =
        write_feature_cache(&ds, &job, &mut extract, &mut |p| seen.push(*p)).expect("cache");
    assert_eq!(report, CacheReport { written: 3, skipped: 0, people: 7 });
    assert_eq!(seen.iter().map(|p| p.people).collect::<Vec<_>>(), [2, 4, 1]);
    // Shard 1 (frames 2, 3: 4 people) takes two backbone calls of 2.
    assert_eq!(calls, 4);
    // A second run skips every shard; removing one redoes only that one.
    let sd = shard_dir(&job.cache_dir, "toy", Split::Train);
    std::fs::remove_file(shard_path(&sd, 1)).expect("remove");
    let again = write_feature_cache(&ds, &job, &mut channel_means, &mut |_| {}).expect("resume");
    assert_eq!(again, CacheReport { written: 1, skipped: 2, people: 4 });
    assert!(!sd.join("shard-00001.safetensors.tmp").exists(), "temporary file renamed away");
    let cache = FeatureCache::open(&job.cache_dir, "toy", Split::Train).expect("open");
    assert_eq!(cache.len(), 7);
    let img = grouprec_image::read_rgb(&png).expect("read");
    let expected =
        channel_means(&[cliff_crop(&img, [1.0, 2.0, 21.0, 28.0]).expect("crop")]).expect("means");
    assert_eq!(cache.get("s", "3", "p1"), Some(expected[0].as_slice()));
    assert_eq!(cache.get("s", "3", "p9"), None);
    // The wrapper fills features, and names people missing from the cache.
    let wrapped = WithFeatures::new(Arc::new(ds.clone()), Arc::new(cache.clone()));
    let f = wrapped.frame(3).expect("frame");
    assert_eq!(f.people[1].feature.as_deref(), Some(expected[0].as_slice()));
    let mut extra = ds;
    extra.frames[0].people[0].id = "ghost".into();
    let err = WithFeatures::new(Arc::new(extra), Arc::new(cache))
        .frame(0)
        .expect_err("missing")
        .to_string();
    assert!(err.contains("person ghost: not in the feature cache"), "{err}");
}

#[test]
fn corrupt_shards_are_errors_naming_the_file() {
    let dir = scratch("corrupt");
    let sd = shard_dir(&dir, "toy", Split::Test);
    std::fs::create_dir_all(&sd).expect("dir");
    std::fs::write(shard_path(&sd, 0), b"not a safetensors file").expect("write");
    let err = FeatureCache::open(&dir, "toy", Split::Test).expect_err("corrupt").to_string();
    assert!(err.contains("shard-00000.safetensors: feature cache"), "{err}");
}
