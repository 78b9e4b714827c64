"""`syncscan run PIPELINE.toml`: validation errors name the file, line and field; a killed
application process is restarted (and logged) while the recording of the other streams has no
gap; SIGTERM shuts the run down cleanly with no stale segments; `--in-process` runs the same
pipeline in threads.
"""
import json
import os
import pathlib
import signal
import struct
import subprocess
import time

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"
mcap_reader = pytest.importorskip("mcap.reader")

SMALL = """\
[pipeline]
name = "small"
seconds = 3.0

[[sensors]]
name = "lsp"
driver = "sim_lsp"

[[sensors]]
name = "tracker"
driver = "sim_tracker"

[[apps]]
name = "surface"
node = "surface"
inputs = [
  { topic = "lsp", pattern = "fifo" },
  { topic = "tracker", pattern = "fifo" },
]
"""


def wait_for(what, cond, watchdog=120.0):
    """Polls `cond` until it returns a true value; a watchdog turns a hang into a failure."""
    deadline = time.monotonic() + watchdog
    while True:
        v = cond()
        if v:
            return v
        if time.monotonic() > deadline:
            raise AssertionError(f"watchdog: {what}")
        time.sleep(0.05)


def read_status(path):
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return None


@pytest.mark.parametrize("example", sorted(p.name for p in EXAMPLES.glob("*.toml")))
def test_examples_are_valid(run, example):
    proc = run("run", str(EXAMPLES / example), "--check", "--json")
    doc = json.loads(proc.stdout)
    assert doc["sensors"] and doc["apps"], doc


@pytest.mark.parametrize("old,new,needle,field,message", [
    ('driver = "sim_lsp"', 'drivr = "sim_lsp"', "drivr", "sensors[0].drivr", "unknown field"),
    ('{ topic = "lsp", pattern = "fifo" }', '{ topic = "lps", pattern = "fifo" }', "lps",
     "apps[0].inputs[0].topic", 'no sensor produces "lps"'),
    ('{ topic = "lsp", pattern = "fifo" }', '{ topic = "lsp", pattern = "latest" }', '"latest"',
     "apps[0].inputs[0].pattern", "reads range streams with fifo"),
    ('driver = "sim_lsp"', 'driver = "sim_laser"', "sim_laser", "sensors[0].driver", "no driver"),
    ('driver = "sim_lsp"', 'driver = "sim_lsp"\nparams = { columns = 0 }', "columns", "sensors[0].params", "columns"),
    ('seconds = 3.0', 'seconds = -2.0', "seconds", "pipeline.seconds", "positive"),
    ('node = "surface"', 'node = "mesher"', "mesher", "apps[0].node", "unknown node"),
])
def test_errors_name_file_line_and_field(run, tmp_path, old, new, needle, field, message):
    text = SMALL.replace(old, new)
    assert text != SMALL
    path = tmp_path / "bad.toml"
    path.write_text(text)
    line = next(i for i, l in enumerate(text.splitlines(), 1) if needle in l)
    proc = run("run", str(path), "--check", check=False)
    assert proc.returncode != 0
    assert f"{path}:{line}:" in proc.stderr, proc.stderr
    assert f" {field}: " in proc.stderr, proc.stderr
    assert message in proc.stderr, proc.stderr
    assert "panicked" not in proc.stderr


def test_a_missing_file_is_a_clear_error(run, tmp_path):
    proc = run("run", str(tmp_path / "none.toml"), check=False)
    assert proc.returncode != 0 and "cannot read" in proc.stderr, proc.stderr


def wire_sequences(mcap_path, topic):
    with open(mcap_path, "rb") as f:
        return [struct.unpack_from("<Q", m.data, 16)[0]
                for _, ch, m in mcap_reader.make_reader(f).iter_messages(topics=[topic])]


def test_a_killed_app_is_restarted_and_the_recording_has_no_gap(syncscan_bin, tmp_path):
    out = tmp_path / "run"
    proc = subprocess.Popen([str(syncscan_bin), "run", str(EXAMPLES / "modeller.toml"), "--out", str(out),
                             "--seconds", "8", "--json"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        status = out / "status.json"

        def surface_running():
            st = read_status(status)
            if not st:
                return None
            c = {c["name"]: c for c in st["components"]}.get("surface")
            return c if c and c["state"] == "running" and c["pid"] else None

        victim = wait_for("the surface app runs", surface_running)
        # Let it consume for a while, then kill it hard (a crash, not a stop).
        time.sleep(1.5)
        os.kill(victim["pid"], signal.SIGKILL)

        def restarted():
            st = read_status(status)
            c = {c["name"]: c for c in st["components"]}.get("surface") if st else None
            return c if c and c["restarts"] == 1 and c["state"] == "running" and c["pid"] != victim["pid"] else None

        wait_for("the surface app is restarted", restarted)
        stdout, stderr = proc.communicate(timeout=180)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 0, stderr
    summary = json.loads(stdout)
    st = read_status(out / "status.json")
    surface = {c["name"]: c for c in st["components"]}["surface"]
    assert surface["restarts"] == 1 and len(surface["pids"]) == 2 and surface["pids"][0] == victim["pid"]
    events = [(e["component"], e["event"]) for e in st["events"]]
    assert ("surface", "crashed") in events and ("surface", "restarting") in events, events
    crash = next(e for e in st["events"] if e["component"] == "surface" and e["event"] == "crashed")
    assert crash["detail"] == "signal 9", crash
    assert "restarting" in stderr and "surface" in stderr  # logged
    # The other streams went on: the recording has every entry, with consecutive sequences.
    prefix = summary["prefix"]
    for stream in ("lsp", "stereo", "rgb", "tracker"):
        seqs = wire_sequences(out / "recording.mcap", f"syncscan/{prefix}.{stream}")
        row = next(r for r in summary["streams"] if r["stream"] == stream)
        assert len(seqs) == row["entries"] > 0, (stream, len(seqs), row)
        assert seqs == list(range(seqs[0], seqs[0] + len(seqs))), stream
    # The restarted surface still wrote a model; nothing is left in /dev/shm.
    assert (out / "model.ply").stat().st_size > 0
    assert list(pathlib.Path("/dev/shm").glob(f"syncscan.{prefix}.*")) == []


def test_sigterm_shuts_down_in_order_and_cleans_up(syncscan_bin, tmp_path):
    out = tmp_path / "term"
    proc = subprocess.Popen([str(syncscan_bin), "run", str(EXAMPLES / "modeller.toml"), "--out", str(out),
                             "--seconds", "60"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        status = out / "status.json"

        def all_running():
            st = read_status(status)
            return st if st and st["components"] and all(c["state"] == "running" for c in st["components"]) else None

        st = wait_for("every component runs", all_running)
        prefix = st["prefix"]
        time.sleep(2.0)
        proc.send_signal(signal.SIGTERM)
        _, stderr = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 1 and "interrupted" in stderr, stderr
    st = read_status(out / "status.json")
    assert st["done"]
    stops = [e["component"] for e in st["events"] if e["event"] == "stopping"]
    assert stops == ["surface", "view", "explore", "record", "bridge"], stops
    assert all(c["state"] == "stopped" and c["last_exit"] == "ok" for c in st["components"]), st["components"]
    # Every component flushed its outputs.
    assert (out / "model.ply").stat().st_size > 0
    assert (out / "recording.mcap").stat().st_size > 0
    assert json.loads((out / "summary.json").read_text())["interrupted"] is True
    assert list(pathlib.Path("/dev/shm").glob(f"syncscan.{prefix}.*")) == []


def test_in_process_runs_the_same_pipeline_in_threads(syncscan_bin, tmp_path):
    out = tmp_path / "threads"
    proc = subprocess.run([str(syncscan_bin), "demo", "--seconds", "3", "--in-process", "--out", str(out), "--json"],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    summary = json.loads(proc.stdout)
    st = read_status(out / "status.json")
    assert all(c["pids"] == [0] for c in st["components"]), st["components"]  # threads
    rows = {r["stream"]: r for r in summary["streams"]}
    assert rows["lsp"]["latency_from"] == "surface (fifo)" and rows["lsp"]["fifo_drops"] == 0
    assert (out / "model.ply").stat().st_size > 0 and (out / "recording.mcap").stat().st_size > 0
    assert list(pathlib.Path("/dev/shm").glob(f"syncscan.{summary['prefix']}.*")) == []


def test_a_recording_replayed_as_sensors_feeds_the_apps(syncscan_bin, tmp_path):
    """A pipeline whose sensors are a recording of the demo: the surface app integrates every
    replayed range frame."""
    demo = tmp_path / "demo"
    proc = subprocess.run([str(syncscan_bin), "demo", "--seconds", "3", "--out", str(demo), "--json",
                           "--instance", f"replayed{os.getpid()}"],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    recorded = json.loads(proc.stdout)
    prefix = recorded["prefix"]
    pipeline = tmp_path / "replay.toml"
    pipeline.write_text(f"""
[pipeline]
name = "replayed"

[[sensors]]
name = "{prefix}.lsp"
replay = "demo/recording.mcap"
kind = "range"

[[sensors]]
name = "{prefix}.tracker"
replay = "demo/recording.mcap"
kind = "pose"

[[apps]]
name = "surface"
node = "surface"
inputs = [ {{ topic = "{prefix}.lsp", pattern = "fifo" }}, {{ topic = "{prefix}.tracker", pattern = "fifo" }} ]
""")
    proc = subprocess.run([str(syncscan_bin), "run", str(pipeline), "--out", str(tmp_path / "out"), "--json"],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    summary = json.loads(proc.stdout)
    rows = {r["stream"]: r for r in summary["streams"]}
    lsp = rows[f"{prefix}.lsp"]
    assert lsp["entries"] == 150 and lsp["fifo_drops"] == 0, lsp
    assert lsp["latency_p50_ms"] is None  # stamps of the recorded run's clock
    # ...and so the run takes the recording's tie of that clock to the wall clock: what it
    # records or shows is at the session's original times.
    assert recorded["wall_clock_offset_ns"] is not None
    assert summary["wall_clock_offset_ns"] == recorded["wall_clock_offset_ns"]
    fusion = summary["apps"]["surface"]["fusion"][f"{prefix}.lsp"]
    assert fusion["received"] == 150 and fusion["fused"] >= 148, fusion
    assert (tmp_path / "out" / "model.ply").stat().st_size > 0


def test_remote_channels_between_two_runs(syncscan_bin, tmp_path):
    """Run A publishes its streams over Zenoh (`[[remote]] direction = "out"`, fixed prefix);
    run B reads them (`direction = "in"`) and reconstructs from them."""
    import socket
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    a, b = tmp_path / "a.toml", tmp_path / "b.toml"
    prefix = f"lab{os.getpid()}"
    a.write_text(f"""
[pipeline]
name = "a"
prefix = "{prefix}"
seconds = 5.0
[[sensors]]
name = "lsp"
driver = "sim_lsp"
[[sensors]]
name = "tracker"
driver = "sim_tracker"
[[remote]]
direction = "out"
topics = ["lsp", "tracker"]
listen = ["tcp/127.0.0.1:{port}"]
""")
    b.write_text(f"""
[pipeline]
name = "b"
seconds = 5.0
[[remote]]
direction = "in"
topics = ["{prefix}.lsp", "{prefix}.tracker"]
kinds = ["range", "pose"]
connect = ["tcp/127.0.0.1:{port}"]
[[apps]]
name = "surface"
node = "surface"
inputs = [ {{ topic = "{prefix}.lsp", pattern = "fifo" }}, {{ topic = "{prefix}.tracker", pattern = "fifo" }} ]
""")
    pa = subprocess.Popen([str(syncscan_bin), "run", str(a), "--out", str(tmp_path / "ra"), "--json"],
                          stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        pb = subprocess.run([str(syncscan_bin), "run", str(b), "--out", str(tmp_path / "rb"), "--json"],
                            capture_output=True, text=True, timeout=300)
        out_a, err_a = pa.communicate(timeout=300)
    finally:
        if pa.poll() is None:
            pa.kill()
            pa.wait()
    assert pa.returncode == 0, err_a
    assert pb.returncode == 0, pb.stderr
    sent = {r["stream"]: r for r in json.loads(out_a)["streams"]}
    got = {r["stream"]: r for r in json.loads(pb.stdout)["streams"]}
    lsp = got[f"{prefix}.lsp"]
    # B joined while A ran: it got most of A's stream, and nothing it got was lost.
    assert 0 < lsp["entries"] <= sent["lsp"]["entries"], (lsp, sent["lsp"])
    assert lsp["drops"] == 0 and lsp["fifo_drops"] == 0, lsp
    fusion = json.loads(pb.stdout)["apps"]["surface"]["fusion"][f"{prefix}.lsp"]
    assert fusion["received"] == lsp["entries"] and fusion["fused"] >= lsp["entries"] - 2, fusion


def test_a_killed_bridge_is_restarted_and_resumes_on_the_same_clock(syncscan_bin, tmp_path):
    """The bridge crashes: the restarted one fast-forwards its devices in virtual time to the
    present and goes on publishing into the same buffers; the apps keep their readers."""
    out = tmp_path / "bridge"
    # 15 s: on a loaded machine the components may take most of 8 s to all be running (the run
    # then ended before the bridge could be killed, and the watchdog fired).
    proc = subprocess.Popen([str(syncscan_bin), "run", str(EXAMPLES / "modeller.toml"), "--out", str(out),
                             "--seconds", "15", "--json"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        status = out / "status.json"

        def apps_running():
            st = read_status(status)
            if not st or not st["components"] or not all(c["state"] == "running" for c in st["components"]):
                return None
            return {c["name"]: c for c in st["components"]}["bridge"]

        bridge = wait_for("every component runs", apps_running)
        time.sleep(2.0)
        os.kill(bridge["pid"], signal.SIGKILL)
        stdout, stderr = proc.communicate(timeout=180)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 0, stderr
    summary = json.loads(stdout)
    assert summary["restarts"]["bridge"] == 1 and summary["restarts"]["surface"] == 0, summary["restarts"]
    for r in summary["streams"]:
        # Stamps after the restart are as good as before (no reading read late and misstamped).
        limit = {"h_synced": 1.0, "s_synced": 50.0}[r["sync"]]
        assert r["stamp_err_p99_us"] <= limit, r
        assert r["recorded"] > 0.5 * r["nominal_hz"] * 8, r
    assert list(pathlib.Path("/dev/shm").glob(f"syncscan.{summary['prefix']}.*")) == []


def _scene_distance(p):
    """Distance of a point (odom frame) to the push-broom bag's scene (`tests/data/laserscan/
    make_pushbroom.py`): the ground z = 0, the wall y = 1.5 (z 0..2) and the box
    x 1.2..1.8, y 0.7..1.1, z 0..0.6; returns (distance, which surface)."""
    x, y, z = p
    lo, hi = (1.2, 0.7, 0.0), (1.8, 1.1, 0.6)
    # Distance to the box's surface (outside: to the solid; inside: to the nearest face).
    out = [max(lo[k] - v, 0.0, v - hi[k]) for k, v in enumerate((x, y, z))]
    if any(out):
        box = sum(d * d for d in out) ** 0.5
    else:
        box = min(min(v - lo[k], hi[k] - v) for k, v in enumerate((x, y, z)))
    wall = abs(y - 1.5) if 0.0 <= z <= 2.0 else float("inf")
    return min((abs(z), "ground"), (wall, "wall"), (box, "box"))


def test_the_laserscan_bag_example_meshes_the_scanned_surfaces(run, tmp_path):
    """`examples/rosbag_laserscan.toml` end to end: the LaserScan + tf bag replayed through the
    `rosbag` driver into the surface node gives a mesh of the ground, the wall and the box the
    bag's scans saw (the scene of `make_pushbroom.py`), in the tf chain's odom frame."""
    out = tmp_path / "bagscan"
    proc = run("run", str(EXAMPLES / "rosbag_laserscan.toml"), "--out", str(out), "--json", timeout=300)
    summary = json.loads(proc.stdout)
    rows = {r["stream"]: r for r in summary["streams"]}
    # 10 s of scans at 20 Hz and tf at 50 Hz, all played.
    assert rows["lms"]["entries"] >= 195, rows["lms"]
    assert rows["pose"]["entries"] >= 490, rows["pose"]
    from test_demo import parse_ply
    (nv, verts), (nf, _) = parse_ply(out / "model.ply")
    assert nv > 1000 and nf > 1000, (nv, nf)
    near = [_scene_distance(v) for v in verts]
    close = [w for d, w in near if d < 0.05]
    # The mesh lies on the scanned surfaces (TSDF at 25 mm voxels, 5 mm noise) ...
    assert len(close) >= 0.95 * len(near), f"{len(close)} of {len(near)} sampled vertices within 5 cm"
    # ... and covers each of them.
    # (The box's face toward the robot is 0.6 x 0.6 m of the ~15 m^2 seen.)
    for surface, share in (("ground", 0.2), ("wall", 0.2), ("box", 0.005)):
        assert close.count(surface) >= share * len(near), (surface, {s: close.count(s) for s in set(close)})
    xs = sorted(v[0] for v in verts)
    # The robot drove 3 m along +x.
    assert xs[len(xs) // 50] < 0.5 and xs[-len(xs) // 50] > 2.5, (xs[0], xs[-1])
    assert (out / "report.html").stat().st_size > 0
    assert list(pathlib.Path("/dev/shm").glob(f"syncscan.{summary['prefix']}.*")) == []


def _run_and_kill_surface_after_checkpoint(syncscan_bin, out, damage=None):
    """Runs the modeller, waits for the surface node's first checkpoint, optionally damages it
    (with the node stopped, so it cannot write a fresh one), then kills the node hard. Returns
    (summary, stderr, pid of the killed node)."""
    proc = subprocess.Popen([str(syncscan_bin), "run", str(EXAMPLES / "modeller.toml"), "--out", str(out),
                             "--seconds", "24", "--json"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env={**os.environ, "RUST_LOG": "warn,syncscan_pipeline::nodes::surface=info"})
    try:
        ckpt = out / ".model.ply.checkpoint"
        wait_for("the surface node writes a checkpoint", lambda: ckpt.exists() and ckpt.stat().st_size > 0)
        st = read_status(out / "status.json")
        victim = {c["name"]: c for c in st["components"]}["surface"]
        os.kill(victim["pid"], signal.SIGSTOP)
        if damage:
            damage(ckpt)
        os.kill(victim["pid"], signal.SIGKILL)
        stdout, stderr = proc.communicate(timeout=240)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 0, stderr
    st = read_status(out / "status.json")
    surface = {c["name"]: c for c in st["components"]}["surface"]
    assert surface["restarts"] == 1 and surface["pids"][0] == victim["pid"], surface
    return json.loads(stdout), stderr, victim["pid"]


def test_a_killed_surface_node_continues_the_model_of_its_checkpoint(syncscan_bin, tmp_path):
    """#21: the restarted surface node restores its predecessor's model (what it had integrated
    up to its last checkpoint) instead of starting empty, so the final model holds it."""
    out = tmp_path / "ckpt"
    summary, _, _ = _run_and_kill_surface_after_checkpoint(syncscan_bin, out)
    surface = summary["apps"]["surface"]
    restored = surface["restored_from_checkpoint"]
    assert restored and restored["frames"] > 0 and restored["blocks"] > 0, surface
    # The restored frames are in the model besides the ones the successor integrated itself, and
    # no block of the restored model was lost.
    assert surface["model_frames"] == restored["frames"] + surface["frames"], surface
    assert surface["blocks"] >= restored["blocks"], surface
    log = (out / "logs" / "surface.log").read_text()
    assert "restored the model of the previous surface node" in log, log[-2000:]
    assert (out / "model.ply").stat().st_size > 0
    # A clean stop removes the checkpoint; nothing is left in /dev/shm.
    assert not (out / ".model.ply.checkpoint").exists()
    assert list(pathlib.Path("/dev/shm").glob(f"syncscan.{summary['prefix']}.*")) == []


def test_a_damaged_checkpoint_is_reported_and_the_model_restarts_empty(syncscan_bin, tmp_path):
    """A checkpoint damaged while the node was down is refused with a warning naming the file;
    the successor builds a new model and the run still succeeds."""
    out = tmp_path / "damaged"

    def damage(path):
        data = bytearray(path.read_bytes())
        data[len(data) // 2:len(data) // 2 + 64] = b"\xff" * 64
        path.write_bytes(bytes(data[: len(data) - 7]))

    summary, _, _ = _run_and_kill_surface_after_checkpoint(syncscan_bin, out, damage)
    surface = summary["apps"]["surface"]
    assert surface["restored_from_checkpoint"] is None, surface
    assert surface["model_frames"] == surface["frames"] > 0, surface
    log = (out / "logs" / "surface.log").read_text()
    assert "cannot restore the model" in log and str(out / ".model.ply.checkpoint") in log, log[-2000:]
    assert "panicked" not in log
    assert (out / "model.ply").stat().st_size > 0
