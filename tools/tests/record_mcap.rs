//! The MCAP recorder, read back with the `mcap` crate: counts, schemas, decodable messages; and
//! a file cut mid-way (as a killed run leaves it) reads up to its last complete chunk.

use rove_engine::scene::LoadedScene;
use rove_systems::record::ros2::{LaserScanMsg, Ros2Message, TfMessage};
use rove_systems::record::{RecordPlugin, Recorders};
use rove_systems::setup::{RunOptions, build_simulation};
use rove_tools::record::{McapConfig, McapRecorder, McapStats};
use std::any::Any;
use std::collections::BTreeMap;
use std::path::Path;

const ROOM: &str = r#"Scene(
    name: "room", seed: 3, duration_secs: 5.0,
    world: Geometry(walls: [Polyline(points: [(-4, -3), (4, -3), (4, 3), (-4, 3)], closed: true)]),
    robots: [Robot(name: "a", start: (x: -2, y: 0), waypoints: [(0, 1.5)]), Robot(name: "b", start: (x: 2, y: 0))],
)"#;

fn record(path: &Path, ticks: u64, config: McapConfig) -> McapStats {
    let loaded = LoadedScene::from_text(Path::new("room.ron"), ROOM.into()).expect("scene parses");
    let mut run = build_simulation(&loaded, &RunOptions::default()).expect("builds");
    let recorder = McapRecorder::create(
        path,
        config,
        BTreeMap::from([("scene".to_string(), "room".to_string())]),
    )
    .expect("creates");
    run.sim
        .add_plugin(RecordPlugin::new(vec![Box::new(recorder)]));
    for _ in 0..ticks {
        run.sim.step();
    }
    let mut recorders = run.sim.world.resource_mut::<Recorders>();
    assert!(
        recorders.error.is_none(),
        "no recording error: {:?}",
        recorders.error
    );
    let mut sinks = recorders.take_sinks();
    let sink = (sinks[0].as_mut() as &mut dyn Any)
        .downcast_mut::<McapRecorder>()
        .expect("the MCAP recorder");
    sink.finish().expect("finishes")
}

#[test]
fn the_mcap_reads_back_with_its_counts_and_schemas() {
    let dir = tempfile::tempdir().expect("temp dir");
    let path = dir.path().join("run.mcap");
    let stats = record(&path, 80, McapConfig::default());
    let bytes = std::fs::read(&path).expect("reads");
    let summary = mcap::Summary::read(&bytes)
        .expect("parses")
        .expect("has a summary");
    let file_stats = summary.stats.as_ref().expect("statistics");
    assert_eq!(
        file_stats.message_count, stats.messages,
        "summary count = recorder count"
    );
    assert_eq!(stats.messages_per_topic["/clock"], 80);
    assert_eq!(
        stats.messages_per_topic["/a/scan"], 80,
        "40 Hz LiDAR, one scan per tick"
    );
    assert_eq!(
        stats.messages_per_topic["/map"], 2,
        "the room is explored: the merged SLAM map at 1 Hz (ticks 1 and 41 of 80)"
    );
    let mut per_topic: BTreeMap<String, u64> = BTreeMap::new();
    let mut scans = 0;
    for message in mcap::MessageStream::new(&bytes).expect("stream") {
        let message = message.expect("message");
        let schema = message
            .channel
            .schema
            .as_ref()
            .expect("every channel has a schema");
        assert_eq!(schema.encoding, "ros2msg");
        assert_eq!(message.channel.message_encoding, "cdr");
        assert!(
            message
                .channel
                .metadata
                .contains_key("offered_qos_profiles")
        );
        assert_eq!(message.log_time, message.publish_time);
        *per_topic.entry(message.channel.topic.clone()).or_default() += 1;
        match schema.name.as_str() {
            "sensor_msgs/msg/LaserScan" => {
                let scan = LaserScanMsg::from_cdr(&message.data).expect("scan decodes");
                assert_eq!(scan.ranges.len(), 1081);
                for r in scan.ranges.iter().filter(|r| r.is_finite()) {
                    let steps = r * 1024.0;
                    assert_eq!(steps, steps.round(), "{r} m is not on the 1/1024 m grid");
                }
                scans += 1;
            }
            "tf2_msgs/msg/TFMessage" if message.channel.topic == "/tf_static" => {
                let tf = TfMessage::from_cdr(&message.data).expect("tf decodes");
                let mounts: Vec<(&str, &str)> = tf
                    .transforms
                    .iter()
                    .map(|t| (t.header.frame_id.as_str(), t.child_frame_id.as_str()))
                    .collect();
                assert_eq!(
                    mounts,
                    [("a/base_link", "a/laser"), ("b/base_link", "b/laser")],
                    "one laser mount per robot"
                );
            }
            "tf2_msgs/msg/TFMessage" => {
                let tf = TfMessage::from_cdr(&message.data).expect("tf decodes");
                assert_eq!(tf.transforms.len(), 6, "three transforms per robot");
            }
            _ => {}
        }
    }
    assert_eq!(per_topic, stats.messages_per_topic);
    assert_eq!(scans, 160);
    let header_profile = &bytes[..64];
    assert!(
        header_profile.windows(4).any(|w| w == b"ros2"),
        "profile ros2 in the header"
    );
}

#[test]
fn the_same_run_gives_the_same_bytes() {
    let dir = tempfile::tempdir().expect("temp dir");
    let (a, b) = (dir.path().join("a.mcap"), dir.path().join("b.mcap"));
    record(&a, 40, McapConfig::default());
    record(&b, 40, McapConfig::default());
    assert!(
        std::fs::read(&a).expect("a") == std::fs::read(&b).expect("b"),
        "byte-identical MCAP files"
    );
}

#[test]
fn a_file_cut_mid_chunk_reads_up_to_its_last_complete_chunk() {
    let dir = tempfile::tempdir().expect("temp dir");
    let path = dir.path().join("run.mcap");
    let stats = record(
        &path,
        200,
        McapConfig {
            chunk_bytes: 64 * 1024,
            ..McapConfig::default()
        },
    );
    let bytes = std::fs::read(&path).expect("reads");
    let summary = mcap::Summary::read(&bytes)
        .expect("parses")
        .expect("summary");
    assert!(
        summary.chunk_indexes.len() >= 4,
        "small chunks: {} of them",
        summary.chunk_indexes.len()
    );
    assert_eq!(summary.chunk_indexes.len() as u64, stats.chunks);
    let per_chunk: Vec<usize> = summary
        .chunk_indexes
        .iter()
        .map(|c| summary.stream_chunk(&bytes, c).expect("chunk").count())
        .collect();
    let k = per_chunk.len() / 2;
    let chunk = &summary.chunk_indexes[k];
    let cut = (chunk.chunk_start_offset + chunk.chunk_length / 2) as usize;
    let truncated = &bytes[..cut];
    let mut read = 0usize;
    let mut ended_with_error = false;
    for message in mcap::MessageStream::new(truncated).expect("stream starts") {
        match message {
            Ok(_) => read += 1,
            Err(_) => {
                ended_with_error = true;
                break;
            }
        }
    }
    assert!(ended_with_error, "the cut is reported");
    assert_eq!(
        read,
        per_chunk[..k].iter().sum::<usize>(),
        "every message of the {k} complete chunks, none after"
    );
}
