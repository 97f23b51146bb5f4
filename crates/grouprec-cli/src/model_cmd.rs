//! `grouprec model info`: parameter counts of the presets beside the official models' counts
//! ([`grouprec_model::counts`]), as a table.

use std::path::{Path, PathBuf};

use crate::output::thousands;
use anyhow::Context;
use clap::Subcommand;
use grouprec_model::ModelConfig;
use grouprec_model::counts::{BackboneCounts, PresetCounts, config_preset, head_breakdown};
use grouprec_model::model::{
    HRNET_W48_PARAMS, OFFICIAL_SMPL_BUFFER_PARAMS, Preset, RESNET50_PARAMS, presets,
};

#[derive(Debug, Subcommand)]
pub enum ModelCommand {
    /// Parameter counts of the paper's Table 5 presets and the official heads, beside the
    /// counts of the official PyTorch models.
    #[command(after_help = "Examples:\n  \
        grouprec model info\n  \
        grouprec model info --preset relation_joint\n  \
        grouprec model info --config my_model.toml")]
    Info {
        /// Show only this preset, with its per-module breakdown (individual, 1, 1,3, 1,3,5,
        /// 1,2,3,5, 1,3,5,11, relation_head, relation, relation_joint).
        #[arg(long, conflicts_with = "config")]
        preset: Option<String>,
        /// Show a model config file (TOML, see `ModelConfig`) instead, with its breakdown.
        #[arg(long)]
        config: Option<PathBuf>,
    },
}

fn scales(config: &ModelConfig) -> String {
    if config.individual || config.scales.is_empty() {
        "-".to_owned()
    } else {
        config.scales.iter().map(ToString::to_string).collect::<Vec<_>>().join(",")
    }
}

fn ok(a: usize, b: usize) -> &'static str {
    if a == b { "ok" } else { "DIFFERS" }
}

/// One table row: our count of the preset's head beside the official model's.
fn row(p: &Preset, c: &PresetCounts) -> String {
    let (spec_head, head_ok) = match c.official_head {
        None => ("-".to_owned(), "-"),
        Some(n) => (thousands(n), ok(c.head, n)),
    };
    let spec_total = c.official_total.map_or("-".to_owned(), |(b, theirs, ours)| {
        format!("{} ({}, {})", thousands(theirs), b.name(), ok(ours, theirs))
    });
    let paper = p.paper_millions.map_or("-".to_owned(), |m| format!("{m:.2}M"));
    let backbone = p.config.backbone().ok().flatten().map_or("none", |b| b.name());
    format!(
        "{:<15} {:<15} {:<10} {:<9} {:>11} {:>15} {:<7} {:>12} {:>12}  {:<32} {:>7}",
        p.name,
        p.config.model.name(),
        backbone,
        scales(&p.config),
        thousands(c.head),
        spec_head,
        head_ok,
        thousands(c.with_resnet50),
        thousands(c.with_hrnet_w48),
        spec_total,
        paper,
    )
}

fn info(preset: Option<&str>, config: Option<&Path>) -> anyhow::Result<()> {
    let device = grouprec_device::flex();
    let mut all = presets();
    if let Some(path) = config {
        all = vec![config_preset(crate::args::read_model_config(path)?, &all)];
    }
    let selected: Vec<&Preset> = match preset {
        Some(name) => {
            let p = all.iter().find(|p| p.name == name).with_context(|| {
                let names: Vec<&str> = all.iter().map(|p| p.name).collect();
                format!("unknown preset {name:?}; known: {}", names.join(", "))
            })?;
            vec![p]
        }
        None => all.iter().collect(),
    };
    let backbones = BackboneCounts::count(&device);
    println!(
        "parameter counts: ours = counted from the burn modules; official = counted from the \
         official PyTorch model constructors"
    );
    println!(
        "backbones counted from the grouprec-backbone modules (BN running statistics excluded): \
         ResNet-50 {} (no fc; official {}, {}), HRNet-W48 {} (no classifier; official {}, {})",
        thousands(backbones.resnet50),
        thousands(RESNET50_PARAMS),
        ok(backbones.resnet50, RESNET50_PARAMS),
        thousands(backbones.hrnet_w48),
        thousands(HRNET_W48_PARAMS),
        ok(backbones.hrnet_w48, HRNET_W48_PARAMS),
    );
    println!(
        "the official SMPL-kind checkpoints also register smpl.pose/smpl.shape ({} values, no \
         weights), not counted here\n",
        OFFICIAL_SMPL_BUFFER_PARAMS
    );
    println!(
        "{:<15} {:<15} {:<10} {:<9} {:>11} {:>15} {:<7} {:>12} {:>12}  {:<32} {:>7}",
        "preset",
        "model",
        "backbone",
        "scales",
        "head (ours)",
        "head (official)",
        "match",
        "+ ResNet-50",
        "+ HRNet-W48",
        "official total (backbone, match)",
        "paper"
    );
    for p in &selected {
        println!("{}", row(p, &PresetCounts::of(p, backbones, &device)?));
    }
    if let [p] = selected.as_slice() {
        println!("\n{}: {}", p.name, p.description);
        for (name, n) in head_breakdown(&p.config.relation_head()?.init(&device)) {
            println!("  {name:<40} {:>11}", thousands(n));
        }
    }
    println!(
        "\npaper = Table 5 (GigaCrowd, ResNet-50); its 29.17M for (1,3) is read as a typo for \
         28.17M, the official model's count for that configuration"
    );
    Ok(())
}

pub fn run(command: ModelCommand) -> anyhow::Result<()> {
    match command {
        ModelCommand::Info { preset, config } => info(preset.as_deref(), config.as_deref()),
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn rows_say_ok_for_every_preset_and_config_files_are_read_strictly() {
        let device = grouprec_device::flex();
        let backbones = BackboneCounts::count(&device);
        for p in presets() {
            let line = row(&p, &PresetCounts::of(&p, backbones, &device).unwrap());
            assert!(!line.contains("DIFFERS") && line.contains(" ok "), "{line}");
        }
        assert_eq!(thousands(5_435_686), "5,435,686");
        assert_eq!(thousands(999), "999");
        let dir = std::env::temp_dir().join(format!("grouprec-model-cmd-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("joint.toml");
        std::fs::write(&path, "model = \"relation_joint\"\nscales = [1, 3, 5]\nslots = 8\n")
            .unwrap();
        let config = crate::args::read_model_config(&path).unwrap();
        assert_eq!(config, ModelConfig::official(grouprec_model::ModelKind::RelationJoint));
        let bad = dir.join("bad.toml");
        std::fs::write(&bad, "model = \"relation\"\nbackbone_weights = \"x\"\n").unwrap();
        let err = format!("{:#}", crate::args::read_model_config(&bad).unwrap_err());
        assert!(err.contains("bad.toml") && err.contains("backbone_weights"), "{err}");
        let big = dir.join("big.toml");
        std::fs::write(&big, "scales = [1, 3, 5, 11]\n").unwrap();
        let err = format!("{:#}", crate::args::read_model_config(&big).unwrap_err());
        assert!(err.contains("big.toml") && err.contains("11"), "{err}");
        let _ = std::fs::remove_dir_all(&dir);
    }
}
