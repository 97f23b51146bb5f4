//! `grouprec smpl …`: convert body-model files once, inspect them, export meshes.

use std::path::{Path, PathBuf};

use clap::Subcommand;
use grouprec_io::write_atomic;
use grouprec_render::write_obj;
use grouprec_smpl::BodyModel;
use grouprec_smpl::load::{BodyModelSpec, save_safetensors};
use grouprec_smpl::mesh::{bounding_box, is_closed_manifold, signed_volume};

#[derive(Debug, Subcommand)]
pub enum SmplCommand {
    /// Convert a body model (.pkl as distributed, .npz, .safetensors) to the project's
    /// safetensors layout, optionally bundling the Halpe / H36M regressors.
    #[command(after_help = "Examples:\n  \
        grouprec smpl convert --body-model SMPL_NEUTRAL.pkl --halpe J_regressor_halpe.npy --h36m J_regressor_h36m.npy\n  \
        grouprec smpl convert --body-model SMPL_NEUTRAL.pkl --output data/smpl_neutral.safetensors")]
    Convert {
        /// Input body model.
        #[arg(long)]
        body_model: PathBuf,
        /// Output `.safetensors` file (written atomically); default
        /// `output/smpl/<input name>.safetensors`.
        #[arg(long)]
        output: Option<PathBuf>,
        /// `J_regressor_halpe.npy` to bundle.
        #[arg(long)]
        halpe: Option<PathBuf>,
        /// `J_regressor_h36m.npy` to bundle.
        #[arg(long)]
        h36m: Option<PathBuf>,
    },
    /// Print a body model's statistics (the bundled surrogate when no file is given).
    #[command(after_help = "Examples:\n  \
        grouprec smpl info\n  \
        grouprec smpl info --body-model SMPL_NEUTRAL.pkl")]
    Info {
        /// Body model file; omit for the surrogate.
        #[arg(long)]
        body_model: Option<PathBuf>,
    },
    /// Write a body model's rest pose (T-pose) as a Wavefront OBJ.
    #[command(after_help = "Examples:\n  \
        grouprec smpl export-obj\n  \
        grouprec smpl export-obj --body-model SMPL_NEUTRAL.pkl --output output/smpl/smpl_tpose.obj")]
    ExportObj {
        /// Body model file; omit for the surrogate.
        #[arg(long)]
        body_model: Option<PathBuf>,
        /// Output `.obj` file; default `output/smpl/<body model name>_tpose.obj`
        /// (`surrogate_tpose.obj` for the surrogate).
        #[arg(long)]
        output: Option<PathBuf>,
    },
}

/// The body model at `path`, or the bundled surrogate.
fn body_model(path: Option<&Path>) -> anyhow::Result<BodyModel> {
    let spec = BodyModelSpec { body_model: path.map(Path::to_path_buf), ..Default::default() };
    Ok(spec.load()?)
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
        SmplCommand::Convert { body_model: input, output, halpe, h36m } => {
            let output = output.unwrap_or_else(|| {
                let name = format!("{}.safetensors", crate::output::bare_stem(&input));
                crate::output::default_path(&["smpl", &name])
            });
            let spec = BodyModelSpec { body_model: Some(input.clone()), halpe, h36m };
            let model = spec.load()?;
            crate::output::create_parent(&output)?;
            save_safetensors(&model, &output)?;
            println!("wrote {}", output.display());
            print_stats(&input.display().to_string(), &model);
        }
        SmplCommand::Info { body_model: path } => {
            let name =
                path.as_ref().map_or("surrogate (bundled)".to_owned(), |p| p.display().to_string());
            print_stats(&name, &body_model(path.as_deref())?);
        }
        SmplCommand::ExportObj { body_model: path, output } => {
            let name =
                path.as_ref().map_or("surrogate (bundled)".to_owned(), |p| p.display().to_string());
            let output = output.unwrap_or_else(|| {
                let stem = path.as_deref().map_or("surrogate".to_owned(), crate::output::bare_stem);
                crate::output::default_path(&["smpl", &format!("{stem}_tpose.obj")])
            });
            let body = body_model(path.as_deref())?;
            let mut bytes = Vec::new();
            write_obj(&mut bytes, &body.data.v_template, &body.data.faces)?;
            crate::output::create_parent(&output)?;
            write_atomic(&output, &bytes)?;
            println!("wrote {}", output.display());
            print_stats(&name, &body);
        }
    }
    Ok(())
}
