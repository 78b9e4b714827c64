"""`syncscan decode velodyne --json` against `velodyne-decoder` 3.1.0 (PyPI), run in the test.

The real captures (tests/data/velodyne, BSD-3) are re-encoded into more cases than the stored
references cover: dual return (synthesized from the real VLP-16 packets: return-mode byte 0x39,
each block pair sharing its azimuth, the strongest block a copy of the last with some returns
moved or dropped), last return, the `--model` override of a wrong product byte (early VLP-16
firmware sends the HDL-32E code 0x21), cut angles, and VLP-32C / Puck Hi-Res packets (the real
HDL-32E / VLP-16 packets with those product bytes). Each case is written as a pcap, decoded by
both, and compared per scan: points and count_per_ring exactly, the range sum (as the sum of the
points' norms) and sum_xyz_mm within 1 mm per 1,000 points.
"""
import json
import pathlib
import re
import struct
import subprocess

import pytest

vd = pytest.importorskip("velodyne_decoder", reason="velodyne-decoder (tests/requirements.txt) is not installed")
np = pytest.importorskip("numpy")

DATA = pathlib.Path(__file__).resolve().parent / "data" / "velodyne"
VLP16 = DATA / "mrpt_sample_velodyne_vlp16_gps.pcap"
HDL32 = DATA / "mrpt_sample_velodyne_hdl32.pcap"
MODELS = {"VLP16": vd.Model.VLP16, "HDL32E": vd.Model.HDL32E, "VLP32C": vd.Model.VLP32C, "PuckHiRes": vd.Model.PuckHiRes}
RINGS = {"VLP16": 16, "HDL32E": 32, "VLP32C": 32, "PuckHiRes": 16}


def read_packets(path):
    """(host time s, payload) of every UDP datagram of a capture, as velodyne-decoder reads them."""
    return [(float(t), bytes(d)) for t, d in vd.util.iter_pcap(str(path))]


def ip_checksum(h):
    s = sum(struct.unpack("!10H", h))
    s = (s & 0xFFFF) + (s >> 16)
    s = (s & 0xFFFF) + (s >> 16)
    return (~s) & 0xFFFF


def write_pcap(path, packets):
    """A classic pcap (Ethernet, IPv4, UDP to 2368 or 8308 by length) of (time, payload)."""
    out = [struct.pack("<IHHiIII", 0xA1B2C3D4, 2, 4, 0, 0, 65535, 1)]
    for t, p in packets:
        port = 8308 if len(p) == 512 else 2368
        udp = struct.pack("!HHHH", port, port, 8 + len(p), 0) + p
        ip = struct.pack("!BBHHHBBH4s4s", 0x45, 0, 20 + len(udp), 0, 0, 64, 17, 0, bytes([192, 168, 1, 201]), bytes([255] * 4))
        ip = ip[:10] + struct.pack("!H", ip_checksum(ip)) + ip[12:]
        frame = b"\xff" * 6 + b"\x60\x76\x88\x00\x00\x01" + b"\x08\x00" + ip + udp
        sec = int(t)
        out.append(struct.pack("<IIII", sec, int(round((t - sec) * 1e6)), len(frame), len(frame)) + frame)
    path.write_bytes(b"".join(out))


def zero_offset_calibration(model):
    """The bundled calibration with vert_offset_correction 0 (the manual's formula, as ours)."""
    txt = vd.Calibration.default_calibs[MODELS[model]].to_string()
    txt = re.sub(r"vert_offset_correction: [-0-9.e]+", "vert_offset_correction: 0", txt)
    return vd.Calibration.from_string(txt)


def reference(path, model, cut_angle=None):
    kw = dict(model=MODELS[model], min_range=0.1, max_range=200.0, calibration=zero_offset_calibration(model))
    if cut_angle is not None:
        kw["cut_angle"] = cut_angle
    scans = []
    for _, pc in vd.read_pcap(str(path), config=vd.Config(**kw), as_pcl_structs=True):
        xyz = [pc[k].astype(np.float64) for k in "xyz"]
        scans.append({
            "points": int(len(pc)),
            "norm_sum_mm": float(np.sqrt(sum(c * c for c in xyz)).sum() * 1000.0),
            "sum_xyz_mm": [float(c.sum() * 1000.0) for c in xyz],
            "count_per_ring": np.bincount(pc["ring"].astype(int), minlength=RINGS[model]).tolist(),
            "return_types": sorted(set(int(x) for x in pc["return_type"])),
        })
    return scans


def ours(run, path, *args):
    return json.loads(run("decode", "velodyne", str(path), *args, "--json").stdout)


def compare(o, ref, what):
    assert len(o["scans"]) == len(ref), f"{what}: {len(o['scans'])} scans, reference {len(ref)}"
    for i, (s, r) in enumerate(zip(o["scans"], ref)):
        ctx = f"{what} scan {i}"
        assert s["points"] == r["points"], ctx
        assert s["count_per_ring"] == r["count_per_ring"], ctx
        tol = max(1.0, r["points"] / 1000.0)
        assert abs(s["range_sum_mm"] - r["norm_sum_mm"]) <= tol + 1, (ctx, s["range_sum_mm"], r["norm_sum_mm"])
        for k in range(3):
            assert abs(s["sum_xyz_mm"][k] - r["sum_xyz_mm"][k]) <= tol, (ctx, k, s["sum_xyz_mm"], r["sum_xyz_mm"])


def patched(packets, fn):
    return [(t, fn(bytearray(p)) if len(p) == 1206 else p) for t, p in packets]


def dual(p):
    """A dual-return packet from a strongest-return one (see the module docs)."""
    p[1204] = 0x39
    for k in range(0, 12, 2):
        a, b = k * 100, (k + 1) * 100
        p[b + 2:b + 4] = p[a + 2:a + 4]
        for j in range(32):
            o = 4 + 3 * j
            d = struct.unpack_from("<H", p, a + o)[0]
            if j % 5 == 1:
                d = 0  # no strongest return
            elif j % 3 == 0 and d:
                d = min(d + 37 * (j + 1), 65535)  # a different strongest return
            struct.pack_into("<H", p, b + o, d)
            p[b + o + 2] = (p[a + o + 2] + 11) % 256
    return bytes(p)


def product(code, mode=None):
    def f(p):
        p[1205] = code
        if mode is not None:
            p[1204] = mode
        return bytes(p)
    return f


def test_the_stored_reference_cases_are_reproduced(run):
    compare(ours(run, VLP16), reference(VLP16, "VLP16"), "vlp16")
    compare(ours(run, HDL32), reference(HDL32, "HDL32E"), "hdl32e")


@pytest.mark.parametrize("cut", [0.0, 90.0, 180.5, 359.0])
def test_cut_angles(run, cut):
    compare(ours(run, VLP16, "--cut-angle", str(cut)), reference(VLP16, "VLP16", cut), f"vlp16 cut {cut}")
    compare(ours(run, HDL32, "--cut-angle", str(cut)), reference(HDL32, "HDL32E", cut), f"hdl32e cut {cut}")


def test_dual_return(run, tmp_path):
    f = tmp_path / "vlp16_dual.pcap"
    write_pcap(f, patched(read_packets(VLP16), dual))
    o = ours(run, f)
    assert o["return_mode"] == "dual"
    ref = reference(f, "VLP16")
    # The synthesized pairs hold equal, differing and missing strongest returns.
    assert {1, 2, 3} <= set(sum((r["return_types"] for r in ref), []))
    compare(o, ref, "vlp16 dual")
    compare(ours(run, f, "--cut-angle", "45"), reference(f, "VLP16", 45.0), "vlp16 dual cut 45")


def test_last_return(run, tmp_path):
    f = tmp_path / "hdl32_last.pcap"
    write_pcap(f, patched(read_packets(HDL32), product(0x21, 0x38)))
    o = ours(run, f)
    assert o["return_mode"] == "last"
    compare(o, reference(f, "HDL32E"), "hdl32e last")


def test_model_override_of_a_wrong_product_byte(run, tmp_path):
    # Early VLP-16 firmware: VLP-16 packets that say HDL-32E.
    f = tmp_path / "vlp16_as_0x21.pcap"
    write_pcap(f, patched(read_packets(VLP16), product(0x21)))
    o = ours(run, f, "--model", "VLP16")
    assert o["model"] == "VLP16"
    compare(o, reference(VLP16, "VLP16"), "vlp16 sent as 0x21, --model VLP16")
    # Without the override the byte is believed, as velodyne-decoder believes it.
    o = ours(run, f)
    assert o["model"] == "HDL32E"
    compare(o, reference(f, "HDL32E"), "vlp16 sent as 0x21")


@pytest.mark.parametrize("source,code,model", [(HDL32, 0x28, "VLP32C"), (VLP16, 0x24, "PuckHiRes")])
def test_other_models_from_their_product_byte(run, tmp_path, source, code, model):
    f = tmp_path / f"{model}.pcap"
    write_pcap(f, patched(read_packets(source), product(code)))
    o = ours(run, f)
    assert o["model"] == model
    compare(o, reference(f, model), model)
    compare(ours(run, f, "--cut-angle", "0"), reference(f, model, 0.0), f"{model} cut 0")


def test_position_packets(run):
    o = ours(run, VLP16)
    tele = [vd.TelemetryPacket(p) for _, p in read_packets(VLP16) if len(p) == 512]
    pos = o["position_packets"]
    assert pos["count"] == len(tele) == 57
    assert pos["pps_locked"] == sum(str(t.pps_status) == "PpsStatus.LOCKED" for t in tele)
    assert pos["first_nmea"] == tele[0].nmea_sentence.strip()
    assert pos["first_usec_toh"] == tele[0].usec_since_toh
    lon, lat, _ = tele[0].gps_position
    assert abs(pos["first_fix"]["longitude_deg"] - lon) < 1e-9
    assert abs(pos["first_fix"]["latitude_deg"] - lat) < 1e-9


def test_garbage_position_packets_are_reported_and_skipped(run, tmp_path):
    pk = read_packets(VLP16)
    bad = []
    for t, p in pk:
        if len(p) == 512:
            q = bytearray(p)
            q[0xCE + 7:0xCE + 12] = b"\x01zz#!"
            bad.append((t, bytes(q)))
        bad.append((t, p))
    f = tmp_path / "garbage_nmea.pcap"
    write_pcap(f, bad)
    proc = run("decode", "velodyne", str(f), "--json")
    o = json.loads(proc.stdout)
    assert o["rejected"] == 57
    assert o["position_packets"]["count"] == 57
    assert "NMEA" in proc.stderr
    compare(o, reference(VLP16, "VLP16"), "vlp16 with garbage position packets")
