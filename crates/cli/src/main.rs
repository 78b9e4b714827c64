//! The `syncscan` binary: parses the command line, sets up logging once for every command,
//! dispatches to one command module, and turns the result into an exit code. The work lives in
//! the library crates.

mod cli;
mod commands;
mod logging;

use std::process::ExitCode;

use clap::Parser;

fn main() -> ExitCode {
    let args = cli::Cli::parse();
    // Supervising commands report their components' starts, crashes and restarts (info); every
    // other command and node shows warnings (losses, rejected input, gaps) and errors.
    let default = match args.command {
        cli::Command::Run(_) | cli::Command::Demo(_) => tracing::Level::INFO,
        _ => tracing::Level::WARN,
    };
    logging::init(default, i32::from(args.verbose) - i32::from(args.log_quiet));
    quiet_on_closed_stdout();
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
        cli::Command::Rosbag(a) => commands::rosbag::run(a),
        cli::Command::Eval(a) => commands::eval::run(a),
        cli::Command::Explore(a) => commands::explore::run(a),
        cli::Command::Recognize(a) => commands::recognize::run(a),
        cli::Command::Drive(a) => commands::drive::run(a),
        cli::Command::Demo(a) => commands::demo::run(a),
        cli::Command::Run(a) => commands::run::run(a),
        cli::Command::Node(a) => commands::node::run(a),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        // The reader of our stdout went away (`syncscan echo ... | head -1`): nothing more to say.
        Err(err) if is_broken_pipe(&err) => ExitCode::SUCCESS,
        Err(err) => {
            eprintln!("error: {err:#}");
            ExitCode::FAILURE
        }
    }
}

/// True if `err` (or a cause of it) is a write to a closed pipe.
fn is_broken_pipe(err: &anyhow::Error) -> bool {
    err.chain().any(|c| {
        c.downcast_ref::<std::io::Error>()
            .is_some_and(|e| e.kind() == std::io::ErrorKind::BrokenPipe)
    })
}

/// SIGPIPE stays ignored (Rust's default), so a write to a closed stdout is an `EPIPE` error;
/// commands that write with `writeln!` return it and `main` ends with status 0. `println!` panics
/// on it instead: this hook turns exactly that panic into a quiet exit with status 0 (every other
/// panic is reported as before).
fn quiet_on_closed_stdout() {
    let default = std::panic::take_hook();
    std::panic::set_hook(Box::new(move |info| {
        let msg = info
            .payload()
            .downcast_ref::<String>()
            .map(String::as_str)
            .or_else(|| info.payload().downcast_ref::<&str>().copied())
            .unwrap_or("");
        if msg.starts_with("failed printing to stdout") && msg.contains("Broken pipe") {
            std::process::exit(0);
        }
        default(info);
    }));
}
