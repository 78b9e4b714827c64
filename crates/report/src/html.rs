//! Rendering of the report page: inline CSS, SVG plots and the canvas 3D preview script.

use std::fmt::Write;

use crate::{Model, StreamReport};

const PALETTE: [&str; 8] = [
    "#1f77b4", "#d62728", "#2ca02c", "#ff7f0e", "#9467bd", "#8c564b", "#e377c2", "#17becf",
];
const W: f64 = 560.0;
const H: f64 = 220.0;
const PAD_L: f64 = 56.0;
const PAD_B: f64 = 34.0;
const PAD_T: f64 = 14.0;
const PAD_R: f64 = 14.0;

/// HTML-escapes text.
pub(crate) fn esc(s: &str) -> String {
    let mut o = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '&' => o.push_str("&amp;"),
            '<' => o.push_str("&lt;"),
            '>' => o.push_str("&gt;"),
            '"' => o.push_str("&quot;"),
            '\'' => o.push_str("&#39;"),
            c => o.push(c),
        }
    }
    o
}

fn base64(bytes: &[u8]) -> String {
    const T: &[u8; 64] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    let mut o = String::with_capacity(bytes.len().div_ceil(3) * 4);
    for c in bytes.chunks(3) {
        let b = [c[0], *c.get(1).unwrap_or(&0), *c.get(2).unwrap_or(&0)];
        let n = (b[0] as u32) << 16 | (b[1] as u32) << 8 | b[2] as u32;
        o.push(T[(n >> 18) as usize & 63] as char);
        o.push(T[(n >> 12) as usize & 63] as char);
        o.push(if c.len() > 1 {
            T[(n >> 6) as usize & 63] as char
        } else {
            '='
        });
        o.push(if c.len() > 2 { T[n as usize & 63] as char } else { '=' });
    }
    o
}

fn fmt_opt(v: Option<f64>, digits: usize) -> String {
    v.filter(|v| v.is_finite())
        .map_or_else(|| "–".into(), |v| format!("{v:.digits$}"))
}

/// "Nice" tick values covering [lo, hi].
fn ticks(lo: f64, hi: f64, n: usize) -> Vec<f64> {
    let span = (hi - lo).max(1e-12);
    let raw = span / n.max(1) as f64;
    let mag = 10f64.powf(raw.log10().floor());
    let step = [1.0, 2.0, 5.0, 10.0]
        .iter()
        .map(|m| m * mag)
        .find(|s| *s >= raw)
        .unwrap_or(10.0 * mag);
    let mut t = (lo / step).ceil() * step;
    let mut out = Vec::new();
    while t <= hi + step * 1e-9 && out.len() < 50 {
        out.push(if t.abs() < step * 1e-9 { 0.0 } else { t });
        t += step;
    }
    out
}

struct Frame {
    x0: f64,
    x1: f64,
    y0: f64,
    y1: f64,
}

/// One [`Series`](crate::Series) as an SVG line plot with its caption; `None` when it has no
/// finite point.
fn series_plot(series: &crate::Series, color: &str) -> Option<String> {
    let pts: Vec<(f64, f64)> = series
        .points
        .iter()
        .copied()
        .filter(|(x, y)| x.is_finite() && y.is_finite())
        .collect();
    if pts.is_empty() {
        return None;
    }
    let (x0, x1, y0, y1) = pts
        .iter()
        .fold((f64::MAX, f64::MIN, f64::MAX, f64::MIN), |(a, b, c, d), &(x, y)| {
            (a.min(x), b.max(x), c.min(y), d.max(y))
        });
    let f = Frame {
        x0,
        x1: if x1 > x0 { x1 } else { x0 + 1.0 },
        y0: y0.min(0.0),
        y1: if y1 > y0.min(0.0) { y1 * 1.05 } else { y0.min(0.0) + 1.0 },
    };
    let mut s = svg_open(&series.title);
    f.axes(&mut s, &series.x_label, &series.y_label);
    let step = pts.len().div_ceil(1500).max(1);
    let mut d = String::new();
    for (i, (x, y)) in pts.iter().step_by(step).enumerate() {
        let _ = write!(d, "{}{:.1},{:.1}", if i == 0 { "M" } else { " L" }, f.x(*x), f.y(*y));
    }
    let _ = write!(s, r#"<path d="{d}" fill="none" stroke="{color}" stroke-width="1.5"/>"#);
    for m in series
        .marks
        .iter()
        .filter(|m| m.is_finite() && **m >= f.x0 && **m <= f.x1)
    {
        let _ = write!(
            s,
            r##"<line class="mark" x1="{x:.1}" y1="{t}" x2="{x:.1}" y2="{b}" stroke="#999" stroke-dasharray="3 3"/>"##,
            x = f.x(*m),
            t = PAD_T,
            b = H - PAD_B
        );
    }
    let _ = write!(s, r#"</svg><p class="cap">{}</p>"#, esc(&series.caption));
    Some(s)
}

impl Frame {
    fn x(&self, v: f64) -> f64 {
        PAD_L + (v - self.x0) / (self.x1 - self.x0).max(1e-12) * (W - PAD_L - PAD_R)
    }
    fn y(&self, v: f64) -> f64 {
        H - PAD_B - (v - self.y0) / (self.y1 - self.y0).max(1e-12) * (H - PAD_B - PAD_T)
    }
    fn axes(&self, svg: &mut String, xlabel: &str, ylabel: &str) {
        let _ = write!(
            svg,
            r##"<line x1="{l}" y1="{b}" x2="{r}" y2="{b}" stroke="#444"/><line x1="{l}" y1="{t}" x2="{l}" y2="{b}" stroke="#444"/>"##,
            l = PAD_L,
            r = W - PAD_R,
            t = PAD_T,
            b = H - PAD_B
        );
        for t in ticks(self.x0, self.x1, 6) {
            let x = self.x(t);
            let _ = write!(
                svg,
                r##"<line x1="{x:.1}" y1="{b}" x2="{x:.1}" y2="{b2}" stroke="#444"/><text x="{x:.1}" y="{ty}" text-anchor="middle">{}</text>"##,
                trim_num(t),
                b = H - PAD_B,
                b2 = H - PAD_B + 4.0,
                ty = H - PAD_B + 15.0
            );
        }
        for t in ticks(self.y0, self.y1, 4) {
            let y = self.y(t);
            let _ = write!(
                svg,
                r##"<line x1="{l2}" y1="{y:.1}" x2="{r}" y2="{y:.1}" stroke="#ddd"/><text x="{tx}" y="{y:.1}" text-anchor="end" dominant-baseline="middle">{}</text>"##,
                trim_num(t),
                l2 = PAD_L,
                r = W - PAD_R,
                tx = PAD_L - 5.0
            );
        }
        let _ = write!(
            svg,
            r#"<text x="{cx}" y="{by}" text-anchor="middle">{}</text><text transform="translate(13 {cy}) rotate(-90)" text-anchor="middle">{}</text>"#,
            esc(xlabel),
            esc(ylabel),
            cx = (PAD_L + W - PAD_R) / 2.0,
            by = H - 4.0,
            cy = (PAD_T + H - PAD_B) / 2.0
        );
    }
}

fn trim_num(v: f64) -> String {
    let s = format!("{v:.6}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    if s == "-0" {
        "0".into()
    } else {
        s.into()
    }
}

fn svg_open(label: &str) -> String {
    format!(
        r#"<svg class="plot" viewBox="0 0 {W} {H}" width="{W}" height="{H}" role="img" aria-label="{}" xmlns="http://www.w3.org/2000/svg">"#,
        esc(label)
    )
}

/// A histogram of `values` (µs), or `None` when there are none.
fn histogram(name: &str, values: &[f64], color: &str) -> Option<String> {
    let v: Vec<f64> = values.iter().copied().filter(|v| v.is_finite()).collect();
    if v.is_empty() {
        return None;
    }
    let (mut lo, mut hi) = v.iter().fold((f64::MAX, f64::MIN), |(a, b), &x| (a.min(x), b.max(x)));
    if hi - lo < 1e-9 {
        lo -= 0.5;
        hi += 0.5;
    }
    let bins = 30usize;
    let mut counts = vec![0u64; bins];
    for x in &v {
        let k = (((x - lo) / (hi - lo)) * bins as f64).floor() as isize;
        counts[k.clamp(0, bins as isize - 1) as usize] += 1;
    }
    let cmax = *counts.iter().max().unwrap_or(&1) as f64;
    let f = Frame {
        x0: lo,
        x1: hi,
        y0: 0.0,
        y1: cmax,
    };
    let mut s = svg_open(&format!("stamp error histogram of {name}"));
    f.axes(&mut s, "stamp error (µs)", "entries");
    let bw = (hi - lo) / bins as f64;
    for (k, &c) in counts.iter().enumerate() {
        if c == 0 {
            continue;
        }
        let (xa, xb) = (f.x(lo + k as f64 * bw), f.x(lo + (k + 1) as f64 * bw));
        let (ya, yb) = (f.y(c as f64), f.y(0.0));
        let _ = write!(
            s,
            r#"<rect x="{xa:.1}" y="{ya:.1}" width="{:.1}" height="{:.1}" fill="{color}"><title>{c}</title></rect>"#,
            (xb - xa - 1.0).max(0.5),
            yb - ya
        );
    }
    let mean = v.iter().sum::<f64>() / v.len() as f64;
    let mut sorted = v.clone();
    sorted.sort_by(f64::total_cmp);
    let p = |q: f64| sorted[((sorted.len() - 1) as f64 * q).round() as usize];
    let _ = write!(
        s,
        r#"</svg><p class="cap">{}: {} entries, mean {:.2} µs, p50 {:.2} µs, max |e| {:.2} µs</p>"#,
        esc(name),
        v.len(),
        mean,
        p(0.5),
        sorted.iter().fold(0.0f64, |a, x| a.max(x.abs()))
    );
    Some(s)
}

fn latency_plot(streams: &[StreamReport]) -> Option<String> {
    let all: Vec<(f64, f64)> = streams
        .iter()
        .flat_map(|s| s.latency_ms.iter().copied())
        .filter(|(t, l)| t.is_finite() && l.is_finite())
        .collect();
    if all.is_empty() {
        return None;
    }
    let (x0, x1, y1) = all.iter().fold((f64::MAX, f64::MIN, 0.0f64), |(a, b, c), &(t, l)| {
        (a.min(t), b.max(t), c.max(l))
    });
    let f = Frame {
        x0,
        x1: if x1 > x0 { x1 } else { x0 + 1.0 },
        y0: 0.0,
        y1: if y1 > 0.0 { y1 * 1.05 } else { 1.0 },
    };
    let mut s = svg_open("latency over time");
    f.axes(&mut s, "time (s)", "latency (ms)");
    let mut legend = String::new();
    for (k, st) in streams.iter().enumerate() {
        let color = PALETTE[k % PALETTE.len()];
        let pts: Vec<&(f64, f64)> = st
            .latency_ms
            .iter()
            .filter(|(t, l)| t.is_finite() && l.is_finite())
            .collect();
        if pts.is_empty() {
            continue;
        }
        // Thin long series to ~1500 vertices per line to keep the file small.
        let step = pts.len().div_ceil(1500).max(1);
        let mut d = String::new();
        for (i, (t, l)) in pts.iter().step_by(step).enumerate() {
            let _ = write!(d, "{}{:.1},{:.1}", if i == 0 { "M" } else { " L" }, f.x(*t), f.y(*l));
        }
        let _ = write!(s, r#"<path d="{d}" fill="none" stroke="{color}" stroke-width="1.2"/>"#);
        let _ = write!(
            legend,
            r#"<span class="key" style="background:{color}"></span>{} "#,
            esc(&st.name)
        );
    }
    let _ = write!(s, r#"</svg><p class="cap">{legend}</p>"#);
    Some(s)
}

fn bars(streams: &[StreamReport]) -> Option<String> {
    if streams.is_empty() {
        return None;
    }
    let rmax = streams
        .iter()
        .map(|s| s.rate_hz)
        .filter(|r| r.is_finite())
        .fold(0.0f64, f64::max)
        .max(1.0);
    let row = 26.0;
    let h = PAD_T + row * streams.len() as f64 + 10.0;
    let mut s = format!(
        r#"<svg class="plot" viewBox="0 0 {W} {h}" width="{W}" height="{h}" role="img" aria-label="rates and drops" xmlns="http://www.w3.org/2000/svg">"#
    );
    let x0 = 130.0;
    let xw = W - x0 - 150.0;
    for (k, st) in streams.iter().enumerate() {
        let y = PAD_T + row * k as f64;
        let w = (st.rate_hz.max(0.0) / rmax * xw).max(1.0);
        let color = PALETTE[k % PALETTE.len()];
        let drop_color = if st.drops > 0 { "#c00" } else { "#444" };
        let _ = write!(
            s,
            r#"<text x="{tx}" y="{ty:.1}" text-anchor="end" dominant-baseline="middle">{name}</text><rect x="{x0}" y="{y:.1}" width="{w:.1}" height="{bh}" fill="{color}"/><text x="{vx:.1}" y="{ty:.1}" dominant-baseline="middle">{rate:.1} Hz</text><text x="{dx:.1}" y="{ty:.1}" dominant-baseline="middle" fill="{drop_color}">{drops} dropped</text>"#,
            tx = x0 - 6.0,
            ty = y + row * 0.4,
            name = esc(&st.name),
            bh = row * 0.8,
            vx = x0 + w + 5.0,
            rate = st.rate_hz,
            dx = W - 80.0,
            drops = st.drops
        );
    }
    s.push_str("</svg>");
    Some(s)
}

fn model_data(m: &Model) -> (String, String, [f32; 3], f32) {
    let mut lo = [f32::MAX; 3];
    let mut hi = [f32::MIN; 3];
    let mut vb = Vec::with_capacity(m.vertices.len() * 12);
    for v in &m.vertices {
        for k in 0..3 {
            let c = if v[k].is_finite() { v[k] } else { 0.0 };
            lo[k] = lo[k].min(c);
            hi[k] = hi[k].max(c);
            vb.extend_from_slice(&c.to_le_bytes());
        }
    }
    let mut tb = Vec::with_capacity(m.triangles.len() * 12);
    for t in &m.triangles {
        for i in t {
            tb.extend_from_slice(&i.to_le_bytes());
        }
    }
    let centre = [0, 1, 2].map(|k| {
        if m.vertices.is_empty() {
            0.0
        } else {
            (lo[k] + hi[k]) / 2.0
        }
    });
    let radius = (0..3).map(|k| hi[k] - lo[k]).fold(0.0f32, f32::max).max(1e-6) / 2.0;
    (
        base64(&vb),
        base64(&tb),
        centre,
        if m.vertices.is_empty() { 1.0 } else { radius },
    )
}

const CSS: &str = r##"
body{font:14px/1.4 system-ui,-apple-system,"Segoe UI",sans-serif;margin:24px;color:#222;background:#fafafa}
h1{font-size:22px;margin:0 0 12px}h2{font-size:17px;margin:28px 0 8px}
table{border-collapse:collapse;background:#fff}td,th{border:1px solid #ccc;padding:4px 10px;text-align:right}
th{background:#eee}td:first-child,th:first-child{text-align:left}
.plot{background:#fff;border:1px solid #ddd;font-size:11px;margin:4px 8px 0 0}
.grid{display:flex;flex-wrap:wrap}.cell{margin-right:12px}
.cap{margin:2px 0 10px;color:#555;font-size:12px}.key{display:inline-block;width:10px;height:10px;margin:0 4px 0 8px}
#view{background:#fff;border:1px solid #ddd;cursor:grab;touch-action:none}
.warn{color:#c00}
.picture{border:1px solid #ddd;image-rendering:pixelated;width:640px;max-width:100%}
"##;

const SCRIPT: &str = r##"
(function(){
  "use strict";
  var el = document.getElementById("model-data");
  var canvas = document.getElementById("view");
  if (!el || !canvas) return;
  var meta = JSON.parse(el.textContent);
  function dec(b64, Ctor){
    var s = atob(b64), n = s.length, u = new Uint8Array(n);
    for (var i = 0; i < n; i++) u[i] = s.charCodeAt(i);
    return new Ctor(u.buffer);
  }
  var V = dec(meta.vertices, Float32Array), T = dec(meta.triangles, Uint32Array);
  var nv = V.length / 3, nt = T.length / 3;
  var ctx = canvas.getContext("2d");
  var yaw = 0.6, pitch = -0.5, zoom = 1.0;
  var P = new Float32Array(nv * 3);
  var order = new Uint32Array(nt > 0 ? nt : nv), depth = new Float32Array(nt > 0 ? nt : nv);
  function draw(){
    var w = canvas.width, h = canvas.height, s = Math.min(w, h) * 0.45 * zoom / meta.radius;
    var cy = Math.cos(yaw), sy = Math.sin(yaw), cp = Math.cos(pitch), sp = Math.sin(pitch);
    for (var i = 0; i < nv; i++){
      var x = V[3*i] - meta.centre[0], y = V[3*i+1] - meta.centre[1], z = V[3*i+2] - meta.centre[2];
      var x1 = cy*x + sy*y, y1 = -sy*x + cy*y;
      var y2 = cp*y1 - sp*z, z2 = sp*y1 + cp*z;
      P[3*i] = w/2 + s*x1; P[3*i+1] = h/2 - s*z2; P[3*i+2] = s*y2;
    }
    ctx.fillStyle = "#ffffff"; ctx.fillRect(0, 0, w, h);
    var n = nt > 0 ? nt : nv, k;
    for (k = 0; k < n; k++){
      order[k] = k;
      depth[k] = nt > 0 ? P[3*T[3*k]+2] + P[3*T[3*k+1]+2] + P[3*T[3*k+2]+2] : P[3*k+2];
    }
    var idx = Array.prototype.slice.call(order, 0, n);
    idx.sort(function(a, b){ return depth[b] - depth[a]; });
    if (nt > 0){
      for (k = 0; k < n; k++){
        var t = idx[k], a = T[3*t], b = T[3*t+1], c = T[3*t+2];
        var ux = P[3*b]-P[3*a], uy = P[3*b+1]-P[3*a+1], uz = P[3*b+2]-P[3*a+2];
        var vx = P[3*c]-P[3*a], vy = P[3*c+1]-P[3*a+1], vz = P[3*c+2]-P[3*a+2];
        var nx = uy*vz - uz*vy, ny = uz*vx - ux*vz, nz = ux*vy - uy*vx;
        var len = Math.sqrt(nx*nx + ny*ny + nz*nz) || 1;
        var lum = Math.round(60 + 170 * Math.abs(nx*0.3 + ny*0.5 + nz*0.8) / len / 1.0);
        if (lum > 235) lum = 235;
        ctx.fillStyle = "rgb(" + Math.round(lum*0.55) + "," + Math.round(lum*0.75) + "," + lum + ")";
        ctx.beginPath(); ctx.moveTo(P[3*a], P[3*a+1]); ctx.lineTo(P[3*b], P[3*b+1]); ctx.lineTo(P[3*c], P[3*c+1]); ctx.closePath(); ctx.fill();
      }
    } else {
      var dmin = Infinity, dmax = -Infinity;
      for (k = 0; k < n; k++){ if (depth[k] < dmin) dmin = depth[k]; if (depth[k] > dmax) dmax = depth[k]; }
      var span = (dmax - dmin) || 1, r = n > 20000 ? 1.5 : 2.5;
      for (k = 0; k < n; k++){
        var p = idx[k], f = (depth[p] - dmin) / span;
        ctx.fillStyle = "rgb(" + Math.round(30 + 60*f) + "," + Math.round(90 + 80*f) + "," + Math.round(200 - 40*f) + ")";
        ctx.fillRect(P[3*p] - r/2, P[3*p+1] - r/2, r, r);
      }
    }
    canvas.dataset.drawn = String(n);
  }
  var dragging = false, lx = 0, ly = 0, pending = false;
  function redraw(){ if (!pending){ pending = true; requestAnimationFrame(function(){ pending = false; draw(); }); } }
  canvas.addEventListener("pointerdown", function(e){ dragging = true; lx = e.clientX; ly = e.clientY; canvas.setPointerCapture(e.pointerId); });
  canvas.addEventListener("pointerup", function(){ dragging = false; });
  canvas.addEventListener("pointermove", function(e){
    if (!dragging) return;
    yaw += (e.clientX - lx) * 0.01; pitch += (e.clientY - ly) * 0.01;
    pitch = Math.max(-1.55, Math.min(1.55, pitch)); lx = e.clientX; ly = e.clientY; redraw();
  });
  canvas.addEventListener("wheel", function(e){ e.preventDefault(); zoom *= Math.exp(-e.deltaY * 0.001); redraw(); }, {passive: false});
  draw();
})();
"##;

/// The first bytes of every PNG file.
const PNG_SIGNATURE: &[u8] = b"\x89PNG\r\n\x1a\n";

/// Renders the whole page.
pub(crate) fn render(
    title: &str,
    summary: &[(String, String)],
    streams: &[StreamReport],
    plots: &[crate::Series],
    pictures: &[crate::Picture],
    model: Option<&Model>,
) -> String {
    let mut h = String::new();
    let _ = write!(
        h,
        "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><meta name=\"viewport\" content=\"width=device-width\"><title>{t}</title><style>{CSS}</style></head><body>\n<h1>{t}</h1>\n",
        t = esc(title)
    );
    if !summary.is_empty() {
        h.push_str("<table id=\"summary\">");
        for (k, v) in summary {
            let _ = write!(h, "<tr><th>{}</th><td>{}</td></tr>", esc(k), esc(v));
        }
        h.push_str("</table>\n");
    }
    h.push_str("<h2>Streams</h2>\n<table id=\"streams\"><tr><th>stream</th><th>rate (Hz)</th><th>entries</th><th>drops</th><th>latency p50 (ms)</th><th>latency p99 (ms)</th><th>stamp error p50 (µs)</th><th>|stamp error| max (µs)</th></tr>");
    for s in streams {
        let mut e: Vec<f64> = s.stamp_errors_us.iter().copied().filter(|v| v.is_finite()).collect();
        e.sort_by(f64::total_cmp);
        let med = (!e.is_empty()).then(|| e[(e.len() - 1) / 2]);
        let max = (!e.is_empty()).then(|| e.iter().fold(0.0f64, |a, x| a.max(x.abs())));
        let _ = write!(
            h,
            "<tr><td>{}</td><td>{:.1}</td><td>{}</td><td{}>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td></tr>",
            esc(&s.name),
            s.rate_hz,
            s.entries,
            if s.drops > 0 { " class=\"warn\"" } else { "" },
            s.drops,
            fmt_opt(s.latency_p50_ms, 3),
            fmt_opt(s.latency_p99_ms, 3),
            fmt_opt(med, 2),
            fmt_opt(max, 2)
        );
    }
    h.push_str("</table>\n");

    h.push_str("<h2>Stamp error per sensor</h2>\n<div class=\"grid\">");
    let mut any = false;
    for (k, s) in streams.iter().enumerate() {
        if let Some(svg) = histogram(&s.name, &s.stamp_errors_us, PALETTE[k % PALETTE.len()]) {
            let _ = write!(h, "<div class=\"cell\">{svg}</div>");
            any = true;
        }
    }
    if !any {
        h.push_str("<p class=\"cap\">No stamp errors: no stream had a ground truth.</p>");
    }
    h.push_str("</div>\n<h2>Latency over time</h2>\n");
    h.push_str(&latency_plot(streams).unwrap_or_else(|| "<p class=\"cap\">No latency samples.</p>".into()));
    h.push_str("\n<h2>Rates and drops</h2>\n");
    h.push_str(&bars(streams).unwrap_or_else(|| "<p class=\"cap\">No streams.</p>".into()));
    for (k, p) in plots.iter().enumerate() {
        let _ = write!(h, "\n<h2>{}</h2>\n", esc(&p.title));
        h.push_str(
            &series_plot(p, PALETTE[k % PALETTE.len()]).unwrap_or_else(|| "<p class=\"cap\">No points.</p>".into()),
        );
    }
    for p in pictures {
        let _ = write!(h, "\n<h2>{}</h2>\n", esc(&p.title));
        if p.png.starts_with(PNG_SIGNATURE) {
            let _ = write!(
                h,
                "<img class=\"picture\" alt=\"{}\" src=\"data:image/png;base64,{}\">",
                esc(&p.title),
                base64(&p.png)
            );
        } else {
            h.push_str("<p class=\"cap\">No image (not a PNG file).</p>");
        }
        let _ = writeln!(h, "<p class=\"cap\">{}</p>", esc(&p.caption));
    }
    h.push_str("\n<h2>Model</h2>\n");
    match model {
        Some(m) if !m.vertices.is_empty() => {
            let (vb, tb, centre, radius) = model_data(m);
            let _ = write!(
                h,
                "<canvas id=\"view\" width=\"720\" height=\"480\"></canvas><p class=\"cap\">{} vertices, {} triangles shown. Drag to rotate, wheel to zoom.</p>\n<script type=\"application/json\" id=\"model-data\">{{\"centre\":[{},{},{}],\"radius\":{},\"vertices\":\"{vb}\",\"triangles\":\"{tb}\"}}</script>\n<script>{SCRIPT}</script>\n",
                m.vertices.len(),
                m.triangles.len(),
                centre[0],
                centre[1],
                centre[2],
                radius
            );
        }
        _ => h.push_str("<p class=\"cap\">No model.</p>\n"),
    }
    h.push_str("</body></html>\n");
    h
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn base64_matches_rfc4648_vectors() {
        for (i, o) in [
            ("", ""),
            ("f", "Zg=="),
            ("fo", "Zm8="),
            ("foo", "Zm9v"),
            ("foobar", "Zm9vYmFy"),
        ] {
            assert_eq!(base64(i.as_bytes()), o);
        }
    }

    #[test]
    fn series_plots_draw_every_point_and_mark() {
        let s = crate::Series {
            title: "explored over time".into(),
            x_label: "time (s)".into(),
            y_label: "explored (%)".into(),
            points: vec![(0.0, 1.0), (1.0, 5.0), (2.0, f64::NAN), (3.0, 9.0)],
            marks: vec![1.0, 99.0],
            caption: "3 views <executed>".into(),
        };
        let svg = series_plot(&s, "#000").unwrap();
        // Three finite points: one move and two lines; one mark inside the range.
        let path = svg.split("<path d=\"").nth(1).unwrap().split('"').next().unwrap();
        assert_eq!(path.matches('M').count(), 1);
        assert_eq!(path.matches('L').count(), 2);
        assert_eq!(svg.matches("class=\"mark\"").count(), 1);
        assert!(svg.contains("3 views &lt;executed&gt;"));
        let empty = crate::Series {
            points: vec![(f64::NAN, 1.0)],
            ..s
        };
        assert!(series_plot(&empty, "#000").is_none());
    }

    #[test]
    fn pictures_are_embedded_png_only() {
        let png = crate::Picture {
            title: "augmented <live> image".into(),
            png: b"\x89PNG\r\n\x1a\nrest".to_vec(),
            caption: "frame at 10.0 s".into(),
        };
        let not = crate::Picture {
            png: b"GIF89a".to_vec(),
            ..png.clone()
        };
        let h = render("t", &[], &[], &[], &[png, not], None);
        assert!(h.contains("<h2>augmented &lt;live&gt; image</h2>"));
        assert_eq!(h.matches("src=\"data:image/png;base64,").count(), 1);
        assert!(h.contains(&base64(b"\x89PNG\r\n\x1a\nrest")));
        assert!(h.contains("not a PNG file") && h.contains("frame at 10.0 s"));
    }

    #[test]
    fn escapes_markup() {
        assert_eq!(esc("<a href=\"x\">&'"), "&lt;a href=&quot;x&quot;&gt;&amp;&#39;");
    }

    #[test]
    fn histogram_counts_every_value() {
        let svg = histogram("s", &[0.0, 1.0, 1.0, 2.0, f64::NAN], "#000").unwrap();
        assert!(svg.contains("4 entries"));
        let bars: u64 = svg
            .match_indices("<title>")
            .map(|(i, _)| svg[i + 7..].split('<').next().unwrap().parse::<u64>().unwrap())
            .sum();
        assert_eq!(bars, 4);
        assert!(histogram("s", &[], "#000").is_none());
    }

    #[test]
    fn ticks_cover_the_range() {
        let t = ticks(-3.0, 7.0, 5);
        assert!(t.first().unwrap() >= &-3.0 && t.last().unwrap() <= &7.0 && t.len() >= 3);
    }
}
