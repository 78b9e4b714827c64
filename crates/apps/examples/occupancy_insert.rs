//! Inserts ray frames from a file into the seed's work-cell occupancy map and prints one JSON
//! line with the insertion rate: the syncscan side of `bench/peers/occupancy.py`.
//!
//! ```text
//! cargo run --release -p syncscan-apps --example occupancy_insert -- FRAMES.bin [REPEATS]
//! ```
//! `FRAMES.bin` (little-endian): the 8 bytes `SSRAYS1\0`, a `u32` frame count, then per frame
//! the sensor origin (3 x `f64`, metres), a `u32` point count and the points (3 x `f32` each).
//! Each repeat inserts every frame into a fresh map; the rate is the median over repeats.

use std::time::Instant;

use syncscan_apps::explore::OccupancyMap;

/// One frame: the sensor origin and the world points.
type Frame = ([f64; 3], Vec<[f32; 3]>);

fn read_frames(path: &str) -> Result<Vec<Frame>, String> {
    let bytes = std::fs::read(path).map_err(|e| format!("{path}: {e}"))?;
    let mut at = 0usize;
    let mut take = |n: usize| -> Result<&[u8], String> {
        let s = bytes
            .get(at..at + n)
            .ok_or_else(|| format!("{path}: truncated at byte {at}"))?;
        at += n;
        Ok(s)
    };
    if take(8)? != b"SSRAYS1\0" {
        return Err(format!("{path}: not a ray file (bad magic)"));
    }
    let u32_of = |b: &[u8]| u32::from_le_bytes(b.try_into().expect("4 bytes"));
    let frames = u32_of(take(4)?);
    let mut out = Vec::new();
    for _ in 0..frames {
        let mut origin = [0.0; 3];
        for o in &mut origin {
            *o = f64::from_le_bytes(take(8)?.try_into().expect("8 bytes"));
        }
        let n = u32_of(take(4)?) as usize;
        let raw = take(n.checked_mul(12).ok_or("point count overflows")?)?;
        let pts = raw
            .chunks_exact(12)
            .map(|c| std::array::from_fn(|k| f32::from_le_bytes(c[4 * k..4 * k + 4].try_into().expect("4 bytes"))))
            .collect();
        out.push((origin, pts));
    }
    Ok(out)
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let Some(path) = args.get(1) else {
        eprintln!("usage: occupancy_insert FRAMES.bin [REPEATS]");
        std::process::exit(2);
    };
    let repeats: usize = match args.get(2).map(|s| s.parse()) {
        None => 5,
        Some(Ok(r)) if r > 0 => r,
        Some(_) => {
            eprintln!("error: REPEATS must be a positive integer");
            std::process::exit(2);
        }
    };
    let frames = match read_frames(path) {
        Ok(f) => f,
        Err(e) => {
            eprintln!("error: {e}");
            std::process::exit(1);
        }
    };
    let points: usize = frames.iter().map(|f| f.1.len()).sum();
    let mut rates = Vec::new();
    let mut counts = None;
    for _ in 0..repeats {
        let mut map = OccupancyMap::work_cell();
        let t = Instant::now();
        for (origin, pts) in &frames {
            if let Err(e) = map.insert_points(*origin, pts) {
                eprintln!("error: {e}");
                std::process::exit(1);
            }
        }
        rates.push(points as f64 / t.elapsed().as_secs_f64());
        counts = Some(map.counts());
    }
    rates.sort_by(f64::total_cmp);
    let c = counts.expect("at least one repeat");
    println!(
        "{{\"points\": {points}, \"frames\": {}, \"points_per_s\": {:.0}, \"occupied\": {}, \"free\": {}}}",
        frames.len(),
        rates[rates.len() / 2],
        c.occupied,
        c.free
    );
}
