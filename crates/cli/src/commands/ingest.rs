use std::path::{Path, PathBuf};

use anyhow::Context;
use coseg_ingest::{Format, IngestOptions, IngestProgress, OnError};
use coseg_store::Location;

#[derive(Debug, clap::Args)]
pub struct IngestArgs {
    /// Layout of the input collection.
    #[arg(long, value_enum)]
    format: Format,
    /// The collection: a folder, `file://…`, or an object-store URL (`s3://bucket/prefix`).
    input: String,
    /// Where to write the dataset: a folder, `file://…`, `s3://bucket/prefix` or `memory://…`.
    #[arg(long)]
    out: String,
    /// Points per shape.
    #[arg(long, default_value_t = 2048)]
    points: usize,
    /// Sampling seed.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    #[arg(long, value_enum, default_value = "fail")]
    on_error: OnError,
    /// Only these categories (case-insensitive), comma-separated.
    #[arg(long, value_delimiter = ',')]
    categories: Vec<String>,
    /// Only shapes of this split (`train`, `val`, `test`; ShapeNet part's train_test_split/).
    #[arg(long)]
    split: Option<String>,
    /// Add label-free over-segmentations of every mesh with these region counts
    /// (comma-separated, e.g. `4,6,8`): regions cut where the surface folds inwards, kept as
    /// `geometric-<n>` segmentations a part prior can train on.
    #[arg(long, value_delimiter = ',')]
    geometric_parts: Vec<usize>,
}

/// Readers work on files; an input on an object store is mirrored to a temporary folder
/// first, one object at a time.
fn local_input(input: &str) -> anyhow::Result<(PathBuf, Option<tempfile::TempDir>)> {
    if !input.contains("://") || input.starts_with("file://") {
        let path = input.strip_prefix("file://").unwrap_or(input);
        return Ok((PathBuf::from(path), None));
    }
    let source = Location::parse(input)?;
    let dir = tempfile::tempdir().context("creating a folder for the input")?;
    let keys = source.list("")?;
    if keys.is_empty() {
        anyhow::bail!("{input}: no objects here");
    }
    for key in keys {
        let target = dir.path().join(&key);
        if let Some(parent) = target.parent() {
            std::fs::create_dir_all(parent).with_context(|| format!("creating {}", parent.display()))?;
        }
        let bytes = source.get(&key)?.with_context(|| format!("{input}/{key} vanished while reading"))?;
        std::fs::write(&target, &bytes).with_context(|| format!("writing {}", target.display()))?;
    }
    // The collection is named after the last segment of the URL, as a local folder would be.
    let name = input.trim_end_matches('/').rsplit('/').next().unwrap_or("input");
    let named = dir.path().join(name);
    let inner: Vec<_> = std::fs::read_dir(dir.path())?.collect::<Result<_, _>>()?;
    std::fs::create_dir(&named).with_context(|| format!("creating {}", named.display()))?;
    for entry in inner {
        std::fs::rename(entry.path(), named.join(entry.file_name()))?;
    }
    Ok((named, Some(dir)))
}

pub fn run(args: IngestArgs, progress: &crate::progress::Progress) -> anyhow::Result<()> {
    let out = Location::parse(&args.out)?;
    let (input, _mirror) = local_input(&args.input)?;
    let options = IngestOptions {
        points: args.points,
        seed: args.seed,
        on_error: args.on_error,
        categories: args.categories,
        split: args.split,
        geometric_parts: args.geometric_parts,
    };
    let bar = progress.bar(0, "ingest");
    let summary = coseg_ingest::ingest(args.format, Path::new(&input), &out, &options, &mut |event| match event {
        IngestProgress::Found(n) => bar.set_length(n as u64),
        IngestProgress::Shape { shape_id, .. } => {
            bar.set_message(shape_id);
            bar.inc(1);
        }
    })
    .with_context(|| format!("ingest of {} failed; {} was left as it was", args.input, args.out))?;
    bar.finish_and_clear();
    println!(
        "ingest: {} shapes × {} points, {} segmentations → {}",
        summary.shapes, summary.points, summary.segmentations, args.out
    );
    for (category, n) in &summary.categories {
        println!("  {category}: {n} shapes");
    }
    if !summary.skipped.is_empty() {
        println!("skipped {} inputs (recorded in {}/_manifest.json):", summary.skipped.len(), args.out);
        for s in &summary.skipped {
            println!("  {}: {}", s.input, s.reason);
        }
    }
    Ok(())
}
