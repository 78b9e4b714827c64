//! The `syncscan` binary: parses the command line, dispatches to one command module, and turns
//! the result into an exit code. The work lives in the library crates.

mod cli;
mod commands;

use clap::Parser;

fn main() {
    let args = cli::Cli::parse();
    let result = match args.command {
        cli::Command::Info(a) => commands::info::run(a),
        cli::Command::Pub(a) => commands::pubsub::run_pub(a),
        cli::Command::Echo(a) => commands::pubsub::run_echo(a),
        cli::Command::Hz(a) => commands::pubsub::run_hz(a),
        cli::Command::Topics(a) => commands::topics::run_topics(a),
        cli::Command::Clean(a) => commands::topics::run_clean(a),
        cli::Command::Bench(a) => commands::bench::run(a),
        cli::Command::Bridge(a) => commands::bridge::run(a),
        cli::Command::Sim(a) => commands::sim::run(a),
        cli::Command::Sync(a) => commands::sync::run(a),
        cli::Command::Decode(a) => commands::decode::run(a),
        cli::Command::Replay(a) => commands::replay::run(a),
        cli::Command::Record(a) => commands::record::run(a),
        cli::Command::Eval(a) => commands::eval::run(a),
        cli::Command::Explore(a) => commands::explore::run(a),
        cli::Command::Recognize(a) => commands::recognize::run(a),
        cli::Command::Drive(a) => commands::drive::run(a),
        cli::Command::Demo(a) => commands::demo::run(a),
        cli::Command::Run(a) => commands::run::run(a),
        cli::Command::Node(a) => commands::node::run(a),
        cli::Command::RosbagExport(a) => commands::rosbag_export::run(&a),
    };
    if let Err(err) = result {
        eprintln!("error: {err:#}");
        std::process::exit(1);
    }
}
