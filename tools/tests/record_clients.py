#!/usr/bin/env python3
"""Checks rove's recordings with the real clients (the `mcap` and `mcap-ros2-support` readers).

    record_clients.py check RUN_DIR [--beams N]   decode every message of RUN_DIR/run.mcap and
                                                  check it against record_stats.json and traj.csv
    record_clients.py partial FILE.mcap           a killed run's MCAP: streamable up to its last
                                                  complete chunk, every message there decodes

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
    "/map": "nav_msgs/msg/OccupancyGrid",
    "/coverage": "std_msgs/msg/Float64",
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
        for frames in [("map", f"{robot}/odom"), (f"{robot}/odom", f"{robot}/base_link"), ("map", f"{robot}/base_link_gt")]:
            expect(frames in tf_frames, f"/tf: no transform {frames[0]} -> {frames[1]}")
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
    args = parser.parse_args()
    if args.command == "check":
        check_run(args.run_dir, args.beams)
    else:
        check_partial(args.mcap)
    for problem in problems:
        print(f"FAIL: {problem}", file=sys.stderr)
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
