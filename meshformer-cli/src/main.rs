//! The `meshformer` command line: train, evaluate, mesh images, draw figures, benchmark.

use clap::{CommandFactory, FromArgMatches, Parser, Subcommand};
use std::process::ExitCode;

mod bench;
mod common;
mod demo;
mod error;
mod eval;
mod gallery;
mod mesh;
mod train;

#[derive(Parser)]
#[command(
    name = "meshformer",
    version,
    about = "Image → 2D triangle mesh with a transformer (Learning 2D Triangular Meshes from Images with Transformers)"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// The shipped model end to end: evaluate on test images, write meshes and a gallery.
    Demo(demo::DemoArgs),
    /// Train a model on MNIST (vendored by default).
    Train(train::TrainArgs),
    /// Evaluate a model on an IDX image file (pixel accuracy, IoU, f_shape, genus match).
    Eval(eval::EvalArgs),
    /// Mesh images (PNG/JPEG or IDX) and write SVG, PNG, OBJ or JSON.
    Mesh(mesh::MeshArgs),
    /// Draw the paper's Figure 6: inputs, surface matrices and meshes.
    Gallery(gallery::GalleryArgs),
    /// Draw the paper's Figure 5: one vertex's cross- and self-attention.
    Attention(gallery::AttentionArgs),
    /// Print the parameter count of the presets.
    Params,
    /// Turn a training checkpoint into a model file without optimiser state.
    Export {
        /// Training checkpoint.
        checkpoint: std::path::PathBuf,
        /// Model file to write (its description goes beside it as .json).
        out: std::path::PathBuf,
        /// Overwrite the model file and its description if they exist.
        #[arg(long)]
        force: bool,
        /// The model's meshes drop components and holes covering fewer than this many
        /// pixel centres of the view unless told otherwise (`--min-feature` of the commands
        /// that mesh); unset, the checkpoint's (0 from training).
        #[arg(long)]
        min_feature: Option<usize>,
        /// The model's meshes take this many steps of boundary smoothing unless told
        /// otherwise (`--smooth-boundary` of the commands that mesh); unset, the
        /// checkpoint's (0 from training).
        #[arg(long)]
        smooth_boundary: Option<usize>,
    },
    /// Time training steps and inference; print one JSON object.
    Bench(bench::BenchArgs),
}

fn main() -> ExitCode {
    let matches = Cli::command().get_matches();
    let cli = Cli::from_arg_matches(&matches).unwrap_or_else(|e| e.exit());
    let train_matches = matches
        .subcommand_matches("train")
        .cloned()
        .unwrap_or_default();
    let r: error::Result<()> = match cli.command {
        Command::Demo(a) => demo::run(a),
        Command::Train(a) => train::run(a, &train_matches),
        Command::Eval(a) => eval::run(a),
        Command::Mesh(a) => mesh::run(a),
        Command::Gallery(a) => gallery::run(a),
        Command::Attention(a) => gallery::run_attention(a),
        Command::Params => common::params(),
        Command::Export {
            checkpoint,
            out,
            force,
            min_feature,
            smooth_boundary,
        } => common::export(&checkpoint, &out, force, min_feature, smooth_boundary),
        Command::Bench(a) => bench::run(a),
    };
    match r {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            if let Some(h) = e.hint() {
                eprintln!("hint: {h}");
            }
            ExitCode::FAILURE
        }
    }
}
