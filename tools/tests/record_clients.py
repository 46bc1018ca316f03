#!/usr/bin/env python3
"""Checks rove's recordings with the real clients (the `mcap` and `mcap-ros2-support` readers).

    record_clients.py check RUN_DIR [--beams N]   decode every message of RUN_DIR/run.mcap and
                                                  check it against record_stats.json and traj.csv
    record_clients.py partial FILE.mcap           a killed run's MCAP: streamable up to its last
                                                  complete chunk, every message there decodes
    record_clients.py describe RUN_DIR --scene S  run.rrd names itself: recording name, the run's
                                                  properties, plot names with units, a blueprint
                                                  with separate plots, walls, an event log
    record_clients.py map-alignment RUN_DIR       the maps lie where the scans hit: in run.rrd
                                                  (decoded as rerun 0.36 draws a GridMap) and in
                                                  run.mcap (nav_msgs/OccupancyGrid, row 0 at the
                                                  origin)

Exits non-zero with one line per problem.
"""

import argparse
import csv
import json
import math
import sys
from collections import Counter
from pathlib import Path

from mcap.exceptions import McapError
from mcap.reader import NonSeekingReader, make_reader
from mcap.records import Chunk, Message
from mcap.stream_reader import StreamReader, breakup_chunk
from mcap_ros2.decoder import DecoderFactory

EXPECTED_SCHEMAS = {
    "/clock": "rosgraph_msgs/msg/Clock",
    "/tf": "tf2_msgs/msg/TFMessage",
    "/tf_static": "tf2_msgs/msg/TFMessage",
    "/map": "nav_msgs/msg/OccupancyGrid",
    "/coverage": "std_msgs/msg/Float64",
    "/rosout": "rcl_interfaces/msg/Log",
}
PER_ROBOT_SCHEMAS = {
    "scan": "sensor_msgs/msg/LaserScan",
    "odom": "nav_msgs/msg/Odometry",
    "ground_truth": "geometry_msgs/msg/PoseStamped",
    "estimate_error": "std_msgs/msg/Float64",
    "plan": "nav_msgs/msg/Path",
    "map": "nav_msgs/msg/OccupancyGrid",
    "frontiers": "geometry_msgs/msg/PoseArray",
}

problems = []


def expect(ok, message):
    if not ok:
        problems.append(message)
    return ok


def yaw(q):
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


def stamp_ns(t):
    return t.sec * 1_000_000_000 + t.nanosec


def check_run(run_dir: Path, beams: int) -> None:
    mcap_path = run_dir / "run.mcap"
    stats = json.loads((run_dir / "record_stats.json").read_text())["mcap"]
    with open(mcap_path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        header = reader.get_header()
        expect(header.profile == "ros2", f"{mcap_path}: profile {header.profile!r}, expected 'ros2'")
        summary = reader.get_summary()
        expect(summary is not None and summary.statistics is not None, f"{mcap_path}: no summary/statistics")
        expect(len(summary.chunk_indexes) > 0, f"{mcap_path}: no chunk indexes")
        for chunk in summary.chunk_indexes:
            expect(chunk.compression == "zstd", f"{mcap_path}: chunk compression {chunk.compression!r}")
            expect(len(chunk.message_index_offsets) > 0, f"{mcap_path}: a chunk without message indexes")
        for channel in summary.channels.values():
            schema = summary.schemas[channel.schema_id]
            expect(channel.message_encoding == "cdr", f"{channel.topic}: message encoding {channel.message_encoding}")
            expect(schema.encoding == "ros2msg", f"{channel.topic}: schema encoding {schema.encoding}")
            expect("offered_qos_profiles" in channel.metadata, f"{channel.topic}: no offered_qos_profiles")
            want = EXPECTED_SCHEMAS.get(channel.topic) or PER_ROBOT_SCHEMAS.get(channel.topic.rsplit("/", 1)[-1])
            expect(want == schema.name, f"{channel.topic}: schema {schema.name}, expected {want}")

        counts = Counter()
        truth = {}
        scans = 0
        tf_frames = set()
        last_time = -1
        for schema, channel, message, decoded in reader.iter_decoded_messages(log_time_order=False):
            counts[channel.topic] += 1
            expect(message.log_time == message.publish_time, f"{channel.topic}: log time != publish time")
            expect(message.log_time >= last_time, f"{channel.topic}: log time goes back")
            last_time = message.log_time
            name = schema.name
            if name == "sensor_msgs/msg/LaserScan":
                scans += 1
                expect(len(decoded.ranges) == beams, f"{channel.topic}: {len(decoded.ranges)} ranges, expected {beams}")
                expect(abs(decoded.angle_min + (beams - 1) * decoded.angle_increment - decoded.angle_max) < 1e-4,
                       f"{channel.topic}: angle_max does not match angle_min + (n-1) increment")
                hits = [r for r in decoded.ranges if math.isfinite(r)]
                expect(all(decoded.range_min <= r <= decoded.range_max for r in hits), f"{channel.topic}: range outside limits")
                expect(stamp_ns(decoded.header.stamp) == message.log_time, f"{channel.topic}: stamp != log time")
            elif name == "tf2_msgs/msg/TFMessage":
                for t in decoded.transforms:
                    tf_frames.add((t.header.frame_id, t.child_frame_id))
            elif name == "geometry_msgs/msg/PoseStamped":
                robot = channel.topic.split("/")[1]
                p = decoded.pose
                truth[(robot, message.log_time)] = (p.position.x, p.position.y, yaw(p.orientation))
            elif name == "nav_msgs/msg/Odometry":
                expect(decoded.header.frame_id.endswith("/odom") and decoded.child_frame_id.endswith("/base_link"),
                       f"{channel.topic}: frames {decoded.header.frame_id} -> {decoded.child_frame_id}")
            elif name == "nav_msgs/msg/OccupancyGrid":
                expect(len(decoded.data) == decoded.info.width * decoded.info.height, f"{channel.topic}: data size")
                expect(set(decoded.data) <= set(range(-1, 101)), f"{channel.topic}: cell values outside -1..100")

    for topic, n in stats["messages_per_topic"].items():
        expect(counts[topic] == n, f"{topic}: decoded {counts[topic]} messages, the recorder wrote {n}")
    expect(sum(counts.values()) == stats["messages"], f"total {sum(counts.values())} != recorder's {stats['messages']}")
    expect(set(counts) == set(stats["messages_per_topic"]), f"topics differ: {sorted(counts)} vs {sorted(stats['messages_per_topic'])}")

    with open(run_dir / "traj.csv") as f:
        rows = list(csv.DictReader(f))
    robots = sorted({r["robot"] for r in rows})
    for robot in robots:
        for frames in [("map", f"{robot}/odom"), (f"{robot}/odom", f"{robot}/base_link"), ("map", f"{robot}/base_link_gt"),
                       (f"{robot}/base_link", f"{robot}/laser")]:
            expect(frames in tf_frames, f"/tf, /tf_static: no transform {frames[0]} -> {frames[1]}")
    matched = 0
    for r in rows:
        key = (r["robot"], round(float(r["time_secs"]) * 1e9))
        if key in truth:
            x, y, th = truth[key]
            ok = abs(x - float(r["gt_x"])) < 1e-5 and abs(y - float(r["gt_y"])) < 1e-5
            ok = ok and abs(math.remainder(th - float(r["gt_theta"]), 2 * math.pi)) < 1e-5
            expect(ok, f"ground truth of {r['robot']} at tick {r['tick']}: MCAP {truth[key]} vs traj.csv {r['gt_x']},{r['gt_y']},{r['gt_theta']}")
            matched += 1
    expect(matched == len(rows) and matched > 0, f"only {matched} of {len(rows)} traj.csv rows found in the MCAP")
    print(f"{mcap_path}: {sum(counts.values())} messages on {len(counts)} topics decoded; {scans} scans of {beams} beams; "
          f"{matched} poses match traj.csv; counts match record_stats.json")


def occupied_near(cell_value, col, row, width, height):
    """Whether a cell within one cell of (col, row) is occupied (>= 65)."""
    for dr in (-1, 0, 1):
        for dc in (-1, 0, 1):
            c, r = col + dc, row + dr
            if 0 <= c < width and 0 <= r < height:
                v = cell_value(c, r)
                if 65 <= v <= 100:
                    return True
    return False


def hits_on_walls(points, cell_value, origin, cell_m, width, height, top_row_first):
    """The fraction of `points` (world x, y) lying within one cell of an occupied cell of a grid
    whose lower-left corner is `origin`; `top_row_first`: the grid's row 0 is its top row (an
    image, as a GridMap is drawn), otherwise its bottom row (ROS)."""
    on = 0
    for x, y in points:
        col = math.floor((x - origin[0]) / cell_m)
        row_up = math.floor((y - origin[1]) / cell_m)
        row = height - 1 - row_up if top_row_first else row_up
        if occupied_near(cell_value, col, row, width, height):
            on += 1
    return on / max(len(points), 1)


def rrd_column(batch, name):
    i = batch.schema.get_field_index(name)
    return batch.column(i) if i >= 0 else None


def check_map_alignment(run_dir: Path) -> None:
    from rerun.experimental import RrdReader

    # The .rrd: the merged map as logged (`/world/map`), and the scan hits drawn in the world.
    maps = []  # (tick, image bytes, width, height, cell_m, (x, y))
    scans = []  # (tick, [(x, y)])
    for chunk in RrdReader(run_dir / "run.rrd").stream():
        path = chunk.entity_path
        if chunk.is_static or not (path == "/world/map" or (path.startswith("/world/robots/") and path.endswith("/scan"))):
            continue
        batch = chunk.to_record_batch()
        ticks = rrd_column(batch, "tick").to_pylist()
        if path == "/world/map":
            data = rrd_column(batch, "GridMap:data")
            formats = rrd_column(batch, "GridMap:format").to_pylist()
            cells = rrd_column(batch, "GridMap:cell_size").to_pylist()
            translations = rrd_column(batch, "GridMap:translation").to_pylist()
            for i, tick in enumerate(ticks):
                if data[i].as_py() is None:
                    continue
                image = bytes(data[i].as_py()[0])
                fmt = formats[i][0]
                maps.append((tick, image, fmt["width"], fmt["height"], cells[i][0], translations[i][0][:2]))
        else:
            for tick, positions in zip(ticks, rrd_column(batch, "Points3D:positions").to_pylist()):
                if positions:
                    scans.append((tick, [(p[0], p[1]) for p in positions]))
    if not expect(maps and scans, f"{run_dir}/run.rrd: no /world/map ({len(maps)}) or no scans ({len(scans)})"):
        return
    tick, image, width, height, cell_m, origin = max(maps, key=lambda m: m[0])
    recent = [p for t, points in scans if tick - 40 <= t <= tick for p in points]
    expect(len(image) == width * height, f"run.rrd: map of {len(image)} bytes for {width} x {height}")
    value = lambda c, r: image[r * width + c]  # noqa: E731
    drawn = hits_on_walls(recent, value, origin, cell_m, width, height, top_row_first=True)
    upside_down = hits_on_walls(recent, value, origin, cell_m, width, height, top_row_first=False)
    expect(drawn >= 0.8, f"run.rrd: only {drawn:.0%} of {len(recent)} scan hits lie on a wall of the map as drawn "
                         f"(upside down: {upside_down:.0%})")
    print(f"{run_dir}/run.rrd: {drawn:.1%} of {len(recent)} scan hits near tick {tick} on walls of the drawn map "
          f"(read upside down: {upside_down:.1%})")

    # The MCAP: /map and each /<robot>/scan placed with /tf (map -> odom -> base_link) at its stamp
    # and /tf_static (base_link -> laser, the scans' frame).
    last_map = None
    tf = {}  # (parent, child) -> {stamp: (x, y, yaw)}
    mounts = {}  # child -> (parent, (x, y, yaw)), from /tf_static
    scan_msgs = []
    with open(run_dir / "run.mcap", "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for schema, channel, message, decoded in reader.iter_decoded_messages(log_time_order=False):
            if channel.topic == "/map":
                last_map = (message.log_time, decoded)
            elif channel.topic == "/tf_static":
                for t in decoded.transforms:
                    q, p = t.transform.rotation, t.transform.translation
                    mounts[t.child_frame_id] = (t.header.frame_id, (p.x, p.y, yaw(q)))
            elif schema.name == "tf2_msgs/msg/TFMessage":
                for t in decoded.transforms:
                    q, p = t.transform.rotation, t.transform.translation
                    tf.setdefault((t.header.frame_id, t.child_frame_id), {})[stamp_ns(t.header.stamp)] = (p.x, p.y, yaw(q))
            elif schema.name == "sensor_msgs/msg/LaserScan":
                scan_msgs.append(decoded)
    if not expect(last_map is not None and scan_msgs, f"{run_dir}/run.mcap: no /map or no scans"):
        return
    map_time, grid = last_map
    points = []
    for scan in scan_msgs:
        stamp = stamp_ns(scan.header.stamp)
        if not (map_time - 1_000_000_000 <= stamp <= map_time):
            continue
        if not expect(scan.header.frame_id in mounts, f"{scan.header.frame_id}: no /tf_static mount"):
            return
        base, mount = mounts[scan.header.frame_id]
        odom = base.rsplit("/", 1)[0] + "/odom"
        a, b = tf.get(("map", odom), {}).get(stamp), tf.get((odom, base), {}).get(stamp)
        if a is None or b is None:
            continue
        for c in (b, mount):
            a = (a[0] + math.cos(a[2]) * c[0] - math.sin(a[2]) * c[1],
                 a[1] + math.sin(a[2]) * c[0] + math.cos(a[2]) * c[1], a[2] + c[2])
        x, y, th = a
        for i, r in enumerate(scan.ranges):
            if math.isfinite(r) and scan.range_min <= r < scan.range_max:
                angle = th + scan.angle_min + i * scan.angle_increment
                points.append((x + r * math.cos(angle), y + r * math.sin(angle)))
    info = grid.info
    w, h = info.width, info.height
    cells = grid.data
    value = lambda c, r: cells[r * w + c]  # noqa: E731
    origin = (info.origin.position.x, info.origin.position.y)
    ros = hits_on_walls(points, value, origin, info.resolution, w, h, top_row_first=False)
    flipped = hits_on_walls(points, value, origin, info.resolution, w, h, top_row_first=True)
    expect(points and ros >= 0.8, f"run.mcap: only {ros:.0%} of {len(points)} scan hits lie on a wall of /map read "
                                  f"with row 0 at the origin (row 0 at the top: {flipped:.0%})")
    print(f"{run_dir}/run.mcap: {ros:.1%} of {len(points)} scan hits on walls of /map with row 0 at origin y "
          f"(row 0 at the top: {flipped:.1%})")


def check_describe(run_dir: Path, scene: str) -> None:
    from rerun.experimental import RrdReader

    rrd = run_dir / "run.rrd"
    reader = RrdReader(rrd)
    static = {}  # entity -> {column: first value}
    entities = set()
    for chunk in reader.stream():
        entities.add(chunk.entity_path)
        batch = chunk.to_record_batch()
        if chunk.is_static:
            row = static.setdefault(chunk.entity_path, {})
            for name in batch.schema.names:
                if not name.startswith("rerun.controls."):
                    row[name] = batch.column(batch.schema.get_field_index(name)).to_pylist()[-1]
    info = static.get("/__properties", {})
    name = (info.get("RecordingInfo:name") or [None])[0]
    expect(name is not None and name.startswith(f"rove: {scene} "), f"{rrd}: recording name {name!r}")
    run = static.get("/__properties/run", {})
    for key in ("scene", "seed", "strategy", "robots"):
        expect(any(c.split(":")[-1] == key for c in run), f"{rrd}: no run property {key!r} (has {sorted(run)})")
    scene_value = next((v for c, v in run.items() if c.split(":")[-1] == "scene"), None)
    expect(scene_value == [scene], f"{rrd}: scene property {scene_value!r}")
    coverage = static.get("/metrics/coverage", {})
    expect(coverage.get("SeriesLines:names") == ["coverage (fraction)"], f"{rrd}: coverage series {coverage}")
    errors = {e: v for e, v in static.items() if e.startswith("/metrics/estimate_error_m/")}
    expect(errors, f"{rrd}: no position error series")
    colors = {tuple(coverage.get("SeriesLines:colors") or [])}
    for entity, row in errors.items():
        names = row.get("SeriesLines:names") or [""]
        expect(names[0].startswith("position error (m)"), f"{entity}: series name {names}")
        colors.add(tuple(row.get("SeriesLines:colors") or []))
    expect(len(colors) == len(errors) + 1, f"{rrd}: series colours repeat: {colors}")
    expect("/world/walls" in entities, f"{rrd}: no /world/walls")
    expect(any(e.startswith("/events/") for e in entities), f"{rrd}: no event log under /events")
    # The blueprint: separate time series views for coverage and the errors.
    views = []
    eyes = []
    for store in reader.blueprints():
        for chunk in reader.stream(store=store):
            batch = chunk.to_record_batch()
            row = {n: batch.column(batch.schema.get_field_index(n)).to_pylist()[-1] for n in batch.schema.names if ":" in n}
            if any(n.endswith("class_identifier") for n in row):
                views.append(row)
            if str(chunk.entity_path).endswith("/EyeControls3D"):
                eyes.append({n.split(":")[-1]: v for n, v in row.items()})
    # The map view looks straight down, north up: the eye above its target, +y up.
    expect(len(eyes) == 1, f"{rrd}: {len(eyes)} EyeControls3D in the blueprint")
    eye = eyes[0]
    (px, py, pz), (tx, ty, tz) = eye["position"][0], eye["look_target"][0]
    expect(pz > tz + 1 and (px, py) == (tx, ty) and eye["eye_up"][0] == [0.0, 1.0, 0.0],
           f"{rrd}: the map view's eye {eye}")
    origins = sorted(str(v) for row in views for n, v in row.items() if n.endswith("space_origin"))
    expect(any("metrics/coverage" in o for o in origins) and any("metrics/estimate_error_m" in o for o in origins),
           f"{rrd}: blueprint view origins {origins}")
    print(f"{rrd}: named {name!r}; properties {sorted(c.split(':')[-1] for c in run)}; "
          f"{len(errors)} error series; views at {origins}")
    check_transform_tree(rrd)


def check_transform_tree(rrd: Path) -> None:
    """Each robot's transform tree, map -> odom -> base_link (-> laser) and map -> base_link_gt,
    composed at a tick, puts the body where its footprint is drawn at that tick (the nose line
    runs from the body's centre along its heading)."""
    from rerun.experimental import RrdReader

    def pose(translation, quaternion):
        x, y, z, w = quaternion
        return translation[0], translation[1], 2.0 * math.atan2(z, w)

    transforms = {}  # entity -> {tick: (x, y, yaw)}
    noses = {}  # entity -> {tick: ((x, y), (x, y))}
    mounts = set()
    for chunk in RrdReader(rrd).stream():
        path = str(chunk.entity_path)
        if not path.startswith("/world/robots/"):
            continue
        batch = chunk.to_record_batch()
        if path.endswith("/laser") and chunk.is_static:
            mounts.add(path)
        if chunk.is_static:
            continue
        ticks = rrd_column(batch, "tick").to_pylist()
        translations = rrd_column(batch, "Transform3D:translation")
        if translations is not None:
            quats = rrd_column(batch, "Transform3D:quaternion").to_pylist()
            for tick, t, q in zip(ticks, translations.to_pylist(), quats):
                if t and q:
                    transforms.setdefault(path, {})[tick] = pose(t[0], q[0])
        strips = rrd_column(batch, "LineStrips3D:strips")
        if strips is not None and path.endswith(("/footprint", "/footprint_gt")):
            for tick, row in zip(ticks, strips.to_pylist()):
                if row:
                    nose = row[1]
                    noses.setdefault(path, {})[tick] = (tuple(nose[0][:2]), tuple(nose[1][:2]))
    robots = sorted(p[: -len("/odom")] for p in transforms if p.endswith("/odom"))
    if not expect(robots, f"{rrd}: no robot transform tree (…/odom)"):
        return
    worst = 0.0
    compared = 0
    for robot in robots:
        expect(f"{robot}/odom/base_link/laser" in mounts, f"{rrd}: no static laser mount under {robot}")
        odom, base = transforms[f"{robot}/odom"], transforms.get(f"{robot}/odom/base_link", {})
        truth = transforms.get(f"{robot}/base_link_gt", {})
        chains = [
            ({t: compose(odom[t], base[t]) for t in odom if t in base}, noses.get(f"{robot}/footprint", {})),
            (truth, noses.get(f"{robot}/footprint_gt", {})),
        ]
        for tree, drawn in chains:
            ticks = [t for t in tree if t in drawn]
            expect(ticks, f"{rrd}: {robot}: no tick with both a transform and a footprint")
            for t in ticks:
                (x, y, th), ((cx, cy), (nx, ny)) = tree[t], drawn[t]
                heading = math.atan2(ny - cy, nx - cx)
                dth = abs((th - heading + math.pi) % (2 * math.pi) - math.pi)
                worst = max(worst, math.hypot(x - cx, y - cy), dth)
                compared += 1
    expect(worst < 1e-3, f"{rrd}: the transform tree is {worst:.2g} (m or rad) off the drawn footprints")
    print(f"{rrd}: transform trees of {len(robots)} robots match the footprints at {compared} ticks "
          f"(worst {worst:.1e})")


def compose(a, b):
    """`a * b` for planar poses (x, y, yaw)."""
    c, s = math.cos(a[2]), math.sin(a[2])
    return a[0] + c * b[0] - s * b[1], a[1] + s * b[0] + c * b[1], a[2] + b[2]


def check_partial(path: Path) -> None:
    # Count the messages inside every complete chunk (raw records, no decoding)...
    chunk_messages = 0
    chunks = 0
    try:
        with open(path, "rb") as f:
            for record in StreamReader(f, emit_chunks=True).records:
                if isinstance(record, Chunk):
                    chunk_messages += sum(1 for r in breakup_chunk(record) if isinstance(r, Message))
                    chunks += 1
    except (McapError, EOFError, ValueError, Exception) as e:  # noqa: B014 - the end of a killed file
        print(f"{path}: stream ends after {chunks} complete chunks ({type(e).__name__})")
    # ...and decode every message a streaming reader yields before the damage.
    decoded = 0
    try:
        with open(path, "rb") as f:
            for _ in NonSeekingReader(f, decoder_factories=[DecoderFactory()]).iter_decoded_messages(log_time_order=False):
                decoded += 1
    except Exception as e:  # noqa: BLE001 - the end of a killed file
        print(f"{path}: decoding stops after {decoded} messages ({type(e).__name__})")
    expect(chunks > 0, f"{path}: no complete chunk in the partial file")
    expect(decoded == chunk_messages, f"{path}: decoded {decoded} messages but the complete chunks hold {chunk_messages}")
    print(f"{path}: partial file readable: {chunks} complete chunks, {decoded} messages decoded")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    c = sub.add_parser("check")
    c.add_argument("run_dir", type=Path)
    c.add_argument("--beams", type=int, default=1081)
    p = sub.add_parser("partial")
    p.add_argument("mcap", type=Path)
    d = sub.add_parser("describe")
    d.add_argument("run_dir", type=Path)
    d.add_argument("--scene", required=True)
    m = sub.add_parser("map-alignment")
    m.add_argument("run_dir", type=Path)
    args = parser.parse_args()
    if args.command == "check":
        check_run(args.run_dir, args.beams)
    elif args.command == "describe":
        check_describe(args.run_dir, args.scene)
    elif args.command == "map-alignment":
        check_map_alignment(args.run_dir)
    else:
        check_partial(args.mcap)
    for problem in problems:
        print(f"FAIL: {problem}", file=sys.stderr)
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
