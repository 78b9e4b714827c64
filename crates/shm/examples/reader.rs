//! A fifo reader: prints each entry of a topic and checks it, until the writer closes.
//!
//! Start it before or after `examples/writer.rs`; it waits up to 30 s for the segment.

use std::time::Duration;
use syncscan_shm::{synthetic, wait_for_segment, FifoOptions, FifoReader, RecvError};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let topic = std::env::args().nth(1).unwrap_or_else(|| "demo".into());
    wait_for_segment(&topic, Duration::from_secs(30))?;
    let mut reader = FifoReader::open(&topic, FifoOptions::default())?;
    loop {
        match reader.next_timeout(Duration::from_secs(5)) {
            Ok(Some(entry)) => {
                let ok = synthetic::verify(entry.bytes()).is_ok_and(|s| s == entry.seq());
                println!(
                    "entry {} ({} B, {}, checksum {})",
                    entry.seq(),
                    entry.bytes().len(),
                    if entry.is_zero_copy() { "zero-copy" } else { "spilled" },
                    if ok { "ok" } else { "BAD" }
                );
            }
            Ok(None) => println!("(nothing for 5 s)"),
            Err(RecvError::WriterClosed { .. }) => break,
            Err(e @ RecvError::WriterDead { .. }) => {
                println!("{e}; waiting for a restarted writer");
                std::thread::sleep(Duration::from_millis(500));
            }
            Err(e) => return Err(e.into()),
        }
    }
    println!("writer closed; {} entries dropped", reader.dropped());
    Ok(())
}
