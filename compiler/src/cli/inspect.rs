//! `dafc inspect`.

use super::args::InspectArgs;
use crate::onnx::read;
use anyhow::Result;

pub fn run(a: InspectArgs) -> Result<i32> {
    let m = read::read(&a.model)?;
    println!("{}", a.model.display());
    print!("{}", read::summary(&m));
    Ok(0)
}
