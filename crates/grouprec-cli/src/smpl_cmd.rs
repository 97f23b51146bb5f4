//! `grouprec smpl …`: convert body-model files once, inspect them, export meshes.

use std::path::{Path, PathBuf};

use anyhow::Context;
use clap::Subcommand;
use grouprec_smpl::BodyModel;
use grouprec_smpl::load::{load_body_model, load_regressor_npy, save_safetensors, write_atomic};
use grouprec_smpl::mesh::{bounding_box, is_closed_manifold, signed_volume, write_obj};

#[derive(Debug, Subcommand)]
pub enum SmplCommand {
    /// Convert a body model (.pkl as distributed, .npz, .safetensors) to the project's
    /// safetensors layout, optionally bundling the Halpe / H36M regressors.
    Convert {
        /// Input body model.
        input: PathBuf,
        /// Output `.safetensors` file (written atomically).
        output: PathBuf,
        /// `J_regressor_halpe.npy` to bundle.
        #[arg(long)]
        halpe: Option<PathBuf>,
        /// `J_regressor_h36m.npy` to bundle.
        #[arg(long)]
        h36m: Option<PathBuf>,
    },
    /// Print a body model's statistics (the bundled surrogate when no file is given).
    Info {
        /// Body model file; omit for the surrogate.
        #[arg(long)]
        model: Option<PathBuf>,
    },
    /// Write a body model's rest pose (T-pose) as a Wavefront OBJ.
    ExportObj {
        /// Body model file; omit for the surrogate.
        #[arg(long)]
        model: Option<PathBuf>,
        /// Output `.obj` file.
        #[arg(long, default_value = "out/surrogate_tpose.obj")]
        output: PathBuf,
    },
}

/// The body model at `path`, or the bundled surrogate.
pub fn body_model(path: Option<&Path>) -> anyhow::Result<BodyModel> {
    match path {
        Some(p) => Ok(load_body_model(p)?),
        None => Ok(BodyModel::surrogate()),
    }
}

fn print_stats(name: &str, model: &BodyModel) {
    let d = &model.data;
    let (lo, hi) = bounding_box(&d.v_template);
    println!("body model      {name}");
    println!("vertices        {}", d.num_vertices);
    println!("faces           {}", d.faces.len());
    println!("shape betas     {}", d.num_betas);
    println!("joints          {}", d.parents.len());
    println!("height (T-pose) {:.3} m", hi[1] - lo[1]);
    println!("width (T-pose)  {:.3} m", hi[0] - lo[0]);
    println!("volume          {:.4} m^3", signed_volume(&d.v_template, &d.faces));
    println!("closed mesh     {}", is_closed_manifold(&d.faces));
    println!(
        "pose correctives {}",
        if d.posedirs.iter().any(|&x| x != 0.0) { "yes" } else { "none (zero)" }
    );
    let regs: Vec<String> = [("halpe", &model.halpe), ("h36m", &model.h36m)]
        .iter()
        .filter_map(|(n, r)| r.as_ref().map(|r| format!("{n} ({} joints)", r.num_joints)))
        .collect();
    println!(
        "regressors      {}",
        if regs.is_empty() { "none".to_owned() } else { regs.join(", ") }
    );
}

pub fn run(command: SmplCommand) -> anyhow::Result<()> {
    match command {
        SmplCommand::Convert { input, output, halpe, h36m } => {
            let mut model = load_body_model(&input)?;
            let nv = model.data.num_vertices;
            if let Some(p) = halpe {
                model.halpe = Some(load_regressor_npy(&p, nv)?);
            }
            if let Some(p) = h36m {
                model.h36m = Some(load_regressor_npy(&p, nv)?);
            }
            save_safetensors(&model, &output)?;
            println!("wrote {}", output.display());
            print_stats(&input.display().to_string(), &model);
        }
        SmplCommand::Info { model } => {
            let name = model
                .as_ref()
                .map_or("surrogate (bundled)".to_owned(), |p| p.display().to_string());
            print_stats(&name, &body_model(model.as_deref())?);
        }
        SmplCommand::ExportObj { model, output } => {
            let name = model
                .as_ref()
                .map_or("surrogate (bundled)".to_owned(), |p| p.display().to_string());
            let body = body_model(model.as_deref())?;
            let mut bytes = Vec::new();
            write_obj(&mut bytes, &body.data.v_template, &body.data.faces)?;
            if let Some(dir) = output.parent().filter(|d| !d.as_os_str().is_empty()) {
                std::fs::create_dir_all(dir)
                    .with_context(|| format!("creating {}", dir.display()))?;
            }
            write_atomic(&output, &bytes)?;
            println!("wrote {}", output.display());
            print_stats(&name, &body);
        }
    }
    Ok(())
}
