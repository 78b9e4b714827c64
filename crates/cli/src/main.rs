//! The `syncscan` binary: parses the command line, dispatches to one command module, and turns
//! the result into an exit code. The work lives in the library crates.

mod cli;
mod commands;

use clap::Parser;

fn main() {
    let args = cli::Cli::parse();
    let result = match args.command {
        cli::Command::Info(a) => commands::info::run(a),
    };
    if let Err(err) = result {
        eprintln!("error: {err:#}");
        std::process::exit(1);
    }
}
