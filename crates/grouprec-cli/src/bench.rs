//! `grouprec bench …`: throughput tables measured on this machine.

use std::path::PathBuf;
use std::time::Instant;

use burn::prelude::*;
use clap::Subcommand;
use grouprec_device::DeviceName;
use grouprec_smpl::{Pose, Smpl, SmplInput};

#[derive(Debug, Subcommand)]
pub enum BenchCommand {
    /// SMPL forward (betas + axis-angle → vertices + Halpe joints), meshes per second.
    Smpl {
        /// Body model; default: the SMPL-sized synthetic model of the reference fixtures when
        /// present (6890 vertices, pose correctives), else the bundled surrogate.
        #[arg(long)]
        model: Option<PathBuf>,
        /// Batch size.
        #[arg(long, default_value_t = 64)]
        batch: usize,
        /// Timed iterations per device (after 3 warm-up iterations).
        #[arg(long, default_value_t = 20)]
        iters: usize,
        /// Devices to compare, comma-separated.
        #[arg(long, value_delimiter = ',', default_value = "ndarray,flex")]
        devices: Vec<DeviceName>,
        /// Also time the official PyTorch SMPL layer (needs `python3` with numpy and torch, and
        /// the reference `smpl_synthetic.npz`) in the same run, with 2 threads.
        #[arg(long)]
        torch: bool,
    },
}

/// The official SMPL layer re-typed in PyTorch, run by `--torch`.
const TORCH_SCRIPT: &str = include_str!("../benches/smpl_torch.py");

/// Runs the PyTorch reference and returns its table row, or why it could not run.
fn torch_row(batch: usize, iters: usize) -> Result<String, String> {
    let reference = grouprec_parity::reference_dir();
    let (npz, halpe) =
        (reference.join("smpl_synthetic.npz"), reference.join("J_regressor_halpe.npy"));
    if !npz.exists() || !halpe.exists() {
        return Err(format!("reference files not found in {}", reference.display()));
    }
    let script =
        std::env::temp_dir().join(format!("grouprec-smpl-torch-{}.py", std::process::id()));
    std::fs::write(&script, TORCH_SCRIPT).map_err(|e| e.to_string())?;
    let output = std::process::Command::new("python3")
        .arg(&script)
        .args([npz.as_os_str(), halpe.as_os_str()])
        .args([batch.to_string(), iters.to_string(), "2".to_owned()])
        .output();
    let _ = std::fs::remove_file(&script);
    let output = output.map_err(|e| format!("python3: {e}"))?;
    let stdout = String::from_utf8_lossy(&output.stdout);
    let fields: Vec<&str> = stdout.split_whitespace().collect();
    match fields[..] {
        ["torch", ms, rate, version] => {
            Ok(format!("| torch {version} (2 threads) | {ms:>10} | {rate:>10} |"))
        }
        _ => Err(String::from_utf8_lossy(&output.stderr)
            .lines()
            .last()
            .unwrap_or("no output")
            .to_owned()),
    }
}

pub fn run(command: BenchCommand) -> anyhow::Result<()> {
    match command {
        BenchCommand::Smpl { model, batch, iters, devices, torch } => {
            let default_model = grouprec_parity::reference_dir().join("smpl_synthetic.pkl");
            let path = model.or_else(|| default_model.exists().then_some(default_model));
            let mut body = crate::smpl_cmd::body_model(path.as_deref())?;
            if body.halpe.is_none() {
                let halpe = grouprec_parity::reference_dir().join("J_regressor_halpe.npy");
                if halpe.exists() {
                    body.halpe = Some(grouprec_smpl::load::load_regressor_npy(
                        &halpe,
                        body.data.num_vertices,
                    )?);
                }
            }
            let name = path.map_or("surrogate (bundled)".to_owned(), |p| p.display().to_string());
            println!("SMPL forward, batch {batch}, {iters} iterations, model {name}");
            println!(
                "({} vertices, pose correctives: {}, Halpe regressor: {})",
                body.data.num_vertices,
                body.data.posedirs.iter().any(|&x| x != 0.0),
                body.halpe.is_some()
            );
            println!();
            println!("| device  | ms / batch | meshes / s |");
            println!("|---------|-----------:|-----------:|");
            for name in devices {
                let device = grouprec_device::device(name)?;
                let smpl = Smpl::new(&body, &device);
                let betas = Tensor::<2>::random(
                    [batch, smpl.num_betas()],
                    burn::tensor::Distribution::Normal(0.0, 1.0),
                    &device,
                );
                let pose = Tensor::<2>::random(
                    [batch, 72],
                    burn::tensor::Distribution::Normal(0.0, 0.3),
                    &device,
                );
                let step = || {
                    let out = smpl.forward(SmplInput {
                        betas: betas.clone(),
                        pose: Pose::AxisAngle(pose.clone()),
                        translation: None,
                    });
                    // Reading a scalar back forces the (possibly lazy) computation to finish.
                    let mut total = out.vertices.sum();
                    if let Some(h) = out.halpe {
                        total = total + h.sum();
                    }
                    let _: f32 = total.into_scalar();
                };
                for _ in 0..3 {
                    step();
                }
                let start = Instant::now();
                for _ in 0..iters {
                    step();
                }
                let secs = start.elapsed().as_secs_f64() / iters.max(1) as f64;
                println!(
                    "| {:7} | {:10.2} | {:10.0} |",
                    name.resolved().as_str(),
                    secs * 1e3,
                    batch as f64 / secs
                );
            }
            if torch {
                match torch_row(batch, iters) {
                    Ok(row) => println!("{row}"),
                    Err(why) => println!("| torch   | not run: {why} |"),
                }
            }
        }
    }
    Ok(())
}
