//! `spinerig bend`.

use anyhow::Result;
use clap::Args;
use spinerig::pose::PoseDoc;
use spinerig::{Angles, report};

use super::common::{SolveArgs, parse_target};

#[derive(Args, Debug)]
pub struct BendCli {
    /// Target sums "F,A,L" in degrees (flexion, axial, lateral), e.g. --target -52,58,-7; with
    /// --coupling on the axial value may be `free` (the axial sum follows the coupling).
    #[arg(long, value_name = "F,A,L", allow_hyphen_values = true, value_parser = parse_target)]
    target: Angles,
    #[command(flatten)]
    solve: SolveArgs,
    /// Print the pose JSON (target, sum, reached, joints) instead of a table.
    #[arg(long)]
    json: bool,
}

pub fn run(b: BendCli) -> Result<()> {
    let (rig, result) = b.solve.solve(b.target)?;
    if b.json {
        println!("{}", serde_json::to_string_pretty(&PoseDoc::from_bend(&rig, &result))?);
    } else {
        print!("{}", report::bend_table(&rig, &result));
    }
    Ok(())
}
