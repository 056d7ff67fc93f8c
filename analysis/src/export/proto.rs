//! A protobuf encoder for the few messages `formation export` writes: Foxglove's well-known
//! schemas (`foxglove.PointCloud`, `FrameTransforms`, `PoseInFrame`, `PosesInFrame`, `Log`) and
//! this project's two flat ones (`formation.UavState`, `formation.FormationState`, whose
//! `FileDescriptorSet` is built here too). Hand-written, with the field numbers of the published
//! `.proto` files, instead of `prost` and its build step: the wire format needs only varints,
//! 64-bit doubles, fixed32 and length-delimited fields (protobuf encoding spec, "Message
//! Structure"). Every field is written, zeros included, so a decoder sees each one.

/// The schemas' serialized `FileDescriptorSet`s as published by Foxglove (`foxglove` crate
/// 0.30.3, `src/messages/data/*.bin`, MIT), each with its dependencies.
pub mod foxglove {
    /// `foxglove.PointCloud`.
    pub const POINT_CLOUD: &[u8] = include_bytes!("schemas/foxglove.PointCloud.bin");
    /// `foxglove.FrameTransforms`.
    pub const FRAME_TRANSFORMS: &[u8] = include_bytes!("schemas/foxglove.FrameTransforms.bin");
    /// `foxglove.PoseInFrame`.
    pub const POSE_IN_FRAME: &[u8] = include_bytes!("schemas/foxglove.PoseInFrame.bin");
    /// `foxglove.PosesInFrame`.
    pub const POSES_IN_FRAME: &[u8] = include_bytes!("schemas/foxglove.PosesInFrame.bin");
    /// `foxglove.Log`.
    pub const LOG: &[u8] = include_bytes!("schemas/foxglove.Log.bin");
}

/// A protobuf message being encoded.
#[derive(Clone, Debug, Default)]
pub struct Pb {
    buf: Vec<u8>,
}

const VARINT: u32 = 0;
const I64: u32 = 1;
const LEN: u32 = 2;
const I32: u32 = 5;

impl Pb {
    /// An empty message.
    pub fn new() -> Self {
        Self::default()
    }

    /// The encoded bytes.
    pub fn bytes(&self) -> &[u8] {
        &self.buf
    }

    /// Empties the message, keeping its buffer.
    pub fn clear(&mut self) {
        self.buf.clear();
    }

    fn varint(&mut self, mut v: u64) {
        while v >= 0x80 {
            self.buf.push((v as u8) | 0x80);
            v >>= 7;
        }
        self.buf.push(v as u8);
    }

    fn key(&mut self, field: u32, wire: u32) {
        self.varint(u64::from(field << 3 | wire));
    }

    /// A `double` field.
    pub fn double(&mut self, field: u32, v: f64) -> &mut Self {
        self.key(field, I64);
        self.buf.extend_from_slice(&v.to_le_bytes());
        self
    }

    /// A `fixed32` field.
    pub fn fixed32(&mut self, field: u32, v: u32) -> &mut Self {
        self.key(field, I32);
        self.buf.extend_from_slice(&v.to_le_bytes());
        self
    }

    /// An `int64`, `int32` (non-negative here) or enum field.
    pub fn int(&mut self, field: u32, v: i64) -> &mut Self {
        self.key(field, VARINT);
        // Negative int32/int64 values are ten-byte two's-complement varints.
        self.varint(v as u64);
        self
    }

    /// A `bool` field.
    pub fn boolean(&mut self, field: u32, v: bool) -> &mut Self {
        self.int(field, i64::from(v))
    }

    /// A `string` or `bytes` field.
    pub fn bytes_field(&mut self, field: u32, v: &[u8]) -> &mut Self {
        self.key(field, LEN);
        self.varint(v.len() as u64);
        self.buf.extend_from_slice(v);
        self
    }

    /// A `string` field.
    pub fn string(&mut self, field: u32, v: &str) -> &mut Self {
        self.bytes_field(field, v.as_bytes())
    }

    /// A nested message field, encoded by `f`.
    pub fn message(&mut self, field: u32, f: impl FnOnce(&mut Pb)) -> &mut Self {
        let mut inner = Pb::new();
        f(&mut inner);
        self.bytes_field(field, &inner.buf)
    }
}

/// `google.protobuf.Timestamp` of simulated time `ns` (seconds 1, nanos 2).
pub fn timestamp(m: &mut Pb, field: u32, ns: u64) {
    m.message(field, |t| {
        t.int(1, (ns / 1_000_000_000) as i64)
            .int(2, (ns % 1_000_000_000) as i64);
    });
}

/// `foxglove.Vector3` (x 1, y 2, z 3).
pub fn vector3(m: &mut Pb, field: u32, v: [f64; 3]) {
    m.message(field, |p| {
        p.double(1, v[0]).double(2, v[1]).double(3, v[2]);
    });
}

/// `foxglove.Quaternion` (x 1, y 2, z 3, w 4) of a rotation by `yaw` \[rad\] about world z.
pub fn yaw_quaternion(m: &mut Pb, field: u32, yaw: f64) {
    let (s, c) = (0.5 * yaw).sin_cos();
    m.message(field, |q| {
        q.double(1, 0.0).double(2, 0.0).double(3, s).double(4, c);
    });
}

/// `foxglove.Pose` (position 1, orientation 2): at `p`, yawed by `yaw` \[rad\].
pub fn pose(m: &mut Pb, field: u32, p: [f64; 3], yaw: f64) {
    m.message(field, |x| {
        vector3(x, 1, p);
        yaw_quaternion(x, 2, yaw);
    });
}

/// One coloured point of a [`point_cloud`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Point {
    /// Position in the cloud's frame \[m\].
    pub p: [f32; 3],
    /// Colour, RGBA.
    pub rgba: [u8; 4],
}

/// Bytes per point: x, y, z as float32, then red, green, blue, alpha as uint8.
pub const POINT_STRIDE: u32 = 16;

/// `foxglove.PointCloud` (timestamp 1, frame_id 2, pose 3, point_stride 4, fields 5, data 6) of
/// coloured points in `frame` (identity pose). The fields are `x`, `y`, `z` (FLOAT32 = 7) and
/// `red`, `green`, `blue`, `alpha` (UINT8 = 1), the names both Foxglove's 3D panel and Rerun's
/// importer read as colour.
pub fn point_cloud(m: &mut Pb, ns: u64, frame: &str, points: &[Point]) {
    timestamp(m, 1, ns);
    m.string(2, frame);
    pose(m, 3, [0.0; 3], 0.0);
    m.fixed32(4, POINT_STRIDE);
    let fields: [(&str, u32, i64); 7] = [
        ("x", 0, 7),
        ("y", 4, 7),
        ("z", 8, 7),
        ("red", 12, 1),
        ("green", 13, 1),
        ("blue", 14, 1),
        ("alpha", 15, 1),
    ];
    for (name, offset, ty) in fields {
        // PackedElementField: name 1, offset 2 (fixed32), type 3.
        m.message(5, |f| {
            f.string(1, name).fixed32(2, offset).int(3, ty);
        });
    }
    let mut data = Vec::with_capacity(points.len() * POINT_STRIDE as usize);
    for q in points {
        for c in q.p {
            data.extend_from_slice(&c.to_le_bytes());
        }
        data.extend_from_slice(&q.rgba);
    }
    m.bytes_field(6, &data);
}

/// One `foxglove.FrameTransform` (timestamp 1, parent 2, child 3, translation 4, rotation 5),
/// as an element (field 1) of a `foxglove.FrameTransforms`.
pub fn frame_transform(m: &mut Pb, ns: u64, parent: &str, child: &str, p: [f64; 3], yaw: f64) {
    m.message(1, |t| {
        timestamp(t, 1, ns);
        t.string(2, parent).string(3, child);
        vector3(t, 4, p);
        yaw_quaternion(t, 5, yaw);
    });
}

/// `foxglove.PoseInFrame` (timestamp 1, frame_id 2, pose 3).
pub fn pose_in_frame(m: &mut Pb, ns: u64, frame: &str, p: [f64; 3], yaw: f64) {
    timestamp(m, 1, ns);
    m.string(2, frame);
    pose(m, 3, p, yaw);
}

/// `foxglove.PosesInFrame` (timestamp 1, frame_id 2, poses 3).
pub fn poses_in_frame(m: &mut Pb, ns: u64, frame: &str, poses: &[([f64; 3], f64)]) {
    timestamp(m, 1, ns);
    m.string(2, frame);
    for &(p, yaw) in poses {
        pose(m, 3, p, yaw);
    }
}

/// `foxglove.Log` levels.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Level {
    /// INFO = 2.
    Info = 2,
    /// WARNING = 3.
    Warning = 3,
    /// ERROR = 4.
    Error = 4,
}

/// `foxglove.Log` (timestamp 1, level 2, message 3, name 4, file 5, line 6).
pub fn log(m: &mut Pb, ns: u64, level: Level, message: &str, name: &str) {
    timestamp(m, 1, ns);
    m.int(2, level as i64).string(3, message).string(4, name);
    m.string(5, "").fixed32(6, 0);
}

/// A field of one of this project's flat messages.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FieldType {
    /// `double` (FieldDescriptorProto.Type TYPE_DOUBLE = 1).
    Double,
    /// `int64` (TYPE_INT64 = 3).
    Int64,
    /// `bool` (TYPE_BOOL = 8).
    Bool,
    /// `string` (TYPE_STRING = 9).
    String,
}

impl FieldType {
    fn descriptor_type(self) -> i64 {
        match self {
            FieldType::Double => 1,
            FieldType::Int64 => 3,
            FieldType::Bool => 8,
            FieldType::String => 9,
        }
    }
}

/// The serialized `google.protobuf.FileDescriptorSet` (descriptor.proto) of one flat proto3
/// message `package.name` whose fields, numbered from 1, are `fields` (name, type, doc-less).
/// FileDescriptorSet.file 1 → FileDescriptorProto (name 1, package 2, message_type 4, syntax 12)
/// → DescriptorProto (name 1, field 2) → FieldDescriptorProto (name 1, number 3, label 4 =
/// LABEL_OPTIONAL 1, type 5, json_name 10).
pub fn flat_descriptor_set(package: &str, name: &str, fields: &[(&str, FieldType)]) -> Vec<u8> {
    let mut set = Pb::new();
    set.message(1, |file| {
        file.string(1, &format!("{package}/{name}.proto"))
            .string(2, package);
        file.message(4, |msg| {
            msg.string(1, name);
            for (k, &(fname, ty)) in fields.iter().enumerate() {
                msg.message(2, |f| {
                    f.string(1, fname)
                        .int(3, k as i64 + 1)
                        .int(4, 1)
                        .int(5, ty.descriptor_type())
                        .string(10, fname);
                });
            }
        });
        file.string(12, "proto3");
    });
    set.buf
}

/// A flat message of `values` in field order (numbered from 1).
pub fn flat_message(m: &mut Pb, values: &[Value<'_>]) {
    for (k, v) in values.iter().enumerate() {
        let f = k as u32 + 1;
        match *v {
            Value::Double(x) => m.double(f, x),
            Value::Int64(x) => m.int(f, x),
            Value::Bool(x) => m.boolean(f, x),
            Value::String(x) => m.string(f, x),
        };
    }
}

/// A value of a flat message's field.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Value<'a> {
    /// `double`.
    Double(f64),
    /// `int64`.
    Int64(i64),
    /// `bool`.
    Bool(bool),
    /// `string`.
    String(&'a str),
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Known encodings from the protobuf encoding guide: field 1 = 150 is `08 96 01`; a string
    /// field 2 "testing" is `12 07 74 65 73 74 69 6e 67`.
    #[test]
    fn wire_format_matches_the_encoding_guide() {
        let mut m = Pb::new();
        m.int(1, 150);
        assert_eq!(m.bytes(), &[0x08, 0x96, 0x01]);
        m.clear();
        m.string(2, "testing");
        assert_eq!(m.bytes(), b"\x12\x07testing");
        m.clear();
        m.double(1, 1.0);
        assert_eq!(m.bytes(), &[0x09, 0, 0, 0, 0, 0, 0, 0xf0, 0x3f]);
        m.clear();
        m.int(3, -1);
        assert_eq!(m.bytes().len(), 11, "negative varints take ten bytes");
    }

    #[test]
    fn foxglove_descriptor_sets_name_their_messages() {
        for (bin, name) in [
            (foxglove::POINT_CLOUD, "PointCloud"),
            (foxglove::FRAME_TRANSFORMS, "FrameTransforms"),
            (foxglove::POSE_IN_FRAME, "PoseInFrame"),
            (foxglove::POSES_IN_FRAME, "PosesInFrame"),
            (foxglove::LOG, "Log"),
        ] {
            let text = String::from_utf8_lossy(bin);
            assert!(text.contains(&format!("foxglove/{name}.proto")), "{name}");
        }
    }
}
