//! A trailer's name, as the configuration, the command line, a CAN
//! signal's table and the profile store spell it: the name its learned
//! profile is kept under (`trailers/<name>.toml`), so it is a file name
//! on every file system, never a path, never hidden.

use std::fmt;

/// 1 to 64 of `A-Z a-z 0-9 _ -`.
#[derive(Debug, Clone, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct TrailerName(String);

/// A name that is not a [`TrailerName`], and why.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("trailer name {name:?}: {reason}")]
pub struct NameError {
    pub name: String,
    pub reason: &'static str,
}

impl TrailerName {
    pub const MAX_LEN: usize = 64;

    pub fn new(name: &str) -> Result<Self, NameError> {
        let refuse = |reason| {
            Err(NameError {
                name: name.chars().take(Self::MAX_LEN + 16).collect(),
                reason,
            })
        };
        if name.is_empty() {
            return refuse("empty: expected 1 to 64 of A-Z a-z 0-9 _ -");
        }
        if name.len() > Self::MAX_LEN {
            return refuse("longer than 64 characters");
        }
        if !name
            .bytes()
            .all(|b| b.is_ascii_alphanumeric() || b == b'_' || b == b'-')
        {
            return refuse("expected only A-Z a-z 0-9 _ -");
        }
        Ok(Self(name.to_owned()))
    }

    pub fn as_str(&self) -> &str {
        &self.0
    }
}

impl fmt::Display for TrailerName {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::str::FromStr for TrailerName {
    type Err = NameError;
    fn from_str(s: &str) -> Result<Self, NameError> {
        Self::new(s)
    }
}

/// Read from a configuration as a string, refused (with the reason, which
/// the TOML error places at its line) unless it is a name.
impl<'de> serde::Deserialize<'de> for TrailerName {
    fn deserialize<D: serde::Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        let text = String::deserialize(deserializer)?;
        Self::new(&text).map_err(serde::de::Error::custom)
    }
}
