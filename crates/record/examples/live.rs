//! Serves Multi-Buffer topics to Foxglove over WebSocket until Ctrl-C.
//!
//! Run: `cargo run -p syncscan-record --example live -- 127.0.0.1:8765 TOPIC...`, then open
//! Foxglove or Lichtblick, "Open connection", Foxglove WebSocket, `ws://127.0.0.1:8765`.

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let addr = args.next().unwrap_or_else(|| "127.0.0.1:8765".into());
    let topics: Vec<String> = args.collect();
    if topics.is_empty() {
        eprintln!("usage: live HOST:PORT TOPIC...");
        std::process::exit(2);
    }
    let live = syncscan_record::LiveView::serve(&addr, &topics)?;
    println!(
        "serving {} topic(s) on ws://{addr} (port {})",
        topics.len(),
        live.port()
    );
    loop {
        std::thread::sleep(std::time::Duration::from_secs(1));
    }
}
