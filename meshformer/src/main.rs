//! The `meshformer` command line: train, evaluate, mesh images, draw figures, benchmark.

use clap::{CommandFactory, FromArgMatches, Parser, Subcommand};
use meshformer::Error;
use std::process::ExitCode;

mod cli;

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
    Demo(cli::demo::DemoArgs),
    /// Train a model on MNIST (vendored by default).
    Train(cli::train::TrainArgs),
    /// Evaluate a model on an IDX image file (pixel accuracy, IoU, f_shape, genus match).
    Eval(cli::eval::EvalArgs),
    /// Mesh images (PNG/JPEG or IDX) and write SVG, PNG, OBJ or JSON.
    Mesh(cli::mesh::MeshArgs),
    /// Draw the paper's Figure 6: inputs, surface matrices and meshes.
    Gallery(cli::gallery::GalleryArgs),
    /// Draw the paper's Figure 5: one vertex's cross- and self-attention.
    Attention(cli::gallery::AttentionArgs),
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
    },
    /// Time training steps and inference; print one JSON object.
    Bench(cli::bench::BenchArgs),
}

fn main() -> ExitCode {
    let matches = Cli::command().get_matches();
    let cli = Cli::from_arg_matches(&matches).unwrap_or_else(|e| e.exit());
    let train_matches = matches
        .subcommand_matches("train")
        .cloned()
        .unwrap_or_default();
    let r: Result<(), Error> = match cli.command {
        Command::Demo(a) => cli::demo::run(a),
        Command::Train(a) => cli::train::run(a, &train_matches),
        Command::Eval(a) => cli::eval::run(a),
        Command::Mesh(a) => cli::mesh::run(a),
        Command::Gallery(a) => cli::gallery::run(a),
        Command::Attention(a) => cli::gallery::run_attention(a),
        Command::Params => cli::params(),
        Command::Export {
            checkpoint,
            out,
            force,
        } => cli::export(&checkpoint, &out, force),
        Command::Bench(a) => cli::bench::run(a),
    };
    match r {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}
