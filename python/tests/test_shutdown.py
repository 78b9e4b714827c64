"""The last one out removes a closed segment, in every shutdown order: the writer first, the
reader first, the writer killed, the reader killed (the other side in another process), and
both orders within one process."""

import os
import signal
import subprocess
import sys
import time

import pytest

import syncscan

WRITER = """
import sys, syncscan
topic, n, hold = sys.argv[1], int(sys.argv[2]), sys.argv[3] == "hold"
w = syncscan.Writer(topic, slots=16, capacity=256)   # more slots than entries: none overwritten
print("READY", flush=True)
sys.stdin.readline()                       # the test opened its reader
for i in range(n):
    w.publish(syncscan.synthetic_fill(64, i + 1), stamp_ns=i)
print("PUBLISHED", flush=True)
if hold:
    sys.stdin.readline()                   # killed here
w.close()
print("CLOSED", flush=True)
"""

READER = """
import sys, syncscan
topic, n = sys.argv[1], int(sys.argv[2])
r = syncscan.FifoReader(topic)
print("OPENED", flush=True)
for _ in range(n):
    e = r.next(60.0)
    assert e is not None
    e.release()
if sys.argv[3] == "hold":
    print("HOLDING", flush=True)
    sys.stdin.readline()                   # killed here
r.close()
print("CLOSED", flush=True)
"""


class Child:
    """A Python helper process speaking line by line; killed at the end if still running."""

    def __init__(self, code, *args):
        self.p = subprocess.Popen([sys.executable, "-c", code, *map(str, args)], stdin=subprocess.PIPE,
                                  stdout=subprocess.PIPE, text=True)

    def expect(self, word):
        line = self.p.stdout.readline().strip()
        assert line == word, f"child said {line!r}, expected {word!r} (exit {self.p.poll()})"

    def send(self):
        self.p.stdin.write("\n")
        self.p.stdin.flush()

    def kill(self):
        self.p.send_signal(signal.SIGKILL)
        self.p.wait(60)

    def finish(self):
        assert self.p.wait(60) == 0

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        if self.p.poll() is None:
            self.kill()


def exists(topic):
    return os.path.exists(syncscan.segment_path(topic))


def test_writer_closing_first_then_the_reader(topic):
    with Child(WRITER, topic, 5, "run") as w:
        w.expect("READY")
        r = syncscan.FifoReader(topic)
        w.send()
        w.expect("PUBLISHED")
        w.expect("CLOSED")
        w.finish()
        assert [e.seq for e in r] == [1, 2, 3, 4, 5]  # iteration ends once the writer closed
        assert r.writer_status.state == "closed"
        assert exists(topic), "a reader is still attached"
        r.close()
    assert not exists(topic), "the last reader out must remove the closed segment"


def test_reader_closing_first_then_the_writer(topic):
    w = syncscan.Writer(topic, slots=4, capacity=256)
    with Child(READER, topic, 3, "run") as r:
        r.expect("OPENED")
        for i in range(3):
            w.publish(syncscan.synthetic_fill(64, i + 1))
        r.expect("CLOSED")
        r.finish()
    assert exists(topic)
    w.close()
    assert not exists(topic), "the writer closing last must remove the segment"


def test_killed_writer_then_the_reader(topic):
    with Child(WRITER, topic, 2, "hold") as w:
        w.expect("READY")
        r = syncscan.SyncReader(topic)
        w.send()
        w.expect("PUBLISHED")
        w.kill()
    deadline = time.monotonic() + 30  # the kill is seen through the writer's pid: a watchdog
    while r.writer_status.state != "dead":
        assert time.monotonic() < deadline, f"writer still {r.writer_status}"
        time.sleep(0.01)
    with pytest.raises(syncscan.RecvError):
        for _ in range(10):  # the entries published, then the dead writer
            r.next(5.0)
    assert exists(topic)
    r.close()
    assert not exists(topic), "the last reader out must remove a dead writer's segment"


def test_killed_reader_then_the_writer(topic):
    w = syncscan.Writer(topic, slots=4, capacity=256)
    with Child(READER, topic, 1, "hold") as r:
        r.expect("OPENED")
        w.publish(syncscan.synthetic_fill(64, 1))
        r.expect("HOLDING")
        r.kill()
    w.publish(syncscan.synthetic_fill(64, 2))
    w.close()
    assert not exists(topic), "a killed reader must not keep the segment"


@pytest.mark.parametrize("writer_first", [True, False])
def test_both_in_one_process(topic, writer_first):
    w = syncscan.Writer(topic, slots=4, capacity=256)
    r = syncscan.LatestReader(topic)
    first, second = (w, r) if writer_first else (r, w)
    first.close()
    assert exists(topic)
    second.close()
    assert not exists(topic)
