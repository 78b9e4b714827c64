//! Writes a report of three synthetic streams and a sphere mesh to `report.html` (or the path
//! given as the first argument).
//!
//! Run: `cargo run -p syncscan-report --example report -- /tmp/report.html`

use syncscan_report::{Model, Report, StreamReport};

fn sphere(n: u32) -> Model {
    let mut m = Model::default();
    for i in 0..=n {
        let th = std::f32::consts::PI * i as f32 / n as f32;
        for j in 0..2 * n {
            let ph = std::f32::consts::PI * j as f32 / n as f32;
            m.vertices.push([th.sin() * ph.cos(), th.sin() * ph.sin(), th.cos()]);
        }
    }
    let w = 2 * n;
    for i in 0..n {
        for j in 0..w {
            let (a, b) = (i * w + j, i * w + (j + 1) % w);
            m.triangles.push([a, b, a + w]);
            m.triangles.push([b, b + w, a + w]);
        }
    }
    m
}

fn main() -> Result<(), syncscan_report::ReportError> {
    let out = std::env::args().nth(1).unwrap_or_else(|| "report.html".into());
    let mut r = Report::new("syncscan report example");
    r.summary("duration", "10.0 s").summary("model", "sphere");
    for (k, (name, rate)) in [("lsp", 200.0), ("tracker", 300.0), ("rgb", 30.0)]
        .into_iter()
        .enumerate()
    {
        let n = (rate * 10.0) as usize;
        // A deterministic pseudo-random spread (no rand dependency in an example).
        let noise = |i: usize| ((i * 7919 + k * 104_729) % 1000) as f64 / 1000.0 - 0.5;
        r.stream(StreamReport {
            name: name.into(),
            rate_hz: rate,
            entries: n as u64,
            drops: if k == 2 { 3 } else { 0 },
            latency_p50_ms: Some(1.0 + k as f64),
            latency_p99_ms: Some(2.5 + k as f64),
            stamp_errors_us: (0..n).map(|i| 20.0 * noise(i) * (k + 1) as f64).collect(),
            latency_ms: (0..n)
                .map(|i| (i as f64 / rate, 1.0 + k as f64 + noise(i + 3)))
                .collect(),
        });
    }
    r.model(sphere(40));
    r.write(&out)?;
    println!("wrote {out}");
    Ok(())
}
