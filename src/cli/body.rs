//! `spinerig body`: the built figure's measurements beside the rig's targets.

use anyhow::Result;
use clap::Args;
use spinerig::body::Figure;
use spinerig::report;

use super::common::{BodyArgs, RigArg};

#[derive(Args, Debug)]
pub struct BodyCli {
    #[command(flatten)]
    rig: RigArg,
    #[command(flatten)]
    body: BodyArgs,
    /// Print `{"rig", "measurements": [{"name", "value", "target", "error"}]}` (metres; error = value /
    /// target − 1) instead of a table.
    #[arg(long)]
    json: bool,
}

pub fn run(c: BodyCli) -> Result<()> {
    let rig = c.body.apply(c.rig.load()?)?;
    let fig = Figure::build(&rig);
    if c.json {
        println!("{}", report::body_json(&rig, &fig));
    } else {
        print!("{}", report::body_table(&rig, &fig));
    }
    Ok(())
}
