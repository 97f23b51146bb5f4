//! The `relation_joint` head (`grouprec-model`, `HeadKind::Joints`): official key manifest,
//! parameter count, strict import, the decoded output layout, and the head part of the
//! `relation_joint` golden run on the golden's own recorded backbone features.

use burn::module::Module;
use burn::prelude::*;
use burn::tensor::Distribution;
use grouprec_model::decode::{HALPE_JOINTS, decode_joints};
use grouprec_model::weights::official_keys;
use grouprec_model::{
    GumbelNoise, HeadKind, RelationHead, RelationHeadConfig, RelationHeadInput, WeightsError,
};
use grouprec_parity::{Golden, ParityRow};
use grouprec_smpl::joints::RELATION_JOINT_HALPE_SLOTS;
use grouprec_tests::{Entry, devices, fixture, read_entries, write_entries};
use safetensors::Dtype;

const MANIFEST: &str = "relation_joint_resnet50_keys.json";
const GOLDEN: &str = "relation_joint_resnet50_golden.safetensors";
/// README tolerance of the two full-model goldens.
const TOLERANCE: f64 = 1e-3;

fn values<const D: usize>(t: Tensor<D>) -> Vec<f32> {
    t.into_data().iter::<f32>().collect()
}

/// One manifest entry: official key, PyTorch shape, dtype name.
#[derive(Debug, Clone, PartialEq)]
struct ManifestEntry {
    key: String,
    shape: Vec<usize>,
    dtype: String,
}

/// The text after `"name":` in one JSON object.
fn field<'a>(object: &'a str, name: &str) -> &'a str {
    let quoted = format!("\"{name}\"");
    let at = object.find(&quoted).unwrap_or_else(|| panic!("no {name} in {object}"));
    object[at + quoted.len()..].trim_start().strip_prefix(':').unwrap().trim_start()
}

fn string_value(rest: &str) -> String {
    let rest = rest.strip_prefix('"').unwrap();
    rest[..rest.find('"').unwrap()].to_owned()
}

/// The manifest is a flat JSON list of `{"key", "shape", "dtype"}` objects (no nesting), so a
/// scan over `{…}` is enough and keeps the tests free of a JSON dependency.
fn manifest() -> Vec<ManifestEntry> {
    let text = std::fs::read_to_string(fixture(MANIFEST)).unwrap();
    text.split('{')
        .skip(1)
        .map(|chunk| {
            let object = &chunk[..chunk.find('}').unwrap()];
            let shape = field(object, "shape").strip_prefix('[').unwrap();
            let shape = &shape[..shape.find(']').unwrap()];
            ManifestEntry {
                key: string_value(field(object, "key")),
                shape: shape
                    .split(',')
                    .map(str::trim)
                    .filter(|s| !s.is_empty())
                    .map(|s| s.parse().unwrap())
                    .collect(),
                dtype: string_value(field(object, "dtype")),
            }
        })
        .collect()
}

/// The manifest without the backbone: exactly the head's official keys.
fn head_manifest() -> Vec<ManifestEntry> {
    let mut out: Vec<ManifestEntry> =
        manifest().into_iter().filter(|e| !e.key.starts_with("backbone.")).collect();
    out.sort_by(|a, b| a.key.cmp(&b.key));
    out
}

/// The fixtures' formula weights (reference README "Formula weights"), re-derived here from
/// the README so this test does not depend on the backbone crate's implementation.
fn formula_value(key: &str, shape: &[usize]) -> Vec<f32> {
    let h = key.bytes().fold(0x811C_9DC5u32, |h, b| (h ^ u32::from(b)).wrapping_mul(0x0100_0193));
    let count: usize = shape.iter().product();
    let fan_in: usize = shape.iter().skip(1).product();
    (0..count as u64)
        .map(|k| {
            let mut z = (u64::from(h) << 32) ^ k;
            z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
            z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            z ^= z >> 31;
            let u = (z >> 40) as f64 / f64::from(1u32 << 24);
            let v = if key.ends_with("running_mean") {
                0.1 * (2.0 * u - 1.0)
            } else if key.ends_with("running_var") {
                0.5 + u
            } else if shape.len() >= 2 {
                (2.0 * u - 1.0) * (3.0 / fan_in as f64).sqrt()
            } else if key.ends_with("weight") {
                1.0 + 0.1 * (2.0 * u - 1.0)
            } else {
                0.1 * (2.0 * u - 1.0)
            };
            v as f32
        })
        .collect()
}

/// The head part of the official `relation_joint` state dict with formula weights.
fn formula_entries() -> Vec<Entry> {
    head_manifest()
        .into_iter()
        .map(|e| {
            let bytes =
                formula_value(&e.key, &e.shape).iter().flat_map(|v| v.to_le_bytes()).collect();
            (e.key, Dtype::F32, e.shape, bytes)
        })
        .collect()
}

fn joint_arch(device: &Device) -> RelationHead {
    RelationHeadConfig::relation_joint().init(device)
}

/// `valid[b]` people per sample out of `n` slots, random features and boxes, official
/// padding values.
fn random_input(valid: &[usize], n: usize, device: &Device) -> RelationHeadInput {
    let b = valid.len();
    let mask: Vec<f32> =
        valid.iter().flat_map(|&v| (0..n).map(move |i| if i < v { 1.0 } else { 0.0 })).collect();
    let m = Tensor::<1>::from_floats(mask.as_slice(), device).reshape([b, n]);
    let m3 = m.clone().reshape([b, n, 1]);
    RelationHeadInput {
        features: Tensor::<3>::random([b, n, 2048], Distribution::Uniform(0.0, 1.0), device)
            * m3.clone(),
        slots: grouprec_model::Slots {
            valid: m.clone(),
            center: Tensor::<3>::random([b, n, 2], Distribution::Uniform(300.0, 900.0), device)
                * m3,
            scale: (Tensor::<2>::random([b, n], Distribution::Uniform(0.5, 2.0), device))
                * m.clone(),
            img_h: m.clone() * 1080.0,
            img_w: m.clone() * 1920.0,
            focal: m.clone() * 2202.9 + (m.ones_like() - m),
        },
    }
}

#[test]
fn joint_head_keys_and_shapes_are_the_official_manifest_minus_the_backbone() {
    let (_, device) = devices().into_iter().next().unwrap();
    let head = joint_arch(&device);
    let expected = head_manifest();
    assert_eq!(expected.len(), 212);
    assert!(expected.iter().all(|e| e.dtype == "float32"));
    let keys = official_keys(&head).unwrap();
    assert_eq!(keys, expected.iter().map(|e| e.key.clone()).collect::<Vec<_>>());
    // Shapes in PyTorch layout, as written by the export.
    let dir = grouprec_tests::scratch("relation-joint", "manifest");
    let path = dir.join("joint.safetensors");
    head.save_safetensors(&path).unwrap();
    let exported: Vec<(String, Vec<usize>)> =
        read_entries(&path).into_iter().map(|(k, _, s, _)| (k, s)).collect();
    let manifest: Vec<(String, Vec<usize>)> =
        expected.into_iter().map(|e| (e.key, e.shape)).collect();
    assert_eq!(exported, manifest);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn joint_head_has_5_435_686_parameters_as_its_manifest() {
    let (_, device) = devices().into_iter().next().unwrap();
    let head = joint_arch(&device);
    assert_eq!(head.num_params(), 5_435_686);
    let from_manifest: usize =
        head_manifest().iter().map(|e| e.shape.iter().product::<usize>()).sum();
    assert_eq!(from_manifest, 5_435_686);
    assert!(head.shape_head.is_none());
    assert_eq!(head.config.head_kind, HeadKind::Joints);
}

#[test]
fn joint_export_then_strict_import_gives_identical_outputs() {
    for (name, device) in devices() {
        let dir = grouprec_tests::scratch("relation-joint", &format!("roundtrip-{name}"));
        let head = joint_arch(&device);
        let input = random_input(&[5, 3], 8, &device);
        let run = |h: &RelationHead| {
            let out = h.forward_joints(&input, GumbelNoise::Off, false).unwrap();
            (values(out.joints), values(out.cam))
        };
        let reference = run(&head);
        let st = dir.join("joint.safetensors");
        head.save_safetensors(&st).unwrap();
        // A fresh architecture has other random weights until the import.
        let arch = joint_arch(&device);
        assert_ne!(run(&arch), reference, "{name}");
        let (back, report) = arch.import(&st).unwrap();
        assert_eq!(report.applied, 212, "{name}");
        assert!(report.ignored.is_empty(), "{name}");
        assert_eq!(run(&back), reference, "{name}");
        let bpk = dir.join("joint.bpk");
        head.save_burnpack(&bpk).unwrap();
        assert_eq!(run(&arch.import(&bpk).unwrap().0), reference, "{name}");
        let _ = std::fs::remove_dir_all(&dir);
    }
}

#[test]
fn joint_import_is_strict() {
    let (_, device) = devices().into_iter().next().unwrap();
    let dir = grouprec_tests::scratch("relation-joint", "strict");
    let arch = joint_arch(&device);
    let base = read_entries(&{
        let p = dir.join("base.safetensors");
        arch.save_safetensors(&p).unwrap();
        p
    });
    let try_load = |file: &str, entries: &[Entry]| {
        let path = dir.join(file);
        write_entries(&path, entries);
        arch.import(&path)
    };
    // The ignore list is the relation_head one: smpl.* and BN counters.
    let mut ignored = base.clone();
    ignored.push(("smpl.pose".into(), Dtype::F32, vec![72], vec![0; 288]));
    ignored.push(("backbone.bn1.num_batches_tracked".into(), Dtype::I64, vec![], vec![0; 8]));
    let (_, report) = try_load("ignored.safetensors", &ignored).unwrap();
    assert_eq!(report.ignored, vec!["backbone.bn1.num_batches_tracked", "smpl.pose"]);
    // Backbone weights are not the head's: unexpected.
    let mut full = base.clone();
    full.push(("backbone.conv1.weight".into(), Dtype::F32, vec![1], vec![0; 4]));
    let err = try_load("full.safetensors", &full).unwrap_err();
    assert!(matches!(err, WeightsError::Checkpoint(_)), "{err}");
    assert!(err.to_string().contains("unexpected: backbone.conv1.weight"), "{err}");
    // A missing key is named as the file spells it.
    let missing: Vec<Entry> = base.iter().filter(|e| e.0 != "cam_head.1.bias").cloned().collect();
    let err = try_load("missing.safetensors", &missing).unwrap_err();
    assert!(err.to_string().contains("missing: cam_head.1.bias"), "{err}");
    // A shape_head is an unexpected key for the joint head …
    let mut shape = base.clone();
    shape.push(("shape_head.1.bias".into(), Dtype::F32, vec![10], vec![0; 40]));
    let err = try_load("shape.safetensors", &shape).unwrap_err();
    assert!(err.to_string().contains("shape_head.1.bias"), "{err}");
    // … and the two head kinds cannot take each other's files: the `head` widths differ
    // (144 vs 42) and `shape_head` is on one side only, all reported at once.
    let err = RelationHeadConfig::official()
        .init(&device)
        .load_safetensors(&dir.join("base.safetensors"))
        .unwrap_err();
    assert!(matches!(err, WeightsError::Checkpoint(_)), "{err}");
    let text = err.to_string();
    assert!(text.contains("head.1.weight: model [144, 2051], file [42, 2051]"), "{text}");
    assert!(text.contains("missing: shape_head.0.bias"), "{text}");
    let err = arch.load_safetensors(&fixture("relation_head_weights.safetensors")).unwrap_err();
    assert!(err.to_string().contains("head.1.weight: model [42, 2051], file [144, 2051]"), "{err}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn decoded_joints_fill_halpe_slots_5_to_18_and_project_with_the_camera() {
    for (name, device) in devices() {
        let head = joint_arch(&device);
        let input = random_input(&[5, 3], 8, &device);
        let raw = head.forward_joints(&input, GumbelNoise::Off, false).unwrap();
        let p = decode_joints(&raw, &input).unwrap();
        let n = raw.rows.len();
        assert_eq!(n, 8);
        assert_eq!(p.pred_joints.dims(), [n, HALPE_JOINTS, 3]);
        assert_eq!(p.pred_keypoints_2d.dims(), [n, HALPE_JOINTS, 2]);
        let joints = values(p.pred_joints.clone());
        let regressed = values(raw.joints.clone());
        let cam = values(raw.cam.clone());
        let cam_t = values(p.pred_cam_t.clone());
        let kp = values(p.pred_keypoints_2d.clone());
        let focal = values(p.focal_length.clone());
        let host = |t: &Tensor<2>| values(t.clone());
        let (center, scale) = (values(input.slots.center.clone()), host(&input.slots.scale));
        let (img_h, img_w) = (host(&input.slots.img_h), host(&input.slots.img_w));
        for (i, &r) in raw.rows.iter().enumerate() {
            // Layout: the 42 numbers in slots 5..18 in order, every other slot exactly zero.
            for j in 0..HALPE_JOINTS {
                let got = &joints[(i * HALPE_JOINTS + j) * 3..][..3];
                if RELATION_JOINT_HALPE_SLOTS.contains(&j) {
                    let s = j - RELATION_JOINT_HALPE_SLOTS.start;
                    assert_eq!(got, &regressed[i * 42 + s * 3..][..3], "{name}");
                } else {
                    assert_eq!(got, [0.0; 3], "{name}: slot {j}");
                }
            }
            // cam_crop_to_full (paper Eq. 6), in f64 on the host.
            let f = f64::from(focal[i]);
            let (cx, cy) = (f64::from(center[r * 2]), f64::from(center[r * 2 + 1]));
            let (w, h) = (f64::from(img_w[r]), f64::from(img_h[r]));
            let bs = 200.0 * f64::from(scale[r]) * f64::from(cam[i * 3]) + 1e-9;
            let t = [
                2.0 * (cx - w / 2.0) / bs + f64::from(cam[i * 3 + 1]),
                2.0 * (cy - h / 2.0) / bs + f64::from(cam[i * 3 + 2]),
                2.0 * f / bs,
            ];
            for (a, b) in t.iter().zip(&cam_t[i * 3..i * 3 + 3]) {
                assert!((a - f64::from(*b)).abs() <= 1e-4 * a.abs().max(1.0), "{name}: t {t:?}");
            }
            // Keypoints: project joints + t, relative to the crop centre, / 256.
            for j in 0..HALPE_JOINTS {
                let pj = &joints[(i * HALPE_JOINTS + j) * 3..][..3];
                let x = f64::from(pj[0]) + f64::from(cam_t[i * 3]);
                let y = f64::from(pj[1]) + f64::from(cam_t[i * 3 + 1]);
                let z = f64::from(pj[2]) + f64::from(cam_t[i * 3 + 2]);
                let u = (f * x / z + w / 2.0 - cx) / 256.0;
                let v = (f * y / z + h / 2.0 - cy) / 256.0;
                let got = &kp[(i * HALPE_JOINTS + j) * 2..][..2];
                for (a, b) in [u, v].iter().zip(got) {
                    assert!(
                        (a - f64::from(*b)).abs() <= 1e-4 * a.abs().max(1.0),
                        "{name}: {u},{v}"
                    );
                }
            }
        }
        // The one-call path gives the same, and nobody valid gives empty outputs.
        let q = head.predict_joints(&input, GumbelNoise::Off).unwrap();
        assert_eq!(values(q.pred_keypoints_2d), kp, "{name}");
        let mut nobody = input.clone();
        nobody.slots.valid = input.slots.valid.zeros_like();
        let e = head.predict_joints(&nobody, GumbelNoise::Off).unwrap();
        assert_eq!(e.pred_joints.dims(), [0, HALPE_JOINTS, 3], "{name}");
        assert_eq!(e.pred_keypoints_2d.dims(), [0, HALPE_JOINTS, 2], "{name}");
    }
}

/// The golden's input with its recorded backbone features (`zero.backbone_features`, valid
/// people only) scattered back into their slots; padding slots get zero features, which
/// never reach a valid output (padding rows of `v` are masked).
fn golden_features_input(g: &Golden, device: &Device) -> RelationHeadInput {
    let t2 = |k: &str| g.tensor::<2>(k, device).unwrap();
    let valid = t2("input.valid");
    let [b, n] = valid.dims();
    let feats = g.get("zero.backbone_features").unwrap();
    let mask: Vec<f32> = values(valid.clone());
    let mut data = vec![0.0f32; b * n * 2048];
    let mut next = 0;
    for (slot, v) in mask.iter().enumerate() {
        if *v > 0.5 {
            data[slot * 2048..][..2048].copy_from_slice(&feats.data[next * 2048..][..2048]);
            next += 1;
        }
    }
    assert_eq!(next * 2048, feats.data.len());
    RelationHeadInput {
        features: Tensor::<1>::from_floats(data.as_slice(), device).reshape([b, n, 2048]),
        slots: grouprec_model::Slots {
            valid,
            center: g.tensor::<3>("input.center", device).unwrap(),
            scale: t2("input.scale"),
            img_h: t2("input.img_h"),
            img_w: t2("input.img_w"),
            focal: t2("input.focal_length"),
        },
    }
}

/// One golden row (shapes must match exactly).
fn check<const D: usize>(g: &Golden, key: &str, ours: Tensor<D>) -> ParityRow {
    ParityRow::compare(&g.name, key, ours, g.get(key).unwrap(), TOLERANCE)
}

#[test]
fn joint_head_on_the_goldens_backbone_features_matches_the_official_head() {
    let g = Golden::open(&fixture(GOLDEN)).unwrap();
    let dir = grouprec_tests::scratch("relation-joint", "golden");
    let weights = dir.join("formula_head.safetensors");
    write_entries(&weights, &formula_entries());
    for (name, device) in devices() {
        let (head, report) = joint_arch(&device).import(&weights).unwrap();
        assert_eq!(report.applied, 212);
        let input = golden_features_input(&g, &device);
        let rows = input.valid_rows();
        let gather = |t: Tensor<2>| {
            let idx: Vec<i32> = rows.iter().map(|&r| r as i32).collect();
            t.select(0, Tensor::<1, Int>::from_ints(idx.as_slice(), &device))
        };
        let raw = head.forward_joints(&input, GumbelNoise::Off, true).unwrap();
        let trace = raw.trace.clone().unwrap();
        let mut report = vec![
            check(&g, "zero.hook.head", raw.joints.clone()),
            check(&g, "zero.hook.cam_head", raw.cam.clone()),
            check(&g, "zero.hook.past_encoder", trace.past_encoder.clone()),
        ];
        for (hook, t) in trace.graph_hooks() {
            report.push(check(&g, &format!("zero.hook.{hook}"), t));
        }
        // project / project1 hooks cover padding slots too, whose (not recorded) backbone
        // features differ from our zeros: compare the valid rows.
        for (key, ours) in
            [("zero.hook.project", &trace.project), ("zero.hook.project1", &trace.project1)]
        {
            let reference = values(gather(g.tensor::<2>(key, &device).unwrap()));
            let error = grouprec_parity::relative_l2(&values(gather(ours.clone())), &reference);
            report.push(ParityRow {
                golden: g.name.clone(),
                key: key.into(),
                error,
                tolerance: TOLERANCE,
            });
        }
        let zero = decode_joints(&raw, &input).unwrap();
        report.push(check(&g, "zero.pred_cam_t", zero.pred_cam_t));
        report.push(check(&g, "zero.pred_joints", zero.pred_joints));
        report.push(check(&g, "zero.pred_keypoints_2d", zero.pred_keypoints_2d));
        report.push(check(&g, "zero.focal_length", zero.focal_length));
        let noise: Vec<Tensor<3>> =
            (0..3).map(|i| g.tensor::<3>(&format!("gumbel.{i}"), &device).unwrap()).collect();
        let noisy = head.predict_joints(&input, GumbelNoise::Injected(noise)).unwrap();
        report.push(check(&g, "noisy.pred_cam_t", noisy.pred_cam_t));
        report.push(check(&g, "noisy.pred_joints", noisy.pred_joints));
        report.push(check(&g, "noisy.pred_keypoints_2d", noisy.pred_keypoints_2d));
        report.push(check(&g, "noisy.focal_length", noisy.focal_length));
        for row in &report {
            println!("{name} {:<40} {:.2e}", row.key, row.error);
        }
        let failures: Vec<_> = report.iter().filter(|r| !r.pass()).collect();
        assert!(failures.is_empty(), "{name}: {failures:?}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}
