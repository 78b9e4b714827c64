"""Python-to-Python IPC latency across two processes: syncscan Multi-Buffers next to iceoryx2.

    python bench/ipc.py [--json] [--iterations N] [--rounds R] [--path loan|publish] [--touch]

Each run is a ping-pong between this process and a child process (`--role echo`): the pinger
publishes an entry of `payload_bytes`, the echo process receives it and publishes an entry of the
same size back. One-way latency is half the round trip. Both implementations poll (syncscan:
`SyncReader(spin=True)`; iceoryx2: `subscriber.receive()` in a loop), copy the payload into a
loaned shared-memory sample with one memmove, and drop the received sample without copying it.
syncscan fills its slot through `Writer.loan()` (`--path loan`, the default: `buf[:] = payload`
into the loaned slot, as iceoryx2's memmove into its loaned sample) or `Writer.publish(payload)`
(`--path publish`); its rows carry `"path"`.
`--touch`: the echo process reads every byte of each entry it receives (a numpy sum over a
zero-copy uint64 view of the shared memory, the same code for both) before it answers: the case of
a consumer that uses the data. Without it the echo process never reads the payload.
`--json` prints one line: a list of rows {"impl", "payload_bytes", "p50_ns", "p99_ns", "touch"}.
The pinger runs on CPU 0 and the echo process on CPU 1 (`--cpus A,B`; `--cpus none` leaves the
placement to the scheduler, which on a 2-core machine may put both spinning processes on one core
and then measures time slices, not IPC).
`SYNCSCAN_BENCH_SLOTS` sets the slots of each syncscan writer (default 4).
This is a benchmark, not a test: it asserts nothing about time.
"""

import argparse
import ctypes
import json
import os
import subprocess
import sys
import time

SIZES = [16, 1_351_680]


def _percentile(samples, q):
    s = sorted(samples)
    return s[min(len(s) - 1, int(q * len(s)))]


# ---------------------------------------------------------------- syncscan


def _touch(array):
    """Reads every byte of a zero-copy uint64 view (the same work for both implementations)."""
    return int(array.sum())


def _syncscan_endpoints(out_topic, in_topic, size, path, touch=False):
    import numpy as np
    import syncscan

    writer = syncscan.Writer(out_topic, slots=int(os.environ.get("SYNCSCAN_BENCH_SLOTS", "4")), capacity=size)
    syncscan.wait_for_segment(in_topic, 60.0)
    reader = syncscan.SyncReader(in_topic, spin=True)
    payload = os.urandom(size)

    if path == "loan":
        def send():
            with writer.loan(size) as buf:
                buf[:] = payload
    else:
        def send():
            writer.publish(payload)

    def recv(timeout):
        entry = reader.next(timeout)
        if entry is None:
            return False
        if touch:
            view = entry.array(np.uint64, (size // 8,))
            _touch(view)
            del view
        entry.release()
        return True

    def close():
        writer.close()
        reader.close()

    return send, recv, close


# ---------------------------------------------------------------- iceoryx2


def _iceoryx2_endpoints(out_topic, in_topic, size, touch=False):
    import iceoryx2 as iox2
    import numpy as np

    node = iox2.NodeBuilder.new().create(iox2.ServiceType.Ipc)

    def service(name):
        return (
            node.service_builder(iox2.ServiceName.new(name))
            .publish_subscribe(iox2.Slice[ctypes.c_uint8])
            .open_or_create()
        )

    out_svc, in_svc = service(out_topic), service(in_topic)
    publisher = out_svc.publisher_builder().initial_max_slice_len(size).create()
    subscriber = in_svc.subscriber_builder().create()
    payload = os.urandom(size)

    def send():
        sample = publisher.loan_slice_uninit(size)
        ctypes.memmove(sample.payload().as_ptr(), payload, size)
        sample.assume_init().send()

    def recv(timeout):
        deadline = time.monotonic() + timeout
        while True:
            sample = subscriber.receive()
            if sample is not None:
                if touch:
                    ptr = ctypes.cast(sample.payload().as_ptr(), ctypes.POINTER(ctypes.c_uint64))
                    view = np.ctypeslib.as_array(ptr, (size // 8,))
                    _touch(view)
                    del view
                del sample
                return True
            if time.monotonic() > deadline:
                return False

    def close():
        pass

    return send, recv, close, (node, out_svc, in_svc, publisher, subscriber)


def endpoints(impl, out_topic, in_topic, size, path, touch=False):
    if impl == "syncscan":
        return _syncscan_endpoints(out_topic, in_topic, size, path, touch)
    send, recv, close, _keep = _iceoryx2_endpoints(out_topic, in_topic, size, touch)
    endpoints._keep = _keep  # keep the node and ports alive
    return send, recv, close


# ---------------------------------------------------------------- roles


def pin_cpu(cpu):
    if cpu is not None:
        os.sched_setaffinity(0, {cpu})


def echo(impl, ping, pong, size, path, cpu, touch):
    pin_cpu(cpu)
    send, recv, close = endpoints(impl, pong, ping, size, path, touch)
    idle_since = time.monotonic()
    while time.monotonic() - idle_since < 5.0:
        try:
            got = recv(0.5)
        except Exception:  # the pinger closed its writer
            break
        if got:
            send()
            idle_since = time.monotonic()
    close()


def ping(impl, size, iterations, path, cpus, touch=False):
    tag = f"{os.getpid()}-{impl}-{size}"
    ping_topic, pong_topic = f"bench-ping-{tag}", f"bench-pong-{tag}"
    child = subprocess.Popen(
        [sys.executable, __file__, "--role", "echo", "--impl", impl, "--size", str(size),
         "--ping", ping_topic, "--pong", pong_topic, "--path", path,
         "--cpus", "none" if cpus is None else f"{cpus[1]},{cpus[0]}"] + (["--touch"] if touch else [])
    )
    pin_cpu(None if cpus is None else cpus[0])
    try:
        send, recv, close = endpoints(impl, ping_topic, pong_topic, size, path)
        # Warm up until the echo process answers (it sees only entries sent after it attached).
        while True:
            send()
            if recv(0.2):
                break
        time.sleep(0.3)
        while recv(0.0):
            pass
        samples = []
        for _ in range(iterations):
            t0 = time.perf_counter_ns()
            send()
            if not recv(10.0):
                raise RuntimeError(f"{impl}: no answer within 10 s")
            samples.append((time.perf_counter_ns() - t0) // 2)
        close()
    finally:
        child.wait(timeout=60)
    for seg in (f"/dev/shm/syncscan.{ping_topic}", f"/dev/shm/syncscan.{pong_topic}"):
        try:
            os.unlink(seg)
        except FileNotFoundError:
            pass
    return samples


def row(impl, size, samples, path, touch=False):
    r = {"impl": impl, "payload_bytes": size,
         "p50_ns": _percentile(samples, 0.50), "p99_ns": _percentile(samples, 0.99), "touch": touch}
    if impl == "syncscan":
        r["path"] = path
    return r


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true", help="print one JSON line")
    ap.add_argument("--iterations", type=int, default=2000)
    ap.add_argument("--impl", choices=["syncscan", "iceoryx2"], action="append")
    ap.add_argument("--rounds", type=int, default=1,
                    help="alternate the implementations this many times per size and pool the samples "
                         "(so that both see the same machine load)")
    ap.add_argument("--path", choices=["loan", "publish"], default="loan",
                    help="how syncscan fills its slot (default: loan, in place)")
    ap.add_argument("--cpus", default="0,1",
                    help="CPUs of the pinger and the echo process, or 'none' (default: 0,1)")
    ap.add_argument("--touch", action="store_true",
                    help="the echo process reads every byte of each entry before answering")
    ap.add_argument("--role", default="ping", help=argparse.SUPPRESS)
    ap.add_argument("--size", type=int, help=argparse.SUPPRESS)
    ap.add_argument("--ping", help=argparse.SUPPRESS)
    ap.add_argument("--pong", help=argparse.SUPPRESS)
    a = ap.parse_args()
    cpus = None if a.cpus == "none" else tuple(int(c) for c in a.cpus.split(","))
    if a.role == "ping" and cpus is not None and (len(cpus) != 2 or not set(cpus) <= os.sched_getaffinity(0)):
        ap.error(f"--cpus {a.cpus}: need two CPUs of {sorted(os.sched_getaffinity(0))}, or 'none'")
    if a.role == "echo":
        echo(a.impl[0], a.ping, a.pong, a.size, a.path, None if cpus is None else cpus[0], a.touch)
        return
    impls = a.impl or ["syncscan", "iceoryx2"]
    rows = []
    for size in SIZES:
        iterations = a.iterations if size <= 4096 else max(50, a.iterations // 10)
        pooled = {impl: [] for impl in impls}
        for _ in range(max(1, a.rounds)):
            for impl in impls:
                pooled[impl] += ping(impl, size, iterations, a.path, cpus, a.touch)
        for impl in impls:
            rows.append(row(impl, size, pooled[impl], a.path, a.touch))
            if not a.json:
                r = rows[-1]
                print(f"{r['impl']:>9} {r.get('path', ''):>7} {r['payload_bytes']:>9} B  p50 {r['p50_ns']:>9} ns  p99 {r['p99_ns']:>9} ns")
    if a.json:
        print(json.dumps(rows))


if __name__ == "__main__":
    main()
