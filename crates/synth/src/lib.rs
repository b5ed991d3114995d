//! `coseg synth`: procedural, part-labelled shape collections for demos and tests.
//!
//! Shapes are unions of boxes and cylinders whose proportions, part counts and topology
//! vary (chairs with and without arms, slatted or solid backs, four legs or a pedestal…).
//! Each shape gets its consistent ground-truth parts and a ComplementMe-style inconsistent
//! segmentation (some adjacent parts merged, some split into their pieces), written in real
//! dataset layouts so that the demo goes through ingest like real data does:
//!
//! ```text
//! OUT/coseg/<category>/shapes/<id>.off + gt/<id>.seg      ground truth, COSEG layout
//! OUT/coseg/<category>/part_names.txt                     its labels' names (`1 back`…)
//! OUT/components/<category>/<id>/<component>.off          inconsistent components
//! ```
//!
//! ```
//! use coseg_synth::{generate, Category, SynthOptions};
//!
//! let dir = tempfile::tempdir()?;
//! let options = SynthOptions { categories: vec![Category::Chair], shapes: 3, seed: 1 };
//! let report = generate(dir.path(), &options)?;
//! assert_eq!(report.shapes, 3);
//! assert!(dir.path().join("coseg/chair/gt/0.seg").is_file());
//! let names = std::fs::read_to_string(dir.path().join("coseg/chair/part_names.txt"))?;
//! assert!(names.starts_with("1 back\n2 seat\n"));
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

mod parts;

use std::path::{Path, PathBuf};

use coseg_geometry::{SeededRng, derive_seed};
use coseg_ingest::collections::PART_NAMES_FILE;
use coseg_ingest::formats::{
    off::write_off,
    seg::{write_part_names, write_seg},
};

pub use parts::{Category, Part, SynthShape, generate_shape};

#[derive(Debug, thiserror::Error)]
pub enum SynthError {
    #[error(transparent)]
    Write(#[from] coseg_ingest::IngestError),
    #[error("unknown category '{0}' (known: chair, table, airplane, lamp)")]
    UnknownCategory(String),
}

#[derive(Debug, Clone)]
pub struct SynthOptions {
    pub categories: Vec<Category>,
    /// Shapes per category.
    pub shapes: usize,
    pub seed: u64,
}

impl Default for SynthOptions {
    fn default() -> Self {
        Self { categories: Category::ALL.to_vec(), shapes: 20, seed: 0 }
    }
}

#[derive(Debug, Clone, Default, PartialEq)]
pub struct SynthReport {
    pub shapes: usize,
    pub coseg_dir: PathBuf,
    pub components_dir: PathBuf,
}

/// Writes the collections. Files are written atomically and deterministically, so running
/// it again with the same options rewrites identical files.
pub fn generate(out: &Path, options: &SynthOptions) -> Result<SynthReport, SynthError> {
    let mut report = SynthReport { shapes: 0, coseg_dir: out.join("coseg"), components_dir: out.join("components") };
    for &category in &options.categories {
        let name = category.name();
        for i in 0..options.shapes {
            let id = i.to_string();
            let mut rng = SeededRng::new(derive_seed(options.seed, &format!("{name}/{id}")));
            let shape = generate_shape(category, &mut rng);
            let (vertices, faces, labels) = shape.ground_truth_mesh();
            let set = report.coseg_dir.join(name);
            write_off(&set.join("shapes").join(format!("{id}.off")), &vertices, &faces)?;
            write_seg(&set.join("gt").join(format!("{id}.seg")), &labels)?;
            if i == 0 {
                // The parts' names, for what matches them (eval, benchmarks, export).
                write_part_names(&set.join(PART_NAMES_FILE), category.part_names(), 1)?;
            }
            let shape_dir = report.components_dir.join(name).join(&id);
            if shape_dir.is_dir() {
                // A rerun may group the pieces differently only if the generator changed;
                // never leave components of an older run beside the new ones.
                std::fs::remove_dir_all(&shape_dir).map_err(|e| coseg_ingest::IngestError::io(&shape_dir, e))?;
            }
            for (k, (vertices, faces)) in shape.inconsistent_components(&mut rng).into_iter().enumerate() {
                write_off(&shape_dir.join(format!("component-{k:02}.off")), &vertices, &faces)?;
            }
            report.shapes += 1;
        }
    }
    Ok(report)
}
