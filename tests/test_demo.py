"""`syncscan demo --seconds 5` end to end: the simulated 3D-Modeller with surface reconstruction
(fifo), a viewer (with the augmented live image) and exploration (latest) as separate processes,
the recorder and the report.

Checks the three output files (the PLY parses, the MCAP read back with the `mcap` package holds
every stream, the report passes the headless-browser check), zero fifo drops, and the stamp errors
of the summary within the synchronization targets.
"""
import json
import pathlib
import struct
import subprocess

import pytest

from test_report import check_report_in_browser, needs_browser

mcap_reader = pytest.importorskip("mcap.reader")

STREAMS = {"lsp": "range", "stereo": "range", "rgb": "image", "tracker": "pose"}
# p99 of |stamp - truth| after the warm-up, microseconds. h-synced stamps are the pulse times (the
# rest is the simulated trigger jitter); s-synced devices interpolate the bridge's sync messages
# (issue #3 measured 4.6 us); unsynced devices with a clock must stay under 100 us (issue #3).
STAMP_P99_US = {"h_synced": 1.0, "s_synced": 50.0, "unsynced_clock": 100.0}


def parse_ply(path):
    """Parses a binary little-endian PLY with float xyz (+ optional uchar rgb) vertices and
    uchar-count int faces; returns (vertices, faces)."""
    data = pathlib.Path(path).read_bytes()
    end = data.index(b"end_header\n") + len(b"end_header\n")
    header = data[:end].decode("ascii").splitlines()
    assert header[0] == "ply" and header[1] == "format binary_little_endian 1.0", header[:2]
    elements, current = [], None
    for line in header[2:]:
        parts = line.split()
        if parts[0] == "element":
            current = [parts[1], int(parts[2]), []]
            elements.append(current)
        elif parts[0] == "property":
            current[2].append(parts[1:])
    sizes = {"float": 4, "uchar": 1, "int": 4, "uint": 4, "double": 8}
    pos = end
    out = {}
    for name, count, props in elements:
        if name == "vertex":
            stride = sum(sizes[p[0]] for p in props)
            xyz = [struct.unpack_from("<fff", data, pos + i * stride) for i in range(0, count, max(1, count // 1000))]
            out["vertex"] = (count, xyz)
            pos += stride * count
        elif name == "face":
            assert props == [["list", "uchar", "int", "vertex_indices"]], props
            faces = []
            for i in range(count):
                n = data[pos]
                idx = struct.unpack_from(f"<{n}i", data, pos + 1)
                if i % max(1, count // 1000) == 0:
                    faces.append(idx)
                pos += 1 + 4 * n
            out["face"] = (count, faces)
    assert pos == len(data), f"{len(data) - pos} trailing bytes"
    return out["vertex"], out["face"]


@pytest.fixture(scope="module")
def demo(syncscan_bin, tmp_path_factory):
    out = tmp_path_factory.mktemp("demo")
    proc = subprocess.run([str(syncscan_bin), "demo", "--seconds", "5", "--out", str(out), "--json"],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    return out, json.loads(proc.stdout), proc.stderr


def test_outputs_exist_and_the_model_parses(demo):
    out, summary, _ = demo
    for name in ("model.ply", "recording.mcap", "report.html", "summary.json"):
        assert (out / name).is_file(), name
    assert summary["files"]["model"] == str(out / "model.ply")
    (nv, verts), (nf, faces) = parse_ply(out / "model.ply")
    assert nv > 1000 and nf > 1000, (nv, nf)
    assert all(0 <= i < nv for f in faces for i in f)
    # The object scene's table and object lie within a few metres of the origin.
    assert all(all(abs(c) < 5.0 for c in v) for v in verts)
    assert summary["apps"]["surface"]["triangles"] == nf


def test_recording_holds_every_stream(demo):
    out, summary, _ = demo
    prefix = summary["prefix"]
    seqs = {}
    with open(out / "recording.mcap", "rb") as f:
        for schema, channel, message in mcap_reader.make_reader(f).iter_messages():
            seqs.setdefault(channel.topic, []).append(message.data)
    rows = {r["stream"]: r for r in summary["streams"]}
    for stream in STREAMS:
        raw = seqs.get(f"syncscan/{prefix}.{stream}")
        assert raw, (stream, sorted(seqs))
        assert len(raw) == rows[stream]["recorded"] == rows[stream]["entries"], (stream, len(raw), rows[stream])
        # Foxglove channels of the stream (point cloud, image or pose) are there too.
        assert any(t == f"/{prefix}.{stream}" or t.startswith(f"/{prefix}.{stream}/") for t in seqs), stream
        # Wire sequence numbers (header offset 16) are consecutive: nothing missing.
        numbers = [struct.unpack_from("<Q", d, 16)[0] for d in raw]
        assert numbers == list(range(numbers[0], numbers[0] + len(numbers))), stream


def wire_image(head, image):
    """(stamp, sequence, width, height, format, pixels) of a wire `Image` entry the recorder
    stored once: its 48-byte header `head` (sequence at 16, stamp at 24; see
    crates/core/src/wire/mod.rs) and the `foxglove.RawImage` `image` logged with it."""
    assert len(head) == 48, len(head)
    seq, stamp = struct.unpack_from("<Qq", head, 16)
    formats = {"mono8": 1, "mono16": 2, "rgb8": 3, "bgr8": 4}
    w, h, stride = image.width, image.height, image.step
    rows = [image.data[y * stride: y * stride + 3 * w] for y in range(h)]
    return stamp, seq, w, h, formats[image.encoding], b"".join(rows)


def test_the_augmented_image_is_recorded_at_the_camera_rate(demo):
    out, summary, _ = demo
    prefix = summary["prefix"]
    protobuf = pytest.importorskip("mcap_protobuf.decoder")
    schemas, raw = {}, {}
    with open(out / "recording.mcap", "rb") as f:
        reader = mcap_reader.make_reader(f, decoder_factories=[protobuf.DecoderFactory()])
        for schema, channel, message in reader.iter_messages(log_time_order=False):
            schemas.setdefault(channel.topic, set()).add(schema.name if schema else None)
            if channel.topic in (f"syncscan/{prefix}.augmented", f"syncscan/{prefix}.rgb",
                                 f"/{prefix}.augmented", f"/{prefix}.rgb"):
                raw.setdefault(channel.topic, []).append((schema, channel, message))
    # Each image entry is stored once: its header on the raw channel, its pixels in the
    # foxglove.RawImage logged with it (the same order on both channels).
    decode = protobuf.DecoderFactory().decoder_for("protobuf", raw[f"/{prefix}.rgb"][0][0])

    def images(stream):
        heads, fox = raw[f"syncscan/{prefix}.{stream}"], raw[f"/{prefix}.{stream}"]
        assert len(heads) == len(fox), (stream, len(heads), len(fox))
        return [wire_image(h[2].data, decode(x[2].data)) for h, x in zip(heads, fox)]
    # A foxglove.RawImage channel (live and recorded: the same logger feeds both sinks) with at
    # least 90 % as many messages as the camera's.
    assert schemas.get(f"/{prefix}.augmented") == {"foxglove.RawImage"}, sorted(schemas)
    cams = images("rgb")
    augs = images("augmented")
    stats = summary["apps"]["view"]["augmented"]
    assert len(augs) >= 0.9 * len(cams), (len(augs), len(cams), stats)
    assert stats["published"] == len(augs) and stats["errors"] == 0, stats
    # Each augmented frame is its camera image (same stamp and sequence) with the model blended
    # in: pixels the model does not cover are the camera's own; covered pixels are
    # 0.4 * camera + 0.6 * shade * tint, with one shade for the three channels.
    tint, alpha = (40.0, 210.0, 255.0), 0.6
    # Keyed by (stamp, sequence): under load the simulated camera can stamp two frames alike.
    by_key = {(c[0], c[1]): c for c in cams}
    covered_frames = 0
    for stamp, seq, w, h, fmt, px in augs:
        cam = by_key.get((stamp, seq))
        assert cam is not None, f"augmented frame {seq} has no camera image with its stamp and sequence"
        assert (cam[1], cam[2], cam[3], fmt) == (seq, w, h, 3)
        same = changed = 0
        for k in range(0, len(px), 3 * 97):  # a sample of the pixels
            a, c = px[k:k + 3], cam[5][k:k + 3]
            if a == c:
                same += 1
                continue
            changed += 1
            shades = [(a[i] - (1 - alpha) * c[i]) / (alpha * tint[i]) for i in range(3)]
            # Rounding to bytes: +-0.5 / (0.6 * tint), the coarsest for red's small tint.
            ok = abs(shades[1] - shades[2]) < 0.015 and abs(shades[0] - shades[2]) < 0.05
            assert ok and 0.2 < shades[2] <= 1.01, (seq, k, a, c, shades)
        assert same > 0, "the whole image covered"
        covered_frames += changed > 0
    # The model grows into view: most frames show some of it.
    assert covered_frames >= 0.5 * len(augs), (covered_frames, len(augs))
    # The report shows one frame.
    assert summary["files"]["augmented"] == str(out / "augmented.png")
    assert (out / "augmented.png").read_bytes().startswith(b"\x89PNG")
    html = (out / "report.html").read_text()
    assert "Augmented live image" in html and "data:image/png;base64," in html


def test_zero_fifo_drops_and_latencies(demo):
    _, summary, _ = demo
    rows = {r["stream"]: r for r in summary["streams"]}
    assert set(rows) == set(STREAMS)
    for name, kind in STREAMS.items():
        r = rows[name]
        assert r["kind"] == kind
        assert r["fifo_drops"] == 0 and r["drops"] == 0, r
        assert r["entries"] > 0
        assert abs(r["rate_hz"] - r["nominal_hz"]) <= 0.02 * r["nominal_hz"], r
        assert 0 < r["latency_p50_ms"] <= r["latency_p99_ms"], r
    # Range and pose streams are consumed by the surface app with the fifo pattern.
    for name in ("lsp", "stereo", "tracker"):
        assert rows[name]["latency_from"] == "surface (fifo)", rows[name]
    assert rows["rgb"]["latency_from"] == "view (latest)"
    assert all(n == 0 for n in summary["restarts"].values()), summary["restarts"]
    assert all(e == "ok" for e in summary["exits"].values()), summary["exits"]


def test_stamp_errors_within_the_sync_targets(demo):
    _, summary, _ = demo
    for r in summary["streams"]:
        limit = STAMP_P99_US[r["sync"]]
        assert r["stamp_err_p99_us"] is not None and r["stamp_err_p99_us"] <= limit, r


def test_no_segments_are_left(demo):
    _, summary, _ = demo
    left = list(pathlib.Path("/dev/shm").glob(f"syncscan.{summary['prefix']}.*"))
    assert left == []


@needs_browser
def test_report_passes_the_browser_check(demo):
    out, summary, _ = demo
    html = (out / "report.html").read_text()
    for stream in STREAMS:
        assert stream in html
    severe, fraction, plots = check_report_in_browser(out / "report.html")
    assert severe == [], severe
    assert plots >= 5, plots
    # The model covers part of the view (the table, the object, speckles of the floor).
    assert fraction > 0.03, f"3D preview looks empty: {fraction:.3%} non-background pixels"
