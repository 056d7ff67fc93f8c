//! The plots of `analysis::plots` on a tiny hand-made dataset (Parquet written here with a subset
//! of the columns of `analysis::schema`, as another tool might write them): every figure the
//! dataset supports is written as a valid PNG and an SVG with the expected number of drawn series,
//! and `report.md` lists them. The geometry helpers (true heading, range errors) are checked
//! against known placements.

use std::fs::File;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use analysis::plots::{self, data};
use analysis::schema::{Table, runs as rc, segments as sc, series as tc};
use arrow_array::{
    ArrayRef, BooleanArray, Float64Array, Int64Array, RecordBatch, StringArray, UInt64Array,
};
use parquet::arrow::ArrowWriter;

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("analysis-plots-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Removes the test's directories, unless `KEEP_PLOTS` is set (to look at the figures).
fn clean(dirs: impl IntoIterator<Item = PathBuf>) {
    if std::env::var_os("KEEP_PLOTS").is_some() {
        return;
    }
    for d in dirs {
        let _ = std::fs::remove_dir_all(d);
    }
}

fn write(dir: &Path, table: &str, cols: Vec<(&str, ArrayRef)>) {
    let d = dir.join(table);
    std::fs::create_dir_all(&d).unwrap();
    let batch = RecordBatch::try_from_iter(cols).unwrap();
    let f = File::create(d.join("part-0.parquet")).unwrap();
    let mut w = ArrowWriter::try_new(f, batch.schema(), None).unwrap();
    w.write(&batch).unwrap();
    w.close().unwrap();
}

fn strs(v: &[String]) -> ArrayRef {
    Arc::new(StringArray::from_iter_values(v))
}
fn f64s(v: Vec<f64>) -> ArrayRef {
    Arc::new(Float64Array::from(v))
}
fn i64s(v: Vec<i64>) -> ArrayRef {
    Arc::new(Int64Array::from(v))
}

fn config(n: usize, steering: &str) -> String {
    format!(
        r#"name = "tiny"
[formation]
n_uav = {n}
shape = "polygon"
edge_m = 1.7
graph = "nearest"
[steering]
mode = "{steering}"
[[steering.goals]]
x = 3.0
y = 1.0
heading_deg = 45.0
[course]
kind = "tiny"
[[course.obstacles]]
kind = "cylinder"
center = [2.0, -2.0]
radius_m = 0.3
[[course.obstacles]]
kind = "wall"
from = [-2.0, 3.0]
to = [3.0, 3.0]
[[course.segments]]
name = "start"
polygon = [[-2.0, -2.5], [1.0, -2.5], [1.0, 2.5], [-2.0, 2.5]]
"#
    )
}

struct RunSpec {
    id: String,
    steering: &'static str,
    n: i64,
    psi: f64,
    seed: u64,
}

fn runs() -> Vec<RunSpec> {
    let mut v = Vec::new();
    for steering in ["leader_follower", "virtual_structure"] {
        for n in [3, 4] {
            for psi in [0.0, 10.0] {
                for seed in 0..2u64 {
                    v.push(RunSpec {
                        id: format!("{steering}-{n}-{psi}-{seed}"),
                        steering,
                        n,
                        psi,
                        seed,
                    });
                }
            }
        }
    }
    v
}

/// Heading of the formation at time t [rad] in the series below.
fn heading(t: f64) -> f64 {
    0.05 * t
}

/// A dataset: 16 runs (2 modes × N ∈ {3, 4} × ψ_b ∈ {0, 10} × 2 seeds), series for the first
/// 3-UAV run of each mode, two segments per run.
fn dataset(dir: &Path) {
    let rs = runs();
    let ids: Vec<String> = rs.iter().map(|r| r.id.clone()).collect();
    let m = |r: &RunSpec| {
        0.1 * r.n as f64
            + 0.01 * r.psi
            + if r.steering == "leader_follower" {
                0.2
            } else {
                0.0
            }
    };
    write(
        dir,
        Table::Runs.dir_name(),
        vec![
            (rc::RUN_ID.name, strs(&ids)),
            (rc::SWEEP.name, strs(&vec!["tiny".to_string(); rs.len()])),
            (rc::SCENARIO.name, strs(&vec!["tiny".to_string(); rs.len()])),
            (
                rc::SEED.name,
                Arc::new(UInt64Array::from(
                    rs.iter().map(|r| r.seed).collect::<Vec<_>>(),
                )),
            ),
            (rc::N_UAV.name, i64s(rs.iter().map(|r| r.n).collect())),
            (rc::PSI_B_DEG.name, f64s(rs.iter().map(|r| r.psi).collect())),
            (
                rc::STEERING.name,
                strs(
                    &rs.iter()
                        .map(|r| r.steering.to_string())
                        .collect::<Vec<_>>(),
                ),
            ),
            (rc::COURSE.name, strs(&vec!["tiny".to_string(); rs.len()])),
            (
                rc::M1_MAX_M.name,
                f64s(rs.iter().map(|r| 2.0 * m(r)).collect()),
            ),
            (rc::M1_MEAN_M.name, f64s(rs.iter().map(m).collect())),
            (rc::M1_STD_M.name, f64s(vec![0.05; rs.len()])),
            (rc::M1_SAMPLES.name, i64s(vec![100; rs.len()])),
            (
                rc::M2_FAIL.name,
                Arc::new(BooleanArray::from(
                    rs.iter()
                        .map(|r| r.steering == "leader_follower" && r.seed == 0)
                        .collect::<Vec<_>>(),
                )),
            ),
            (rc::STATUS.name, strs(&vec!["ok".to_string(); rs.len()])),
            (
                rc::CONFIG_TOML.name,
                strs(
                    &rs.iter()
                        .map(|r| config(r.n as usize, r.steering))
                        .collect::<Vec<_>>(),
                ),
            ),
        ],
    );
    // Segments.
    let mut seg_id = Vec::new();
    let mut seg = Vec::new();
    let (mut t_in, mut mean, mut max) = (Vec::new(), Vec::new(), Vec::new());
    for r in &rs {
        for (k, name) in ["start", "curve1"].iter().enumerate() {
            seg_id.push(r.id.clone());
            seg.push(name.to_string());
            t_in.push(10.0 * k as f64);
            mean.push(m(r) * (1.0 + k as f64));
            max.push(2.0 * m(r) * (1.0 + k as f64));
        }
    }
    let n_seg = seg.len();
    write(
        dir,
        Table::Segments.dir_name(),
        vec![
            (sc::RUN_ID.name, strs(&seg_id)),
            (sc::SEGMENT.name, strs(&seg)),
            (sc::T_ENTER_S.name, f64s(t_in.clone())),
            (
                sc::T_EXIT_S.name,
                f64s(t_in.iter().map(|t| t + 10.0).collect()),
            ),
            (sc::M1_MAX_M.name, f64s(max)),
            (sc::M1_MEAN_M.name, f64s(mean)),
            (
                sc::BROKE.name,
                Arc::new(BooleanArray::from(vec![false; n_seg])),
            ),
        ],
    );
    // Series: the 3-UAV triangle (circumradius 1.7/√3) translating and rotating, a little
    // stretched (×1.1) so every designed pair has a range error of 0.17 m.
    let r0 = 1.7 / 3f64.sqrt() * 1.1;
    let mut c: Vec<(&str, Vec<f64>)> = [
        tc::T_S,
        tc::X_M,
        tc::Y_M,
        tc::YAW_DEG,
        tc::M1_M,
        tc::APERTURE_DEG,
        tc::APERTURE_DES_DEG,
        tc::BEARING_J_DEG,
        tc::BEARING_K_DEG,
        tc::EST_FX_DEG,
        tc::EXT_CX_M,
        tc::EXT_CY_M,
        tc::EXT_HEADING_DEG,
    ]
    .into_iter()
    .map(|n| (n.name, Vec::new()))
    .collect();
    let (mut sid, mut uav) = (Vec::new(), Vec::new());
    for steering in ["leader_follower", "virtual_structure"] {
        let id = format!("{steering}-3-0-0");
        let vs = steering == "virtual_structure";
        for k in 0..200 {
            let t = 0.1 * k as f64;
            let (cx, cy, h) = (0.1 * t, 0.05 * t, heading(t));
            for i in 0..3 {
                let a = h + std::f64::consts::TAU * i as f64 / 3.0;
                let v = [
                    t,
                    cx + r0 * a.cos(),
                    cy + r0 * a.sin(),
                    h.to_degrees() + 180.0 + 120.0 * i as f64,
                    0.17,
                    if vs { f64::NAN } else { 60.0 + (t * 0.5).sin() },
                    if vs { f64::NAN } else { 60.0 },
                    if vs { f64::NAN } else { 30.0 },
                    if vs { f64::NAN } else { -30.0 },
                    if vs { h.to_degrees() + 1.0 } else { f64::NAN },
                    if vs { cx + 0.02 } else { f64::NAN },
                    if vs { cy - 0.02 } else { f64::NAN },
                    if vs { h.to_degrees() - 1.0 } else { f64::NAN },
                ];
                for (col, x) in c.iter_mut().zip(v) {
                    col.1.push(x);
                }
                sid.push(id.clone());
                uav.push(i as i64);
            }
        }
    }
    let mut cols: Vec<(&str, ArrayRef)> =
        vec![(tc::RUN_ID.name, strs(&sid)), (tc::UAV.name, i64s(uav))];
    cols.extend(c.into_iter().map(|(n, v)| (n, f64s(v))));
    write(dir, Table::Series.dir_name(), cols);
}

fn check_png(p: &Path) {
    let b = std::fs::read(p).unwrap();
    assert!(b.len() > 2000, "{} is only {} bytes", p.display(), b.len());
    assert_eq!(&b[..8], b"\x89PNG\r\n\x1a\n", "{}", p.display());
}

fn svg(p: &Path) -> String {
    let s = std::fs::read_to_string(p).unwrap();
    assert!(
        s.contains("<svg") && s.trim_end().ends_with("</svg>"),
        "{}",
        p.display()
    );
    s
}

/// Polylines drawn in this colour with this width.
fn polylines(svg: &str, colour: &str, width: u32) -> usize {
    svg.lines()
        .filter(|l| {
            l.contains("<polyline")
                && l.contains(&format!("stroke=\"{colour}\""))
                && l.contains(&format!("stroke-width=\"{width}\""))
        })
        .count()
}

#[test]
fn every_supported_figure_is_written() {
    let dir = tmp("ds");
    dataset(&dir);
    let out = tmp("out");
    let set = plots::write_all(&dir, &out, "").unwrap();
    let names: Vec<String> = set
        .plots
        .iter()
        .map(|p| p.png.file_name().unwrap().to_string_lossy().into_owned())
        .collect();
    let want = [
        "tiny-leader_follower-seed0-trajectories.png",
        "tiny-leader_follower-seed0-range-errors.png",
        "tiny-leader_follower-seed0-bearings.png",
        "tiny-virtual_structure-seed0-trajectories.png",
        "tiny-virtual_structure-seed0-range-errors.png",
        "tiny-virtual_structure-seed0-estimates.png",
        "m1-vs-n-uav.png",
        "m1-vs-psi-b.png",
        "m1-by-segment.png",
        "m2-by-steering.png",
    ];
    assert_eq!(names, want, "{:?}", set.notes);
    for p in &set.plots {
        check_png(&p.png);
        svg(&p.svg);
        assert!(
            p.title.contains("Fig") || p.title.contains("M2"),
            "{}",
            p.title
        );
    }

    // Range errors: one line per designed pair (3 for the triangle) in the palette's first
    // three colours, each drawn once plus its legend sample.
    let s = svg(&out.join("tiny-virtual_structure-seed0-range-errors.svg"));
    for c in ["#1F77B4", "#FF7F0E", "#2CA02C"] {
        assert_eq!(polylines(&s, c, 2), 2, "colour {c}");
    }
    assert_eq!(polylines(&s, "#D62728", 2), 0, "a fourth pair was drawn");
    assert!(s.contains("Fig 7.14"));
    assert!(s.contains("t [s]") && s.contains("[m]"));

    // Trajectories: a path per UAV (+ legend), 5 snapshots × 3 black triangles, obstacles.
    let s = svg(&out.join("tiny-leader_follower-seed0-trajectories.svg"));
    for c in ["#1F77B4", "#FF7F0E", "#2CA02C"] {
        assert_eq!(polylines(&s, c, 2), 2, "colour {c}");
    }
    let black_polys = s
        .lines()
        .filter(|l| l.contains("<polygon") && l.contains("fill=\"#000000\""))
        .count();
    assert_eq!(
        black_polys,
        15 + 1,
        "5 snapshots × 3 UAVs + the legend triangle"
    );
    assert!(s.contains("x [m]") && s.contains("y [m]") && s.contains("obstacle"));

    // Bearings: LF only; estimates: VS only.
    assert!(
        !out.join("tiny-leader_follower-seed0-estimates.png")
            .exists()
    );
    assert!(
        !out.join("tiny-virtual_structure-seed0-bearings.png")
            .exists()
    );

    // M1 vs N: with two ψ_b values, one line per (mode, ψ_b) = 4 lines, each with 2 points.
    let s = svg(&out.join("m1-vs-n-uav.svg"));
    assert!(s.contains("Fig 7.20"));
    assert_eq!(s.matches("<circle").count(), 8, "4 lines × 2 values of N");

    // The report lists them.
    let rep = analysis::report::build(&dir).unwrap();
    let rout = tmp("rep");
    let files = analysis::report::write(&[rep], &rout).unwrap();
    let md = std::fs::read_to_string(rout.join("report.md")).unwrap();
    assert!(md.contains("## Plots"));
    assert!(md.contains("![") && md.contains("(m1-vs-n-uav.png)"));
    assert!(files.iter().any(|f| f.ends_with("m2-by-steering.svg")));
    clean([dir, out, rout]);
}

#[test]
fn heading_and_range_errors_are_reconstructed() {
    let dir = tmp("geom");
    dataset(&dir);
    let runs = data::load_run_infos(&dir).unwrap();
    let run = runs
        .iter()
        .find(|r| r.run_id == "virtual_structure-3-0-0")
        .unwrap();
    let series = data::load_series(&dir, &[run.run_id.as_str()]).unwrap();
    let s = &series[&run.run_id];
    assert_eq!(s.samples.len(), 3);
    assert_eq!(s.t.len(), 200);
    let scene = data::scene(run).unwrap();
    assert_eq!(scene.footprints.len(), 2);
    assert_eq!(scene.goals.len(), 1);
    let d = plots::RunData {
        run,
        series: s,
        scene: &scene,
    };
    // The test's triangle has UAV 0 at angle h from the centre; the engine's polygon has
    // vertex 0 at the front (+x of F), so the heading of F is h.
    for (k, h) in d.true_heading_deg().iter().enumerate() {
        let want = heading(s.t[k]).to_degrees();
        assert!((h - want).abs() < 1e-6, "t = {}: {h} vs {want}", s.t[k]);
    }
    let e = d.range_errors();
    assert_eq!(e.len(), 3);
    for (_, v) in e {
        assert!(v.iter().all(|x| (x - 0.17).abs() < 1e-9));
    }
    clean([dir]);
}

#[test]
fn a_dataset_without_series_or_axes_gets_only_what_it_supports() {
    let dir = tmp("bare");
    dataset(&dir);
    std::fs::remove_dir_all(dir.join("series")).unwrap();
    std::fs::remove_dir_all(dir.join("segments")).unwrap();
    let out = tmp("bare-out");
    let set = plots::write_all(&dir, &out, "p-").unwrap();
    let names: Vec<String> = set
        .plots
        .iter()
        .map(|p| p.png.file_name().unwrap().to_string_lossy().into_owned())
        .collect();
    assert_eq!(
        names,
        [
            "p-m1-vs-n-uav.png",
            "p-m1-vs-psi-b.png",
            "p-m2-by-steering.png"
        ]
    );
    clean([dir, out]);
}
