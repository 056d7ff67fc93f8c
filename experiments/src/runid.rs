//! Run identity (CONTRACT.md "Determinism"): `run_id` = the first 16 hex digits of SHA-256 over
//! the canonical resolved scenario and the seed, never the position in a grid; the shard hash
//! used by `--shard K/N`.

use engine::config::ScenarioConfig;
use serde::Serialize;
use sha2::{Digest, Sha256};

/// Top-level keys left out of the identity: free text that cannot change a result, so editing a
/// scenario's description does not invalidate a `--resume`.
const NOT_IDENTITY: &[&str] = &["description"];

/// The canonical form of a resolved config: JSON with keys sorted at every level, `null`s (unset
/// options) dropped, and every number rendered as an `f64` in Rust's shortest round-trip form,
/// so `120` and `120.0` agree and the text is the same on every machine and Rust version.
pub fn canonical_config(cfg: &ScenarioConfig) -> String {
    let mut v = serde_json::to_value(cfg).expect("a ScenarioConfig always serialises to JSON");
    if let serde_json::Value::Object(m) = &mut v {
        for k in NOT_IDENTITY {
            m.remove(*k);
        }
    }
    canonical_json(&v)
}

/// [`canonical_config`]'s normal form for any serialisable value.
pub fn canonical_of<T: Serialize>(value: &T) -> Result<String, serde_json::Error> {
    Ok(canonical_json(&serde_json::to_value(value)?))
}

/// Renders a JSON value in the canonical form described at [`canonical_config`].
pub fn canonical_json(v: &serde_json::Value) -> String {
    let mut out = String::new();
    write_canonical(v, &mut out);
    out
}

fn write_canonical(v: &serde_json::Value, out: &mut String) {
    use serde_json::Value;
    match v {
        Value::Null => out.push_str("null"),
        Value::Bool(b) => out.push_str(if *b { "true" } else { "false" }),
        Value::Number(n) => out.push_str(&canonical_number(n)),
        Value::String(s) => {
            out.push_str(&serde_json::to_string(s).expect("strings always serialise"))
        }
        Value::Array(a) => {
            out.push('[');
            for (i, x) in a.iter().enumerate() {
                if i > 0 {
                    out.push(',');
                }
                write_canonical(x, out);
            }
            out.push(']');
        }
        Value::Object(m) => {
            // Sorted explicitly: serde_json's map order depends on a feature another crate
            // could switch on (`preserve_order`).
            let mut keys: Vec<&String> = m.keys().filter(|k| !m[*k].is_null()).collect();
            keys.sort();
            out.push('{');
            for (i, k) in keys.into_iter().enumerate() {
                if i > 0 {
                    out.push(',');
                }
                out.push_str(&serde_json::to_string(k).expect("strings always serialise"));
                out.push(':');
                write_canonical(&m[k], out);
            }
            out.push('}');
        }
    }
}

/// Every number as an `f64` (`{:?}`: shortest round-trip, always with a `.` or exponent),
/// except integers an `f64` cannot hold exactly, which keep their digits.
fn canonical_number(n: &serde_json::Number) -> String {
    if let Some(u) = n.as_u64() {
        let f = u as f64;
        if f as u64 == u && f < 2f64.powi(53) {
            return format!("{f:?}");
        }
        return u.to_string();
    }
    if let Some(i) = n.as_i64() {
        let f = i as f64;
        if f as i64 == i && f.abs() < 2f64.powi(53) {
            return format!("{f:?}");
        }
        return i.to_string();
    }
    let f = n.as_f64().expect("a JSON number is u64, i64 or f64");
    // -0.0 and 0.0 are the same configuration.
    let f = if f == 0.0 { 0.0 } else { f };
    format!("{f:?}")
}

/// The SHA-256 of the canonical config and the seed (`<canonical>\nseed=<seed>`).
pub fn run_digest(cfg: &ScenarioConfig, seed: u64) -> [u8; 32] {
    digest_of_canonical(&canonical_config(cfg), seed)
}

/// [`run_digest`] from an already computed [`canonical_config`]: a sweep computes the canonical
/// form once per cell and hashes it with every seed.
pub fn digest_of_canonical(canonical: &str, seed: u64) -> [u8; 32] {
    let mut h = Sha256::new();
    h.update(canonical.as_bytes());
    h.update(format!("\nseed={seed}").as_bytes());
    h.finalize().into()
}

/// [`run_id`] from an already computed [`canonical_config`].
pub fn run_id_of_canonical(canonical: &str, seed: u64) -> String {
    hex16(&digest_of_canonical(canonical, seed))
}

fn hex16(d: &[u8; 32]) -> String {
    d[..8].iter().map(|b| format!("{b:02x}")).collect()
}

/// The stable run id: the first 16 hex digits (8 bytes) of [`run_digest`].
pub fn run_id(cfg: &ScenarioConfig, seed: u64) -> String {
    hex16(&run_digest(cfg, seed))
}

/// `h(run_id)` of `--shard K/N`: the first 8 bytes of the run's hash read as a big-endian `u64`,
/// which are exactly the 16 hex digits of the id. Not a Rust `Hasher`, so it is stable across
/// Rust versions and machines. An id that is not 16 hex digits (never produced here) is hashed
/// with SHA-256 instead, so the function is total.
pub fn shard_hash(run_id: &str) -> u64 {
    if run_id.len() == 16
        && let Ok(h) = u64::from_str_radix(run_id, 16)
    {
        return h;
    }
    let d = Sha256::digest(run_id.as_bytes());
    u64::from_be_bytes(d[..8].try_into().expect("8 bytes"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn integer_and_float_agree() {
        let a: serde_json::Value = serde_json::from_str(r#"{"d": 120, "x": [1, 2.5]}"#).unwrap();
        let b: serde_json::Value =
            serde_json::from_str(r#"{"x": [1.0, 2.5], "d": 120.0}"#).unwrap();
        assert_eq!(canonical_json(&a), canonical_json(&b));
        assert_eq!(canonical_json(&a), r#"{"d":120.0,"x":[1.0,2.5]}"#);
    }

    #[test]
    fn key_order_is_irrelevant() {
        let a: serde_json::Value =
            serde_json::from_str(r#"{"b": {"z": 1, "a": true}, "a": "s"}"#).unwrap();
        let b: serde_json::Value =
            serde_json::from_str(r#"{"a": "s", "b": {"a": true, "z": 1}}"#).unwrap();
        assert_eq!(canonical_json(&a), canonical_json(&b));
    }

    #[test]
    fn config_from_120_and_120_0_has_one_id() {
        let mut a = ScenarioConfig::default();
        a.sim.duration_s = 120.0;
        let b: ScenarioConfig = toml::from_str("[sim]\nduration_s = 120\n").unwrap();
        let mut b2 = b.clone();
        b2.sim.duration_s = 120.0;
        assert_eq!(run_id(&b, 1), run_id(&b2, 1));
        assert_eq!(run_id(&a, 1), run_id(&b, 1));
    }

    #[test]
    fn seed_and_config_change_the_id_description_does_not() {
        let a = ScenarioConfig::default();
        assert_ne!(run_id(&a, 0), run_id(&a, 1));
        let mut b = a.clone();
        b.uncertainty.psi_b_deg = 5.0;
        assert_ne!(run_id(&a, 0), run_id(&b, 0));
        let mut c = a.clone();
        c.description = "edited".into();
        assert_eq!(run_id(&a, 0), run_id(&c, 0));
        let id = run_id(&a, 0);
        assert_eq!(id.len(), 16);
        assert!(id.chars().all(|c| c.is_ascii_hexdigit()));
    }

    #[test]
    fn shard_hash_is_the_id_read_big_endian() {
        let a = ScenarioConfig::default();
        let d = run_digest(&a, 3);
        let id = run_id(&a, 3);
        assert_eq!(
            shard_hash(&id),
            u64::from_be_bytes(d[..8].try_into().unwrap())
        );
        assert_eq!(shard_hash("00000000000000ff"), 255);
    }
}
