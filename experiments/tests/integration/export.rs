//! `formation export` (CONTRACT.md "formation export"): the MCAP file read back with the `mcap`
//! crate — channels, schemas, message counts per UAV, the time range of the run, poses bit-exact
//! against the `series` table — and an untraced run refused with the command that traces it.

use std::collections::BTreeMap;
use std::path::Path;

use arrow_array::{Array, Float64Array, Int64Array, StringArray};
use experiments::output::{self, Table};

use crate::common::{formation, s, stderr, tmp};

const CAMERA: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/scenarios/s722_fov_camera.toml"
);

/// The `runs` row's id of a one-run dataset.
fn only_run_id(dir: &Path) -> String {
    let ids = output::read_run_ids(dir).unwrap();
    assert_eq!(ids.len(), 1, "{ids:?}");
    ids[0].0.clone()
}

/// `series` positions per UAV, in time order: (t, x, y, z).
fn series_positions(dir: &Path) -> BTreeMap<i64, Vec<[f64; 4]>> {
    let mut out: BTreeMap<i64, Vec<[f64; 4]>> = BTreeMap::new();
    for b in output::read_table(dir, Table::Series).unwrap() {
        let f = |n: &str| {
            b.column_by_name(n)
                .unwrap()
                .as_any()
                .downcast_ref::<Float64Array>()
                .unwrap()
                .clone()
        };
        let (t, x, y, z) = (f("t_s"), f("x_m"), f("y_m"), f("z_m"));
        let uav = b.column_by_name("uav").unwrap();
        let uav = uav.as_any().downcast_ref::<Int64Array>().unwrap();
        for i in 0..b.num_rows() {
            out.entry(uav.value(i)).or_default().push([
                t.value(i),
                x.value(i),
                y.value(i),
                z.value(i),
            ]);
        }
    }
    for v in out.values_mut() {
        v.sort_by(|a, b| a[0].total_cmp(&b[0]));
    }
    out
}

/// The protobuf fields of a message: (number, wire type, payload bytes or fixed value).
fn fields(mut b: &[u8]) -> Vec<(u32, u8, Vec<u8>)> {
    fn varint(b: &mut &[u8]) -> u64 {
        let (mut v, mut s) = (0u64, 0);
        loop {
            let x = b[0];
            *b = &b[1..];
            v |= u64::from(x & 0x7f) << s;
            s += 7;
            if x < 0x80 {
                return v;
            }
        }
    }
    let mut out = Vec::new();
    while !b.is_empty() {
        let k = varint(&mut b);
        let (num, wire) = ((k >> 3) as u32, (k & 7) as u8);
        let payload = match wire {
            0 => varint(&mut b).to_le_bytes().to_vec(),
            1 => {
                let p = b[..8].to_vec();
                b = &b[8..];
                p
            }
            2 => {
                let n = varint(&mut b) as usize;
                let p = b[..n].to_vec();
                b = &b[n..];
                p
            }
            5 => {
                let p = b[..4].to_vec();
                b = &b[4..];
                p
            }
            w => panic!("wire type {w}"),
        };
        out.push((num, wire, payload));
    }
    out
}

fn field(b: &[u8], num: u32) -> Vec<u8> {
    fields(b)
        .into_iter()
        .find(|f| f.0 == num)
        .unwrap_or_else(|| panic!("field {num} missing"))
        .2
}

fn double(b: &[u8]) -> f64 {
    f64::from_le_bytes(b.try_into().unwrap())
}

#[test]
fn an_export_reads_back_with_the_mcap_crate_and_holds_the_run() {
    let d = tmp("export");
    let o = formation(&[
        "run",
        CAMERA,
        "--seed",
        "1",
        "--trace",
        "--quiet",
        "--set",
        "sim.duration_s=8",
        "--out",
        s(&d),
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let id = only_run_id(&d);
    let file = d.join("run.mcap");
    let o = formation(&["export", s(&d), "--run", &id, "--out", s(&file)]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert!(stderr(&o).contains("rerun "), "{}", stderr(&o));

    let bytes = std::fs::read(&file).unwrap();
    let summary = mcap::Summary::read(&bytes)
        .unwrap()
        .expect("a summary section");
    let n = 4; // s722_fov_camera flies four UAVs.
    // Channels and their schemas: every one protobuf, Foxglove's well-known schemas where one
    // exists.
    let mut topics: BTreeMap<String, (String, String)> = BTreeMap::new();
    for c in summary.channels.values() {
        let sc = c.schema.as_ref().expect("every channel has a schema");
        assert_eq!(c.message_encoding, "protobuf", "{}", c.topic);
        assert_eq!(sc.encoding, "protobuf", "{}", c.topic);
        assert!(!sc.data.is_empty(), "{}", c.topic);
        topics.insert(
            c.topic.clone(),
            (sc.name.clone(), c.metadata["frame_id"].clone()),
        );
    }
    let want = |t: &str, schema: &str, frame: &str| {
        assert_eq!(
            topics.get(t),
            Some(&(schema.to_string(), frame.to_string())),
            "{t} in {topics:?}"
        );
    };
    want("/world", "foxglove.PointCloud", "world");
    want("/tf", "foxglove.FrameTransforms", "world");
    want("/formation/uavs", "foxglove.PointCloud", "world");
    want("/formation/edges", "foxglove.PointCloud", "world");
    want("/formation/centre", "foxglove.PoseInFrame", "world");
    want("/formation/state", "formation.FormationState", "world");
    want("/events", "foxglove.Log", "");
    for i in 0..n {
        want(&format!("/uav{i}/pose"), "foxglove.PoseInFrame", "world");
        want(&format!("/uav{i}/state"), "formation.UavState", "world");
        want(
            &format!("/uav{i}/tracks"),
            "foxglove.PointCloud",
            &format!("uav{i}"),
        );
        want(
            &format!("/uav{i}/fov"),
            "foxglove.PointCloud",
            &format!("uav{i}"),
        );
        want(
            &format!("/uav{i}/aperture"),
            "foxglove.PointCloud",
            &format!("uav{i}"),
        );
    }
    assert!(!topics.contains_key(&format!("/uav{n}/pose")));
    // The file states its frames and units.
    let meta = summary
        .metadata_indexes
        .iter()
        .map(|m| m.name.as_str())
        .collect::<Vec<_>>();
    assert!(
        meta.contains(&"formation") && meta.contains(&"scenario"),
        "{meta:?}"
    );

    // Every message, grouped by topic.
    let series = series_positions(&d);
    let mut by_topic: BTreeMap<String, Vec<(u64, Vec<u8>)>> = BTreeMap::new();
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        by_topic
            .entry(m.channel.topic.clone())
            .or_default()
            .push((m.log_time, m.data.into_owned()));
    }
    let stats = summary.stats.as_ref().expect("statistics");
    assert_eq!(
        stats.message_count,
        by_topic.values().map(|v| v.len() as u64).sum::<u64>()
    );
    // Message counts per UAV: one pose, one state, one tracks message per series row.
    for i in 0..n {
        let rows = &series[&(i as i64)];
        for ch in ["pose", "state", "tracks", "aperture"] {
            assert_eq!(
                by_topic[&format!("/uav{i}/{ch}")].len(),
                rows.len(),
                "uav{i} {ch}"
            );
        }
        assert_eq!(by_topic[&format!("/uav{i}/fov")].len(), 1);
    }
    assert_eq!(by_topic["/tf"].len(), series[&0].len());
    // Time range = the run: the first and last series times, in simulated ns.
    let ns = |t: f64| (t * 1e9).round() as u64;
    let (t0, t1) = (series[&0][0][0], series[&0].last().unwrap()[0]);
    // Events (the timeline's first command) may come before the first trace time.
    let first_event = by_topic["/events"].first().map_or(u64::MAX, |e| e.0);
    assert_eq!(stats.message_start_time, ns(t0).min(first_event));
    assert_eq!(by_topic["/tf"][0].0, ns(t0));
    assert!(
        stats.message_end_time >= ns(t1),
        "{} < {}",
        stats.message_end_time,
        ns(t1)
    );
    assert!(stats.message_end_time <= ns(8.0), "beyond the 8 s run");
    assert!(t1 > 7.5, "the series covers the run: last t {t1}");
    // A round trip of the poses, bit-exact: PoseInFrame.pose (3) .position (1) .x/.y/.z (1-3)
    // against the series, and its timestamp (1) against t.
    for i in 0..n {
        let rows = &series[&(i as i64)];
        let msgs = &by_topic[&format!("/uav{i}/pose")];
        for k in [0, rows.len() / 2, rows.len() - 1] {
            let (log_time, data) = &msgs[k];
            assert_eq!(*log_time, ns(rows[k][0]));
            assert_eq!(String::from_utf8(field(data, 2)).unwrap(), "world");
            let pos = field(&field(data, 3), 1);
            for (a, want) in [1, 2, 3].into_iter().zip(&rows[k][1..]) {
                let got = double(&field(&pos, a));
                assert_eq!(got.to_bits(), want.to_bits(), "uav{i} row {k} axis {a}");
            }
        }
    }
    // The events table reached the log, in order: the take-off and mode changes at least.
    let events = &by_topic["/events"];
    assert!(!events.is_empty());
    assert!(events.windows(2).all(|w| w[0].0 <= w[1].0));
    let text: Vec<String> = events
        .iter()
        .map(|(_, m)| String::from_utf8(field(m, 3)).unwrap())
        .collect();
    assert!(text.iter().any(|t| t.starts_with("mode ")), "{text:?}");
    // The same file again is refused without --force.
    let o = formation(&["export", s(&d), "--run", &id, "--out", s(&file)]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("--force"));
    std::fs::remove_dir_all(&d).unwrap();
}

#[test]
fn an_untraced_run_is_refused_with_the_command_that_traces_it() {
    let d = tmp("export-untraced");
    let hover = crate::common::HOVER;
    let o = formation(&[
        "run",
        hover,
        "--seed",
        "3",
        "--quiet",
        "--set",
        "sim.duration_s=2",
        "--out",
        s(&d),
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let id = only_run_id(&d);
    let o = formation(&["export", s(&d), "--run", &id]);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains("not traced") && err.contains("nothing was written"),
        "{err}"
    );
    assert!(!d.join("mcap").exists(), "nothing written");
    // The command it gives traces the same run (same run id) and that run exports.
    let cmd = err
        .lines()
        .map(str::trim)
        .find(|l| l.starts_with("formation run "))
        .unwrap_or_else(|| panic!("no command in:\n{err}"));
    assert!(cmd.contains("--seed 3") && cmd.contains("--trace"), "{cmd}");
    let args: Vec<&str> = cmd.split_whitespace().skip(1).collect();
    let o = formation(&args);
    assert_eq!(o.status.code(), Some(0), "{cmd}: {}", stderr(&o));
    let traced = d.join("traced").join(&id);
    assert_eq!(only_run_id(&traced), id, "{cmd} traced another run");
    let o = formation(&["export", s(&traced), "--run", &id]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert!(traced.join("mcap").join(format!("{id}.mcap")).is_file());
    // A run that is not there at all is refused too.
    let o = formation(&["export", s(&d), "--run", "0000000000000000"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    std::fs::remove_dir_all(&d).unwrap();
}

#[test]
fn the_trace_tables_agree_with_the_runs_row() {
    let d = tmp("trace-tables");
    let o = formation(&[
        "run",
        CAMERA,
        "--seed",
        "2",
        "--trace",
        "--quiet",
        "--set",
        "sim.duration_s=8",
        "--out",
        s(&d),
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let runs = output::read_runs(&d).unwrap();
    let run = &runs[0];
    let mut breaks = Vec::new();
    let mut n_events = 0;
    for b in output::read_table(&d, Table::Events).unwrap() {
        let t = b.column_by_name("t_s").unwrap();
        let t = t.as_any().downcast_ref::<Float64Array>().unwrap();
        let e = b.column_by_name("event").unwrap();
        let e = e.as_any().downcast_ref::<StringArray>().unwrap();
        for i in 0..b.num_rows() {
            n_events += 1;
            if e.value(i) == "break" {
                breaks.push(t.value(i));
            }
        }
    }
    assert!(n_events > 0);
    // The first `break` event is the run's time_to_break_s, and there is one iff it broke.
    assert_eq!(breaks.first().copied(), run.time_to_break_s, "{breaks:?}");
    // One tracks row per series time and designed (directed) edge: s722 flies the Fig 7.13a
    // graph, every UAV with two designed neighbours.
    let series_rows: usize = output::read_table(&d, Table::Series)
        .unwrap()
        .iter()
        .map(|b| b.num_rows())
        .sum();
    let track_rows: usize = output::read_table(&d, Table::Tracks)
        .unwrap()
        .iter()
        .map(|b| b.num_rows())
        .sum();
    assert_eq!(track_rows, 2 * series_rows);
    std::fs::remove_dir_all(&d).unwrap();
}
