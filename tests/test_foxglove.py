"""Recordings and the live view as Foxglove users see them (issue #24), end to end.

One short run of the simulated 3D-Modeller (surface app, fused points recorded, live view on a
free port) gives a recording and a live server. Checked with other people's readers only: the
`mcap` package (CRCs, order), `mcap-protobuf-support` (the Foxglove schemas) and `websockets`
(the Foxglove WebSocket protocol, as the Foxglove app speaks it):
- the transform tree: every range cloud in its sensor frame, composed through `/tf_static` and
  `/tf` (interpolated at the cloud's stamp) to `world`, lies on the fused points within 1 mm;
- real time: stamps are Unix-epoch ns, within a minute of the wall clock at recording time, and
  the offset is in the MCAP metadata and in `summary.json`;
- MCAP order: log times never decrease (so never within a chunk), chunk CRCs hold;
- a live client that connects 5 s after the start gets every channel advertised, and the
  latched `/tf_static` and `.info` messages when it subscribes; the same with the npm
  `@foxglove/ws-protocol` client (`tests/js`, legacy subprotocol `foxglove.websocket.v1`),
  whose messages decode with the schemas it was advertised;
- `syncscan replay mcap --live` shows the recording's original times, or with `--shift-time`
  the same times moved to the replay's start.
"""
import asyncio
import json
import os
import pathlib
import signal
import socket
import struct
import subprocess
import sys
import time
import base64
import shutil

import pytest

np = pytest.importorskip("numpy")
mcap_reader = pytest.importorskip("mcap.reader")
mcap_stream = pytest.importorskip("mcap.stream_reader")
mcap_records = pytest.importorskip("mcap.records")
protobuf_decoder = pytest.importorskip("mcap_protobuf.decoder")
websockets = pytest.importorskip("websockets")

SECONDS = 9.0
ROOT = pathlib.Path(__file__).resolve().parents[1]
JS_DIR = ROOT / "tests" / "js"

PIPELINE = """
[pipeline]
name = "{name}"
seconds = {seconds}
warmup = 1.0
scene = "object"
motion = "sweep"

[buffers]
slots = 16

[[sensors]]
name = "lsp"
driver = "sim_lsp"
slots = 32

[[sensors]]
name = "stereo"
driver = "sim_stereo"
params = {{ width = 160, height = 120, f = 131.25 }}

[[sensors]]
name = "rgb"
driver = "sim_rgb"

[[sensors]]
name = "tracker"
driver = "sim_tracker"
slots = 64

[[apps]]
name = "surface"
node = "surface"
voxel_mm = 4.0
inputs = [
  {{ topic = "lsp", pattern = "fifo" }},
  {{ topic = "stereo", pattern = "fifo" }},
  {{ topic = "tracker", pattern = "fifo" }},
  {{ topic = "rgb", pattern = "latest" }},
]

[record]
out = "recording.mcap"
fused = true

[live]
addr = "127.0.0.1:{port}"
"""


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


async def live_client(port, subprotocol, listen_s):
    """Connects, subscribes to every advertised channel, collects messages for `listen_s`.

    Returns ({channel id: topic}, {topic: [payload bytes]})."""
    channels, got = {}, {}
    async with websockets.connect(f"ws://127.0.0.1:{port}", subprotocols=[subprotocol],
                                  max_size=None, open_timeout=30) as ws:
        assert ws.subprotocol == subprotocol
        subs, next_sub = {}, 1
        deadline = time.monotonic() + listen_s
        while time.monotonic() < deadline:
            try:
                msg = await asyncio.wait_for(ws.recv(), timeout=max(0.05, deadline - time.monotonic()))
            except asyncio.TimeoutError:
                break
            if isinstance(msg, str):
                doc = json.loads(msg)
                if doc.get("op") == "advertise":
                    new = []
                    for ch in doc["channels"]:
                        channels[ch["id"]] = ch["topic"]
                        subs[next_sub] = ch["topic"]
                        new.append({"id": next_sub, "channelId": ch["id"]})
                        next_sub += 1
                    await ws.send(json.dumps({"op": "subscribe", "subscriptions": new}))
            elif msg[0] == 1:  # messageData: opcode, subscription id u32, log time u64, payload
                sub, = struct.unpack_from("<I", msg, 1)
                got.setdefault(subs.get(sub, "?"), []).append(bytes(msg[13:]))
    return channels, got


def skip(reason):
    """Skips the test, logging the reason where `scripts/test.sh` lists the skips."""
    log = os.environ.get("SYNCSCAN_SKIP_LOG")
    if log:
        test = os.environ.get("PYTEST_CURRENT_TEST", "?").split(" ")[0]
        with open(log, "a", encoding="utf-8") as f:
            f.write(f"pytest {test}: {reason}\n")
    pytest.skip(reason)


def node_client_missing():
    """Why the npm client cannot run (None when it can)."""
    if shutil.which("node") is None:
        return "node is not installed"
    if not (JS_DIR / "node_modules" / "@foxglove" / "ws-protocol").is_dir():
        return "tests/js has no node_modules (run `npm ci --prefix tests/js`)"
    return None


def start_node_client(port, seconds):
    """Starts tests/js/live_client.mjs (the npm @foxglove/ws-protocol client), or None."""
    if node_client_missing():
        return None
    return subprocess.Popen(["node", str(JS_DIR / "live_client.mjs"), f"ws://127.0.0.1:{port}", str(seconds)],
                            cwd=JS_DIR, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


@pytest.fixture(scope="module")
def session(syncscan_bin, tmp_path_factory):
    """Runs the pipeline; two live clients (Python websockets with `foxglove.sdk.v1`, the npm
    client with `foxglove.websocket.v1`) connect 5 s after the start. Returns a dict."""
    root = tmp_path_factory.mktemp("foxglove")
    port = free_port()
    pipeline = root / "fox.toml"
    pipeline.write_text(PIPELINE.format(name=f"test-fox-{os.getpid()}", seconds=SECONDS, port=port))
    out = root / "run"
    wall_before = time.time_ns()
    proc = subprocess.Popen([str(syncscan_bin), "run", str(pipeline), "--out", str(out), "--json"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    node = None
    try:
        time.sleep(5.0)
        assert proc.poll() is None, proc.stderr.read()
        node = start_node_client(port, 2.5)
        live = asyncio.run(live_client(port, "foxglove.sdk.v1", 2.0))
        node_out = node.communicate(timeout=120) if node is not None else None
        stdout, stderr = proc.communicate(timeout=240)
    finally:
        for p in (proc, node):
            if p is not None and p.poll() is None:
                p.kill()
                p.wait()
    assert proc.returncode == 0, stderr
    if node_out is not None:
        assert node.returncode == 0, f"npm client failed: {node_out[1]}\n{node_out[0][:2000]}"
        node_doc = json.loads(node_out[0])
    else:
        node_doc = node_client_missing()
    return {"summary": json.loads(stdout), "mcap": out / "recording.mcap", "live": live, "node": node_doc,
            "wall_before": wall_before, "wall_after": time.time_ns()}


def decoded_messages(path):
    """[(topic, schema name, log time, decoded)] of every Foxglove (protobuf) channel, and
    [(topic, log time, data)] of every raw channel, in file order."""
    fox, raw = [], []
    with open(path, "rb") as f:
        reader = mcap_reader.make_reader(f, decoder_factories=[protobuf_decoder.DecoderFactory()])
        for schema, channel, message in reader.iter_messages(log_time_order=False):
            if channel.message_encoding == "protobuf":
                continue
            raw.append((channel.topic, message.log_time, message.data))
        f.seek(0)
        reader = mcap_reader.make_reader(f, decoder_factories=[protobuf_decoder.DecoderFactory()])
        topics = sorted({c.topic for c in reader.get_summary().channels.values()
                         if c.message_encoding == "protobuf"})
        for schema, channel, message, decoded in reader.iter_decoded_messages(
                topics=topics, log_time_order=False):
            fox.append((channel.topic, schema.name, message.log_time, decoded))
    return fox, raw


def stamp_ns(ts):
    return ts.seconds * 1_000_000_000 + ts.nanos


def quat_matrix(q):
    x, y, z, w = q.x, q.y, q.z, q.w
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def transform(tf):
    m = np.eye(4)
    m[:3, :3] = quat_matrix(tf.rotation)
    m[:3, 3] = [tf.translation.x, tf.translation.y, tf.translation.z]
    return m


def slerp(q0, q1, a):
    q0, q1 = np.array(q0, float), np.array(q1, float)
    d = float(np.dot(q0, q1))
    if d < 0:
        q1, d = -q1, -d
    if d > 0.9995:
        q = q0 + a * (q1 - q0)
        return q / np.linalg.norm(q)
    th = np.arccos(d)
    return (np.sin((1 - a) * th) * q0 + np.sin(a * th) * q1) / np.sin(th)


def interpolate(track, t):
    """world_T_local at t from [(stamp, FrameTransform)] sorted by stamp (None outside)."""
    stamps = [s for s, _ in track]
    i = int(np.searchsorted(stamps, t))
    if i < len(track) and stamps[i] == t:
        return transform(track[i][1])
    if i == 0 or i == len(track):
        return None
    (s0, a), (s1, b) = track[i - 1], track[i]
    f = (t - s0) / (s1 - s0)
    q = slerp([a.rotation.x, a.rotation.y, a.rotation.z, a.rotation.w],
              [b.rotation.x, b.rotation.y, b.rotation.z, b.rotation.w], f)
    m = np.eye(4)
    m[:3, :3] = quat_matrix(type("Q", (), dict(zip("xyzw", q)))())
    ta = np.array([a.translation.x, a.translation.y, a.translation.z])
    tb = np.array([b.translation.x, b.translation.y, b.translation.z])
    m[:3, 3] = ta + f * (tb - ta)
    return m


def cloud_points(cloud):
    assert cloud.point_stride == 12 and [f.name for f in cloud.fields] == ["x", "y", "z"]
    return np.frombuffer(cloud.data, dtype="<f4").reshape(-1, 3).astype(np.float64)


def wire_header(data):
    """(type, sensor id, stamp) of a syncscan wire message."""
    magic, _version, msg_type, sensor_id = struct.unpack_from("<4sHHI", data, 0)
    assert magic == b"SSCN"
    stamp, = struct.unpack_from("<q", data, 24)
    return msg_type, sensor_id, stamp


def sensor_info_id_name(data):
    """(id, name) of a SensorInfo message (see syncscan_core::wire::sensor_info)."""
    msg_type, sensor_id, _ = wire_header(data)
    assert msg_type == 1
    return sensor_id


def test_clouds_composed_through_the_transform_tree_lie_on_the_fused_points(session):
    fox, raw = decoded_messages(session["mcap"])
    prefix = session["summary"]["prefix"]
    statics = [d for t, _, _, d in fox if t == "/tf_static"]
    assert statics, "no /tf_static"
    static = {(tf.parent_frame_id, tf.child_frame_id): transform(tf) for tf in statics[-1].transforms}
    assert {c for _, c in static} == {"lsp", "stereo", "rgb"}, static.keys()
    assert {p for p, _ in static} == {"tracker"}
    track = sorted(((stamp_ns(tf.timestamp), tf) for t, _, _, d in fox if t == "/tf" for tf in d.transforms),
                   key=lambda x: x[0])
    assert track and all(tf.parent_frame_id == "world" and tf.child_frame_id == "tracker" for _, tf in track)
    offset = session["summary"]["wall_clock_offset_ns"]
    # The sensor ids of the range streams, from their descriptions.
    ids = {}
    for topic, _, data in raw:
        if topic.endswith(".info") and topic != f"syncscan/{prefix}.surface.points.info":
            ids[sensor_info_id_name(data)] = topic[len(f"syncscan/{prefix}."):-len(".info")]
    fused = {}
    for topic, _, data in raw:
        if topic == f"syncscan/{prefix}.surface.points":
            msg_type, sensor_id, stamp = wire_header(data)
            assert msg_type == 5
            count, = struct.unpack_from("<I", data, 48)
            pts = np.frombuffer(data, dtype="<f4", count=count * 3, offset=80).reshape(-1, 3)
            fused[(ids[sensor_id], stamp + offset)] = pts.astype(np.float64)
    assert len(fused) > 20, len(fused)
    checked = {"lsp": 0, "stereo": 0}
    worst = 0.0
    for topic, schema, _, cloud in fox:
        sensor = topic[len(f"/{prefix}."):]
        if schema != "foxglove.PointCloud" or sensor not in checked:
            continue
        assert cloud.frame_id == sensor
        t = stamp_ns(cloud.timestamp)
        want = fused.get((sensor, t))
        if want is None:
            continue  # not fused (too early for the pose track, or dropped by the app)
        world_t_local = interpolate(track, t)
        assert world_t_local is not None
        m = world_t_local @ static[("tracker", sensor)]
        pts = cloud_points(cloud)
        got = pts @ m[:3, :3].T + m[:3, 3]
        assert got.shape == want.shape, (sensor, got.shape, want.shape)
        err = float(np.max(np.linalg.norm(got - want, axis=1))) if len(got) else 0.0
        worst = max(worst, err)
        checked[sensor] += 1
    print(f"transform tree: {checked} clouds, largest distance {worst * 1e3:.4f} mm", file=sys.stderr)
    assert checked["lsp"] > 10 and checked["stereo"] > 2, checked
    assert worst < 1e-3, f"largest distance to the fused points: {worst * 1e3:.3f} mm"


def test_stamps_are_unix_epoch_within_a_minute_of_the_wall_clock(session):
    fox, _ = decoded_messages(session["mcap"])
    lo, hi = session["wall_before"] - 60_000_000_000, session["wall_after"] + 60_000_000_000
    stamps = [stamp_ns(d.timestamp) for t, s, _, d in fox if s in ("foxglove.PointCloud", "foxglove.RawImage")]
    stamps += [stamp_ns(tf.timestamp) for t, _, _, d in fox if t in ("/tf", "/tf_static") for tf in d.transforms]
    assert len(stamps) > 100
    assert all(lo <= s <= hi for s in stamps), (min(stamps), max(stamps), lo, hi)
    log_times = [lt for _, _, lt, _ in fox]
    assert all(lo <= t <= hi for t in log_times)
    offset = session["summary"]["wall_clock_offset_ns"]
    assert lo <= offset <= hi
    with open(session["mcap"], "rb") as f:
        meta = {m.name: m.metadata for m in mcap_reader.make_reader(f).iter_metadata()}
    assert meta["syncscan"]["wall_clock_offset_ns"] == str(offset)
    assert meta["syncscan"]["wall_clock_source"] == "run"


def test_log_times_never_decrease_and_chunk_crcs_hold(session):
    chunks = messages = 0
    with open(session["mcap"], "rb") as f:
        last = 0
        # validate_crcs: every chunk's (and the data section's) CRC is checked.
        for record in mcap_stream.StreamReader(f, validate_crcs=True, emit_chunks=True).records:
            if isinstance(record, mcap_records.Chunk):
                chunks += 1
                assert record.compression == "zstd"
                inner_last = 0
                for inner in mcap_stream.breakup_chunk(record, validate_crc=True):
                    if isinstance(inner, mcap_records.Message):
                        assert inner.log_time >= inner_last, "log time decreases within a chunk"
                        assert inner.log_time >= last, "log time decreases from one chunk to the next"
                        inner_last = last = inner.log_time
                        messages += 1
    assert chunks > 1 and messages > 100


def test_the_raw_channels_have_a_schema(session):
    with open(session["mcap"], "rb") as f:
        summary = mcap_reader.make_reader(f).get_summary()
    raw = [c for c in summary.channels.values() if c.message_encoding == "syncscan-wire-v1"]
    assert raw
    for c in raw:
        s = summary.schemas[c.schema_id]
        assert (s.name, s.encoding) == ("syncscan.wire.v1", "syncscan-wire-v1")
        assert b"SSCN" in s.data


def test_a_late_live_client_gets_every_channel_and_the_latched_messages(session):
    channels, got = session["live"]
    fox, raw = decoded_messages(session["mcap"])
    recorded_topics = {t for t, _, _, _ in fox}
    prefix = session["summary"]["prefix"]
    topics = set(channels.values())
    # Every Foxglove channel of the recording was advertised; raw data channels are off.
    assert recorded_topics <= topics, recorded_topics - topics
    assert not any(t.startswith("syncscan/") and not t.endswith(".info") for t in topics), topics
    infos = {t for t, _, _ in raw if t.endswith(".info")}
    assert {f"syncscan/{prefix}.{s}.info" for s in ("lsp", "stereo", "rgb", "tracker")} <= infos
    with open(session["mcap"], "rb") as f:
        recorded = {}
        for _, channel, message in mcap_reader.make_reader(f).iter_messages(topics=sorted(infos) + ["/tf_static"]):
            recorded.setdefault(channel.topic, []).append(message.data)
    for t in sorted(infos) + ["/tf_static"]:
        assert t in got, f"{t}: nothing delivered to the client that joined after 5 s"
        assert got[t][0] == recorded[t][-1], t


TINY = """
[pipeline]
name = "{name}"
seconds = {seconds}

[[sensors]]
name = "tracker"
driver = "sim_tracker"

[record]
out = "recording.mcap"
"""


def channel_topics(path):
    with open(path, "rb") as f:
        return sorted(c.topic for c in mcap_reader.make_reader(f).get_summary().channels.values())


def test_two_runs_have_the_same_names_and_a_concurrent_one_needs_an_instance(syncscan_bin, tmp_path):
    name = f"test-names-{os.getpid()}"
    short, long = tmp_path / "short.toml", tmp_path / "long.toml"
    short.write_text(TINY.format(name=name, seconds=1.0))
    long.write_text(TINY.format(name=name, seconds=30.0))
    topics = []
    for k in range(2):
        proc = subprocess.run([str(syncscan_bin), "run", str(short), "--out", str(tmp_path / f"r{k}"), "--json"],
                              capture_output=True, text=True, timeout=120)
        assert proc.returncode == 0, proc.stderr
        assert json.loads(proc.stdout)["prefix"] == name
        topics.append(channel_topics(tmp_path / f"r{k}" / "recording.mcap"))
    assert topics[0] == topics[1]
    assert f"syncscan/{name}.tracker" in topics[0] and f"/{name}.tracker" in topics[0], topics[0]
    # While one runs, a second run of the same pipeline is refused; with an instance name it runs.
    first = subprocess.Popen([str(syncscan_bin), "run", str(long), "--out", str(tmp_path / "held")],
                             stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 60
        while not os.path.exists(f"/dev/shm/syncscan.{name}.tracker"):
            assert first.poll() is None and time.monotonic() < deadline, "watchdog: the first run never started"
            time.sleep(0.05)
        again = subprocess.run([str(syncscan_bin), "run", str(short), "--out", str(tmp_path / "again")],
                               capture_output=True, text=True, timeout=120)
        assert again.returncode != 0
        assert f'pipeline "{name}" is already running' in again.stderr and "--instance" in again.stderr, again.stderr
        assert "panicked" not in again.stderr
        other = subprocess.run([str(syncscan_bin), "run", str(short), "--out", str(tmp_path / "other"),
                                "--instance", "b", "--json"], capture_output=True, text=True, timeout=120)
        assert other.returncode == 0, other.stderr
        assert json.loads(other.stdout)["prefix"] == f"{name}-b"
    finally:
        first.send_signal(signal.SIGINT)
        try:
            first.wait(timeout=60)
        except subprocess.TimeoutExpired:
            first.kill()
            first.wait()
    assert not list(pathlib.Path("/dev/shm").glob(f"syncscan.{name}*"))


def protobuf_decoder_for(schema_name, schema_b64):
    """A decoder for a channel the live view advertised (protobuf, FileDescriptorSet base64)."""
    schema = mcap_records.Schema(id=1, name=schema_name, encoding="protobuf", data=base64.b64decode(schema_b64))
    return protobuf_decoder.DecoderFactory().decoder_for("protobuf", schema)


def test_the_npm_ws_protocol_client_gets_every_channel_and_decodes_them(session):
    doc = session["node"]
    if isinstance(doc, str):
        skip(doc)
    assert doc["errors"] == [], doc["errors"]
    assert doc["subprotocol"] == "foxglove.websocket.v1"
    assert doc["serverInfo"]["name"] == "syncscan"
    fox, raw = decoded_messages(session["mcap"])
    prefix = session["summary"]["prefix"]
    advertised = {c["topic"]: c for c in doc["channels"]}
    # Every Foxglove channel of the recording was advertised and subscribed to.
    assert {t for t, _, _, _ in fox} <= set(advertised), {t for t, _, _, _ in fox} - set(advertised)
    # The latched messages reached a client that joined 5 s after the start.
    infos = {f"syncscan/{prefix}.{s}.info" for s in ("lsp", "stereo", "rgb", "tracker")}
    with open(session["mcap"], "rb") as f:
        recorded = {}
        for _, channel, message in mcap_reader.make_reader(f).iter_messages(topics=sorted(infos) + ["/tf_static"]):
            recorded.setdefault(channel.topic, []).append(message.data)
    for t in sorted(infos) + ["/tf_static"]:
        assert t in doc["topics"], f"{t}: nothing delivered to the npm client"
        assert base64.b64decode(doc["topics"][t]["messages"][0]) == recorded[t][-1], t
    # The streams flowed, and each decodes with the schema it was advertised with.
    lo, hi = session["wall_before"], session["wall_after"] + 60_000_000_000
    decoded_topics = 0
    for topic, ch in advertised.items():
        if ch["encoding"] != "protobuf" or topic not in doc["topics"]:
            continue
        got = doc["topics"][topic]
        msg = protobuf_decoder_for(ch["schemaName"], ch["schema"])(base64.b64decode(got["messages"][0]))
        assert type(msg).DESCRIPTOR.full_name == ch["schemaName"]
        if ch["schemaName"] in ("foxglove.PointCloud", "foxglove.RawImage"):
            assert lo - 60_000_000_000 <= stamp_ns(msg.timestamp) <= hi, (topic, msg.timestamp)
        assert lo <= int(got["firstLogTime"]) <= hi
        decoded_topics += 1
    for t in (f"/{prefix}.lsp", f"/{prefix}.stereo", f"/{prefix}.rgb", "/tf"):
        assert doc["topics"].get(t, {}).get("count", 0) > 0, f"{t}: no messages in 2.5 s"
    assert decoded_topics >= 6, decoded_topics


def replay_live(syncscan_bin, mcap, shift, tag):
    """Replays `mcap` with a live view; a websockets client listens. Returns (json doc,
    {topic: [decoded protobuf message]}, wall ns before the replay)."""
    port = free_port()
    args = [str(syncscan_bin), "replay", "mcap", str(mcap), "--rate", "4", "--start-delay", "1.5",
            "--linger", "1", "--prefix", f"test-rp{tag}-{os.getpid()}-", f"--live=127.0.0.1:{port}", "--json"]
    if shift:
        args.append("--shift-time")
    wall = time.time_ns()
    proc = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 60
        while True:
            assert proc.poll() is None, proc.stderr.read()
            assert time.monotonic() < deadline, "watchdog: the replay's live view never listened"
            try:
                socket.create_connection(("127.0.0.1", port), timeout=1).close()
                break
            except OSError:
                time.sleep(0.05)
        channels, got = asyncio.run(live_client(port, "foxglove.sdk.v1", 4.5))
        stdout, stderr = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 0, stderr
    with open(mcap, "rb") as f:
        summary = mcap_reader.make_reader(f).get_summary()
    schemas = {c.topic: summary.schemas[c.schema_id] for c in summary.channels.values()
               if c.message_encoding == "protobuf"}
    decoded = {}
    for topic, payloads in got.items():
        if topic in schemas:
            dec = protobuf_decoder.DecoderFactory().decoder_for("protobuf", schemas[topic])
            decoded[topic] = [dec(p) for p in payloads]
    return json.loads(stdout), decoded, wall


def test_a_replay_keeps_the_original_times_unless_asked_to_shift_them(syncscan_bin, session):
    fox, _ = decoded_messages(session["mcap"])
    prefix = session["summary"]["prefix"]
    cloud_topic = f"/{prefix}.lsp"
    recorded = {stamp_ns(d.timestamp) for t, _, _, d in fox if t == cloud_topic}
    recorded_tf = {stamp_ns(tf.timestamp) for t, _, _, d in fox if t == "/tf" for tf in d.transforms}
    offset = session["summary"]["wall_clock_offset_ns"]

    doc, got, _ = replay_live(syncscan_bin, session["mcap"], False, "k")
    assert (doc["wall_clock_offset_ns"], doc["wall_clock_source"], doc["time_shift_ns"]) == (offset, "metadata", 0)
    stamps = [stamp_ns(m.timestamp) for m in got.get(cloud_topic, [])]
    assert len(stamps) > 5, got.keys()
    assert set(stamps) <= recorded, "a replayed cloud's stamp is not one of the recording's"
    tf = [stamp_ns(t.timestamp) for m in got["/tf"] for t in m.transforms]
    assert tf and set(tf) <= recorded_tf

    doc, got, wall = replay_live(syncscan_bin, session["mcap"], True, "s")
    shift = doc["time_shift_ns"]
    # The recording is older than this replay: its first arrival moves to the replay's start.
    assert shift >= wall - session["wall_after"] > 0, (shift, wall, session["wall_after"])
    stamps = [stamp_ns(m.timestamp) for m in got.get(cloud_topic, [])]
    assert len(stamps) > 5
    assert {s - shift for s in stamps} <= recorded, "shifted stamps are not the recording's plus one shift"
    now = time.time_ns()
    assert all(wall - 5_000_000_000 <= s <= now + 60_000_000_000 for s in stamps)
