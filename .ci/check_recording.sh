#!/usr/bin/env bash
# Checks rove's recordings with the real clients: the Python `mcap` + `mcap-ros2-support`
# readers decode every message, `rerun rrd verify` / `rerun mcap info` read the files, two runs
# with 1 and 2 threads give identical recordings, the maps lie where the scans hit (in the .rrd
# as the viewer draws it and in the MCAP), the .rrd names itself, `rove replay` converts a bag
# of an independent writer (and its truncated copy), the live view streams the same recording,
# headless Chromium draws a run served by `rove view --web`, and a killed run leaves a readable
# MCAP.
# Needs the `rove` binary built (ROVE=path overrides) and Python 3 with venv.
set -euo pipefail
cd "$(dirname "$0")/.."
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$HOME/.cache/rove-target}"
VENV="${ROVE_VENV:-$HOME/.cache/rove-venv}"
if [ ! -x "$VENV/bin/rerun" ] || ! "$VENV/bin/python" -c "import mcap, mcap_ros2, websocket, PIL" 2>/dev/null; then
    python3 -m venv "$VENV"
    "$VENV/bin/pip" install --quiet "rerun-sdk==0.36.3" mcap mcap-ros2-support lz4 websocket-client pillow
fi
command -v chromium >/dev/null || { echo "chromium is missing (.ci/install installs it: apt-get install chromium)"; exit 1; }
PY="$VENV/bin/python"
RERUN="$VENV/bin/rerun"
"$RERUN" analytics disable >/dev/null 2>&1 || true
if [ -z "${ROVE:-}" ]; then
    # The binary `cargo test --workspace --release` already built; `cargo build --release
    # --bin rove` resolves the same features (tools/Cargo.toml keeps it so) and reuses it.
    cargo build --release --bin rove --quiet
    ROVE="$CARGO_TARGET_DIR/release/rove"
fi
WORK="$(mktemp -d)"
trap 'rm -rf "$WORK"' EXIT
passed=0
failed=0
step() {
    local name="$1"
    shift
    if "$@"; then
        echo "ok: $name"
        passed=$((passed + 1))
    else
        echo "FAILED: $name"
        failed=$((failed + 1))
    fi
}

RAYON_NUM_THREADS=1 "$ROVE" run scenes/office_team.ron --duration 5 --quiet --out "$WORK/t1"
RAYON_NUM_THREADS=2 "$ROVE" run scenes/office_team.ron --duration 5 --quiet --out "$WORK/t2"
step "python mcap + mcap-ros2-support decode every message, counts and poses match" \
    "$PY" tools/tests/record_clients.py check "$WORK/t1" --beams 1081
step "rerun rrd verify (run)" "$RERUN" rrd verify "$WORK/t1/run.rrd"
step "rerun mcap info" bash -c "'$RERUN' mcap info '$WORK/t1/run.mcap' > '$WORK/info.txt' && grep -q 'sensor_msgs/msg/LaserScan' '$WORK/info.txt'"
step "rove replay" "$ROVE" replay "$WORK/t1/run.mcap" --rrd "$WORK/t1/replay.rrd"
step "rerun rrd verify (replay)" "$RERUN" rrd verify "$WORK/t1/replay.rrd"
step "MCAP byte-identical with RAYON_NUM_THREADS=1 and 2" cmp "$WORK/t1/run.mcap" "$WORK/t2/run.mcap"
step "rerun rrd compare --unordered (1 vs 2 threads)" "$RERUN" rrd compare --unordered "$WORK/t1/run.rrd" "$WORK/t2/run.rrd"
step "maps lie where the scans hit (run.rrd as drawn, run.mcap with row 0 at the origin)" \
    "$PY" tools/tests/record_clients.py map-alignment "$WORK/t1"
step "run.rrd: recording name, run properties, plot names with units, blueprint" \
    "$PY" tools/tests/record_clients.py describe "$WORK/t1" --scene office_team

# A single-robot ROS 2 bag from an independent writer: lz4, /rosout, a topic of a type rove does
# not know (/chatter), /tf_static, frames without a namespace, a message that does not decode,
# and a truncated copy.
step "mcap-ros2-support writes a single-robot bag" "$PY" tools/tests/ros2_bag.py write "$WORK/bag"
step "rove replay: the bag (unknown /chatter listed, the bad message counted)" bash -c \
    "'$ROVE' replay '$WORK/bag/bag.mcap' --rrd '$WORK/bag/bag.rrd' 2> '$WORK/bag/err.txt' && grep -q 'skipped topic /chatter' '$WORK/bag/err.txt' && grep -q 'do not decode' '$WORK/bag/err.txt'"
step "rove replay: the truncated bag, with a warning" bash -c \
    "'$ROVE' replay '$WORK/bag/bag_cut.mcap' --rrd '$WORK/bag/bag_cut.rrd' 2> '$WORK/bag/cut.txt' && grep -q 'warning' '$WORK/bag/cut.txt'"
step "replayed bag: scans on the walls through /tf_static, map aligned, /rosout logged, the cut bag in part" \
    "$PY" tools/tests/ros2_bag.py check "$WORK/bag"
step "rerun rrd verify (replayed bag)" "$RERUN" rrd verify "$WORK/bag/bag.rrd"

# The live view. `--connect`: a headless Rerun server saves what it receives while the run goes
# on; `--viewer`: rove starts the viewer itself (here a `rerun` that saves instead of drawing,
# through ROVE_RERUN). Both streams, and the files, hold the same data as a run without a viewer.
free_port() { "$PY" -c 'import socket; s = socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])'; }
mkdir -p "$WORK/live"
port="$(free_port)"
setsid "$RERUN" --port "$port" --save "$WORK/live/received.rrd" >/dev/null 2>&1 &
server=$!
sleep 2
"$ROVE" run --duration 5 --quiet --connect "rerun+http://127.0.0.1:$port/proxy" --out "$WORK/live/connect"
"$ROVE" run --duration 5 --quiet --out "$WORK/live/plain"
kill -TERM -- "-$server"
wait "$server" 2>/dev/null || true
step "rove run --connect: the file is the same as without a viewer" "$RERUN" rrd compare --unordered "$WORK/live/connect/run.rrd" "$WORK/live/plain/run.rrd"
step "rove run --connect: the server received the whole recording" "$RERUN" rrd compare --unordered "$WORK/live/received.rrd" "$WORK/live/plain/run.rrd"
cat > "$WORK/live/rerun-saving" <<EOF
#!/usr/bin/env bash
# rerun, saving what it receives to spawned.rrd instead of opening a window.
[ "\$1" = "--version" ] && exec "$RERUN" --version
exec "$RERUN" --save "$WORK/live/spawned.rrd" "\$@"
EOF
chmod +x "$WORK/live/rerun-saving"
ROVE_RERUN="$WORK/live/rerun-saving" "$ROVE" run --duration 5 --quiet --viewer --viewer-port "$(free_port)" --out "$WORK/live/spawn"
sleep 1
pkill -TERM -f "$WORK/live/spawned.rrd" || true
sleep 2
step "rove run --viewer: the viewer it started received the whole recording" "$RERUN" rrd compare --unordered "$WORK/live/spawned.rrd" "$WORK/live/plain/run.rrd"
step "rove run --viewer without a viewer installed: says how to install one, runs nothing" bash -c \
    "! ROVE_RERUN=/nonexistent/rerun '$ROVE' run --duration 1 --quiet --viewer --out '$WORK/live/none' 2> '$WORK/live/none.txt' && grep -q 'pip install rerun-sdk==0.36.3' '$WORK/live/none.txt' && [ ! -e '$WORK/live/none' ]"

# The web viewer in a real browser: `rove view --web` serves a 20 s office run, headless Chromium
# renders it, and the screenshot must show the map with the scans on its walls.
"$ROVE" run --duration 20 --quiet --out "$WORK/web"
step "rove view --web: headless Chromium draws the map where the scans hit" \
    env ROVE_RERUN="$RERUN" "$PY" tools/tests/web_view.py "$ROVE" "$WORK/web" "$WORK/web/screenshot.png"

# Fault tolerance: SIGKILL a long run after a few seconds.
"$ROVE" run scenes/office_team.ron --duration 3600 --quiet --out "$WORK/killed" &
pid=$!
sleep 4
kill -KILL "$pid"
wait "$pid" 2>/dev/null || true
step "killed run: MCAP readable up to its last complete chunk" "$PY" tools/tests/record_clients.py partial "$WORK/killed/run.mcap"

echo "recording client checks: $passed passed, $failed failed"
[ "$failed" -eq 0 ]
