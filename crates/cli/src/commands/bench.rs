//! `syncscan bench ...`: runs the `syncscan-bench` binary (crate `crates/bench`), which holds
//! the comparison peers so that they stay out of the product, the way cargo runs `cargo-foo`
//! for `cargo foo`.

use anyhow::Context;

/// Arguments of `syncscan bench`: passed through to `syncscan-bench`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Benchmark and its flags, e.g. `ipc --json --quick` (see `syncscan bench ipc --help`).
    #[arg(trailing_var_arg = true, allow_hyphen_values = true)]
    pub args: Vec<String>,
}

/// Runs `syncscan bench`: `syncscan-bench` next to this executable, else from `PATH`.
pub fn run(a: Args) -> anyhow::Result<()> {
    let beside = std::env::current_exe()
        .ok()
        .and_then(|p| Some(p.parent()?.join("syncscan-bench")))
        .filter(|p| p.exists());
    let program = beside.unwrap_or_else(|| "syncscan-bench".into());
    let status = std::process::Command::new(&program)
        .args(&a.args)
        .status()
        .with_context(|| {
            format!(
                "running {} (build it with `cargo build --release -p syncscan-bench`)",
                program.display()
            )
        })?;
    if !status.success() {
        anyhow::bail!("syncscan-bench failed: {status}");
    }
    Ok(())
}
