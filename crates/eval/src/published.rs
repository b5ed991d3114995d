//! Published figures, shipped as data (`data/published.toml`) and printed beside coseg's own
//! numbers: the AdaCoSeg paper's COSEG table and how far apart people are on PSB.
use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

/// One published table: per method, a value per category.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
pub struct PublishedTable {
    pub id: String,
    pub title: String,
    /// The field of coseg's category report the values compare with (`ri_error`).
    pub metric: String,
    pub rows: Vec<PublishedRow>,
}

#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
pub struct PublishedRow {
    pub method: String,
    /// Lower-case singular category name (`chair`) → value.
    pub values: BTreeMap<String, f64>,
}

#[derive(Debug, Deserialize)]
struct PublishedFile {
    table: Vec<PublishedTable>,
}

const PUBLISHED: &str = include_str!("../data/published.toml");

/// Every shipped table.
pub fn published_tables() -> Vec<PublishedTable> {
    // The file is part of the crate and checked by a test; an unreadable one means no tables.
    toml::from_str::<PublishedFile>(PUBLISHED).map(|f| f.table).unwrap_or_default()
}

/// The published key of a category name: lower case, without a plural `s`
/// (`chairs`, `Chair` → `chair`).
pub fn published_key(category: &str) -> String {
    let lower = category.to_lowercase();
    lower.strip_suffix('s').filter(|s| !s.is_empty()).map_or(lower.clone(), str::to_string)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_shipped_tables_parse_and_hold_the_papers_numbers() {
        let tables = published_tables();
        let coseg = tables.iter().find(|t| t.id == "adacoseg-coseg").unwrap();
        assert_eq!(coseg.rows[0].method, "AdaCoSeg");
        assert_eq!(coseg.rows[0].values["chair"], 0.055);
        assert_eq!(coseg.rows[3].values["vase"], 0.102);
        let humans = tables.iter().find(|t| t.id == "psb-humans").unwrap();
        assert_eq!(humans.rows[0].values["table"], 0.0933);
        assert_eq!(published_key("chairs"), "chair");
        assert_eq!(published_key("Airplane"), "airplane");
        assert_eq!(published_key("tele-aliens"), "tele-alien");
    }
}
