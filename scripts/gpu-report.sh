#!/usr/bin/env bash
# The GPU report of issue 12, as one command: the sampler bench (GPU against the CPU's early
# exit, work next to time), the closed-loop ticks of paper-mc seeds 0-4 (work and tick time of
# both early exits, examples/tick_work.rs), the fleet load (64 `dense` sessions: GPU coalesced, GPU one
# submission per tick, CPU) and a 20-run robust lockstep Monte Carlo on `dense` (GPU, CPU), then
# one table with the adapter's name; also the fixed cost of a call (the sampler bench's
# floor_1x1 and the adapter's empty round trips, examples/round_trip.rs).
#
#   scripts/gpu-report.sh prepare   # here: build the five programs into .gpu-report/ (stripped)
#   scripts/gpu-report.sh [run]     # there: run them (or build them first where cargo can)
#
# A machine without network (the `device` tool's) cannot fetch crates: build here with
# `prepare`, then run `scripts/gpu-report.sh` there with `.gpu-report` carried. Outputs go to
# $OUT (the device tool's folder) or out/gpu-report: report.md (the table), bench.txt,
# round_trip.jsonl, ticks.jsonl, fleet-*.json, mc-*/table.json, info.json.
#
# Environment: GPU_REPORT_BIN (the programs' folder, default .gpu-report), FLEET_S (seconds per
# fleet run, default 20), MC_RUNS (runs per mode, default 20), BENCH_MEASURE_S (criterion
# measurement time per case, default 3).
set -euo pipefail
cd "$(dirname "$0")/.."

bin=${GPU_REPORT_BIN:-.gpu-report}
out=${OUT:-out/gpu-report}
fleet_s=${FLEET_S:-20}
mc_runs=${MC_RUNS:-20}
measure_s=${BENCH_MEASURE_S:-3}

prepare() {
    cargo build --release --locked --bin ccoguide --example load --example tick_work --example round_trip
    local bench
    # The sampler bench's own artifact (cargo may report the library's binary after it).
    bench=$(cargo bench --locked --bench sampler --no-run --message-format=json 2>/dev/null |
        grep '"kind":\["bench"\]' | grep '"name":"sampler"' |
        sed -n 's/.*"executable":"\([^"]*\)".*/\1/p' | tail -n 1)
    [ -x "$bench" ] || { echo "gpu-report: the sampler bench did not build" >&2; exit 1; }
    mkdir -p "$bin"
    cp target/release/ccoguide target/release/examples/load target/release/examples/tick_work \
        target/release/examples/round_trip "$bin/"
    cp "$bench" "$bin/sampler-bench"
    strip "$bin"/ccoguide "$bin"/load "$bin"/tick_work "$bin"/round_trip "$bin"/sampler-bench 2>/dev/null || true
    du -sh "$bin"
}

case "${1:-run}" in
prepare)
    prepare
    exit 0
    ;;
run) ;;
*)
    echo "usage: scripts/gpu-report.sh [prepare|run]" >&2
    exit 2
    ;;
esac

if [ ! -x "$bin/ccoguide" ] || [ ! -x "$bin/round_trip" ]; then
    command -v cargo >/dev/null || {
        echo "gpu-report: programs missing from $bin and no cargo: run 'scripts/gpu-report.sh prepare' first" >&2
        exit 1
    }
    prepare
fi
mkdir -p "$out"
export NODEVICE_SELECT=1

echo "== adapter" >&2
"$bin/ccoguide" info >"$out/info.json"
cat "$out/info.json" >&2

echo "== sampler bench (criterion, ${measure_s} s per case)" >&2
"$bin/sampler-bench" --bench --warm-up-time 1 --measurement-time "$measure_s" \
    --output-format bencher 2>&1 | tee "$out/bench.txt" >&2

echo "== the adapter's own floor: empty round trips (examples/round_trip.rs)" >&2
"$bin/round_trip" --dispatches 0,1,4 --copies 0,10 | tee "$out/round_trip.jsonl" >&2

echo "== closed-loop ticks: paper-mc seeds 0-4, default and dense" >&2
"$bin/tick_work" | tee "$out/ticks.jsonl" >&2

fleet() { # name, then load's flags
    local name=$1
    shift
    echo "== fleet $name" >&2
    "$bin/load" --scenario sessions --samples dense --clients 64 --duration "$fleet_s" "$@" \
        >"$out/fleet-$name.json"
    cat "$out/fleet-$name.json" >&2
}
fleet gpu-coalesced --backend gpu
fleet gpu-one-per-tick --backend gpu --max-batch 1
fleet cpu --backend cpu

for b in gpu cpu; do
    echo "== Monte Carlo, $mc_runs runs per mode, dense, $b" >&2
    "$bin/ccoguide" montecarlo --runs "$mc_runs" --modes robust --samples dense --backend "$b" --mcap none \
        --out "$out/mc-$b" >/dev/null
done

python3 - "$out" <<'EOF' | tee "$out/report.md"
import json, re, sys
out = sys.argv[1]
info = json.load(open(f"{out}/info.json"))
adapters, chosen = info.get("adapters", []), info.get("chosen")
a = adapters[chosen] if isinstance(chosen, int) and chosen < len(adapters) else {}
name = a.get("name", "no adapter")
print(f"# GPU report: {name} ({a.get('device_type', '?')}, {a.get('driver_info', '?')})\n")
print(f"`auto` answers on: {info.get('auto_backend')}; kernel shape: {json.dumps(info.get('shape'))}; "
      f"crossover: {json.dumps(info.get('auto_crossover'))}\n")
ns = {}
for line in open(f"{out}/bench.txt"):
    m = re.match(r"test (\S+)\s+\.\.\. bench:\s+([\d,]+) ns/iter", line)
    if m:
        ns[m.group(1)] = int(m.group(2).replace(",", ""))
work = {}
for line in open(f"{out}/bench.txt"):
    m = re.match(r"(\S+): .*work: CPU early exit (\d+) pairs, (\d+) pair-steps", line)
    if m:
        work.setdefault(m.group(1), {})["cpu"] = int(m.group(3))
    m = re.match(r"(\S+): work: GPU early exit (\d+) pairs, (\d+) pair-steps", line)
    if m:
        work.setdefault(m.group(1), {})["gpu"] = int(m.group(3))
print("## Sampler bench (one tick end to end)\n")
print("| size | CPU early exit [ms] | GPU [ms] | GPU exhaustive [ms] | GPU ÷ CPU | pair-steps GPU ÷ CPU |")
print("| --- | --- | --- | --- | --- | --- |")
for key in sorted({k.split("/", 2)[2] for k in ns if k.startswith("sampler/cpu_early_exit/")},
                  key=lambda s: [int(x) for x in re.findall(r"\d+", s)]):
    c = ns.get(f"sampler/cpu_early_exit/{key}")
    g = ns.get(f"sampler/gpu/{key}")
    ge = ns.get(f"sampler/gpu_exhaustive/{key}")
    w = work.get(key, {})
    f = lambda x: f"{x / 1e6:.3f}" if x else "—"
    r = f"{g / c:.2f}" if c and g else "—"
    wr = f"{w['gpu'] / w['cpu']:.2f}" if w.get("cpu") and w.get("gpu") is not None else "—"
    print(f"| {key} | {f(c)} | {f(g)} | {f(ge)} | {r} | {wr} |")
for k in sorted(ns):
    if "batch_8" in k:
        print(f"| {k.split('/', 1)[1]} | | {ns[k] / 1e6:.3f} | | | |")
print("\n## Fixed cost per call\n")
print("| what | median [µs] |")
print("| --- | --- |")
for k, what in [("sampler/floor_1x1/0obs/cpu_early_exit", "CPU tick, 1 × 1 sample, no obstacle"),
                ("sampler/floor_1x1/0obs/gpu", "GPU tick, 1 × 1 sample, no obstacle")]:
    if k in ns:
        print(f"| {what} | {ns[k] / 1e3:.0f} |")
for line in open(f"{out}/round_trip.jsonl"):
    r = json.loads(line)
    print(f"| adapter round trip: {r['dispatches']} dispatches, {r['copies']} extra copies, map | "
          f"{r['round_trip_p50_us']:.0f} |")
print("\n## Closed-loop ticks (`paper-mc` seeds 0–4, robust; examples/tick_work.rs)\n")
print("| preset | ticks | pair-steps CPU | pair-steps GPU | GPU ÷ CPU | tick p50 CPU [ms] | tick p50 GPU [ms] | GPU ÷ CPU | ticks choosing differently |")
print("| --- | --- | --- | --- | --- | --- | --- | --- | --- |")
for line in open(f"{out}/ticks.jsonl"):
    r = json.loads(line)
    print(f"| {r['preset']} | {r['ticks']} | {r['cpu']['pair_steps']:,} | {r['gpu']['pair_steps']:,} | "
          f"{r['pair_steps_gpu_over_cpu']:.2f} | {r['cpu']['tick_p50_us'] / 1e3:.3f} | "
          f"{r['gpu']['tick_p50_us'] / 1e3:.3f} | {r['tick_p50_gpu_over_cpu']:.2f} | {r['ticks_choosing_differently']} |")
print("\n## Fleet: 64 `dense` sessions\n")
print("| evaluator | ticks/s | p50 · p99 [ms] | ticks per call | GPU fallbacks |")
print("| --- | --- | --- | --- | --- |")
fleet = {}
for n in ["gpu-coalesced", "gpu-one-per-tick", "cpu"]:
    r = json.load(open(f"{out}/fleet-{n}.json"))
    fleet[n] = r["throughput_per_s"]
    mb = r.get("mean_batch")
    print(f"| {n} | {r['throughput_per_s']:.0f} | {r['ok_p50_ms']:.1f} · {r['ok_p99_ms']:.1f} | "
          f"{mb:.1f} | {r.get('gpu_fallbacks')} |" if mb is not None else
          f"| {n} | {r['throughput_per_s']:.0f} | {r['ok_p50_ms']:.1f} · {r['ok_p99_ms']:.1f} | — | — |")
print(f"\nGPU coalesced ÷ CPU: {fleet['gpu-coalesced'] / fleet['cpu']:.2f}; "
      f"coalesced ÷ one per tick: {fleet['gpu-coalesced'] / fleet['gpu-one-per-tick']:.2f}\n")
print("## Lockstep Monte Carlo on `dense`\n")
print("| backend | robust runs | wall [s] | answered by | CR |")
print("| --- | --- | --- | --- | --- |")
walls = {}
for b in ["gpu", "cpu"]:
    t = json.load(open(f"{out}/mc-{b}/table.json"))
    walls[b] = t["wall_s"]
    modes = t["modes"]
    items = modes.items() if isinstance(modes, dict) else [(m["mode"], m) for m in modes]
    cr = ", ".join(f"{m} {s.get('collision_rate')}" for m, s in items)
    print(f"| {b} | {t['runs']} | {t['wall_s']:.1f} | {t['backend']} | {cr} |")
print(f"\nGPU ÷ CPU wall: {walls['gpu'] / walls['cpu']:.2f}")
EOF
