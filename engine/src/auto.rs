//! A key that is a number or the word `"auto"`: sized at load from the rest of the scenario
//! (`sim::resolve_auto`), so that a run, its `config_toml` and its `run_id` only ever see the
//! number. Used by the IR channel's and code book's sizes (`sensor.ir.channel.slots`,
//! `sensor.ir.ids.codes`, `sensor.ir.ids.d_min`).

use serde::de::{self, Deserializer, Unexpected, Visitor};
use serde::{Serialize, Serializer};

/// A number, or `"auto"` until it is resolved.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum OrAuto<T> {
    /// `"auto"`: sized at load.
    Auto,
    /// The number as given (or as resolved).
    Fixed(T),
}

impl<T: Copy> OrAuto<T> {
    /// The number, `None` while `"auto"`.
    pub fn fixed(self) -> Option<T> {
        match self {
            OrAuto::Fixed(v) => Some(v),
            OrAuto::Auto => None,
        }
    }

    /// The number, or `unresolved` while `"auto"`.
    pub fn or(self, unresolved: T) -> T {
        self.fixed().unwrap_or(unresolved)
    }

    /// Whether it is `"auto"`.
    pub fn is_auto(self) -> bool {
        matches!(self, OrAuto::Auto)
    }
}

impl<T: std::fmt::Display> std::fmt::Display for OrAuto<T> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            OrAuto::Auto => write!(f, "\"auto\""),
            OrAuto::Fixed(v) => write!(f, "{v}"),
        }
    }
}

impl<T: Serialize> Serialize for OrAuto<T> {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        match self {
            OrAuto::Auto => s.serialize_str("auto"),
            OrAuto::Fixed(v) => v.serialize(s),
        }
    }
}

impl<'de, T: TryFrom<u64>> serde::Deserialize<'de> for OrAuto<T> {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V<T>(std::marker::PhantomData<T>);
        impl<T: TryFrom<u64>> Visitor<'_> for V<T> {
            type Value = OrAuto<T>;
            fn expecting(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                write!(f, "a non-negative integer or \"auto\"")
            }
            fn visit_u64<E: de::Error>(self, v: u64) -> Result<Self::Value, E> {
                T::try_from(v)
                    .map(OrAuto::Fixed)
                    .map_err(|_| E::invalid_value(Unexpected::Unsigned(v), &self))
            }
            fn visit_i64<E: de::Error>(self, v: i64) -> Result<Self::Value, E> {
                match u64::try_from(v) {
                    Ok(u) => self.visit_u64(u),
                    Err(_) => Err(E::invalid_value(Unexpected::Signed(v), &self)),
                }
            }
            fn visit_str<E: de::Error>(self, v: &str) -> Result<Self::Value, E> {
                if v == "auto" {
                    Ok(OrAuto::Auto)
                } else {
                    Err(E::invalid_value(Unexpected::Str(v), &self))
                }
            }
        }
        d.deserialize_any(V(std::marker::PhantomData))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Debug, PartialEq, Serialize, serde::Deserialize)]
    struct T {
        n: OrAuto<u32>,
    }

    #[test]
    fn a_number_or_the_word_auto_and_nothing_else() {
        let t: T = toml::from_str("n = 60").unwrap();
        assert_eq!(t.n, OrAuto::Fixed(60));
        let t: T = toml::from_str("n = \"auto\"").unwrap();
        assert_eq!(t.n, OrAuto::Auto);
        assert_eq!(toml::to_string(&t).unwrap().trim(), "n = \"auto\"");
        let t = T {
            n: OrAuto::Fixed(7),
        };
        assert_eq!(toml::to_string(&t).unwrap().trim(), "n = 7");
        for bad in [
            "n = -1",
            "n = 4294967296",
            "n = \"many\"",
            "n = 1.5",
            "n = true",
        ] {
            let e = toml::from_str::<T>(bad).unwrap_err().to_string();
            assert!(e.contains("\"auto\""), "{bad}: {e}");
        }
    }
}
