//! Dataset readers (grouprec-data): JSON layouts, the official annotation pkl, feature-cache
//! shards, the `[data]` TOML section, image decoding and crops.

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use grouprec_data::annotation::{Dataset, Split};
use grouprec_data::config::{DataConfig, open_dataset};
use grouprec_data::fixtures;
use grouprec_image::decode::{Orientation, ReadOptions};

use crate::scratch;

/// The fixture layouts the harnesses rewrite one file of, written once per process. Each file
/// a harness rewrites has a layout of its own, so what an input reads never depends on the
/// inputs before it.
struct Layouts {
    detections: PathBuf,
    jta_npy: PathBuf,
    coco: PathBuf,
    jta: PathBuf,
    gigacrowd: PathBuf,
    gigacrowd_npy: PathBuf,
    panoptic_calibration: PathBuf,
    panoptic_scene: PathBuf,
}

#[allow(clippy::expect_used)]
fn layouts() -> &'static Layouts {
    static LAYOUTS: OnceLock<Layouts> = OnceLock::new();
    LAYOUTS.get_or_init(|| {
        let dir = scratch::dir().join("layouts");
        let sub = |name: &str| {
            let d = dir.join(name);
            std::fs::create_dir_all(&d).expect("create a layout directory");
            d
        };
        // One sequence each: the harness rewrites it.
        let jta = fixtures::example_jta(&sub("jta")).expect("write the JTA example");
        let _ = std::fs::remove_file(jta.join("annotations/test/seq_258.npy"));
        let jta_npy = fixtures::example_jta(&sub("jta_npy")).expect("write the JTA example");
        let _ = std::fs::remove_file(jta_npy.join("annotations/test/seq_256.json"));
        Layouts {
            detections: fixtures::example_detections(&sub("detections"))
                .expect("write the detections example"),
            coco: fixtures::example_coco(&sub("coco"), false).expect("write the COCO example"),
            jta,
            jta_npy,
            gigacrowd: fixtures::example_gigacrowd(&sub("gigacrowd"))
                .expect("write the GigaCrowd example"),
            gigacrowd_npy: fixtures::example_gigacrowd(&sub("gigacrowd_npy"))
                .expect("write the GigaCrowd example"),
            panoptic_calibration: fixtures::example_panoptic(&sub("panoptic_calibration"))
                .expect("write the Panoptic example"),
            panoptic_scene: fixtures::example_panoptic(&sub("panoptic_scene"))
                .expect("write the Panoptic example"),
        }
    })
}

/// Opens a dataset from a `[[data.datasets]]` entry and reads every frame of it.
fn open_and_read(entry: &str) {
    let Ok(config) = DataConfig::from_toml(entry, Path::new("fuzz.toml")) else { return };
    for dataset in &config.datasets {
        if let Ok(ds) = open_dataset(dataset) {
            read_all(&*ds);
        }
    }
}

fn read_all(ds: &dyn Dataset) {
    for i in 0..ds.len().min(64) {
        let _ = ds.frame(i);
    }
    let _ = grouprec_data::stats::dataset_stats(ds, 8);
}

fn entry(format: &str, root: &Path, extra: &str) -> String {
    // TOML basic strings: the scratch paths hold no quotes or backslashes.
    format!(
        "[[data.datasets]]\nname = \"fuzz\"\nformat = \"{format}\"\nroot = \"{}\"\n{extra}",
        root.display()
    )
}

/// A JSON annotation file: the first byte picks the reader (detections, COCO, JTA,
/// GigaCrowd, Panoptic calibration, Panoptic body scene), the rest is the file.
pub fn json(bytes: &[u8]) {
    let Some((&which, text)) = bytes.split_first() else { return };
    let l = layouts();
    match which % 6 {
        0 => {
            let _ = std::fs::write(&l.detections, text);
            let _ = grouprec_data::detections::parse_detections(&l.detections);
            open_and_read(&entry("detections", &l.detections, "split = \"test\""));
        }
        1 => {
            let _ = std::fs::write(&l.coco, text);
            open_and_read(&entry("coco", &l.coco, ""));
            open_and_read(&entry("crowdpose", &l.coco, ""));
        }
        2 => {
            let _ = std::fs::write(l.jta.join("annotations/test/seq_256.json"), text);
            open_and_read(&entry("jta", &l.jta, "split = \"test\""));
        }
        3 => {
            let _ = std::fs::write(l.gigacrowd.join("annotations/playground1_00.json"), text);
            open_and_read(&entry("gigacrowd", &l.gigacrowd, "split = \"test\""));
        }
        4 => {
            let seq = "160422_haggling1";
            let file = l.panoptic_calibration.join(seq).join(format!("calibration_{seq}.json"));
            let _ = std::fs::write(&file, text);
            let _ = grouprec_data::panoptic::read_camera(&file, "00_16");
            open_and_read(&entry("panoptic", &l.panoptic_calibration, "split = \"test\""));
        }
        _ => {
            let file = l
                .panoptic_scene
                .join("160422_haggling1/hdPose3d_stage1_coco19/body3DScene_00000100.json");
            let _ = std::fs::write(&file, text);
            open_and_read(&entry("panoptic", &l.panoptic_scene, "split = \"test\""));
        }
    }
}

/// A `.npy` file where the datasets read one: the first byte picks a JTA sequence
/// (`seq_*.npy`, N × 10) or GigaCrowd's `cam_para.npy` / `ground.npy`.
pub fn npy(bytes: &[u8]) {
    let Some((&which, file)) = bytes.split_first() else { return };
    let l = layouts();
    match which % 3 {
        0 => {
            let _ = std::fs::write(l.jta_npy.join("annotations/test/seq_258.npy"), file);
            open_and_read(&entry("jta", &l.jta_npy, "split = \"test\""));
        }
        1 => {
            let dir = l.gigacrowd_npy.join("params/playground1_00");
            let _ = std::fs::write(dir.join("cam_para.npy"), file);
            let _ = std::fs::copy(
                l.gigacrowd.join("params/playground1_00/ground.npy"),
                dir.join("ground.npy"),
            );
            open_and_read(&entry("gigacrowd", &l.gigacrowd_npy, "split = \"test\""));
        }
        _ => {
            let dir = l.gigacrowd_npy.join("params/playground1_00");
            let _ = std::fs::copy(
                l.gigacrowd.join("params/playground1_00/cam_para.npy"),
                dir.join("cam_para.npy"),
            );
            let _ = std::fs::write(dir.join("ground.npy"), file);
            open_and_read(&entry("gigacrowd", &l.gigacrowd_npy, "split = \"test\""));
        }
    }
}

/// An official annotation pickle (`annot/{train,test}.pkl`), read under each 3D-key rule.
pub fn official_pkl(bytes: &[u8]) {
    let path = scratch::file("annot.pkl", bytes);
    for name in ["Panoptic", "JTA", "GigaCrowd"] {
        open_and_read(&entry("official_pkl", &path, &format!("name = \"{name}\"")).replacen(
            "name = \"fuzz\"\n",
            "",
            1,
        ));
    }
}

/// One feature-cache shard (`<cache>/<dataset>/<split>/*.safetensors`).
pub fn feature_shard(bytes: &[u8]) {
    let cache = scratch::dir().join("cache");
    let dir = grouprec_data::features::shard_dir(&cache, "fuzz", Split::Train);
    if std::fs::create_dir_all(&dir).is_err() {
        return;
    }
    let _ = std::fs::write(grouprec_data::features::shard_path(&dir, 0), bytes);
    if let Ok(cache) = grouprec_data::features::FeatureCache::open(&cache, "fuzz", Split::Train) {
        let _ = cache.len();
        let _ = cache.get("0", "0", "0");
    }
}

/// The `[data]` section of a TOML config, and opening what it names.
pub fn data_toml(bytes: &[u8]) {
    let Ok(text) = std::str::from_utf8(bytes) else { return };
    let Ok(config) = DataConfig::from_toml(text, Path::new("fuzz.toml")) else { return };
    for dataset in &config.datasets {
        let _ = dataset.read_options();
        // Only the in-memory synthetic format: the others would read arbitrary paths.
        if dataset.format == grouprec_data::config::DatasetFormat::Synthetic
            && let Ok(ds) = open_dataset(dataset)
        {
            read_all(&*ds);
        }
    }
}

/// An image file: decoded both orientations, then cropped (CLIFF and SPIN) around a box the
/// first 16 bytes choose, and letterboxed.
pub fn image(bytes: &[u8]) {
    let (head, file) = bytes.split_at(bytes.len().min(16));
    let mut b = [0u8; 16];
    b[..head.len()].copy_from_slice(head);
    for orientation in [Orientation::Apply, Orientation::Ignore] {
        let options = ReadOptions { orientation, ..FUZZ_READ };
        let Ok(img) = grouprec_image::decode::decode_rgb(file, &options) else { continue };
        let (w, h) = (f64::from(img.width()), f64::from(img.height()));
        let q = |i: usize| f64::from(i16::from_le_bytes([b[i], b[i + 1]]));
        let boxes = [
            [0.0, 0.0, w, h],
            [q(0), q(2), q(0) + q(4), q(2) + q(6)],
            [q(8) * w / 64.0, q(10) * h / 64.0, q(12) * w / 64.0, q(14) * h / 64.0],
        ];
        for bbox in boxes {
            let _ = grouprec_image::crops::cliff_crop(&img, bbox);
            let _ = grouprec_image::crops::spin_crop(&img, bbox);
        }
        let _ = grouprec_image::letterbox::letterbox(
            &img,
            [64, 96],
            grouprec_image::letterbox::Preprocessing::Legacy,
        );
    }
}

/// The decoder limit under fuzzing: far below the 2 GiB the fuzzer allows a process, so that
/// an input over it is refused rather than reported as an out-of-memory crash.
const FUZZ_READ: ReadOptions =
    ReadOptions { orientation: Orientation::Apply, max_alloc: 256 << 20 };
