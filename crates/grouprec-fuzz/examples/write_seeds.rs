//! Writes the fuzz seeds that come from the project's own fixture writers (JSON layouts,
//! official annotation pickle, dataset `.npy` files, configs, images) into
//! `fuzz/corpus/<target>/`. The seeds that need Python's writers come from
//! `fuzz/seeds/make_seeds.py`.
//!
//! `cargo run -p grouprec-fuzz --features full --example write_seeds`
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::{Path, PathBuf};

use grouprec_data::fixtures;

fn corpus(target: &str) -> PathBuf {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../fuzz/corpus").join(target);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn put(target: &str, name: &str, prefix: &[u8], file: &Path) {
    let mut bytes = prefix.to_vec();
    bytes.extend(std::fs::read(file).unwrap_or_else(|e| panic!("{}: {e}", file.display())));
    std::fs::write(corpus(target).join(name), bytes).unwrap();
}

fn main() {
    let tmp = std::env::temp_dir().join(format!("grouprec-seeds-{}", std::process::id()));
    let sub = |name: &str| {
        let d = tmp.join(name);
        std::fs::create_dir_all(&d).unwrap();
        d
    };

    // json: the first byte picks the reader (see grouprec_fuzz::data::json).
    let detections = fixtures::example_detections(&sub("detections")).unwrap();
    put("json", "detections.json", &[0], &detections);
    let coco = fixtures::example_coco(&sub("coco"), false).unwrap();
    put("json", "coco.json", &[1], &coco);
    let crowdpose = fixtures::example_coco(&sub("crowdpose"), true).unwrap();
    put("json", "crowdpose.json", &[1], &crowdpose);
    let jta = fixtures::example_jta(&sub("jta")).unwrap();
    put("json", "jta_seq_256.json", &[2], &jta.join("annotations/test/seq_256.json"));
    let giga = fixtures::example_gigacrowd(&sub("giga")).unwrap();
    put("json", "gigacrowd.json", &[3], &giga.join("annotations/playground1_00.json"));
    let pan = fixtures::example_panoptic(&sub("panoptic")).unwrap();
    let seq = "160422_haggling1";
    put(
        "json",
        "panoptic_calibration.json",
        &[4],
        &pan.join(seq).join(format!("calibration_{seq}.json")),
    );
    let scenes = pan.join(seq).join("hdPose3d_stage1_coco19");
    put("json", "panoptic_scene_100.json", &[5], &scenes.join("body3DScene_00000100.json"));
    put("json", "panoptic_scene_101.json", &[5], &scenes.join("body3DScene_00000101.json"));

    // npy (first byte 1 = dataset readers; second byte: JTA, cam_para, ground).
    put("npy", "jta_seq_258.npy", &[1, 0], &jta.join("annotations/test/seq_258.npy"));
    let params = giga.join("params/playground1_00");
    put("npy", "gigacrowd_cam_para.npy", &[1, 1], &params.join("cam_para.npy"));
    put("npy", "gigacrowd_ground.npy", &[1, 2], &params.join("ground.npy"));

    // pkl_layouts (first byte 1 = official annotation pickle).
    for name in ["Panoptic", "JTA", "GigaCrowd"] {
        let root = fixtures::example_official(&sub(&format!("official_{name}")), name).unwrap();
        put(
            "pkl_layouts",
            &format!("official_{name}_test.pkl"),
            &[1],
            &root.join("annot/test.pkl"),
        );
    }

    // toml (first byte 0 = training config, 1 = the [data] section alone).
    let configs = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs");
    for name in ["demo", "official_relation_head", "paper_resnet50_e2e"] {
        put("toml", &format!("train_{name}.toml"), &[0], &configs.join(format!("{name}.toml")));
    }
    for entry in std::fs::read_dir(configs.join("data")).unwrap() {
        let path = entry.unwrap().path();
        let name = path.file_name().unwrap().to_string_lossy().into_owned();
        put("toml", &format!("data_{name}"), &[1], &path);
    }

    // image: 16 box bytes, then the file, one per format the reader decodes.
    let png = sub("img").join("a.png");
    fixtures::write_png(&png, 12, 9).unwrap();
    let img = image::open(&png).unwrap();
    let mut box_bytes = [0u8; 16];
    for (k, v) in [2i16, 1, 8, 6, 8, 8, 48, 40].iter().enumerate() {
        box_bytes[2 * k..2 * k + 2].copy_from_slice(&v.to_le_bytes());
    }
    put("image", "rgb.png", &box_bytes, &png);
    for (name, img) in [
        ("rgb.jpg", img.clone()),
        ("gray.jpg", image::DynamicImage::ImageLuma8(img.to_luma8())),
        ("rgba.png", image::DynamicImage::ImageRgba8(img.to_rgba8())),
        ("gray16.png", image::DynamicImage::ImageLuma16(img.to_luma16())),
        ("rgb.bmp", img.clone()),
        ("rgb.tiff", img.clone()),
        ("rgb.webp", img.clone()),
        ("rgb.ppm", img.clone()),
    ] {
        let path = sub("img").join(name);
        img.save(&path).unwrap_or_else(|e| panic!("{name}: {e}"));
        put("image", name, &box_bytes, &path);
    }

    std::fs::remove_dir_all(&tmp).unwrap();
}
