#!/usr/bin/env bash
# A chaos run: the demo pipeline (examples/modeller.toml, its apps allowed 100 restarts a
# minute) for SECONDS while a random component
# (the bridge included) is killed with kill -9 every few seconds; then it checks and prints:
#   - restarts per component, and that the run ended with every component ending cleanly;
#   - that every kill was followed by exactly one restart of the killed component;
#   - per recorded fifo stream: entries published (the Multi-Buffer's count, carried by the
#     bridge across its restarts) vs recorded (all parts of the split recording) vs counted lost
#     (the recorder's named readers, across the recorder's restarts) -- recorded + lost must
#     equal published;
#   - that no entry was lost after the kill of a component that does not produce the stream
#     (the losses counted by the recorder's readers are polled with `syncscan topics --json`
#     and charged to the kill before them): killing the recorder loses nothing;
#   - that no segment of the run is left in /dev/shm;
#   - every component's peak memory (VmHWM of each of its processes, sampled from /proc), which
#     must not exceed twice the median of its sampled VmRSS; printed beside it, its private
#     memory (RssAnon, peak and median of the samples) and its touched Multi-Buffer pages.
# Exits non-zero if a check fails, or if the run checked nothing (no kill, no fifo stream, no
# status read).
#
# Usage: scripts/chaos.sh SECONDS [--every S] [--victims a,b,...] [--bin PATH] [--out DIR]
#                                 [--seed N] [--no-memory-check]
#   --every S     seconds between kills (default 5)
#   --victims     components that may be killed (default: all of them: bridge, record, apps)
#   --bin         the syncscan binary (default target/debug/syncscan, or SYNCSCAN_BIN)
#   --out         the run's output directory (default: a fresh temporary one, removed on success)
#   --no-memory-check  print the peak memory without failing on it
set -euo pipefail
cd "$(dirname "$0")/.."
exec python3 - "$@" <<'PY'
import argparse, json, os, random, signal, statistics, subprocess, sys, tempfile, threading, time, shutil

ap = argparse.ArgumentParser(prog="scripts/chaos.sh")
ap.add_argument("seconds", type=float)
ap.add_argument("--every", type=float, default=5.0)
ap.add_argument("--victims", default="")
ap.add_argument("--bin", default=os.environ.get("SYNCSCAN_BIN", "target/debug/syncscan"))
ap.add_argument("--out", default="")
ap.add_argument("--seed", type=int, default=None)
ap.add_argument("--memory-check", action="store_true", help="(the default; kept for old callers)")
ap.add_argument("--no-memory-check", action="store_true")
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
    """(VmHWM, VmRSS, RssAnon, RssShmem) of a process in kB, or None."""
    try:
        with open(f"/proc/{pid}/status") as f:
            d = dict(l.split(":", 1) for l in f if ":" in l)
        return tuple(int(d[k].split()[0]) for k in ("VmHWM", "VmRSS", "RssAnon", "RssShmem"))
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
# Losses counted by the recorder's named readers ("record/<stream>"), polled: stream -> newest
# count, and the increases seen as (t, stream, n).
lost_seen, lost_steps = {}, []
polling = True

def poll_losses():
    while polling:
        t = time.monotonic() - t0
        try:
            rows = json.loads(subprocess.run([a.bin, "topics", "--json"], capture_output=True, text=True,
                                             timeout=30).stdout or "[]")
        except (subprocess.SubprocessError, ValueError, OSError):
            rows = []
        for row in rows:
            if not prefix or not str(row.get("topic", "")).startswith(prefix + "."):
                continue
            for r in row.get("readers") or []:
                name = r.get("name") or ""
                if not name.startswith("record/"):
                    continue
                stream, n = name[len("record/"):], int(r.get("dropped") or 0)
                if n > lost_seen.get(stream, 0):
                    lost_steps.append((t, stream, n - lost_seen.get(stream, 0)))
                    lost_seen[stream] = n
        time.sleep(0.5)

hwm = {}          # component -> {pid: peak kB}
rss = {}          # component -> [kB samples]
anon = {}         # component -> [private (RssAnon) kB samples]
shmem = {}        # component -> [shared memory (RssShmem) kB samples]
prefix = None
t0 = time.monotonic()
next_kill = t0 + a.every
poller = threading.Thread(target=poll_losses, daemon=True)
poller.start()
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
            anon.setdefault(c["name"], []).append(m[2])
            shmem.setdefault(c["name"], []).append(m[3])
    now = time.monotonic()
    # No kill in the last eight seconds: the supervisor's ordered shutdown is not under test
    # here, and a component killed then must have the time to restart (its backoff grows to a
    # few seconds when it was killed often within the minute).
    if now >= next_kill and now - t0 < a.seconds - 8:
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
polling = False
poller.join(timeout=60)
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
check(prefix is not None, "the run's status (and its topic prefix) was read")
if a.seconds > a.every + 3:
    check(len(kills) > 0, f"components were killed ({len(kills)} kills)")
if summary is None:
    check(False, "summary.json was written")
else:
    print("\nrestarts per component:")
    killed = {}
    for _, name, _ in kills:
        killed[name] = killed.get(name, 0) + 1
    for name, n in sorted(summary["restarts"].items()):
        print(f"  {name:<12} killed {killed.get(name, 0):>3}  restarts {n:>3}  exit {summary['exits'].get(name)}")
    for name, k in sorted(killed.items()):
        n = summary["restarts"].get(name, 0)
        check(n == k, f"{name}: each of its {k} kills was followed by a restart ({n} restarts)")
    # The recorder's count of what its named fifo readers lost, across its restarts.
    rec_lost = {}
    try:
        for t in json.load(open(os.path.join(out, "stats", "record.json")))["topics"]:
            rec_lost[t["topic"]] = t.get("dropped", 0)
    except (OSError, ValueError, KeyError):
        pass
    # Who produces each stream: the bridge for the driver sensors (every stream of the demo);
    # losses are excused only after a kill of the stream's producer.
    producer = {s["stream"]: "bridge" for s in summary["streams"]}
    print("\nper stream (fifo: the recorder):")
    print(f"  {'stream':<10} {'published':>10} {'recorded':>10} {'lost':>8} {'unaccounted':>12}")
    checked = 0
    for s in summary["streams"]:
        if s.get("recorded") is None:
            continue
        checked += 1
        topic = f"{summary['prefix']}.{s['stream']}"
        pub, rec, lost = s["entries"], s["recorded"], rec_lost.get(topic, 0)
        miss = pub - rec - lost
        print(f"  {s['stream']:<10} {pub:>10} {rec:>10} {lost:>8} {miss:>12}")
        check(miss == 0, f"{s['stream']}: recorded + lost = published ({rec} + {lost} vs {pub})")
        # Charge each loss the poller saw (and what it missed at the end) to the kill before it.
        steps = [(t, n) for t, st, n in lost_steps if st == s["stream"]]
        rest = lost - sum(n for _, n in steps)
        if rest > 0:
            steps.append((float("inf"), rest))
        blamed = {}
        for t, n in steps:
            before_it = [k for k in kills if k[0] <= t]
            who = before_it[-1][1] if before_it else "(no kill)"
            blamed[who] = blamed.get(who, 0) + n
        for who, n in sorted(blamed.items()):
            print(f"    lost {n} after the kill of {who}")
        bad = {w: n for w, n in blamed.items() if w != producer.get(s["stream"])}
        check(not bad, f"{s['stream']}: nothing lost after a kill of a component that does not produce it"
              + (f" ({bad})" if bad else ""))
    check(checked > 0, f"fifo streams were checked ({checked})")
    parts = sorted(v for k, v in summary["files"].items() if k.startswith("recording"))
    print(f"\nrecording: {len(parts)} part(s): {', '.join(os.path.basename(p) for p in parts)}")
left = sorted(n for n in shm() - before if prefix and n.startswith(f"syncscan.{prefix}."))
check(not left, "no segment of the run left in /dev/shm" + (f": {left}" if left else ""))
# The check is on the total (VmHWM, the kernel's peak, against the median of the sampled
# VmRSS); the private memory (RssAnon, sampled every 0.25 s) and the touched Multi-Buffer pages
# (RssShmem) are printed beside it, to tell a component's own growth from its mapped rings.
print("\nmemory per component (MiB): peak VmHWM of its processes vs median sampled VmRSS;")
print("beside it private memory (RssAnon) sampled peak / median, and the median RssShmem")
for name in sorted(hwm):
    peak = max(hwm[name].values()) / 1024
    med = statistics.median(rss[name]) / 1024
    ratio = peak / med if med else float("inf")
    apeak, amed = max(anon[name]) / 1024, statistics.median(anon[name]) / 1024
    aratio = apeak / amed if amed else float("inf")
    line = (f"{name}: peak {peak:.1f} MiB, median {med:.1f} MiB ({ratio:.2f}x, {len(hwm[name])} process(es)); "
            f"private {apeak:.1f} / {amed:.1f} MiB ({aratio:.2f}x); shared {statistics.median(shmem[name]) / 1024:.1f} MiB")
    if not a.no_memory_check:
        check(ratio <= 2.0, line)
    else:
        print(f"  {line}")
print(f"\nchaos: {'FAILED: ' + '; '.join(failed) if failed else 'all checks passed'}")
if not failed and not a.out:
    shutil.rmtree(out, ignore_errors=True)
sys.exit(1 if failed else 0)
PY
