//! A writer: publishes self-checking synthetic entries on a topic at 100 Hz.
//!
//! ```text
//! cargo run -p syncscan-shm --example writer -- demo 500
//! cargo run -p syncscan-shm --example reader -- demo      # in another terminal
//! ```

use std::time::Duration;
use syncscan_shm::{synthetic, WriterOptions};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let topic = args.next().unwrap_or_else(|| "demo".into());
    let count: u64 = args.next().map_or(Ok(500), |s| s.parse())?;
    let mut writer = WriterOptions::new(&topic).slots(16).capacity(4096).create()?;
    println!("writing {count} entries to {}", writer.segment());
    for _ in 0..count {
        let mut loan = writer.loan()?;
        // Encode in place: the entry never exists outside shared memory.
        let seq = loan.seq();
        synthetic::fill(&mut loan.buf_mut()[..1024], seq);
        let now = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH)?;
        loan.publish(1024, syncscan_core::Stamp::from_nanos(now.as_nanos() as i64))?;
        std::thread::sleep(Duration::from_millis(10));
    }
    Ok(())
}
