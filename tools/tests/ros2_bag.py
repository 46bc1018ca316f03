#!/usr/bin/env python3
"""A single-robot ROS 2 bag written by an independent writer (`mcap-ros2-support`), for testing
`rove replay` on input rove did not write.

    ros2_bag.py write DIR          DIR/bag.mcap: lz4 chunks; /chatter (a type rove does not know),
                                   /rosout, /tf_static (base_link -> laser, 0.3 m ahead), /tf (map -> odom
                                   -> base_link, no robot namespace), /odom, /scan (frame `laser`,
                                   one message that does not decode), /map; and DIR/bag_cut.mcap,
                                   its first 60 %
    ros2_bag.py check DIR          after `rove replay` of both into DIR/bag.rrd and DIR/bag_cut.rrd:
                                   every scan hit drawn lies on a wall of the room, the map lies
                                   where the scans hit, the robot is `robot`, /rosout is in the
                                   event log, and the cut bag replayed a part of the scans

The room: walls x = -5 and 5, y = -3 and 5; the map covers x -6..6, y -4..8 (unequal margins,
so a map drawn upside down would not meet the walls). Exits non-zero with one line per problem.
"""

import argparse
import math
import sys
from pathlib import Path

from mcap.writer import CompressionType
from mcap_ros2.writer import Writer

sys.path.insert(0, str(Path(__file__).parent))
from record_clients import expect, hits_on_walls, problems, rrd_column  # noqa: E402

WALLS_X = (-5.0, 5.0)
WALLS_Y = (-3.0, 5.0)
MAP_ORIGIN = (-6.0, -4.0)
MAP_CELL = 0.05
MAP_SIZE = (240, 240)  # 12 x 12 m
LASER_IN_BASE = (0.3, 0.0)
MAP_FROM_ODOM = (0.5, -0.25, 0.1)
SCANS = 80  # 10 Hz, 8 s
BEAMS = 541
BAD_SCAN = 30  # this scan's bytes are garbage

TIME = "builtin_interfaces/Time"
SEP = "=" * 80
DEFS = {
    "builtin_interfaces/Time": "int32 sec\nuint32 nanosec\n",
    "std_msgs/Header": "builtin_interfaces/Time stamp\nstring frame_id\n",
    "geometry_msgs/Vector3": "float64 x\nfloat64 y\nfloat64 z\n",
    "geometry_msgs/Point": "float64 x\nfloat64 y\nfloat64 z\n",
    "geometry_msgs/Quaternion": "float64 x\nfloat64 y\nfloat64 z\nfloat64 w\n",
    "geometry_msgs/Transform": "geometry_msgs/Vector3 translation\ngeometry_msgs/Quaternion rotation\n",
    "geometry_msgs/TransformStamped": "std_msgs/Header header\nstring child_frame_id\ngeometry_msgs/Transform transform\n",
    "geometry_msgs/Pose": "geometry_msgs/Point position\ngeometry_msgs/Quaternion orientation\n",
    "geometry_msgs/PoseWithCovariance": "geometry_msgs/Pose pose\nfloat64[36] covariance\n",
    "geometry_msgs/Twist": "geometry_msgs/Vector3 linear\ngeometry_msgs/Vector3 angular\n",
    "geometry_msgs/TwistWithCovariance": "geometry_msgs/Twist twist\nfloat64[36] covariance\n",
    "nav_msgs/MapMetaData": "builtin_interfaces/Time map_load_time\nfloat32 resolution\nuint32 width\nuint32 height\ngeometry_msgs/Pose origin\n",
}
TOP = {
    "tf2_msgs/msg/TFMessage": ("geometry_msgs/TransformStamped[] transforms\n",
                               ["geometry_msgs/TransformStamped", "std_msgs/Header", TIME,
                                "geometry_msgs/Transform", "geometry_msgs/Vector3", "geometry_msgs/Quaternion"]),
    "sensor_msgs/msg/LaserScan": ("std_msgs/Header header\nfloat32 angle_min\nfloat32 angle_max\n"
                                  "float32 angle_increment\nfloat32 time_increment\nfloat32 scan_time\n"
                                  "float32 range_min\nfloat32 range_max\nfloat32[] ranges\nfloat32[] intensities\n",
                                  ["std_msgs/Header", TIME]),
    "nav_msgs/msg/Odometry": ("std_msgs/Header header\nstring child_frame_id\n"
                              "geometry_msgs/PoseWithCovariance pose\ngeometry_msgs/TwistWithCovariance twist\n",
                              ["std_msgs/Header", TIME, "geometry_msgs/PoseWithCovariance", "geometry_msgs/Pose",
                               "geometry_msgs/Point", "geometry_msgs/Quaternion", "geometry_msgs/TwistWithCovariance",
                               "geometry_msgs/Twist", "geometry_msgs/Vector3"]),
    "nav_msgs/msg/OccupancyGrid": ("std_msgs/Header header\nnav_msgs/MapMetaData info\nint8[] data\n",
                                   ["std_msgs/Header", TIME, "nav_msgs/MapMetaData", "geometry_msgs/Pose",
                                    "geometry_msgs/Point", "geometry_msgs/Quaternion"]),
    "rcl_interfaces/msg/Log": ("byte DEBUG=10\nbyte INFO=20\nbyte WARN=30\nbyte ERROR=40\nbyte FATAL=50\n"
                               "builtin_interfaces/Time stamp\nuint8 level\nstring name\nstring msg\n"
                               "string file\nstring function\nuint32 line\n", [TIME]),
    "std_msgs/msg/String": ("string data\n", []),
}


def msgdef(name):
    text, deps = TOP[name]
    return text + "".join(f"{SEP}\nMSG: {d}\n{DEFS[d]}" for d in deps)


def stamp(ns):
    return {"sec": ns // 1_000_000_000, "nanosec": ns % 1_000_000_000}


def quat(yaw):
    return {"x": 0.0, "y": 0.0, "z": math.sin(yaw / 2), "w": math.cos(yaw / 2)}


def compose(a, b):
    x, y, th = a
    return (x + math.cos(th) * b[0] - math.sin(th) * b[1], y + math.sin(th) * b[0] + math.cos(th) * b[1], th + b[2])


def inverse(a):
    x, y, th = a
    c, s = math.cos(th), math.sin(th)
    return (-(c * x + s * y), s * x - c * y, -th)


def truth_at(k):
    t = k * 0.1
    return (-2.0 + 0.5 * t, -1.0 + 0.3 * t, 0.4 * t)


def range_to_walls(x, y, angle):
    c, s = math.cos(angle), math.sin(angle)
    best = math.inf
    for wx in WALLS_X:
        if abs(c) > 1e-9 and (d := (wx - x) / c) > 0:
            best = min(best, d)
    for wy in WALLS_Y:
        if abs(s) > 1e-9 and (d := (wy - y) / s) > 0:
            best = min(best, d)
    return best


def on_wall(x, y, tol):
    return min(abs(x - WALLS_X[0]), abs(x - WALLS_X[1]), abs(y - WALLS_Y[0]), abs(y - WALLS_Y[1])) < tol


def room_map():
    w, h = MAP_SIZE
    data = []
    for row in range(h):  # ROS: row 0 at the origin (the bottom)
        y = MAP_ORIGIN[1] + (row + 0.5) * MAP_CELL
        for col in range(w):
            x = MAP_ORIGIN[0] + (col + 0.5) * MAP_CELL
            inside = WALLS_X[0] - 0.05 <= x <= WALLS_X[1] + 0.05 and WALLS_Y[0] - 0.05 <= y <= WALLS_Y[1] + 0.05
            data.append(100 if inside and on_wall(x, y, 0.05) else (0 if inside else -1))
    return data


def transform(parent, child, pose, ns):
    return {"header": {"stamp": stamp(ns), "frame_id": parent}, "child_frame_id": child,
            "transform": {"translation": {"x": pose[0], "y": pose[1], "z": 0.0}, "rotation": quat(pose[2])}}


def write(out_dir: Path) -> None:
    out_dir.mkdir(parents=True, exist_ok=True)
    path = out_dir / "bag.mcap"
    with open(path, "wb") as f:
        writer = Writer(f, chunk_size=16 * 1024, compression=CompressionType.LZ4)
        schemas = {name: writer.register_msgdef(name, msgdef(name)) for name in TOP}
        t0 = 1_700_000_000_000_000_000
        writer.write_message("/rosout", schemas["rcl_interfaces/msg/Log"],
                             {"stamp": stamp(t0), "level": 20, "name": "bag_writer", "msg": "starting",
                              "file": "ros2_bag.py", "function": "write", "line": 1}, log_time=t0)
        writer.write_message("/tf_static", schemas["tf2_msgs/msg/TFMessage"],
                             {"transforms": [transform("base_link", "laser", (*LASER_IN_BASE, 0.0), t0)]}, log_time=t0)
        grid = {"header": {"stamp": stamp(t0), "frame_id": "map"},
                "info": {"map_load_time": stamp(t0), "resolution": MAP_CELL, "width": MAP_SIZE[0],
                         "height": MAP_SIZE[1],
                         "origin": {"position": {"x": MAP_ORIGIN[0], "y": MAP_ORIGIN[1], "z": 0.0},
                                    "orientation": quat(0.0)}},
                "data": room_map()}
        writer.write_message("/map", schemas["nav_msgs/msg/OccupancyGrid"], grid, log_time=t0)
        odom_from_map = inverse(MAP_FROM_ODOM)
        fov = math.radians(270)
        for k in range(SCANS):
            ns = t0 + (k + 1) * 100_000_000
            truth = truth_at(k)
            odom_pose = compose(odom_from_map, truth)
            writer.write_message("/tf", schemas["tf2_msgs/msg/TFMessage"],
                                 {"transforms": [transform("map", "odom", MAP_FROM_ODOM, ns),
                                                 transform("odom", "base_link", odom_pose, ns)]}, log_time=ns)
            writer.write_message("/odom", schemas["nav_msgs/msg/Odometry"],
                                 {"header": {"stamp": stamp(ns), "frame_id": "odom"}, "child_frame_id": "base_link",
                                  "pose": {"pose": {"position": {"x": odom_pose[0], "y": odom_pose[1], "z": 0.0},
                                                    "orientation": quat(odom_pose[2])}, "covariance": [0.0] * 36},
                                  "twist": {"twist": {"linear": {"x": 0.5, "y": 0.0, "z": 0.0},
                                                      "angular": {"x": 0.0, "y": 0.0, "z": 0.4}},
                                            "covariance": [0.0] * 36}}, log_time=ns)
            laser = compose(truth, (*LASER_IN_BASE, 0.0))
            inc = fov / (BEAMS - 1)
            ranges = [range_to_walls(laser[0], laser[1], laser[2] - fov / 2 + i * inc) for i in range(BEAMS)]
            scan = {"header": {"stamp": stamp(ns), "frame_id": "laser"}, "angle_min": -fov / 2, "angle_max": fov / 2,
                    "angle_increment": inc, "time_increment": 0.0, "scan_time": 0.1, "range_min": 0.1,
                    "range_max": 30.0, "ranges": ranges, "intensities": []}
            writer.write_message("/scan", schemas["sensor_msgs/msg/LaserScan"], scan, log_time=ns)
            if k == BAD_SCAN:
                # A message that does not decode as its schema says (raw bytes on /scan's channel).
                writer._writer.add_message(channel_id=writer._channel_ids["/scan"], log_time=ns, publish_time=ns,
                                           sequence=0, data=b"\x00\x01\x00\x00garbage")
            if k % 10 == 0:
                writer.write_message("/chatter", schemas["std_msgs/msg/String"], {"data": f"hello {k}"}, log_time=ns)
            if k % 20 == 0:
                writer.write_message("/rosout", schemas["rcl_interfaces/msg/Log"],
                                     {"stamp": stamp(ns), "level": 20, "name": "bag_writer", "msg": f"scan {k}",
                                      "file": "ros2_bag.py", "function": "write", "line": 2}, log_time=ns)
        writer.finish()
    data = path.read_bytes()
    (out_dir / "bag_cut.mcap").write_bytes(data[: len(data) * 6 // 10])
    print(f"{path}: {len(data)} bytes, lz4 chunks; {out_dir / 'bag_cut.mcap'}: the first 60 %")


def scans_in(rrd: Path):
    from rerun.experimental import RrdReader

    scans = {}  # entity -> [[(x, y)]]
    maps = []
    logs = []  # (entity, text)
    for chunk in RrdReader(rrd).stream():
        path = chunk.entity_path
        if chunk.is_static:
            continue
        batch = chunk.to_record_batch()
        if path.endswith("/scan"):
            for positions in rrd_column(batch, "Points3D:positions").to_pylist():
                if positions:
                    scans.setdefault(path, []).append([(p[0], p[1]) for p in positions])
        elif path.startswith("/events/"):
            logs.extend((path, t[0]) for t in rrd_column(batch, "TextLog:text").to_pylist() if t)
        elif path == "/world/map":
            data = rrd_column(batch, "GridMap:data")
            formats = rrd_column(batch, "GridMap:format").to_pylist()
            translations = rrd_column(batch, "GridMap:translation").to_pylist()
            cells = rrd_column(batch, "GridMap:cell_size").to_pylist()
            for i in range(len(batch)):
                if data[i].as_py():
                    fmt = formats[i][0]
                    maps.append((bytes(data[i].as_py()[0]), fmt["width"], fmt["height"], cells[i][0],
                                 translations[i][0][:2]))
    return scans, maps, logs


def check(out_dir: Path) -> None:
    scans, maps, logs = scans_in(out_dir / "bag.rrd")
    expect(("/events/bag_writer", "scan 20") in logs, f"bag.rrd: /rosout not in the event log: {logs[:5]}")
    expect(list(scans) == ["/world/robots/robot/scan"], f"bag.rrd: scan entities {sorted(scans)}, expected the robot `robot`")
    points = [p for frames in scans.values() for frame in frames for p in frame]
    on = sum(1 for x, y in points if on_wall(x, y, 0.06))
    expect(points and on == len(points), f"bag.rrd: {len(points) - on} of {len(points)} scan hits off the walls "
                                         "(the laser's /tf_static mount or the odom chain ignored?)")
    n_scans = sum(len(v) for v in scans.values())
    # 80 scans at 10 Hz, one does not decode; the .rrd keeps at most one per 0.2 s (5 Hz).
    expect(n_scans >= SCANS // 2 - 2, f"bag.rrd: {n_scans} scans drawn, expected about {SCANS // 2}")
    if expect(len(maps) == 1, f"bag.rrd: {len(maps)} maps, expected 1"):
        image, w, h, cell, origin = maps[0]
        value = lambda c, r: image[r * w + c]  # noqa: E731
        drawn = hits_on_walls(points, value, origin, cell, w, h, top_row_first=True)
        flipped = hits_on_walls(points, value, origin, cell, w, h, top_row_first=False)
        expect(drawn >= 0.99, f"bag.rrd: {drawn:.0%} of the scan hits on the drawn map's walls (upside down: {flipped:.0%})")
        print(f"bag.rrd: map drawn: {drawn:.1%} of scan hits on its walls (read upside down: {flipped:.1%})")
    cut, _, _ = scans_in(out_dir / "bag_cut.rrd")
    n_cut = sum(len(v) for v in cut.values())
    expect(0 < n_cut < n_scans, f"bag_cut.rrd: {n_cut} scans, expected some but fewer than the whole bag's {n_scans}")
    print(f"bag.rrd: {n_scans} scans, {len(points)} hits, all on the walls; bag_cut.rrd: {n_cut} scans")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    for name in ("write", "check"):
        sub.add_parser(name).add_argument("dir", type=Path)
    args = parser.parse_args()
    if args.command == "write":
        write(args.dir)
    else:
        check(args.dir)
    for problem in problems:
        print(f"FAIL: {problem}", file=sys.stderr)
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
