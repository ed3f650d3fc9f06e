//! `meshformer gallery` and `meshformer attention`.

use clap::Args;
use meshformer::Error;

#[derive(Args, Debug)]
pub struct GalleryArgs {}

#[derive(Args, Debug)]
pub struct AttentionArgs {}

pub fn run(_a: GalleryArgs) -> Result<(), Error> {
    Err(Error::Invalid("gallery: not yet available".into()))
}

pub fn run_attention(_a: AttentionArgs) -> Result<(), Error> {
    Err(Error::Invalid("attention: not yet available".into()))
}
