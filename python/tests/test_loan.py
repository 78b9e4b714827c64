"""In-place loans: `with writer.loan() as buf:` fills a slot without a copy and publishes it."""

import ctypes
import gc

import numpy as np
import pytest

import syncscan
from test_shm import data_pointer, mapped_ranges


def test_loan_publishes_in_place(topic):
    with syncscan.Writer(topic, slots=4, capacity=4096) as writer:
        reader = syncscan.FifoReader(topic)
        ranges = np.arange(12, dtype=np.float32).reshape(3, 4)
        loan = writer.loan(ranges.nbytes, stamp_ns=77)
        assert loan.seq == writer_seq_next(reader) and loan.open
        with loan as buf:
            assert isinstance(buf, memoryview) and not buf.readonly and len(buf) == ranges.nbytes
            # The memoryview points into this process's mapping of the segment: no copy.
            addr = ctypes.addressof(ctypes.c_char.from_buffer(buf))
            assert any(lo <= addr < hi for lo, hi in mapped_ranges(topic))
            np.frombuffer(buf, np.float32)[:] = ranges.ravel()
            assert loan.views >= 1
        assert not loan.open and loan.views == 0
        with reader.next(5.0) as entry:
            assert entry.seq == loan.seq and entry.stamp_ns == 77 and len(entry) == ranges.nbytes
            np.testing.assert_array_equal(entry.array(np.float32, (3, 4)), ranges)


def writer_seq_next(reader):
    return reader.next_seq


def test_loan_array_and_nbytes(topic):
    with syncscan.Writer(topic, slots=4, capacity=4096) as writer:
        reader = syncscan.SyncReader(topic)
        with writer.loan() as buf:
            assert len(buf) == 4096
        with reader.next(5.0) as entry:
            assert len(entry) == 4096
        loan = writer.loan()
        with loan:
            loan.array(np.float64, (4, 4))[:] = np.eye(4) * 2.0  # a temporary view: gone at once
            loan.nbytes = 128
            loan.stamp_ns = 9
        with reader.next(5.0) as entry:
            assert len(entry) == 128 and entry.stamp_ns == 9
            np.testing.assert_array_equal(entry.array(np.float64, (4, 4)), np.eye(4) * 2.0)
        # an explicit publish inside the block; the block's end then does nothing
        with writer.loan(8) as buf:
            buf[:] = b"abcdefgh"
        with writer.loan(8) as buf:
            buf[:] = b"ijklmnop"
        assert writer.written == 3 + 1


def test_loan_abandoned_on_exception(topic):
    with syncscan.Writer(topic, slots=2, capacity=64) as writer:
        reader = syncscan.FifoReader(topic)
        with pytest.raises(RuntimeError):
            with writer.loan(8) as buf:
                buf[:] = b"xxxxxxxx"
                raise RuntimeError("producer failed")
        assert reader.try_next() is None and writer.written == 0
        # the slot came back: both slots can still be loaned
        for _ in range(4):
            with writer.loan(4) as buf:
                buf[:] = b"okay"
        assert writer.written == 4


def test_block_view_is_invalidated(topic):
    with syncscan.Writer(topic, slots=2, capacity=64) as writer:
        with writer.loan(4) as buf:
            buf[:] = b"abcd"
        with pytest.raises(ValueError, match="released"):
            buf[0] = 1
        with pytest.raises(ValueError):
            bytes(buf)


def test_escaped_view_refuses_publish(topic):
    with syncscan.Writer(topic, slots=2, capacity=64) as writer:
        reader = syncscan.FifoReader(topic)
        loan = writer.loan(8)
        with pytest.raises(syncscan.LoanError, match="1 view"):
            with loan as buf:
                kept = np.frombuffer(buf, np.uint8)
                kept[:] = 5
        # refused: nothing published, the slot stays claimed, the writer refuses other work
        assert loan.open and loan.views == 1 and reader.try_next() is None
        with pytest.raises(syncscan.LoanError, match="loan of entry"):
            writer.publish(b"x")
        with pytest.raises(syncscan.LoanError):
            writer.loan()
        with pytest.raises(syncscan.LoanError):
            writer.close()
        with pytest.raises(syncscan.LoanError):
            loan.publish()
        del kept
        gc.collect()
        assert loan.views == 0
        assert loan.publish() == loan.seq
        with reader.next(5.0) as entry:
            assert entry.bytes() == bytes([5] * 8)
        with pytest.raises(syncscan.ClosedError):
            loan.publish()
        with pytest.raises(syncscan.ClosedError):
            loan.array(np.uint8, (4,))
        with pytest.raises(BufferError):
            memoryview(loan)


def test_loan_array_escape_and_abandon(topic):
    with syncscan.Writer(topic, slots=2, capacity=64) as writer:
        loan = writer.loan()
        with loan:
            a = loan.array(np.float32, (4,))
            a[:] = 1.0
            with pytest.raises(syncscan.LoanError):
                loan.abandon()
            del a
            loan.abandon()
        assert not loan.open and writer.written == 0


def test_dropped_handle_abandons(topic):
    with syncscan.Writer(topic, slots=2, capacity=64) as writer:
        writer.loan(8)  # the handle dies at once: the slot is given back on the next use
        gc.collect()
        assert writer.written == 0
        writer.publish(b"after")
        assert writer.written == 1


def test_loan_bad_input(topic):
    with syncscan.Writer(topic, slots=2, capacity=64) as writer:
        with pytest.raises(syncscan.PublishError, match="exceeds the slot capacity"):
            writer.loan(65)
        loan = writer.loan(8)
        with pytest.raises(syncscan.PublishError):
            loan.nbytes = 65
        with pytest.raises(ValueError, match="does not fit"):
            loan.array(np.float64, (9,))
        with pytest.raises(ValueError, match="multiple"):
            loan.array(np.float64, (2,), offset=4)
        with pytest.raises(TypeError):
            loan.array("not-a-dtype", (2,))
        with pytest.raises(syncscan.PublishError):
            loan.publish(nbytes=100)
        assert loan.open
        loan.abandon()
    # a closed writer
    with pytest.raises(syncscan.ClosedError):
        writer.loan()


def test_all_slots_leased_raises(topic):
    with syncscan.Writer(topic, slots=2, capacity=64) as writer:
        r1, r2 = syncscan.LatestReader(topic), syncscan.LatestReader(topic)
        writer.publish(b"a")
        held = [r1.latest()]
        writer.publish(b"b")
        held.append(r2.latest())
        assert [e.bytes() for e in held] == [b"a", b"b"]
        with pytest.raises(syncscan.LoanError, match="leased"):
            writer.loan()
        for e in held:
            e.release()
        with writer.loan(1) as buf:
            buf[:] = b"c"


@pytest.mark.parametrize("pattern", ["sync", "fifo"])
def test_loaned_entries_to_a_rust_reader(topic, pattern):
    """Entries filled in place through loans are checked by the Rust `syncscan echo`."""
    import json
    import subprocess
    import time

    from test_crossproc import BIN

    if BIN is None:
        pytest.skip("syncscan CLI binary not built (set SYNCSCAN_BIN)")
    count = 30
    with syncscan.Writer(topic, slots=16, capacity=1024) as writer:
        echo = subprocess.Popen(
            [BIN, "echo", topic, "--pattern", pattern, "--json", "--count", str(count), "--wait", "60"],
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        )
        while echo.poll() is None:
            loan = writer.loan(1024, stamp_ns=1)
            with loan as buf:
                buf[:] = syncscan.synthetic_fill(1024, loan.seq)
            time.sleep(0.002)
    out, err = echo.communicate(timeout=120)
    assert echo.returncode == 0, err
    summary = json.loads(out.strip().splitlines()[-1])
    assert summary["entries"] == count and summary["bad"] == 0, summary
    if pattern == "fifo":
        assert summary["gaps"] == 0 and summary["dropped"] == 0, summary


def test_range_image_encoded_in_place(topic):
    with syncscan.Writer(topic, slots=4, capacity=4096) as writer:
        reader = syncscan.FifoReader(topic)
        ranges = np.arange(6 * 5, dtype=np.float32).reshape(6, 5) / 10
        loan = writer.loan(stamp_ns=1234)
        with loan:
            cells = loan.range_image(6, 5, sensor_id=3, sequence=17, sync="unsynced")
            assert cells.shape == (6, 5) and cells.dtype == np.float32 and cells.flags.writeable
            assert np.isnan(cells).all()  # "no return" until written
            cells[:] = ranges
            del cells
        expect = syncscan.encode_range_image(ranges, sensor_id=3, sequence=17, stamp_ns=1234, sync="unsynced")
        assert loan.nbytes == len(expect)
        with reader.next(5.0) as entry:
            assert entry.bytes() == expect and entry.stamp_ns == 1234
            msg = entry.message()
            assert (msg["sensor_id"], msg["sequence"], msg["nu"], msg["nv"]) == (3, 17, 6, 5)
            np.testing.assert_array_equal(msg["array"], ranges)
            del msg
        # defaults: the entry's seq and the loan's stamp
        loan = writer.loan(stamp_ns=99)
        with loan:
            loan.range_image(1, 2)[:] = 1.0
        with reader.next(5.0) as entry:
            msg = entry.message()
            assert msg["sequence"] == loan.seq and msg["stamp_ns"] == 99
            del msg


def test_range_image_in_place_bad_input(topic):
    with syncscan.Writer(topic, slots=2, capacity=256) as writer:
        loan = writer.loan()
        with pytest.raises(syncscan.EncodeError, match="256 bytes"):
            loan.range_image(100, 100)
        with pytest.raises(ValueError, match="sync"):
            loan.range_image(2, 2, sync="gps")
        loan.abandon()
        with pytest.raises(syncscan.ClosedError):
            loan.range_image(2, 2)
