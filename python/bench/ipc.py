"""Python-to-Python IPC latency across two processes: syncscan Multi-Buffers next to iceoryx2.

    python bench/ipc.py [--json] [--iterations N] [--rounds R] [--path loan|publish|both] [--touch]

Each run is a ping-pong between this process and a child process (`--role echo`): the pinger
publishes an entry of `payload_bytes`, the echo process receives it and publishes an entry of the
same size back. One-way latency is half the round trip. Both implementations poll (syncscan:
`SyncReader(spin=True)`; iceoryx2: `subscriber.receive()` in a loop) and drop the received sample
without copying it. The payload is a numpy array (what a Python producer of frames holds); each
side writes it into shared memory with one copy:
- syncscan, `path: "loan"` (what a Python producer should do): `Writer.loan()`, a numpy view of the
  loaned slot (`loan.array(np.uint8, ...)`) filled in place with `np.copyto`, then `loan.publish()`;
- syncscan, `path: "publish"`: `Writer.publish(array)` (the writer copies the array's buffer);
- iceoryx2 (PyPI `iceoryx2`): `loan_slice_uninit`, one `ctypes.memmove` from the array, `send()`.
`--path both` (the default) measures both syncscan paths in the same run.
`--touch`: the echo process reads every byte of each entry it receives (a numpy sum over a
zero-copy uint64 view of the shared memory, the same code for both) before it answers: the case of
a consumer that uses the data. Without it the echo process never reads the payload.
`--rounds R` (default 1) runs every implementation R times per size, interleaved round by round;
`p50_ns` / `p99_ns` are the medians of the rounds' figures and `p50_spread_ns` the lowest and
highest round p50.
`--json` prints one line: a list of rows {"impl", "payload_bytes", "p50_ns", "p99_ns", "touch",
"rounds", "p50_spread_ns"} (syncscan rows also "path").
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
    payload = np.frombuffer(os.urandom(size), dtype=np.uint8)

    if path == "loan":
        def send():
            loan = writer.loan(size)
            view = loan.array(np.uint8, (size,))
            np.copyto(view, payload)
            del view
            loan.publish()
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
    payload = np.frombuffer(os.urandom(size), dtype=np.uint8)
    src = payload.ctypes.data

    def send():
        sample = publisher.loan_slice_uninit(size)
        ctypes.memmove(sample.payload().as_ptr(), src, size)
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
    tag = f"{os.getpid()}-{impl}-{path}-{size}"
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


def _median(values):
    s = sorted(values)
    return s[len(s) // 2]


def row(impl, size, rounds, path, touch=False):
    """One row from the samples of each round: medians of the rounds' p50 and p99."""
    p50s = [_percentile(r, 0.50) for r in rounds]
    r = {"impl": impl, "payload_bytes": size,
         "p50_ns": _median(p50s), "p99_ns": _median([_percentile(r, 0.99) for r in rounds]),
         "touch": touch, "rounds": len(rounds), "p50_spread_ns": [min(p50s), max(p50s)]}
    if impl == "syncscan":
        r["path"] = path
    return r


def variants(impls, path):
    """(impl, path) pairs of a run, in the order each round runs them."""
    out = []
    for impl in impls:
        if impl == "syncscan":
            out += [(impl, p) for p in (["loan", "publish"] if path == "both" else [path])]
        else:
            out.append((impl, "loan"))
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true", help="print one JSON line")
    ap.add_argument("--iterations", type=int, default=2000)
    ap.add_argument("--impl", choices=["syncscan", "iceoryx2"], action="append")
    ap.add_argument("--rounds", type=int, default=1,
                    help="run the implementations this many times per size, interleaved round by round "
                         "(so that all see the same machine load); figures are medians over the rounds")
    ap.add_argument("--path", choices=["loan", "publish", "both"], default="both",
                    help="how syncscan fills its slot: loan (in place), publish (copy of the array), "
                         "or both, measured side by side (default)")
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
    if a.rounds < 1:
        ap.error("--rounds must be at least 1")
    runs = variants(impls, a.path)
    rows = []
    for size in SIZES:
        iterations = a.iterations if size <= 4096 else max(50, a.iterations // 10)
        per = {v: [] for v in runs}
        for _ in range(a.rounds):
            for impl, path in runs:
                per[(impl, path)].append(ping(impl, size, iterations, path, cpus, a.touch))
        for impl, path in runs:
            rows.append(row(impl, size, per[(impl, path)], path, a.touch))
            if not a.json:
                r = rows[-1]
                lo, hi = r["p50_spread_ns"]
                print(f"{r['impl']:>9} {r.get('path', ''):>7} {r['payload_bytes']:>9} B  p50 {r['p50_ns']:>9} ns "
                      f"[{lo}-{hi}]  p99 {r['p99_ns']:>9} ns")
    if a.json:
        print(json.dumps(rows))
    else:
        for size in SIZES:
            iox = [r for r in rows if r["impl"] == "iceoryx2" and r["payload_bytes"] == size]
            for r in rows:
                if r["impl"] == "syncscan" and r["payload_bytes"] == size and iox:
                    print(f"{size} B: syncscan {r['path']} p50 / iceoryx2 p50 = {r['p50_ns'] / iox[0]['p50_ns']:.2f}")
        print(f"(medians of {a.rounds} interleaved round(s))")


if __name__ == "__main__":
    main()
