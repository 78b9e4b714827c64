"""Publish range images computed in place in shared memory (no copy) with `Writer.loan()`.

    python python/examples/loan_writer.py [--topic demo-loan] [--frames 100]

Run `python python/examples/reader.py demo-loan` (or `syncscan hz demo-loan`) beside it.
`loan.range_image(nu, nv, ...)` writes the wire header into the loaned slot and returns a
writable numpy view of the cells: the distances are computed straight into shared memory, and
the entry is published when the `with` block ends.
"""

import argparse
import time

import numpy as np

import syncscan

NU, NV = 64, 48


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--topic", default="demo-loan")
    ap.add_argument("--frames", type=int, default=100)
    a = ap.parse_args()
    u = np.linspace(0, np.pi, NU, dtype=np.float32)[:, None]
    with syncscan.Writer(a.topic, slots=8, capacity=64 * 1024) as writer:
        print(f"writing {a.frames} range images to {writer.segment}, filled in place")
        for k in range(a.frames):
            loan = writer.loan(stamp_ns=time.time_ns())
            with loan:
                ranges = loan.range_image(NU, NV, sensor_id=1, sequence=k)   # view of the slot
                np.add(2.0, 0.5 * np.sin(u + 0.1 * k), out=ranges)            # no copy
                del ranges                       # views must not outlive the loan (else LoanError)
            time.sleep(0.02)


if __name__ == "__main__":
    main()
