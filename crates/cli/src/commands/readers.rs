//! Flags of every command that opens Multi-Buffer readers (`echo`, `hz`, `record`,
//! `bridge out`, `node ...`).

use syncscan_shm::TrustUids;

/// `--trust-uid UID` (repeatable).
#[derive(Debug, Clone, Default, clap::Args)]
pub struct TrustFlags {
    /// Also read Multi-Buffers whose segment is owned by this uid (repeatable, at most 8).
    /// Without it, readers open only segments owned by this process's effective uid; root is
    /// refused other users' segments the same way.
    #[arg(long = "trust-uid", value_name = "UID")]
    pub trust_uid: Vec<u32>,
}

impl TrustFlags {
    /// Makes every reader of this process trust the given uids; returns them.
    pub fn apply(&self) -> anyhow::Result<TrustUids> {
        let t = TrustUids::new(&self.trust_uid)?;
        syncscan_shm::set_process_trust(t);
        Ok(t)
    }
}
