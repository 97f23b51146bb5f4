//! The backbone feature cache: every person crop of a dataset through a backbone once,
//! written to sharded safetensors, and read back into [`PersonAnnotation::feature`] for
//! head-only training (the official pipeline's precomputed `gt_box_cliff_features_hr48`).
//!
//! Layout: `<cache_dir>/<dataset>/<split>/shard-<k:05>.safetensors`, shard `k` holding the
//! people of frames `k·S .. (k+1)·S` (S = `shard_frames`) as one `F32` tensor `features`
//! `[people, D]`, with metadata `keys` (a JSON list of `[sequence, frame, person id]`, one per
//! row), `dataset`, `split`, `frames` (`"start..end"`) and `backbone`.
//!
//! Writing is **resumable** and **atomic**: a shard that exists is complete and skipped; a
//! shard is written to `shard-<k>.safetensors.tmp` and renamed into place, so an interrupted
//! run leaves at most a stray temporary file, overwritten by the next run.

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use safetensors::tensor::{Dtype, SafeTensors, TensorView};

use crate::DataError;
use crate::annotation::{Dataset, FrameAnnotation, Split};
use crate::groups::CropStyle;
use grouprec_image::crops::{Crop, cliff_crop, spin_crop};
use grouprec_image::decode::{ReadOptions, read_rgb_with};

/// The directory of one dataset split's shards.
pub fn shard_dir(cache_dir: &Path, dataset: &str, split: Split) -> PathBuf {
    cache_dir.join(dataset).join(split.to_string())
}

/// Shard file `index`.
pub fn shard_path(dir: &Path, index: usize) -> PathBuf {
    dir.join(format!("shard-{index:05}.safetensors"))
}

/// A feature-cache run.
#[derive(Debug, Clone, PartialEq)]
pub struct CacheJob {
    /// Cache root.
    pub cache_dir: PathBuf,
    /// Frames per shard.
    pub shard_frames: usize,
    /// Crops per backbone call.
    pub batch: usize,
    /// Crop of each person's box: CLIFF (HRNet-W48, `relation`) or SPIN (ResNet-50).
    pub crop: CropStyle,
    /// Backbone description stored in each shard's metadata.
    pub backbone: String,
    /// How the images are decoded (the dataset's `exif_orientation`).
    pub image: ReadOptions,
}

/// Progress of a run, reported after each shard.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CacheProgress {
    /// Shard just finished (or skipped).
    pub shard: usize,
    /// Shards in total.
    pub shards: usize,
    /// Whether it existed already.
    pub skipped: bool,
    /// People in the shard.
    pub people: usize,
}

/// What a run did.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct CacheReport {
    /// Shards written now.
    pub written: usize,
    /// Shards that existed and were skipped.
    pub skipped: usize,
    /// People whose features were computed now.
    pub people: usize,
}

/// Turns crops into feature rows (a backbone, or a stand-in in tests).
pub type Extractor<'a> = dyn FnMut(&[Crop]) -> Result<Vec<Vec<f32>>, DataError> + 'a;

fn person_box(frame: &FrameAnnotation, k: usize) -> Result<[f64; 4], DataError> {
    let p = &frame.people[k];
    p.bbox
        .or_else(|| {
            p.crop.map(|c| {
                let r = 100.0 * c.scale;
                [c.center[0] - r, c.center[1] - r, c.center[0] + r, c.center[1] + r]
            })
        })
        .ok_or_else(|| DataError::Sample {
            dataset: frame.dataset.clone(),
            sequence: frame.sequence.clone(),
            frame: frame.frame.clone(),
            person: p.id.clone(),
            reason: "no box to crop for the feature cache".into(),
        })
}

/// Runs `extract` over every person crop of `dataset` and writes the missing shards.
pub fn write_feature_cache(
    dataset: &dyn Dataset,
    job: &CacheJob,
    extract: &mut Extractor<'_>,
    progress: &mut dyn FnMut(&CacheProgress),
) -> Result<CacheReport, DataError> {
    let dir = shard_dir(&job.cache_dir, dataset.name(), dataset.split());
    std::fs::create_dir_all(&dir).map_err(|e| DataError::io(&dir, e))?;
    let per = job.shard_frames.max(1);
    let shards = dataset.len().div_ceil(per);
    let mut report = CacheReport::default();
    for shard in 0..shards {
        let path = shard_path(&dir, shard);
        if path.exists() {
            report.skipped += 1;
            progress(&CacheProgress { shard, shards, skipped: true, people: 0 });
            continue;
        }
        let (start, end) = (shard * per, ((shard + 1) * per).min(dataset.len()));
        let mut keys: Vec<[String; 3]> = Vec::new();
        let mut rows: Vec<Vec<f32>> = Vec::new();
        let mut pending: Vec<Crop> = Vec::new();
        let mut flush =
            |pending: &mut Vec<Crop>, rows: &mut Vec<Vec<f32>>| -> Result<(), DataError> {
                if pending.is_empty() {
                    return Ok(());
                }
                let out = extract(pending)?;
                if out.len() != pending.len() {
                    return Err(DataError::Batch(format!(
                        "extractor gave {} rows for {} crops",
                        out.len(),
                        pending.len()
                    )));
                }
                rows.extend(out);
                pending.clear();
                Ok(())
            };
        for fi in start..end {
            let frame = dataset.frame(fi)?;
            if frame.people.is_empty() {
                continue;
            }
            let image = frame.image.as_deref().ok_or_else(|| {
                DataError::Batch(format!(
                    "{} {} frame {}: no image to crop",
                    frame.dataset, frame.sequence, frame.frame
                ))
            })?;
            let img = read_rgb_with(image, &job.image)?;
            for k in 0..frame.people.len() {
                let b = person_box(&frame, k)?;
                pending.push(match job.crop {
                    CropStyle::Cliff => cliff_crop(&img, b)?,
                    CropStyle::Spin => spin_crop(&img, b)?,
                });
                keys.push([
                    frame.sequence.clone(),
                    frame.frame.clone(),
                    frame.people[k].id.clone(),
                ]);
                if pending.len() >= job.batch.max(1) {
                    flush(&mut pending, &mut rows)?;
                }
            }
        }
        flush(&mut pending, &mut rows)?;
        write_shard(&path, dataset, job, (start, end), &keys, &rows)?;
        report.written += 1;
        report.people += rows.len();
        progress(&CacheProgress { shard, shards, skipped: false, people: rows.len() });
    }
    Ok(report)
}

fn cache_err(path: &Path, reason: impl std::fmt::Display) -> DataError {
    DataError::Cache { path: path.to_owned(), reason: reason.to_string() }
}

fn write_shard(
    path: &Path,
    dataset: &dyn Dataset,
    job: &CacheJob,
    (start, end): (usize, usize),
    keys: &[[String; 3]],
    rows: &[Vec<f32>],
) -> Result<(), DataError> {
    let dim = rows.first().map_or(0, Vec::len);
    if rows.iter().any(|r| r.len() != dim) {
        return Err(cache_err(path, "feature rows of different lengths"));
    }
    let bytes: Vec<u8> = rows.iter().flatten().flat_map(|x| x.to_le_bytes()).collect();
    let view = TensorView::new(Dtype::F32, vec![rows.len(), dim], &bytes)
        .map_err(|e| cache_err(path, e))?;
    let keys_json = serde_json::to_string(keys).map_err(|e| cache_err(path, e))?;
    let meta = HashMap::from([
        ("keys".to_owned(), keys_json),
        ("dataset".to_owned(), dataset.name().to_owned()),
        ("split".to_owned(), dataset.split().to_string()),
        ("frames".to_owned(), format!("{start}..{end}")),
        ("backbone".to_owned(), job.backbone.clone()),
    ]);
    let out =
        safetensors::serialize([("features", view)], Some(meta)).map_err(|e| cache_err(path, e))?;
    let tmp = path.with_extension("safetensors.tmp");
    std::fs::write(&tmp, out).map_err(|e| DataError::io(&tmp, e))?;
    std::fs::rename(&tmp, path).map_err(|e| DataError::io(path, e))
}

/// Features of one dataset split, loaded from its shards.
#[derive(Debug, Clone, Default)]
pub struct FeatureCache {
    dir: PathBuf,
    features: HashMap<(String, String, String), Vec<f32>>,
}

impl FeatureCache {
    /// Loads every shard of `<cache_dir>/<dataset>/<split>/` (all in memory: 8 KB per person
    /// at D = 2048).
    pub fn open(cache_dir: &Path, dataset: &str, split: Split) -> Result<Self, DataError> {
        let dir = shard_dir(cache_dir, dataset, split);
        let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
            .map_err(|e| DataError::io(&dir, e))?
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.extension().and_then(|e| e.to_str()) == Some("safetensors"))
            .collect();
        files.sort();
        let mut cache = Self { dir: dir.clone(), features: HashMap::new() };
        for f in files {
            cache.read_shard(&f)?;
        }
        Ok(cache)
    }

    fn read_shard(&mut self, path: &Path) -> Result<(), DataError> {
        let bytes = std::fs::read(path).map_err(|e| DataError::io(path, e))?;
        let (_, meta) = SafeTensors::read_metadata(&bytes).map_err(|e| cache_err(path, e))?;
        let keys = meta
            .metadata()
            .as_ref()
            .and_then(|m| m.get("keys"))
            .ok_or_else(|| cache_err(path, "no `keys` metadata"))?;
        let keys: Vec<[String; 3]> =
            serde_json::from_str(keys).map_err(|e| cache_err(path, format!("keys: {e}")))?;
        let st = SafeTensors::deserialize(&bytes).map_err(|e| cache_err(path, e))?;
        let t = st.tensor("features").map_err(|e| cache_err(path, e))?;
        let (&[n, d], Dtype::F32) = (t.shape(), t.dtype()) else {
            return Err(cache_err(
                path,
                format!("features is {:?} {:?}, expected F32 [n, D]", t.dtype(), t.shape()),
            ));
        };
        if n != keys.len() {
            return Err(cache_err(path, format!("{n} feature rows for {} keys", keys.len())));
        }
        let values: Vec<f32> = t
            .data()
            .chunks_exact(4)
            .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
            .collect();
        for ([s, f, p], row) in keys.into_iter().zip(values.chunks_exact(d.max(1))) {
            self.features.insert((s, f, p), row.to_vec());
        }
        Ok(())
    }

    /// Number of people in the cache.
    pub fn len(&self) -> usize {
        self.features.len()
    }

    /// Whether the cache is empty.
    pub fn is_empty(&self) -> bool {
        self.features.is_empty()
    }

    /// The feature of (sequence, frame, person id).
    pub fn get(&self, sequence: &str, frame: &str, person: &str) -> Option<&[f32]> {
        self.features
            .get(&(sequence.to_owned(), frame.to_owned(), person.to_owned()))
            .map(Vec::as_slice)
    }
}

/// A dataset whose people get their [`PersonAnnotation::feature`] from a [`FeatureCache`]
/// (a person missing from the cache is an error naming it).
///
/// [`PersonAnnotation::feature`]: crate::annotation::PersonAnnotation::feature
#[derive(Debug, Clone)]
pub struct WithFeatures {
    inner: Arc<dyn Dataset>,
    cache: Arc<FeatureCache>,
}

impl WithFeatures {
    /// Wraps `inner`.
    pub fn new(inner: Arc<dyn Dataset>, cache: Arc<FeatureCache>) -> Self {
        Self { inner, cache }
    }
}

impl Dataset for WithFeatures {
    fn name(&self) -> &str {
        self.inner.name()
    }

    fn split(&self) -> Split {
        self.inner.split()
    }

    fn len(&self) -> usize {
        self.inner.len()
    }

    fn frame(&self, index: usize) -> Result<FrameAnnotation, DataError> {
        let mut f = self.inner.frame(index)?;
        for p in &mut f.people {
            let feature =
                self.cache.get(&f.sequence, &f.frame, &p.id).ok_or_else(|| DataError::Sample {
                    dataset: f.dataset.clone(),
                    sequence: f.sequence.clone(),
                    frame: f.frame.clone(),
                    person: p.id.clone(),
                    reason: format!("not in the feature cache {}", self.cache.dir.display()),
                })?;
            p.feature = Some(feature.to_vec());
        }
        Ok(f)
    }
}

#[cfg(test)]
mod tests;
