//! `formation export`: one traced run of a dataset as an MCAP file that Rerun (`rerun
//! FILE.mcap`) and Foxglove open as a 3-D scene with a time slider, in simulated time.
//!
//! Read: the run's `runs` row (seed, resolved scenario), its `series`, `tracks`, `events` and
//! `segments` rows ([`data`]). Written, every message protobuf-encoded ([`proto`]) in one of
//! Foxglove's well-known schemas that Rerun's importer maps onto its own types
//! (`foxglove.PointCloud` → Points3D, `FrameTransforms` → Transform3D, `PoseInFrame` /
//! `PosesInFrame` → InstancePoses3D, `Log` → TextLog) or, for the numbers to plot, in two flat
//! schemas of this project (`formation.UavState`, `formation.FormationState`) that Rerun decodes
//! field by field through their descriptors and Foxglove plots by field path. The channels,
//! frames and units are listed in docs/CONTRACT.md ("formation export") and in the file's own
//! `formation` metadata record.
//!
//! Frames: `world` (W, z up, MODEL §0) and `uav<i>` (UAV i's flying frame L_i: at its true
//! position, yawed by its true heading; `/tf` carries W → L_i). Units: metres, radians in the
//! quaternions, degrees and m/s in the flat messages (named in each field). Time: every
//! message's log and publish time is the simulated time since t = 0, in nanoseconds, not a
//! wall-clock date.

pub mod data;
pub mod proto;
pub mod scene;

use crate::AnalysisError;
use crate::schema::Table;
use data::{Frame, RunHead, RunTrace, TrackRow, ix};
use proto::{FieldType, Level, Pb, Point, Value};
use std::collections::BTreeMap;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

/// Why a run could not be exported.
#[derive(Debug, thiserror::Error)]
pub enum ExportError {
    /// The dataset could not be read.
    #[error(transparent)]
    Analysis(#[from] AnalysisError),
    /// No `runs` row of that id.
    #[error("{}: no run `{run_id}` in its runs table ({known} runs there)", dir.display())]
    NoRun {
        /// The dataset.
        dir: PathBuf,
        /// The id asked for.
        run_id: String,
        /// Runs the dataset has.
        known: usize,
    },
    /// The run has no `series` rows: it was not traced.
    #[error("{}: run `{run_id}` (seed {seed}) has no `series` rows: it was not traced", dir.display())]
    NotTraced {
        /// The dataset.
        dir: PathBuf,
        /// The run.
        run_id: String,
        /// Its seed.
        seed: u64,
    },
    /// The output exists.
    #[error("{} exists; pass --force to replace it, or choose another --out (nothing was written)", path.display())]
    Exists {
        /// The file.
        path: PathBuf,
    },
    /// The output could not be written.
    #[error("{}: {message}", path.display())]
    Write {
        /// The file.
        path: PathBuf,
        /// Why.
        message: String,
    },
}

/// What one export wrote.
#[derive(Clone, Debug, PartialEq)]
pub struct ExportSummary {
    /// The file.
    pub path: PathBuf,
    /// The run.
    pub run_id: String,
    /// Messages per topic.
    pub messages: BTreeMap<String, u64>,
    /// File size \[bytes\].
    pub bytes: u64,
    /// First and last message time \[s\] (simulated).
    pub time_range_s: (f64, f64),
}

/// The fields of `formation.UavState`: one UAV at one trace time, truth beside its own
/// estimates and commands (the `series` row; the true velocity also in L for comparison with
/// the estimate).
pub const UAV_STATE_FIELDS: &[(&str, FieldType)] = &[
    ("t_s", FieldType::Double),
    ("uav", FieldType::Int64),
    ("x_m", FieldType::Double),
    ("y_m", FieldType::Double),
    ("z_m", FieldType::Double),
    ("yaw_deg", FieldType::Double),
    ("vx_mps", FieldType::Double),
    ("vy_mps", FieldType::Double),
    ("vz_mps", FieldType::Double),
    ("vx_l_mps", FieldType::Double),
    ("vy_l_mps", FieldType::Double),
    ("est_z_m", FieldType::Double),
    ("est_vx_l_mps", FieldType::Double),
    ("est_vy_l_mps", FieldType::Double),
    ("cmd_ax_l_mps2", FieldType::Double),
    ("cmd_ay_l_mps2", FieldType::Double),
    ("cmd_yaw_rate_dps", FieldType::Double),
    ("mode", FieldType::String),
    ("n_tracked", FieldType::Int64),
    ("aperture_deg", FieldType::Double),
    ("aperture_des_deg", FieldType::Double),
    ("est_fx_deg", FieldType::Double),
];

/// The fields of `formation.FormationState`: the formation at one trace time.
pub const FORMATION_STATE_FIELDS: &[(&str, FieldType)] = &[
    ("t_s", FieldType::Double),
    ("m1_m", FieldType::Double),
    ("n_tracked", FieldType::Int64),
    ("designed_edges", FieldType::Int64),
    ("tracked_edges", FieldType::Int64),
    ("detectable_edges", FieldType::Int64),
    ("broken", FieldType::Bool),
    ("centre_x_m", FieldType::Double),
    ("centre_y_m", FieldType::Double),
    ("heading_deg", FieldType::Double),
    ("ext_cx_m", FieldType::Double),
    ("ext_cy_m", FieldType::Double),
    ("ext_heading_deg", FieldType::Double),
];

/// Range error drawn fully red \[m\] \[chosen: 0.5 m, a quarter of the thesis's 2 m edges, well
/// above the ≈ 0.1 m M1 of a settled formation (Fig 7.20)\].
pub const EDGE_ERROR_FULL_M: f64 = 0.5;

/// The traced runs of DIR (those with `series` rows), in `runs` file order.
pub fn traced_runs(dir: &Path) -> Result<Vec<String>, ExportError> {
    let survey = crate::integrity::checked(dir, &Table::ALL)?;
    let traced = crate::plots::data::series_run_ids(dir)?;
    Ok(data::run_heads(dir, &survey)?
        .into_iter()
        .filter(|h| traced.contains(&h.run_id))
        .map(|h| h.run_id)
        .collect())
}

/// Exports run `run_id` of DIR to `out`. Refused, with nothing written, when the run is not in
/// DIR, has no `series` rows, or `out` exists and `force` is not given.
pub fn export_run(
    dir: &Path,
    run_id: &str,
    out: &Path,
    force: bool,
) -> Result<ExportSummary, ExportError> {
    let survey = crate::integrity::checked(dir, &Table::ALL)?;
    let heads = data::run_heads(dir, &survey)?;
    let known = heads.len();
    let Some(head) = heads.into_iter().find(|h| h.run_id == run_id) else {
        return Err(ExportError::NoRun {
            dir: dir.to_owned(),
            run_id: run_id.to_string(),
            known,
        });
    };
    if out.exists() && !force {
        return Err(ExportError::Exists {
            path: out.to_owned(),
        });
    }
    let drawn: scene::Drawn =
        toml::from_str(&head.config_toml).map_err(|e| AnalysisError::Config {
            run_id: run_id.to_string(),
            message: e.to_string(),
        })?;
    let n = drawn.formation.n_uav;
    let seed = head.seed;
    let trace = data::load_trace(dir, &survey, head, n)?;
    if trace.frames.is_empty() {
        return Err(ExportError::NotTraced {
            dir: dir.to_owned(),
            run_id: run_id.to_string(),
            seed,
        });
    }
    let bytes = encode(&trace, &drawn).map_err(|message| ExportError::Write {
        path: out.to_owned(),
        message,
    })?;
    write_atomic(out, &bytes.0)?;
    Ok(ExportSummary {
        path: out.to_owned(),
        run_id: run_id.to_string(),
        messages: bytes.1,
        bytes: bytes.0.len() as u64,
        time_range_s: bytes.2,
    })
}

/// Writes `bytes` under a hidden temporary name beside `path`, syncs, renames.
fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), ExportError> {
    let err = |e: std::io::Error| ExportError::Write {
        path: path.to_owned(),
        message: e.to_string(),
    };
    if let Some(d) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(d).map_err(err)?;
    }
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let tmp = path.with_file_name(format!(".{name}.tmp"));
    let mut f = BufWriter::new(std::fs::File::create(&tmp).map_err(err)?);
    f.write_all(bytes).map_err(err)?;
    let f = f.into_inner().map_err(|e| err(e.into_error()))?;
    f.sync_all().map_err(err)?;
    std::fs::rename(&tmp, path).map_err(err)
}

/// Simulated seconds → MCAP time (ns since t = 0).
pub fn ns(t_s: f64) -> u64 {
    (t_s.max(0.0) * 1e9).round() as u64
}

/// One channel being written.
struct Chan {
    id: u16,
    topic: String,
    seq: u32,
}

/// The MCAP writer with its channels and the message counts.
struct Out {
    w: mcap::Writer<std::io::Cursor<Vec<u8>>>,
    schemas: BTreeMap<&'static str, u16>,
    counts: BTreeMap<String, u64>,
    m: Pb,
}

type McapResult<T> = Result<T, String>;

fn e(x: mcap::McapError) -> String {
    x.to_string()
}

impl Out {
    fn schema(&mut self, name: &'static str, data: &[u8]) -> McapResult<u16> {
        if let Some(&id) = self.schemas.get(name) {
            return Ok(id);
        }
        let id = self.w.add_schema(name, "protobuf", data).map_err(e)?;
        self.schemas.insert(name, id);
        Ok(id)
    }

    fn channel(&mut self, topic: &str, schema: u16, frame: &str, units: &str) -> McapResult<Chan> {
        let meta = BTreeMap::from([
            ("frame_id".to_string(), frame.to_string()),
            ("units".to_string(), units.to_string()),
        ]);
        let id = self
            .w
            .add_channel(schema, topic, "protobuf", &meta)
            .map_err(e)?;
        self.counts.insert(topic.to_string(), 0);
        Ok(Chan {
            id,
            topic: topic.to_string(),
            seq: 0,
        })
    }

    /// Writes the message in `self.m` on `c` at `t` ns, and clears it.
    fn send(&mut self, c: &mut Chan, t: u64) -> McapResult<()> {
        let header = mcap::records::MessageHeader {
            channel_id: c.id,
            sequence: c.seq,
            log_time: t,
            publish_time: t,
        };
        self.w
            .write_to_known_channel(&header, self.m.bytes())
            .map_err(e)?;
        self.m.clear();
        c.seq += 1;
        *self.counts.get_mut(&c.topic).expect("channel registered") += 1;
        Ok(())
    }
}

/// Per UAV: its channels.
struct UavChans {
    pose: Chan,
    state: Chan,
    tracks: Chan,
    fov: Chan,
    aperture: Chan,
}

/// The file's bytes, the message counts per topic, and the time range \[s\].
type Encoded = (Vec<u8>, BTreeMap<String, u64>, (f64, f64));

/// The run as MCAP bytes, the message counts per topic, and the time range \[s\].
fn encode(run: &RunTrace, drawn: &scene::Drawn) -> McapResult<Encoded> {
    let opts = mcap::WriteOptions::new()
        .compression(None)
        .profile("")
        .library(format!("formation {}", env!("CARGO_PKG_VERSION")));
    let w = mcap::Writer::with_options(std::io::Cursor::new(Vec::new()), opts).map_err(e)?;
    let mut o = Out {
        w,
        schemas: BTreeMap::new(),
        counts: BTreeMap::new(),
        m: Pb::new(),
    };
    let uav_state = proto::flat_descriptor_set("formation", "UavState", UAV_STATE_FIELDS);
    let formation_state =
        proto::flat_descriptor_set("formation", "FormationState", FORMATION_STATE_FIELDS);
    let s_cloud = o.schema("foxglove.PointCloud", proto::foxglove::POINT_CLOUD)?;
    let s_tf = o.schema(
        "foxglove.FrameTransforms",
        proto::foxglove::FRAME_TRANSFORMS,
    )?;
    let s_pose = o.schema("foxglove.PoseInFrame", proto::foxglove::POSE_IN_FRAME)?;
    let s_poses = o.schema("foxglove.PosesInFrame", proto::foxglove::POSES_IN_FRAME)?;
    let s_log = o.schema("foxglove.Log", proto::foxglove::LOG)?;
    let s_uav = o.schema("formation.UavState", &uav_state)?;
    let s_form = o.schema("formation.FormationState", &formation_state)?;

    let n = drawn.formation.n_uav;
    let spec = engine::control::formation::FormationSpec::from_config(&drawn.formation);
    let m = "m; quaternion of the yaw about world z";
    let mut world = o.channel("/world", s_cloud, "world", "m")?;
    let mut tf = o.channel("/tf", s_tf, "world", m)?;
    let mut uavs = o.channel("/formation/uavs", s_cloud, "world", "m")?;
    let mut edges = o.channel(
        "/formation/edges",
        s_cloud,
        "world",
        "m; colour = |range error|",
    )?;
    let mut centre = o.channel("/formation/centre", s_pose, "world", m)?;
    let ext_runs = run
        .frames
        .iter()
        .any(|f| first(f).is_some_and(|r| r.v[ix::EXT_CX].is_finite()));
    let mut centre_est = if ext_runs {
        Some(o.channel("/formation/centre_estimate", s_pose, "world", m)?)
    } else {
        None
    };
    let vs_runs = run.frames.iter().any(|f| {
        f.uavs
            .iter()
            .flatten()
            .any(|r| r.v[ix::EST_FX_DEG].is_finite())
    });
    let mut heading_est = if vs_runs {
        Some(o.channel("/formation/heading_estimates", s_poses, "world", m)?)
    } else {
        None
    };
    let mut fstate = o.channel("/formation/state", s_form, "world", "named in each field")?;
    let mut events = o.channel("/events", s_log, "", "")?;
    let mut per: Vec<UavChans> = Vec::with_capacity(n);
    for i in 0..n {
        let fr = format!("uav{i}");
        per.push(UavChans {
            pose: o.channel(&format!("/uav{i}/pose"), s_pose, "world", m)?,
            state: o.channel(
                &format!("/uav{i}/state"),
                s_uav,
                "world",
                "named in each field",
            )?,
            tracks: o.channel(&format!("/uav{i}/tracks"), s_cloud, &fr, "m")?,
            fov: o.channel(&format!("/uav{i}/fov"), s_cloud, &fr, "m")?,
            aperture: o.channel(&format!("/uav{i}/aperture"), s_cloud, &fr, "m")?,
        });
    }
    metadata(&mut o, run, n)?;

    let t0 = run.frames[0].t_s;
    let t1 = run.frames[run.frames.len() - 1].t_s;
    // The static scene at the first trace time: the world and each sensor's field of view in
    // its UAV's frame (it moves with `/tf`).
    let pts = scene::world(drawn, run.head.seed);
    proto::point_cloud(&mut o.m, ns(t0), "world", &pts);
    o.send(&mut world, ns(t0))?;
    for (i, c) in per.iter_mut().enumerate() {
        let pts = scene::fov(&drawn.sensor, scene::uav_colour(i, 90));
        proto::point_cloud(&mut o.m, ns(t0), &format!("uav{i}"), &pts);
        o.send(&mut c.fov, ns(t0))?;
    }

    let mut ev = run.events.iter().peekable();
    let mut broken = false;
    let mut pts: Vec<Point> = Vec::new();
    for f in &run.frames {
        let t = ns(f.t_s);
        // Events up to this frame first, so that the log leads the picture.
        while let Some(x) = ev.next_if(|x| x.t_s <= f.t_s) {
            broken = match x.event.as_str() {
                "break" => true,
                "recover" => false,
                _ => broken,
            };
            log_event(&mut o, &mut events, x)?;
        }
        let poses: Vec<Option<([f64; 3], f64)>> = f
            .uavs
            .iter()
            .map(|r| {
                r.as_ref().map(|r| {
                    (
                        [r.v[ix::X], r.v[ix::Y], r.v[ix::Z]],
                        r.v[ix::YAW_DEG].to_radians(),
                    )
                })
            })
            .collect();
        // W → L_i for every UAV in one message.
        for (i, p) in poses.iter().enumerate() {
            if let Some((p, yaw)) = p {
                proto::frame_transform(&mut o.m, t, "world", &format!("uav{i}"), *p, *yaw);
            }
        }
        o.send(&mut tf, t)?;
        pts.clear();
        for (i, p) in poses.iter().enumerate() {
            if let Some((p, yaw)) = p {
                let start = pts.len();
                scene::uav_marker(&mut pts, scene::uav_colour(i, 255));
                place(&mut pts[start..], *p, *yaw);
            }
        }
        proto::point_cloud(&mut o.m, t, "world", &pts);
        o.send(&mut uavs, t)?;
        // Designed edges (i < j) coloured by |e_ij − e_ij,d|, dimmed while neither end can detect
        // the other in truth.
        pts.clear();
        let mut designed = 0i64;
        for (i, j) in spec.edges() {
            let (Some((a, _)), Some((b, _))) = (poses[i], poses[j]) else {
                continue;
            };
            designed += 1;
            let err = ((b[0] - a[0]).hypot(b[1] - a[1]) - spec.desired_range(i, j)).abs();
            let seen = f.tracks.iter().any(|k| {
                k.detectable && ((k.uav, k.target) == (i, j) || (k.uav, k.target) == (j, i))
            });
            let alpha = if seen { 255 } else { 70 };
            scene::line(
                &mut pts,
                a,
                b,
                0.25,
                scene::error_colour(err, EDGE_ERROR_FULL_M, alpha),
            );
        }
        proto::point_cloud(&mut o.m, t, "world", &pts);
        o.send(&mut edges, t)?;
        // The formation's true centre and best-fit heading; the estimates beside them.
        let (c, psi) = true_centre(&spec, &poses);
        proto::pose_in_frame(&mut o.m, t, "world", c, psi);
        o.send(&mut centre, t)?;
        let r0 = first(f);
        if let (Some(ch), Some(r)) = (&mut centre_est, r0)
            && r.v[ix::EXT_CX].is_finite()
        {
            let p = [r.v[ix::EXT_CX], r.v[ix::EXT_CY], c[2]];
            proto::pose_in_frame(
                &mut o.m,
                t,
                "world",
                p,
                r.v[ix::EXT_HEADING_DEG].to_radians(),
            );
            o.send(ch, t)?;
        }
        if let Some(ch) = &mut heading_est {
            let est: Vec<([f64; 3], f64)> = f
                .uavs
                .iter()
                .flatten()
                .filter(|r| r.v[ix::EST_FX_DEG].is_finite())
                .map(|r| {
                    (
                        [r.v[ix::X], r.v[ix::Y], r.v[ix::Z]],
                        r.v[ix::EST_FX_DEG].to_radians(),
                    )
                })
                .collect();
            proto::poses_in_frame(&mut o.m, t, "world", &est);
            o.send(ch, t)?;
        }
        let tracked = f.tracks.iter().filter(|k| k.tracked).count() as i64;
        let detectable = f.tracks.iter().filter(|k| k.detectable).count() as i64;
        let n_tracked: i64 = f.uavs.iter().flatten().map(|r| r.n_tracked).sum();
        let ext = |k: usize| r0.map_or(f64::NAN, |r| r.v[k]);
        proto::flat_message(
            &mut o.m,
            &[
                Value::Double(f.t_s),
                Value::Double(ext(ix::M1)),
                Value::Int64(n_tracked),
                Value::Int64(designed),
                Value::Int64(tracked),
                Value::Int64(detectable),
                Value::Bool(broken),
                Value::Double(c[0]),
                Value::Double(c[1]),
                Value::Double(psi.to_degrees()),
                Value::Double(ext(ix::EXT_CX)),
                Value::Double(ext(ix::EXT_CY)),
                Value::Double(ext(ix::EXT_HEADING_DEG)),
            ],
        );
        o.send(&mut fstate, t)?;
        for (i, c) in per.iter_mut().enumerate() {
            let Some(r) = &f.uavs[i] else { continue };
            uav_frame(&mut o, c, f, i, r, &poses, &mut pts)?;
        }
    }
    for x in ev {
        log_event(&mut o, &mut events, x)?;
    }
    o.w.finish().map_err(e)?;
    let Out { w, counts, .. } = o;
    let bytes = w.into_inner().into_inner();
    let t_last = run.events.last().map_or(t1, |x| x.t_s.max(t1));
    Ok((bytes, counts, (t0, t_last)))
}

/// The first UAV's row of a frame (the formation-wide columns are the same on every row).
fn first(f: &Frame) -> Option<&data::UavRow> {
    f.uavs.iter().flatten().next()
}

/// Moves points from a UAV's frame to the world: rotate by `yaw` about z, translate to `p`.
fn place(pts: &mut [Point], p: [f64; 3], yaw: f64) {
    let (s, c) = yaw.sin_cos();
    for q in pts {
        let (x, y) = (q.p[0] as f64, q.p[1] as f64);
        q.p = [
            (p[0] + c * x - s * y) as f32,
            (p[1] + s * x + c * y) as f32,
            (p[2] + q.p[2] as f64) as f32,
        ];
    }
}

/// The true formation centre (mean of the true positions) and heading ψ_f: the angle of the
/// best-fit (2-D Kabsch) rotation of the desired shape (`FormationSpec::pos_f`) onto the true
/// horizontal positions, both centred \[chosen: the ground-truth counterpart of the VS and
/// external estimates, which a controller never sees\].
fn true_centre(
    spec: &engine::control::formation::FormationSpec,
    poses: &[Option<([f64; 3], f64)>],
) -> ([f64; 3], f64) {
    let have: Vec<(usize, [f64; 3])> = poses
        .iter()
        .enumerate()
        .filter_map(|(i, p)| p.map(|p| (i, p.0)))
        .collect();
    let k = have.len().max(1) as f64;
    let mut c = [0.0; 3];
    let mut d = [0.0; 2];
    for &(i, p) in &have {
        for a in 0..3 {
            c[a] += p[a] / k;
        }
        d[0] += spec.pos_f[i].x / k;
        d[1] += spec.pos_f[i].y / k;
    }
    let (mut cross, mut dot) = (0.0, 0.0);
    for &(i, p) in &have {
        let a = [spec.pos_f[i].x - d[0], spec.pos_f[i].y - d[1]];
        let b = [p[0] - c[0], p[1] - c[1]];
        cross += a[0] * b[1] - a[1] * b[0];
        dot += a[0] * b[0] + a[1] * b[1];
    }
    (c, cross.atan2(dot))
}

/// One UAV's messages at one trace time.
fn uav_frame(
    o: &mut Out,
    c: &mut UavChans,
    f: &Frame,
    i: usize,
    r: &data::UavRow,
    poses: &[Option<([f64; 3], f64)>],
    pts: &mut Vec<Point>,
) -> McapResult<()> {
    let t = ns(f.t_s);
    let (p, yaw) = (
        [r.v[ix::X], r.v[ix::Y], r.v[ix::Z]],
        r.v[ix::YAW_DEG].to_radians(),
    );
    proto::pose_in_frame(&mut o.m, t, "world", p, yaw);
    o.send(&mut c.pose, t)?;
    let (s, co) = yaw.sin_cos();
    let to_l = |v: [f64; 3]| [co * v[0] + s * v[1], -s * v[0] + co * v[1], v[2]];
    let vl = to_l([r.v[ix::VX], r.v[ix::VY], r.v[ix::VZ]]);
    proto::flat_message(
        &mut o.m,
        &[
            Value::Double(f.t_s),
            Value::Int64(i as i64),
            Value::Double(p[0]),
            Value::Double(p[1]),
            Value::Double(p[2]),
            Value::Double(r.v[ix::YAW_DEG]),
            Value::Double(r.v[ix::VX]),
            Value::Double(r.v[ix::VY]),
            Value::Double(r.v[ix::VZ]),
            Value::Double(vl[0]),
            Value::Double(vl[1]),
            Value::Double(r.v[ix::EST_Z]),
            Value::Double(r.v[ix::EST_VX_L]),
            Value::Double(r.v[ix::EST_VY_L]),
            Value::Double(r.v[ix::CMD_AX_L]),
            Value::Double(r.v[ix::CMD_AY_L]),
            Value::Double(r.v[ix::CMD_YAW_RATE_DPS]),
            Value::String(&r.mode),
            Value::Int64(r.n_tracked),
            Value::Double(r.v[ix::APERTURE_DEG]),
            Value::Double(r.v[ix::APERTURE_DES_DEG]),
            Value::Double(r.v[ix::EST_FX_DEG]),
        ],
    );
    o.send(&mut c.state, t)?;
    // Tracked neighbours as this UAV estimates them (its tracker's x̂_ij in L_i), each a small
    // cross in the neighbour's colour, with a faint line to where the neighbour truly is.
    pts.clear();
    for k in f
        .tracks
        .iter()
        .filter(|k: &&TrackRow| k.uav == i && k.tracked)
    {
        let e = k.est_l;
        let col = scene::uav_colour(k.target, 255);
        for d in [[0.12, 0.0, 0.0], [0.0, 0.12, 0.0], [0.0, 0.0, 0.12]] {
            scene::line(pts, sub(e, d), add(e, d), 0.08, col);
        }
        if let Some(Some((q, _))) = poses.get(k.target) {
            let truth = to_l(sub(*q, p));
            scene::line(pts, e, truth, 0.15, [220, 220, 220, 160]);
        }
    }
    proto::point_cloud(&mut o.m, t, &format!("uav{i}"), pts);
    o.send(&mut c.tracks, t)?;
    // The aperture direction (Eqs 5.20–5.22): the bisector of the widest pair's measured
    // bearings, 1.5 m, with the two bearings at 1 m; empty without FOV control.
    pts.clear();
    let (bj, bk) = (r.v[ix::BEARING_J_DEG], r.v[ix::BEARING_K_DEG]);
    if r.v[ix::APERTURE_DEG].is_finite() && bj.is_finite() && bk.is_finite() {
        let (bj, bk) = (bj.to_radians(), bk.to_radians());
        let mid = bj + 0.5 * engine::math::wrap_pi(bk - bj);
        let ray = |a: f64, l: f64| [l * a.cos(), l * a.sin(), 0.0];
        let col = scene::uav_colour(i, 255);
        scene::line(pts, [0.0; 3], ray(mid, 1.5), 0.15, [255, 255, 255, 255]);
        scene::line(pts, [0.0; 3], ray(bj, 1.0), 0.15, col);
        scene::line(pts, [0.0; 3], ray(bk, 1.0), 0.15, col);
    }
    proto::point_cloud(&mut o.m, t, &format!("uav{i}"), pts);
    o.send(&mut c.aperture, t)
}

fn add(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}
fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

/// One event as a `foxglove.Log`: a warning for what breaks the formation or loses a
/// neighbour, an error for a contact or crash, information otherwise.
fn log_event(o: &mut Out, c: &mut Chan, x: &data::EventRow) -> McapResult<()> {
    let ev = x.event.as_str();
    let level = if ev.contains("contact") || ev.contains("crash") {
        Level::Error
    } else if ev == "break" || ev.contains("lost") || ev.contains("timed_out") {
        Level::Warning
    } else {
        Level::Info
    };
    let name = if x.uav < 0 {
        "formation".to_string()
    } else {
        format!("uav{}", x.uav)
    };
    proto::log(
        &mut o.m,
        ns(x.t_s),
        level,
        &format!("{ev} [{}]", x.source),
        &name,
    );
    o.send(c, ns(x.t_s))
}

/// The file's `formation` metadata record: the run, the frames, the units, the time base and
/// the channels; and `scenario`: the resolved scenario.
fn metadata(o: &mut Out, run: &RunTrace, n: usize) -> McapResult<()> {
    let h: &RunHead = &run.head;
    let kv = |k: &str, v: String| (k.to_string(), v);
    let meta = BTreeMap::from([
        kv("run_id", h.run_id.clone()),
        kv("sweep", h.sweep.clone()),
        kv("scenario", h.scenario.clone()),
        kv("seed", h.seed.to_string()),
        kv("status", h.status.clone()),
        kv("sim_time_s", h.sim_time_s.to_string()),
        kv("engine_version", h.engine_version.clone()),
        kv("n_uav", n.to_string()),
        kv(
            "time",
            "log_time = publish_time = simulated time since t = 0 in ns (not a wall-clock date); \
             messages at the series times (sim.trace_hz), events at their own times"
                .into(),
        ),
        kv(
            "frames",
            "world: W, right-handed, z up (MODEL §0); uav<i>: UAV i's flying frame L_i (x along \
             its true heading, z up, no roll or pitch), /tf carries world -> uav<i> from the \
             true pose"
                .into(),
        ),
        kv(
            "units",
            "positions m; velocities m/s; accelerations m/s^2; quaternions (x, y, z, w) of the \
             yaw about world z; angles in the formation.* messages in deg (field suffix _deg), \
             rates deg/s (_dps); point colours RGBA 0-255"
                .into(),
        ),
        kv(
            "channels",
            "/world scene (obstacles grey, segments blue); /tf world->uav<i>; /formation/uavs \
             true poses as markers; /formation/edges designed edges coloured by |range error| \
             (green 0, red >= 0.5 m; faint while undetectable in truth); /formation/centre true \
             centre and best-fit heading; /formation/centre_estimate external system's estimate; \
             /formation/heading_estimates each UAV's VS estimate of the formation x axis; \
             /formation/state M1, n_tracked, edge counts, broken; /events the events table; \
             /uav<i>/pose true pose; /uav<i>/state truth, self-state estimate, commands, mode; \
             /uav<i>/tracks tracked neighbours as estimated (crosses) with a line to the truth; \
             /uav<i>/fov the sensor's field of view; /uav<i>/aperture the FOV-control bisector"
                .into(),
        ),
        kv(
            "segments",
            run.segments
                .iter()
                .map(|s| {
                    format!(
                        "{} {:.2}-{:.2} s m1_max {:.3} m broke {}",
                        s.segment, s.t_enter_s, s.t_exit_s, s.m1_max_m, s.broke
                    )
                })
                .collect::<Vec<_>>()
                .join("; "),
        ),
    ]);
    o.w.write_metadata(&mcap::records::Metadata {
        name: "formation".into(),
        metadata: meta,
    })
    .map_err(e)?;
    o.w.write_metadata(&mcap::records::Metadata {
        name: "scenario".into(),
        metadata: BTreeMap::from([kv("config_toml", h.config_toml.clone())]),
    })
    .map_err(e)
}
