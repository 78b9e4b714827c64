#!/usr/bin/env bash
# A chaos run: the demo pipeline (examples/modeller.toml, its apps allowed 100 restarts a
# minute) for SECONDS while a random component
# (the bridge included) is killed with kill -9 every few seconds; then it checks and prints:
#   - restarts per component, and that the run ended with every component ending cleanly;
#   - per recorded fifo stream: entries published (bridge) vs recorded (all parts of the split
#     recording) vs counted lost (the recorder's reader) -- recorded + lost must equal published;
#   - that no segment of the run is left in /dev/shm;
#   - every component's peak memory (VmHWM of each of its processes, sampled from /proc) next to
#     the median of its sampled VmRSS.
# Exits non-zero if a check fails.
#
# Usage: scripts/chaos.sh SECONDS [--every S] [--victims a,b,...] [--bin PATH] [--out DIR]
#                                 [--seed N] [--memory-check]
#   --every S     seconds between kills (default 5)
#   --victims     components that may be killed (default: all of them: bridge, record, apps)
#   --bin         the syncscan binary (default target/debug/syncscan, or SYNCSCAN_BIN)
#   --out         the run's output directory (default: a fresh temporary one, removed on success)
#   --memory-check  also fail if a component's peak memory is above twice its median
set -euo pipefail
cd "$(dirname "$0")/.."
exec python3 - "$@" <<'PY'
import argparse, json, os, random, signal, statistics, subprocess, sys, tempfile, time, shutil

ap = argparse.ArgumentParser(prog="scripts/chaos.sh")
ap.add_argument("seconds", type=float)
ap.add_argument("--every", type=float, default=5.0)
ap.add_argument("--victims", default="")
ap.add_argument("--bin", default=os.environ.get("SYNCSCAN_BIN", "target/debug/syncscan"))
ap.add_argument("--out", default="")
ap.add_argument("--seed", type=int, default=None)
ap.add_argument("--memory-check", action="store_true")
a = ap.parse_args()
if not os.path.exists(a.bin):
    sys.exit(f"chaos: {a.bin} not found (cargo build -p syncscan-cli, or --bin)")
seed = a.seed if a.seed is not None else int(time.time())
rng = random.Random(seed)
out = a.out or tempfile.mkdtemp(prefix="syncscan-chaos-")
os.makedirs(out, exist_ok=True)
victims = [v for v in a.victims.split(",") if v]
print(f"chaos: {a.seconds:.0f} s demo, a kill -9 every {a.every:g} s "
      f"(victims: {', '.join(victims) or 'any component'}), seed {seed}, output {out}", flush=True)

def shm():
    try:
        return set(os.listdir("/dev/shm"))
    except OSError:
        return set()

def status():
    try:
        with open(os.path.join(out, "status.json")) as f:
            return json.load(f)
    except (OSError, ValueError):
        return None

def mem_kb(pid):
    """(VmHWM, VmRSS) of a process in kB, or None."""
    try:
        with open(f"/proc/{pid}/status") as f:
            d = dict(l.split(":", 1) for l in f if ":" in l)
        return int(d["VmHWM"].split()[0]), int(d["VmRSS"].split()[0])
    except (OSError, KeyError, ValueError):
        return None

before = shm()
log = open(os.path.join(out, "demo.stderr"), "w")
# The demo's pipeline, with a restart limit for the apps that a kill every few seconds does not
# exhaust (the bridge and the recorder allow 10 within a minute already).
toml = open("examples/modeller.toml").read().replace("[[apps]]\n", "[[apps]]\nrestarts = 100\n")
pipeline = os.path.join(out, "chaos.toml")
with open(pipeline, "w") as f:
    f.write(toml)
demo = subprocess.Popen([a.bin, "run", pipeline, "--out", out, "--seconds", str(a.seconds), "--json"],
                        stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=log, text=True)
kills = []        # (t, component, pid)
hwm = {}          # component -> {pid: peak kB}
rss = {}          # component -> [kB samples]
prefix = None
t0 = time.monotonic()
next_kill = t0 + a.every
while demo.poll() is None:
    time.sleep(0.25)
    st = status()
    if not st:
        continue
    prefix = st.get("prefix") or prefix
    running = [c for c in st["components"] if c.get("state") == "running" and c.get("pid")]
    for c in running:
        m = mem_kb(c["pid"])
        if m:
            hwm.setdefault(c["name"], {})[c["pid"]] = max(m[0], hwm.get(c["name"], {}).get(c["pid"], 0))
            rss.setdefault(c["name"], []).append(m[1])
    now = time.monotonic()
    # No kill in the last two seconds: the supervisor's ordered shutdown is not under test here.
    if now >= next_kill and now - t0 < a.seconds - 2:
        pool = [c for c in running if not victims or c["name"] in victims]
        if pool:
            c = rng.choice(pool)
            try:
                os.kill(c["pid"], signal.SIGKILL)
                kills.append((round(now - t0, 1), c["name"], c["pid"]))
                print(f"  t={now - t0:6.1f} s  kill -9 {c['name']} (pid {c['pid']})", flush=True)
            except ProcessLookupError:
                pass
        next_kill = now + a.every
stdout, _ = demo.communicate()
log.close()
time.sleep(0.5)

failed = []
def check(ok, what):
    print(f"  [{'ok' if ok else 'FAIL'}] {what}")
    if not ok:
        failed.append(what)

try:
    summary = json.load(open(os.path.join(out, "summary.json")))
except (OSError, ValueError) as e:
    summary = None
print(f"\ndemo exit status {demo.returncode}; {len(kills)} kills")
check(demo.returncode == 0, f"the run ended cleanly (exit {demo.returncode}; see {out}/demo.stderr)")
if summary is None:
    check(False, "summary.json was written")
else:
    print("\nrestarts per component:")
    killed = {}
    for _, name, _ in kills:
        killed[name] = killed.get(name, 0) + 1
    for name, n in sorted(summary["restarts"].items()):
        print(f"  {name:<12} killed {killed.get(name, 0):>3}  restarts {n:>3}  exit {summary['exits'].get(name)}")
    # The recorder's own count of what its fifo readers lost (its last process's).
    rec_lost = {}
    try:
        for t in json.load(open(os.path.join(out, "stats", "record.json")))["topics"]:
            rec_lost[t["topic"]] = t.get("dropped", 0)
    except (OSError, ValueError, KeyError):
        pass
    print("\nper stream (fifo: the recorder):")
    print(f"  {'stream':<10} {'published':>10} {'recorded':>10} {'lost':>8} {'unaccounted':>12}")
    for s in summary["streams"]:
        if s.get("recorded") is None:
            continue
        topic = f"{summary['prefix']}.{s['stream']}"
        pub, rec, lost = s["entries"], s["recorded"], rec_lost.get(topic, 0)
        miss = pub - rec - lost
        print(f"  {s['stream']:<10} {pub:>10} {rec:>10} {lost:>8} {miss:>12}")
        check(miss == 0, f"{s['stream']}: recorded + lost = published ({rec} + {lost} vs {pub})")
    parts = sorted(v for k, v in summary["files"].items() if k.startswith("recording"))
    print(f"\nrecording: {len(parts)} part(s): {', '.join(os.path.basename(p) for p in parts)}")
left = sorted(n for n in shm() - before if prefix and n.startswith(f"syncscan.{prefix}."))
check(not left, "no segment of the run left in /dev/shm" + (f": {left}" if left else ""))
print("\npeak memory per component (MiB): peak VmHWM of its processes, median VmRSS sampled")
for name in sorted(hwm):
    peak = max(hwm[name].values()) / 1024
    med = statistics.median(rss[name]) / 1024
    ratio = peak / med if med else float("inf")
    line = f"{name}: peak {peak:.1f} MiB, median {med:.1f} MiB ({ratio:.2f}x, {len(hwm[name])} process(es))"
    if a.memory_check:
        check(ratio <= 2.0, line)
    else:
        print(f"  {line}")
print(f"\nchaos: {'FAILED: ' + '; '.join(failed) if failed else 'all checks passed'}")
if not failed and not a.out:
    shutil.rmtree(out, ignore_errors=True)
sys.exit(1 if failed else 0)
PY
