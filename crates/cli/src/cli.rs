//! Argument types of every subcommand; each flag is documented once, here.

use clap::{Parser, Subcommand};

/// syncscan: multi-sensor 3D acquisition and fusion on one global clock.
#[derive(Debug, Parser)]
#[command(name = "syncscan", version, about, propagate_version = true)]
pub struct Cli {
    /// What to do.
    #[command(subcommand)]
    pub command: Command,
}

/// The subcommands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Print what this build of syncscan contains (crates, wire format version).
    Info(crate::commands::info::Args),
}
