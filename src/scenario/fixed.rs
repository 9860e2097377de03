//! Fixed-length arrays read strictly. The toml crate fills a `[f64; 3]` from the first
//! three entries of any longer array and drops the rest, whatever their type
//! (`target = [0.16, 0.03, 0.12, "junk"]` read as a point); these readers refuse every
//! length but the one the type names, with the array's line.
//!
//! Use: `#[serde(deserialize_with = "fixed::array")]` on an `[T; N]` field,
//! `#[serde(default, deserialize_with = "fixed::option")]` on an `Option<[T; N]>` one.

use serde::{de::Error, Deserialize, Deserializer};

/// An array of exactly `N` entries.
pub fn array<'de, D, T, const N: usize>(d: D) -> Result<[T; N], D::Error>
where
    D: Deserializer<'de>,
    T: Deserialize<'de>,
{
    let v: Vec<T> = Vec::deserialize(d)?;
    let n = v.len();
    v.try_into()
        .map_err(|_| D::Error::invalid_length(n, &format!("an array of exactly {N}").as_str()))
}

/// An optional array of exactly `N` entries (absent: None).
pub fn option<'de, D, T, const N: usize>(d: D) -> Result<Option<[T; N]>, D::Error>
where
    D: Deserializer<'de>,
    T: Deserialize<'de>,
{
    array(d).map(Some)
}
