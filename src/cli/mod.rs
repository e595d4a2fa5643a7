//! Subcommands, one module each; every module turns its arguments into library calls.

mod bake;
mod batch;
mod bend;
mod bind;
mod body;
mod common;
mod pose;
mod reach;
mod retarget;
mod rig;
mod trace;

use anyhow::Result;
use clap::{Parser, Subcommand};

/// Kinematic spine and torso model (Monheit & Badler 1991): spine database, Bendspine solver, rigged torso assets.
#[derive(Parser, Debug)]
#[command(name = "spinerig", version, about, long_about = None)]
pub struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Inspect the spine database.
    #[command(subcommand)]
    Rig(rig::RigCommand),
    /// Bend the spine to a target (the sum of joint angles per DOF) and print the joint angles.
    Bend(bend::BendCli),
    /// Write the posed, rigged torso asset (.glb, .gltf, .usda).
    Pose(pose::PoseCli),
    /// Bake clips (breathing, roll, circle, or clip files) into an animated asset.
    Bake(bake::BakeCli),
    /// Trace the world paths of the head site and chosen joints through a clip (.svg or .csv).
    Trace(trace::TraceCli),
    /// Generate many assets from a manifest, in parallel.
    Batch(batch::BatchCli),
    /// Put the vertebral chain into a skinned humanoid character (.glb) in place of its spine bones.
    Bind(bind::BindCli),
    /// Find the Bendspine target that brings a site (head or a joint) closest to a point.
    Reach(reach::ReachCli),
    /// Print the built body's measurements beside the rig's targets (ANSUR II landmarks).
    Body(body::BodyCli),
}

/// Runs a parsed command line.
pub fn run(cli: Cli) -> Result<()> {
    let done = match cli.command {
        Command::Rig(c) => rig::run(c),
        Command::Bend(c) => bend::run(c),
        Command::Pose(c) => pose::run(c),
        Command::Bake(c) => bake::run(c),
        Command::Trace(c) => trace::run(c),
        Command::Batch(c) => batch::run(c),
        Command::Body(c) => body::run(c),
        Command::Bind(c) => bind::run(c),
        Command::Reach(c) => reach::run(c),
    };
    done.map_err(common::word_flags)
}
