#!/usr/bin/env python3
"""Runs a command and samples the memory of every process of its tree (issue #17, bounded
long runs): every --every seconds, VmRSS, RssAnon and RssShmem of each descendant from
/proc/PID/status, labelled by its component (`node surface`, `bridge`, `record`, ...: the
command line's words after the binary, up to the first flag).

    scripts/rss_watch.py [--every 10] [--out samples.jsonl] -- target/release/syncscan demo --seconds 600 --json

Each sample is one JSON line on --out: {"t_s": seconds since start, "pid", "component",
"rss_mib", "anon_mib", "shmem_mib", "cpu_cores" (CPU time since the previous sample of that
process over the wall time, null at its first), "load1" (the machine's 1-minute load)}. At the end a table goes to stderr: per component, the
summed VmRSS (MiB) at a few times, and the ratio of the last sample to the one nearest 120 s
(the issue's "memory flat" check: at most 1.3), and the median and largest CPU use in cores
(the issue's "within one core"). The command's stdout and exit code pass
through.
"""

import argparse
import json
import os
import subprocess
import sys
import time
from collections import defaultdict


def children(pid):
    """All descendants of pid (from /proc/*/stat's parent field)."""
    parent = {}
    for d in os.listdir("/proc"):
        if not d.isdigit():
            continue
        try:
            with open(f"/proc/{d}/stat") as f:
                s = f.read()
            # The command name is in parentheses and may hold spaces: the fields after the last ')'.
            ppid = int(s[s.rindex(")") + 2:].split()[1])
            parent[int(d)] = ppid
        except (OSError, ValueError, IndexError):
            continue
    out, todo = [], [pid]
    while todo:
        p = todo.pop()
        for c, pp in parent.items():
            if pp == p:
                out.append(c)
                todo.append(c)
    return out


def component(pid):
    try:
        with open(f"/proc/{pid}/cmdline", "rb") as f:
            argv = [a.decode(errors="replace") for a in f.read().split(b"\0") if a]
    except OSError:
        return None
    if not argv:
        return None
    words = [os.path.basename(argv[0])]
    for a in argv[1:]:
        if a.startswith("-"):
            break
        words.append(a)
    # `syncscan node surface ...` -> "node surface"; the binary's name is dropped when it has words.
    return " ".join(words[1:3]) if len(words) > 1 else words[0]


def mem(pid):
    try:
        with open(f"/proc/{pid}/status") as f:
            d = dict(l.split(":", 1) for l in f if ":" in l)
        return tuple(int(d[k].split()[0]) / 1024 for k in ("VmRSS", "RssAnon", "RssShmem"))
    except (OSError, KeyError, ValueError):
        return None


def cpu_s(pid):
    """utime + stime of a process, seconds (from /proc/PID/stat), or None."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            s = f.read()
        fields = s[s.rindex(")") + 2:].split()
        return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
    except (OSError, ValueError, IndexError):
        return None


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--every", type=float, default=10.0, help="seconds between samples (default 10)")
    ap.add_argument("--out", default=None, help="JSON lines of the samples (default: none)")
    ap.add_argument("cmd", nargs=argparse.REMAINDER, help="-- COMMAND ...")
    a = ap.parse_args()
    cmd = a.cmd[1:] if a.cmd[:1] == ["--"] else a.cmd
    if not cmd:
        ap.error("give the command after --")
    out = open(a.out, "w") if a.out else None
    t0 = time.monotonic()
    proc = subprocess.Popen(cmd)
    # totals[component][t] = summed VmRSS of its processes at sample time t.
    totals = defaultdict(dict)
    # cpu[component][t] = summed CPU use (cores) of its processes since the previous sample.
    cpu = defaultdict(dict)
    last_cpu = {}
    next_t = 0.0
    while proc.poll() is None:
        now = time.monotonic() - t0
        if now >= next_t:
            next_t += a.every
            t = round(now, 1)
            for pid in [proc.pid] + children(proc.pid):
                name, m = component(pid), mem(pid)
                if name is None or m is None:
                    continue
                totals[name][t] = totals[name].get(t, 0.0) + m[0]
                c, cores = cpu_s(pid), None
                if c is not None and pid in last_cpu and t > last_cpu[pid][0]:
                    cores = (c - last_cpu[pid][1]) / (t - last_cpu[pid][0])
                    cpu[name][t] = cpu[name].get(t, 0.0) + cores
                if c is not None:
                    last_cpu[pid] = (t, c)
                if out:
                    out.write(json.dumps({"t_s": t, "pid": pid, "component": name, "rss_mib": round(m[0], 1),
                                          "anon_mib": round(m[1], 1), "shmem_mib": round(m[2], 1),
                                          "cpu_cores": None if cores is None else round(cores, 3),
                                          "load1": float(open("/proc/loadavg").read().split()[0])}) + "\n")
                    out.flush()
        time.sleep(0.2)
    if out:
        out.close()
    print("\nVmRSS per component (MiB, summed over its processes) at t seconds:", file=sys.stderr)
    for name in sorted(totals):
        series = sorted(totals[name].items())
        if not series:
            continue
        picks = [series[0], series[len(series) // 4], series[len(series) // 2], series[-1]]
        at120 = min(series, key=lambda s: abs(s[0] - 120.0))
        ratio = series[-1][1] / at120[1] if at120[1] > 0 else float("nan")
        cells = "  ".join(f"{t:.0f}s {v:.0f}" for t, v in picks)
        c = sorted(cpu[name].values())
        cores = f"  cpu cores median {c[len(c) // 2]:.2f} max {c[-1]:.2f}" if c else ""
        print(f"  {name:<22} {cells}  last/{at120[0]:.0f}s {ratio:.2f}  peak {max(v for _, v in series):.0f}{cores}",
              file=sys.stderr)
    return proc.returncode


if __name__ == "__main__":
    sys.exit(main())
