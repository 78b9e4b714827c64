"""`syncscan.export` and `syncscan.rosbag_play`: the wrappers against the binary's `rosbag`
commands, on a recording the demo makes here. Skipped (with the reason) without the binary, or
when the binary has no `rosbag play` yet."""

import glob
import os
import pathlib
import subprocess

import pytest

import syncscan
from test_crossproc import BIN, needs_bin


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    out = tmp_path_factory.mktemp("demo")
    syncscan.run_cli(["demo", "--seconds", "2", "--out", out], binary=BIN, timeout=600)
    path = out / "recording.mcap"
    assert path.is_file()
    return path


def _has_command(*words):
    proc = subprocess.run([BIN, *words, "--help"], capture_output=True, text=True)
    return proc.returncode == 0


def test_argument_errors_need_no_binary(tmp_path):
    with pytest.raises(ValueError, match="not both"):
        syncscan.rosbag_play(tmp_path / "x.bag", rate=2.0, fast=True)
    with pytest.raises(ValueError, match="positive"):
        syncscan.rosbag_play(tmp_path / "x.bag", rate=0.0)
    with pytest.raises(ValueError, match="at least one"):
        syncscan.export([], tmp_path / "bag")


@needs_bin
def test_export_writes_a_bag_and_returns_the_cli_document(recording, tmp_path):
    out = tmp_path / "bag"
    doc = syncscan.export(recording, out, binary=BIN, timeout=600)
    assert pathlib.Path(doc["out_dir"]) == out
    assert (out / "metadata.yaml").is_file()
    assert pathlib.Path(doc["storage_file"]).is_file()
    topics = {t["topic"]: t for t in doc["topics"]}
    for t in ["/lsp", "/stereo", "/rgb/image", "/rgb/camera_info", "/tracker", "/tf", "/tf_static"]:
        assert t in topics and topics[t]["messages"] > 0, t
    assert topics["/lsp"]["type"] == "sensor_msgs/msg/PointCloud2"
    assert doc["skipped"] == sum(doc["skipped_by_reason"].values())
    # The metadata lists the same counts.
    text = (out / "metadata.yaml").read_text()
    for t, v in topics.items():
        assert f"name: {t}\n" in text
    assert f"message_count: {doc['messages']}\n" in text
    # A second export into the now non-empty directory fails with the tool's message.
    with pytest.raises(syncscan.CliError, match="not empty"):
        syncscan.export(recording, out, binary=BIN, timeout=600)


@needs_bin
def test_rosbag_play_of_an_exported_bag(recording, tmp_path):
    if not _has_command("rosbag", "play"):
        pytest.skip("this syncscan binary has no `rosbag play` command")
    out = tmp_path / "bag"
    exported = {t["topic"]: t["messages"] for t in syncscan.export(recording, out, binary=BIN)["topics"]}
    prefix = f"pytest-rosbag-{os.getpid()}."
    try:
        doc = syncscan.rosbag_play(out, topics={"/tracker": "tracker"}, prefix=prefix, fast=True, binary=BIN,
                                   timeout=600)
        rows = [s for s in doc["streams"] if s["topic"] == "/tracker"]
        assert len(rows) == 1 and rows[0]["messages"] == exported["/tracker"]
        assert rows[0]["published"] == exported["/tracker"]
    finally:
        for seg in glob.glob(f"/dev/shm/syncscan.{prefix}*"):
            os.unlink(seg)
