#!/usr/bin/env bash
# Fly the PX4 SITL cases on a loaded machine and write one table (docs/px4_sitl.md).
#
#   bash scripts/sitl_campaign.sh BUILD_DIR OUT_DIR [HOGS ...]
#
# BUILD_DIR  PX4 SITL build (scripts/build_px4_sitl.sh): BUILD_DIR/bin/px4
# OUT_DIR    one log per run, runs.jsonl (one JSON object per run) and table.md
# HOGS       the CPU hogs kept busy beside each condition (default: 1 2): busy-loop
#            processes at normal priority, as a second graph or a camera driver would be
#
# Per hog count: line 0.5 and 1.0 m/s, circle_0p5 and figure8_0p8 as processes and
# composed, and line 0.5 and circle_0p5 as processes with --record. Each run's outcome is
# the orchestrator's `px4_sitl result` (judged on the SIH stand-in's truth); "our
# failsafes" counts guidance's FAILSAFE lines, the recorder its reported drops.
set -uo pipefail
if [ $# -lt 2 ]; then
    echo "usage: $0 BUILD_DIR OUT_DIR [HOGS ...]" >&2
    exit 2
fi
BUILD=$(realpath "$1"); OUT=$(realpath -m "$2"); shift 2
HOGS=("$@"); [ ${#HOGS[@]} -eq 0 ] && HOGS=(1 2)
[ -x "$BUILD/bin/px4" ] || { echo "$BUILD/bin/px4: no PX4 SITL build" >&2; exit 2; }
cd "$(dirname "$0")/.."
mkdir -p "$OUT"; : > "$OUT/runs.jsonl"
export ROS_DOMAIN_ID=${ROS_DOMAIN_ID:-42} ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST

run() {  # NAME HOGS ARGS...
    local name=$1 hogs=$2; shift 2
    local pids=() i
    for ((i = 0; i < hogs; i++)); do python3 -c "while True: pass" & pids+=($!); done
    sleep 1
    local t0=$SECONDS
    timeout 400 .venv/bin/mpc-landing run --profile px4_sitl --px4-build "$BUILD" "$@" \
        > "$OUT/$name.log" 2>&1
    local rc=$? load
    load=$(cut -d' ' -f1 /proc/loadavg)
    [ ${#pids[@]} -gt 0 ] && kill "${pids[@]}" 2>/dev/null
    wait "${pids[@]}" 2>/dev/null
    .venv/bin/python - "$OUT/$name.log" "$name" "$hogs" "$rc" "$((SECONDS - t0))" "$load" "$*" \
        >> "$OUT/runs.jsonl" <<'EOF'
import json, re, sys
log, name, hogs, rc, wall, load, args = sys.argv[1:]
text = open(log, errors="replace").read()
m = re.search(r"px4_sitl result: (\{.*\})", text)
drops = re.findall(r"dropped (\d+)", text)
print(json.dumps({"run": name, "hogs": int(hogs), "args": args, "rc": int(rc),
                  "wall_s": int(wall), "load1": float(load),
                  "failsafes": len(re.findall(r"guidance\]: mode \S+ -> FAILSAFE", text)),
                  "recorder_dropped": int(drops[-1]) if drops else None,
                  "result": json.loads(m.group(1)) if m else None}))
EOF
    echo "[sitl_campaign] $name: rc $rc, load $load"
}

for h in "${HOGS[@]}"; do
    run "h${h}_line05" "$h" --platform-speed 0.5
    run "h${h}_line10" "$h" --platform-speed 1.0
    run "h${h}_circle" "$h" --scenario circle_0p5
    run "h${h}_fig8" "$h" --scenario figure8_0p8
    run "h${h}_line05_composed" "$h" --platform-speed 0.5 --composed
    run "h${h}_line10_composed" "$h" --platform-speed 1.0 --composed
    run "h${h}_circle_composed" "$h" --scenario circle_0p5 --composed
    run "h${h}_fig8_composed" "$h" --scenario figure8_0p8 --composed
    run "h${h}_line05_record" "$h" --platform-speed 0.5 --record "$OUT/bag_h${h}_line05"
    run "h${h}_circle_record" "$h" --scenario circle_0p5 --record "$OUT/bag_h${h}_circle"
done

.venv/bin/python - "$OUT/runs.jsonl" > "$OUT/table.md" <<'EOF'
import json, sys
rows = [json.loads(line) for line in open(sys.argv[1]) if line.strip()]
print("| case | hogs | nodes | record | landed | surface | error | contact | our failsafes "
      "| PX4 failsafes | recorder dropped | load (1 min) |")
print("|---|---|---|---|---|---|---|---|---|---|---|---|")
for d in rows:
    r, a = d["result"] or {}, d["args"]
    case = " ".join(w for w in a.split() if w not in ("--composed", "--record")
                    and not w.startswith("/"))
    landed = "yes" if r.get("outcome") == "LANDED" else f"no: {r.get('guidance_mode', '?')}"
    err = r.get("touchdown_error_m")
    speed = r.get("relative_speed_mps")
    print(f"| {case} | {d['hogs']} | {'composed' if '--composed' in a else 'processes'} "
          f"| {'yes' if '--record' in a else 'no'} | {landed} | {r.get('surface', '-')} "
          f"| {'-' if err is None else f'{100 * err:.1f} cm'} "
          f"| {'-' if speed is None else f'{speed:.2f} m/s'} | {d['failsafes']} "
          f"| {len(r.get('px4_failsafes', []))} | {d['recorder_dropped'] or '-'} "
          f"| {d['load1']} |")
n = sum((d["result"] or {}).get("outcome") == "LANDED" for d in rows)
print(f"\n{n} of {len(rows)} landed on the pad.")
EOF
cat "$OUT/table.md"
