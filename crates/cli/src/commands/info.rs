//! `syncscan info`: what this build contains.

/// Arguments of `syncscan info`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Print one JSON document instead of text.
    #[arg(long)]
    pub json: bool,
}

/// Runs `syncscan info`.
pub fn run(args: Args) -> anyhow::Result<()> {
    let version = env!("CARGO_PKG_VERSION");
    if args.json {
        println!(
            "{}",
            serde_json::json!({ "version": version, "wire_version": syncscan_core::wire::VERSION })
        );
    } else {
        println!(
            "syncscan {version} (wire format version {})",
            syncscan_core::wire::VERSION
        );
    }
    Ok(())
}
