"""`syncscan bridge ros out` seen by implementations others wrote: the Python `eclipse-zenoh`
(the same Zenoh version as syncscan's) receives the liveliness tokens, keys, attachments and
payloads, `rosbags` decodes the CDR payloads and computes the RIHS01 type hashes, and `xxhash`
recomputes the GIDs (rmw_zenoh: XXH3-128 of the entity's token, low then high 64 bits, little
endian). The expected names come from rmw_zenoh's `docs/design.md`, not from syncscan.

The stream is real data: a VLP-16 capture (`velodyne/` of the test data) replayed by
`syncscan drive`.
"""
import collections
import json
import os
import pathlib
import signal
import socket
import struct
import subprocess
import threading
import time

import pytest

zenoh = pytest.importorskip("zenoh")
zenoh_ext = pytest.importorskip("zenoh.ext")
xxhash = pytest.importorskip("xxhash")
typesys = pytest.importorskip("rosbags.typesys")

PCAP = "velodyne/mrpt_sample_velodyne_vlp16_gps.pcap"
TYPESTORE = typesys.get_typestore(typesys.Stores.ROS2_JAZZY)


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def peer_config(listen=None, connect=None):
    conf = zenoh.Config()
    conf.insert_json5("mode", '"peer"')
    conf.insert_json5("scouting/multicast/enabled", "false")
    conf.insert_json5("listen/endpoints", json.dumps([listen] if listen else []))
    if connect:
        conf.insert_json5("connect/endpoints", json.dumps([connect]))
    return conf


def dds(ros_type):
    pkg, kind, name = ros_type.split("/")
    return f"{pkg}::{kind}::dds_::{name}_"


def wait_for(cond, seconds, what):
    end = time.time() + seconds
    while time.time() < end:
        if cond():
            return
        time.sleep(0.05)
    raise AssertionError(f"timed out waiting for {what}")


def clean_segments(prefix):
    for p in pathlib.Path("/dev/shm").glob(f"syncscan.{prefix}*"):
        try:
            p.unlink()
        except OSError:
            pass


def test_bridge_ros_out_read_by_eclipse_zenoh_and_rosbags(syncscan_bin, test_data):
    pcap = test_data(PCAP)
    port = free_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    prefix = f"test-roslive-{os.getpid()}"
    lock = threading.Lock()
    tokens = set()  # live now
    seen = set()  # ever declared
    samples = collections.defaultdict(list)

    def on_token(s):
        with lock:
            if s.kind == zenoh.SampleKind.PUT:
                tokens.add(str(s.key_expr))
                seen.add(str(s.key_expr))
            else:
                tokens.discard(str(s.key_expr))

    def on_data(s):
        att = s.attachment.to_bytes() if s.attachment is not None else None
        with lock:
            samples[str(s.key_expr)].append((s.payload.to_bytes(), att))

    session = zenoh.open(peer_config(listen=endpoint))
    bridge = None
    try:
        liv = session.liveliness().declare_subscriber("@ros2_lv/0/**", on_token, history=True)
        sub = session.declare_subscriber("0/**", on_data)
        bridge = subprocess.Popen(
            [str(syncscan_bin), "bridge", "ros", "out", "--connect", endpoint, "--node", "scanner",
             f"{prefix}.velodyne:/lidar", "--json"],
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        wait_for(lambda: any(t.endswith("/NN/%/%/scanner") for t in tokens), 30, "the node token")
        drive = subprocess.run(
            [str(syncscan_bin), "drive", "velodyne", "--capture", str(pcap), "--prefix", prefix,
             "--name", "velodyne", "--json"],
            capture_output=True, text=True, timeout=300)
        assert drive.returncode == 0, drive.stderr
        cloud_hash = TYPESTORE.hash_rihs01("sensor_msgs/msg/PointCloud2")
        tf_hash = TYPESTORE.hash_rihs01("tf2_msgs/msg/TFMessage")
        cloud_key = f"0/lidar/{dds('sensor_msgs/msg/PointCloud2')}/{cloud_hash}"
        static_key = f"0/tf_static/{dds('tf2_msgs/msg/TFMessage')}/{tf_hash}"
        wait_for(lambda: samples.get(cloud_key), 30, f"a sample on {cloud_key}")
        time.sleep(1.0)
        bridge.send_signal(signal.SIGINT)
        out, err = bridge.communicate(timeout=60)
        assert bridge.returncode == 0, err
        report = json.loads(out)
        time.sleep(0.5)
        with lock:
            got = {k: list(v) for k, v in samples.items()}
            toks = set(seen)
            live_after_exit = set(tokens)
        liv.undeclare()
        sub.undeclare()
    finally:
        if bridge is not None and bridge.poll() is None:
            bridge.kill()
            bridge.wait()
        session.close()
        clean_segments(prefix)

    zid = report["zid"]
    # Tokens: the node and each publisher, names mangled, QoS strings as rmw_zenoh writes them
    # (rmw_zenoh's default profile: reliable, volatile, keep last 42).
    node_token = f"@ros2_lv/0/{zid}/0/0/NN/%/%/scanner"
    assert node_token in toks, toks
    # The bridge undeclared every token of its session when it exited.
    assert not [t for t in live_after_exit if f"/{zid}/" in t], live_after_exit
    by_topic = {}
    for t in toks:
        parts = t.split("/")
        if len(parts) == 13 and parts[5] == "MP":
            assert parts[:4] == ["@ros2_lv", "0", zid, "0"], t
            by_topic[parts[9].replace("%", "/")] = (t, parts)
    cloud_token, parts = by_topic["/lidar"]
    assert parts[10] == dds("sensor_msgs/msg/PointCloud2") and parts[11] == cloud_hash, cloud_token
    assert parts[12] == "::,10:,:,:,,", cloud_token
    static_token, parts = by_topic["/tf_static"]
    assert parts[10] == dds("tf2_msgs/msg/TFMessage") and parts[11] == tf_hash
    assert parts[12] == ":1:,1:,:,:,,", static_token  # transient local, depth 1

    # The --json report.
    rows = {r["ros_name"]: r for r in report["topics"]}
    assert rows["/lidar"]["key"] == cloud_key and rows["/lidar"]["type"] == "sensor_msgs/msg/PointCloud2"
    assert rows["/lidar"]["topic"] == f"{prefix}.velodyne"
    assert rows["/tf_static"]["key"] == static_key

    # Every published cloud arrived, with rmw_zenoh's attachment.
    clouds = got[cloud_key]
    assert len(clouds) == rows["/lidar"]["published"] > 0
    gid = xxhash.xxh3_128_intdigest(cloud_token.encode()).to_bytes(16, "little")
    now = time.time_ns()
    for i, (payload, att) in enumerate(clouds):
        assert att is not None and len(att) == 33
        seq, ts, n = struct.unpack_from("<qqB", att)
        assert (seq, n) == (i + 1, 16)
        assert abs(now - ts) < 600e9
        assert att[17:] == gid
        assert payload[:4] == b"\x00\x01\x00\x00"  # CDR little endian
        msg = TYPESTORE.deserialize_cdr(payload, "sensor_msgs/msg/PointCloud2")
        assert [f.name for f in msg.fields] == ["x", "y", "z"]
        assert msg.point_step == 12 and msg.height == 1
        assert len(msg.data) == msg.width * 12 and msg.width > 0
        assert msg.header.frame_id
        stamp = msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec
        assert abs(now - stamp) < 600e9

    # /tf_static names the lidar's frame under world.
    static = got[static_key]
    assert len(static) == rows["/tf_static"]["published"] >= 1
    tf = TYPESTORE.deserialize_cdr(static[-1][0], "tf2_msgs/msg/TFMessage")
    assert [t.child_frame_id for t in tf.transforms] == [msg.header.frame_id]
    assert tf.transforms[0].header.frame_id == "world"
    static_gid = xxhash.xxh3_128_intdigest(static_token.encode()).to_bytes(16, "little")
    assert static[-1][1][17:] == static_gid


def test_tf_static_reaches_a_late_joiner(syncscan_bin, test_data):
    """A subscriber that joins after /tf_static was published gets it (advanced publisher's
    cache, queried by zenoh-ext's advanced subscriber, as rmw_zenoh's transient-local
    subscriptions do)."""
    pcap = test_data(PCAP)
    port = free_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    prefix = f"test-roslate-{os.getpid()}"
    router = zenoh.open(peer_config(listen=endpoint))
    bridge = None
    late = None
    try:
        bridge = subprocess.Popen(
            [str(syncscan_bin), "bridge", "ros", "out", "--connect", endpoint, f"{prefix}.velodyne:/lidar",
             "--json"],
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        # The bridge is up (its node token) before the capture plays, with its timing (a fast
        # replay can end before the bridge has attached to the stream).
        nodes = []
        liv = router.liveliness().declare_subscriber(
            "@ros2_lv/0/**", lambda s: nodes.append(str(s.key_expr)), history=True)
        wait_for(lambda: any("/NN/" in t for t in nodes), 30, "the node token")
        liv.undeclare()
        drive = subprocess.run(
            [str(syncscan_bin), "drive", "velodyne", "--capture", str(pcap), "--prefix", prefix,
             "--name", "velodyne", "--json"],
            capture_output=True, text=True, timeout=300)
        assert drive.returncode == 0, drive.stderr
        time.sleep(2.0)
        # Joins now, after the capture ended.
        late = zenoh.open(peer_config(connect=endpoint))
        got = []
        tf_hash = TYPESTORE.hash_rihs01("tf2_msgs/msg/TFMessage")
        key = f"0/tf_static/{dds('tf2_msgs/msg/TFMessage')}/{tf_hash}"
        sub = zenoh_ext.declare_advanced_subscriber(
            late, key, lambda s: got.append(s.payload.to_bytes()),
            history=zenoh_ext.HistoryConfig(detect_late_publishers=True))
        try:
            wait_for(lambda: got, 20, "the cached /tf_static")
        except AssertionError:
            bridge.send_signal(signal.SIGINT)
            out, err = bridge.communicate(timeout=60)
            raise AssertionError(f"no cached /tf_static; the bridge reported {out} {err[-2000:]}")
        tf = TYPESTORE.deserialize_cdr(got[0], "tf2_msgs/msg/TFMessage")
        assert len(tf.transforms) == 1 and tf.transforms[0].header.frame_id == "world"
        sub.undeclare()
        bridge.send_signal(signal.SIGINT)
        out, err = bridge.communicate(timeout=60)
        assert bridge.returncode == 0, err
    finally:
        if bridge is not None and bridge.poll() is None:
            bridge.kill()
            bridge.wait()
        if late is not None:
            late.close()
        router.close()
        clean_segments(prefix)


def rmw_attachment(seq, ts, gid):
    """rmw_zenoh's attachment: sequence number, source timestamp (i64 LE each), the GID's
    length (16) and the GID."""
    return struct.pack("<qqB", seq, ts, 16) + gid


def test_python_publisher_through_bridge_ros_in_and_out(syncscan_bin):
    """An rmw_zenoh publisher written here (eclipse-zenoh: tokens, keys, attachments; rosbags:
    CDR payloads and type hashes) feeds `bridge ros in`; its streams are published again by
    `bridge ros out` and decoded by rosbags: sensor_msgs/Imu and NavSatFix keep every field,
    PointCloud2 keeps its points and intensities. A cloud larger than the stream's slots
    (`--max-points`) is dropped whole and counted as `too_large`, never truncated."""
    T = TYPESTORE.types
    Time, Header = T["builtin_interfaces/msg/Time"], T["std_msgs/msg/Header"]
    Quat, Vec3 = T["geometry_msgs/msg/Quaternion"], T["geometry_msgs/msg/Vector3"]
    PointField = T["sensor_msgs/msg/PointField"]
    np = pytest.importorskip("numpy")
    port = free_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    prefix = f"test-rosecho-{os.getpid()}"
    lock = threading.Lock()
    tokens = set()
    echoes = collections.defaultdict(list)
    topics = {
        "/py_imu": "sensor_msgs/msg/Imu",
        "/py_fix": "sensor_msgs/msg/NavSatFix",
        "/py_cloud": "sensor_msgs/msg/PointCloud2",
    }

    base_ns = time.time_ns()  # the publisher's clock is this machine's

    def header(k, frame):
        ns = base_ns + k * 50_000_000
        return Header(stamp=Time(sec=ns // 10**9, nanosec=ns % 10**9), frame_id=frame)

    def imu(k):
        return T["sensor_msgs/msg/Imu"](
            header=header(k, "imu_link"), orientation=Quat(x=0.0, y=0.0, z=0.6, w=0.8),
            orientation_covariance=np.full(9, 0.01), angular_velocity=Vec3(x=float(k), y=0.5, z=0.25),
            angular_velocity_covariance=np.arange(9, dtype=np.float64),
            linear_acceleration=Vec3(x=0.125, y=-0.5, z=9.81),
            linear_acceleration_covariance=np.full(9, 0.03))

    def fix(k):
        return T["sensor_msgs/msg/NavSatFix"](
            header=header(k, "gps_link"), status=T["sensor_msgs/msg/NavSatStatus"](status=1, service=5),
            latitude=48.1 + k * 1e-6, longitude=11.5, altitude=520.25,
            position_covariance=np.array([0.5, 0, 0, 0, 0.5, 0, 0, 0, 2.0]), position_covariance_type=2)

    def cloud(k, n):
        pts = np.array([[k, i, 1.5, 10.0 + i] for i in range(n)], dtype="<f4")
        fields = [PointField(name=c, offset=4 * i, datatype=7, count=1) for i, c in enumerate("xyz")]
        fields.append(PointField(name="intensity", offset=12, datatype=7, count=1))
        return T["sensor_msgs/msg/PointCloud2"](
            header=header(k, "lidar_link"), height=1, width=n, fields=fields, is_bigendian=False,
            point_step=16, row_step=16 * n, data=np.frombuffer(pts.tobytes(), dtype=np.uint8), is_dense=True)

    def on_token(s):
        with lock:
            (tokens.add if s.kind == zenoh.SampleKind.PUT else tokens.discard)(str(s.key_expr))

    def on_echo(s):
        name = str(s.key_expr).split("/")[1]
        if name.startswith("echo_"):
            with lock:
                echoes[name].append(s.payload.to_bytes())

    session = zenoh.open(peer_config(listen=endpoint))
    procs = []
    try:
        zid = str(session.info.zid())
        liv = session.liveliness().declare_subscriber("@ros2_lv/0/**", on_token, history=True)
        echo_sub = session.declare_subscriber("0/**", on_echo)
        held = [session.liveliness().declare_token(f"@ros2_lv/0/{zid}/0/0/NN/%/%/py_talker")]
        pubs = {}
        for i, (topic, ty) in enumerate(topics.items()):
            h = TYPESTORE.hash_rihs01(ty)
            token = f"@ros2_lv/0/{zid}/0/{i + 1}/MP/%/%/py_talker/{topic.replace('/', '%')}/{dds(ty)}/{h}/::,10:,:,:,,"
            held.append(session.liveliness().declare_token(token))
            gid = xxhash.xxh3_128_intdigest(token.encode()).to_bytes(16, "little")
            pubs[topic] = (session.declare_publisher(f"0{topic}/{dds(ty)}/{h}"), gid, ty)
        seqs = collections.Counter()

        def send(topic, msg):
            pub, gid, ty = pubs[topic]
            seqs[topic] += 1
            pub.put(bytes(TYPESTORE.serialize_cdr(msg, ty)),
                    attachment=rmw_attachment(seqs[topic], time.time_ns(), gid))

        bridge_in = subprocess.Popen(
            [str(syncscan_bin), "bridge", "ros", "in", "--connect", endpoint, "--node", "in_bridge",
             "--max-points", "4", "--json", f"/py_imu={prefix}.imu", f"/py_fix={prefix}.fix",
             f"/py_cloud={prefix}.cloud"],
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        procs.append(bridge_in)
        bridge_out = subprocess.Popen(
            [str(syncscan_bin), "bridge", "ros", "out", "--connect", endpoint, "--node", "out_bridge",
             "--epoch-ns", "0", "--json", f"{prefix}.imu:/echo_imu", f"{prefix}.fix:/echo_fix",
             f"{prefix}.cloud:/echo_cloud"],
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        procs.append(bridge_out)
        # bridge ros in subscribes (its MS tokens) once it has seen the publishers' types (and
        # to /tf_static from the start).
        wait_for(lambda: sum("/MS/" in t and "/in_bridge/" in t and "/%tf_static/" not in t for t in tokens) == 3,
                 30, "bridge ros in's subscriptions")
        sent_clouds = []
        k = 0
        end = time.time() + 60
        while True:
            with lock:
                n = {t: len(echoes[t]) for t in ("echo_imu", "echo_fix", "echo_cloud")}
            if min(n.values()) >= 5 and k >= 12:
                break
            assert time.time() < end, f"echoes after 60 s: {n}"
            send("/py_imu", imu(k))
            send("/py_fix", fix(k))
            # Clouds of 1..4 points fit the slots (--max-points 4); entry 10 has 10 points.
            size = 10 if k == 10 else k % 4 + 1
            send("/py_cloud", cloud(k, size))
            sent_clouds.append(size)
            k += 1
            time.sleep(0.05)
        time.sleep(1.0)
        reports = []
        for p in procs:
            p.send_signal(signal.SIGINT)
            out, err = p.communicate(timeout=60)
            assert p.returncode == 0, err
            reports.append(json.loads(out))
        liv.undeclare()
        echo_sub.undeclare()
        for t in held:
            t.undeclare()
    finally:
        for p in procs:
            if p.poll() is None:
                p.kill()
                p.wait()
        session.close()
        clean_segments(prefix)

    rin, rout = reports
    by_in = {t["ros_topic"]: t for t in rin["topics"]}
    for topic, ty in topics.items():
        t = by_in[topic]
        assert t["type"] == ty and t["received"] == seqs[topic] and t["gaps"] == 0, t
    assert by_in["/py_imu"]["published"] == seqs["/py_imu"] and not by_in["/py_imu"]["rejected"]
    assert by_in["/py_fix"]["published"] == seqs["/py_fix"] and not by_in["/py_fix"]["rejected"]
    c = by_in["/py_cloud"]
    assert c["rejected"] == {"too_large": 1}, c
    assert c["published"] == seqs["/py_cloud"] - 1
    assert "10 points" in c["last_error"] and "4 points" in c["last_error"], c["last_error"]

    # Every echo is a message that was sent, decoded by rosbags, each field as sent.
    imus = [TYPESTORE.deserialize_cdr(b, "sensor_msgs/msg/Imu") for b in echoes["echo_imu"]]
    for m in imus:
        k = int(m.angular_velocity.x)
        want = imu(k)
        assert m.header.frame_id == "imu_link"
        stamp = m.header.stamp.sec * 10**9 + m.header.stamp.nanosec
        want_ns = want.header.stamp.sec * 10**9 + want.header.stamp.nanosec
        assert abs(stamp - want_ns) < 10**9  # through the sync layer's clock correction
        o = m.orientation
        assert (o.x, o.y, o.z, o.w) == (0.0, 0.0, 0.6, 0.8)
        assert list(m.orientation_covariance) == list(want.orientation_covariance)
        assert list(m.angular_velocity_covariance) == list(range(9))
        a = m.linear_acceleration
        assert (a.x, a.y, a.z) == (0.125, -0.5, 9.81)
        assert list(m.linear_acceleration_covariance) == list(want.linear_acceleration_covariance)
    assert len({int(m.angular_velocity.x) for m in imus}) == len(imus) >= 5
    fixes = [TYPESTORE.deserialize_cdr(b, "sensor_msgs/msg/NavSatFix") for b in echoes["echo_fix"]]
    for m in fixes:
        k = round((m.latitude - 48.1) / 1e-6)
        want = fix(k)
        assert m.header.frame_id == "gps_link"
        assert (m.status.status, m.status.service) == (1, 5)
        assert (m.latitude, m.longitude, m.altitude) == (want.latitude, 11.5, 520.25)
        assert list(m.position_covariance) == list(want.position_covariance)
        assert m.position_covariance_type == 2
    assert len(fixes) >= 5
    clouds = [TYPESTORE.deserialize_cdr(b, "sensor_msgs/msg/PointCloud2") for b in echoes["echo_cloud"]]
    for m in clouds:
        assert [f.name for f in m.fields] == ["x", "y", "z", "intensity"] and m.point_step == 16
        pts = np.frombuffer(bytes(m.data), dtype="<f4").reshape(-1, 4)
        k = int(pts[0, 0])
        assert k != 10 and m.width == sent_clouds[k], (k, m.width)  # never a truncated cloud
        assert pts.tolist() == [[k, i, 1.5, 10.0 + i] for i in range(m.width)]
        assert m.header.frame_id == "world"
    assert len(clouds) >= 5
    out_rows = {t["ros_name"]: t for t in rout["topics"]}
    assert out_rows["/echo_imu"]["type"] == "sensor_msgs/msg/Imu"
    assert out_rows["/echo_fix"]["type"] == "sensor_msgs/msg/NavSatFix"
    assert out_rows["/echo_imu"]["key"] == f"0/echo_imu/{dds('sensor_msgs/msg/Imu')}/{TYPESTORE.hash_rihs01('sensor_msgs/msg/Imu')}"
    assert out_rows["/echo_imu"]["published"] == len(imus)


def test_late_bridge_ros_in_gets_tf_static_from_a_transient_local_publisher(syncscan_bin):
    """A static transform broadcaster written here (eclipse-zenoh's advanced publisher with a
    cache of 1, its MP token transient local as rmw_zenoh declares a tf2 static broadcaster;
    rosbags: the CDR) publishes /tf_static once, *before* `bridge ros in` starts. The bridge,
    joining late, gets it from the cache (rmw_zenoh's transient-local subscription): the IMU
    stream it makes is mounted at base_link_T_imu_link composed from the two static links, the
    report names base_link as the mounting's parent, and `bridge ros out`, republishing the
    stream, puts that mounting on its own /tf_static (decoded by rosbags)."""
    T = TYPESTORE.types
    Time, Header = T["builtin_interfaces/msg/Time"], T["std_msgs/msg/Header"]
    Quat, Vec3 = T["geometry_msgs/msg/Quaternion"], T["geometry_msgs/msg/Vector3"]
    np = pytest.importorskip("numpy")
    port = free_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    prefix = f"test-rostfs-{os.getpid()}"
    lock = threading.Lock()
    tokens = set()
    statics = []
    echoed_imus = []
    now_ns = time.time_ns()

    def stamp(ns):
        return Time(sec=ns // 10**9, nanosec=ns % 10**9)

    def link(parent, child, t, q):
        return T["geometry_msgs/msg/TransformStamped"](
            header=Header(stamp=stamp(now_ns), frame_id=parent), child_frame_id=child,
            transform=T["geometry_msgs/msg/Transform"](
                translation=Vec3(x=t[0], y=t[1], z=t[2]), rotation=Quat(x=q[0], y=q[1], z=q[2], w=q[3])))

    # base_link -> mast (1 m up), mast -> imu_link (0.5 m forward, turned about z).
    tf_static = T["tf2_msgs/msg/TFMessage"](transforms=[
        link("base_link", "mast", (0.0, 0.0, 1.0), (0.0, 0.0, 0.0, 1.0)),
        link("mast", "imu_link", (0.5, 0.0, 0.0), (0.0, 0.0, 0.6, 0.8)),
    ])

    def imu(k):
        return T["sensor_msgs/msg/Imu"](
            header=Header(stamp=stamp(now_ns + k * 50_000_000), frame_id="imu_link"),
            orientation=Quat(x=0.0, y=0.0, z=0.0, w=1.0), orientation_covariance=np.zeros(9),
            angular_velocity=Vec3(x=float(k), y=0.0, z=0.0), angular_velocity_covariance=np.zeros(9),
            linear_acceleration=Vec3(x=0.0, y=0.0, z=9.81), linear_acceleration_covariance=np.zeros(9))

    def on_token(s):
        with lock:
            (tokens.add if s.kind == zenoh.SampleKind.PUT else tokens.discard)(str(s.key_expr))

    tf_type, imu_type = "tf2_msgs/msg/TFMessage", "sensor_msgs/msg/Imu"
    tf_hash, imu_hash = TYPESTORE.hash_rihs01(tf_type), TYPESTORE.hash_rihs01(imu_type)

    def on_echo(s):
        key = str(s.key_expr)
        with lock:
            if key == f"1/tf_static/{dds(tf_type)}/{tf_hash}":
                statics.append(s.payload.to_bytes())
            elif key.startswith("1/echo_imu/"):
                echoed_imus.append(s.payload.to_bytes())

    session = zenoh.open(peer_config(listen=endpoint))
    procs = []
    held = []
    try:
        zid = str(session.info.zid())
        liv = session.liveliness().declare_subscriber("@ros2_lv/0/**", on_token, history=True)
        held.append(session.liveliness().declare_token(f"@ros2_lv/0/{zid}/0/0/NN/%/%/py_static"))
        # rmw_zenoh's tf2 static broadcaster: reliable, transient local, keep last 1.
        tf_token = (f"@ros2_lv/0/{zid}/0/1/MP/%/%/py_static/%tf_static/{dds(tf_type)}/{tf_hash}"
                    "/:1:,1:,:,:,,")
        imu_token = f"@ros2_lv/0/{zid}/0/2/MP/%/%/py_static/%py_imu/{dds(imu_type)}/{imu_hash}/::,10:,:,:,,"
        held += [session.liveliness().declare_token(t) for t in (tf_token, imu_token)]
        tf_gid = xxhash.xxh3_128_intdigest(tf_token.encode()).to_bytes(16, "little")
        imu_gid = xxhash.xxh3_128_intdigest(imu_token.encode()).to_bytes(16, "little")
        tf_pub = zenoh_ext.declare_advanced_publisher(
            session, f"0/tf_static/{dds(tf_type)}/{tf_hash}", cache=zenoh_ext.CacheConfig(max_samples=1),
            publisher_detection=True, sample_miss_detection=zenoh_ext.MissDetectionConfig(sporadic_heartbeat=0.5))
        imu_pub = session.declare_publisher(f"0/py_imu/{dds(imu_type)}/{imu_hash}")
        tf_pub.put(bytes(TYPESTORE.serialize_cdr(tf_static, tf_type)),
                   attachment=rmw_attachment(1, time.time_ns(), tf_gid))
        # bridge ros out publishes on domain 1, so that bridge ros in (domain 0) does not take
        # its /tf_static (world -> imu_link) as a newer claim on imu_link's parent.
        echo_sub = session.declare_subscriber("1/**", on_echo)
        time.sleep(0.5)
        # Joins after /tf_static was published.
        bridge_in = subprocess.Popen(
            [str(syncscan_bin), "bridge", "ros", "in", "--connect", endpoint, "--node", "in_bridge", "--json",
             f"/py_imu={prefix}.imu"],
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        procs.append(bridge_in)
        bridge_out = subprocess.Popen(
            [str(syncscan_bin), "bridge", "ros", "out", "--connect", endpoint, "--node", "out_bridge",
             "--domain", "1", "--epoch-ns", "0", "--json", f"{prefix}.imu:/echo_imu"],
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        procs.append(bridge_out)
        wait_for(lambda: sum("/MS/" in t and "/in_bridge/" in t for t in tokens) == 2, 30,
                 "bridge ros in's subscriptions of /tf_static and /py_imu")
        ms_static = [t for t in tokens if "/MS/" in t and "/in_bridge/%tf_static/" in t]
        k = 0
        end = time.time() + 60
        while True:
            with lock:
                done = len(echoed_imus) >= 3 and any(
                    "imu_link" in [t.child_frame_id for t in TYPESTORE.deserialize_cdr(b, tf_type).transforms]
                    for b in statics)
            if done:
                break
            assert time.time() < end, f"after 60 s: {len(echoed_imus)} echoed imus, {len(statics)} /tf_static"
            k += 1
            imu_pub.put(bytes(TYPESTORE.serialize_cdr(imu(k), imu_type)),
                        attachment=rmw_attachment(k, time.time_ns(), imu_gid))
            time.sleep(0.05)
        reports = []
        for p in procs:
            p.send_signal(signal.SIGINT)
            out, err = p.communicate(timeout=60)
            assert p.returncode == 0, err
            reports.append(json.loads(out))
        liv.undeclare()
        echo_sub.undeclare()
        tf_pub.undeclare()
        imu_pub.undeclare()
    finally:
        for t in held:
            t.undeclare()
        for p in procs:
            if p.poll() is None:
                p.kill()
                p.wait()
        session.close()
        clean_segments(prefix)

    rin, _ = reports
    # The subscription is transient local as tf2's static listener's (depth 100).
    assert len(ms_static) == 1 and ms_static[0].endswith("/:1:,100:,:,:,,"), ms_static
    tfs = rin["tf_static"]
    assert tfs["type"] == tf_type and tfs["received"] == tfs["published"] >= 1, tfs
    assert not tfs["rejected"] and tfs["gaps"] == 0, tfs
    imu_row = rin["topics"][0]
    assert imu_row["mount_parent"] == "base_link" and not imu_row["rejected"], imu_row
    # bridge ros out's /tf_static (its parent is world: no pose stream) mounts imu_link where
    # base_link_T_mast * mast_T_imu_link puts it.
    mounts = []
    for b in statics:
        for t in TYPESTORE.deserialize_cdr(b, tf_type).transforms:
            if t.child_frame_id == "imu_link":
                mounts.append(t)
    m = mounts[-1]
    assert m.header.frame_id == "world"
    tr, q = m.transform.translation, m.transform.rotation
    assert np.allclose([tr.x, tr.y, tr.z], [0.5, 0.0, 1.0], atol=1e-9), tr
    # q and -q are the same rotation.
    assert min(np.abs(np.array([q.x, q.y, q.z, q.w]) - s * np.array([0.0, 0.0, 0.6, 0.8])).max()
               for s in (1, -1)) < 1e-9, q
