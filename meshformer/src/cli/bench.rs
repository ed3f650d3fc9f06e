//! `meshformer bench --json`.

use clap::Args;
use meshformer::Error;

#[derive(Args, Debug)]
pub struct BenchArgs {}

pub fn run(_a: BenchArgs) -> Result<(), Error> {
    Err(Error::Invalid("bench: not yet available".into()))
}
