//! The one key of a category: its folder name in every dataset and run layout.
use std::fmt;

use serde::{Deserialize, Serialize};

/// A category's key: lower case, anything but `[a-z0-9_-]` replaced by `-`, so that it is a
/// safe folder name on every store and URL (`Four Leg` → `four-leg`, `Sièges` → `si-ges`).
/// Every place that files a category (datasets, priors, batches, final labels, the report)
/// derives it here, so a name with capitals, spaces or accents is found under one key.
///
/// ```
/// use coseg_store::CategoryKey;
/// assert_eq!(CategoryKey::of("Four Leg").as_str(), "four-leg");
/// assert_eq!(CategoryKey::of("CHAIR"), CategoryKey::of("chair"));
/// ```
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(transparent)]
pub struct CategoryKey(String);

impl CategoryKey {
    pub fn of(name: &str) -> Self {
        Self(
            name.to_lowercase()
                .chars()
                .map(|c| if c.is_ascii_alphanumeric() || c == '_' || c == '-' { c } else { '-' })
                .collect(),
        )
    }

    pub fn as_str(&self) -> &str {
        &self.0
    }
}

impl fmt::Display for CategoryKey {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}
