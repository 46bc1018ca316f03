#!/usr/bin/env bash
# Runs every Explore-Bench scene with 1, 2 and 4 robots and prints a Markdown table of T_90,
# T_99, total distance and overlap (needs ../shared/data/explore-bench and a release build).
# Usage: tools/scripts/explore_bench_table.sh [ROVE_BINARY] [OUT_DIR]
set -euo pipefail
cd "$(dirname "$0")/../.."
rove="${1:-target/release/rove}"
out="${2:-runs/explore-bench}"
echo "| map | robots | T_90 (s) | T_99 (s) | coverage | total distance (m) | overlap | wall (s) |"
echo "|---|---|---|---|---|---|---|---|"
for scene in scenes/explore_bench_*.ron; do
    name=$(basename "$scene" .ron)
    name=${name#explore_bench_}
    for n in 1 2 4; do
        dir="$out/$name-$n"
        "$rove" run "$scene" --robots "$n" --duration 600 --no-record --quiet --out "$dir"
        python3 - "$dir/metrics.json" "$name" "$n" <<'PY'
import json, sys
m = json.load(open(sys.argv[1]))
f = lambda v: "never" if v is None else f"{v:.1f}"
print(f"| {sys.argv[2]} | {sys.argv[3]} | {f(m['t90_secs'])} | {f(m['t99_secs'])} | {m['coverage']*100:.1f}% | {m['distance_total_m']:.1f} | {m['overlap']:.2f} | {m['wall_secs']:.1f} |")
PY
    done
done
