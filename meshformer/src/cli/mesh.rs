//! `meshformer mesh`.

use clap::Args;
use meshformer::Error;
use std::path::PathBuf;

#[derive(Args, Debug)]
pub struct MeshArgs {
    /// Images: PNG/JPEG files or IDX image files.
    images: Vec<PathBuf>,
}

pub fn run(_a: MeshArgs) -> Result<(), Error> {
    Err(Error::Invalid("mesh: not yet available".into()))
}
