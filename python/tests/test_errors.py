"""The exceptions live under `syncscan`: picklable, named `syncscan.X` in tracebacks, with the
builtin bases they refine."""

import pickle
import traceback

import numpy as np
import pytest

import syncscan
import syncscan.errors

ALL = [getattr(syncscan, n) for n in syncscan.errors.__all__] + [syncscan.CliError]


@pytest.mark.parametrize("cls", ALL, ids=lambda c: c.__name__)
def test_every_exception_pickles_and_is_named_under_syncscan(cls):
    assert issubclass(cls, syncscan.SyncscanError)
    assert cls.__module__ == "syncscan" or cls is syncscan.CliError
    err = cls("something named /dev/shm/syncscan.x went wrong")
    back = pickle.loads(pickle.dumps(err))
    assert type(back) is cls and str(back) == str(err)


def test_builtin_bases():
    assert issubclass(syncscan.PoseLookupError, LookupError)
    assert issubclass(syncscan.WaitTimeoutError, TimeoutError)
    assert issubclass(syncscan.SegmentTimeoutError, TimeoutError)
    assert issubclass(syncscan.SegmentTimeoutError, syncscan.SegmentOpenError)
    assert issubclass(syncscan.MessageTypeError, TypeError)
    assert issubclass(syncscan.MessageTypeError, syncscan.DecodeError)
    assert not hasattr(syncscan, "LookupError"), "must not hide the builtin"


def test_native_errors_are_the_package_classes(topic):
    with syncscan.Writer(topic, slots=4, capacity=64) as w:
        r = syncscan.SyncReader(topic)
    with pytest.raises(syncscan.RecvError) as err:
        r.next(1.0)
    text = "".join(traceback.format_exception(err.type, err.value, err.tb))
    assert "syncscan.RecvError: " in text and "_syncscan" not in text.splitlines()[-1]
    back = pickle.loads(pickle.dumps(err.value))
    assert type(back) is syncscan.RecvError and str(back) == str(err.value)
    r.close()
    del w

    track = syncscan.PoseTrack()
    with pytest.raises(LookupError) as err:
        track.lookup(5)
    assert type(err.value) is syncscan.PoseLookupError


def test_cli_error_keeps_its_fields():
    err = syncscan.CliError("failed", returncode=3, stderr="boom")
    back = pickle.loads(pickle.dumps(err))
    assert (str(back), back.returncode, back.stderr) == ("failed", 3, "boom")


def test_closed_and_decode_errors(topic):
    with pytest.raises(syncscan.DecodeError):
        syncscan.decode_message(b"\0" * 64)
    with syncscan.Writer(topic, slots=4, capacity=64) as w:
        r = syncscan.FifoReader(topic)
        w.publish(np.zeros(2))
        entry = r.next(1.0)
        entry.release()
        with pytest.raises(syncscan.ClosedError):
            entry.bytes()
        r.close()
