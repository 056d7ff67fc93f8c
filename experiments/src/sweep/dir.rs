//! The two types every part of a sweep's DIR handling shares ([`super::dataset`], [`super::lock`],
//! [`super::quarantine`]): which shard a process writes and why a DIR cannot be used. They live
//! here, below all three, so that none of those files imports another in a circle.

use crate::manifest::ShardInfo;
use crate::output::OutputError;

/// Why a sweep cannot use its DIR, or could not write it.
#[derive(Debug, thiserror::Error)]
pub enum DirError {
    /// Bad usage: the DIR is not usable as asked (exit 2, nothing written).
    #[error("{0}")]
    Usage(String),
    /// Reading or writing failed (exit 1).
    #[error(transparent)]
    Output(#[from] OutputError),
}

/// Shard `k` of `n`, 1-based; `1/1` is an unsharded sweep.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Shard {
    /// This shard.
    pub k: u64,
    /// Shard count.
    pub n: u64,
}

impl Shard {
    /// The whole sweep.
    pub const WHOLE: Shard = Shard { k: 1, n: 1 };

    /// `s<K>of<N>`, the start of every data file this shard writes.
    pub fn tag(self) -> String {
        format!("s{}of{}", self.k, self.n)
    }

    /// `manifest.json` unsharded, else `manifest-<K>-of-<N>.json`.
    pub fn manifest_name(self) -> String {
        if self.n == 1 {
            "manifest.json".into()
        } else {
            format!("manifest-{}-of-{}.json", self.k, self.n)
        }
    }

    /// For manifests.
    pub fn info(self) -> Option<ShardInfo> {
        (self.n > 1).then_some(ShardInfo {
            k: self.k,
            n: self.n,
        })
    }
}
