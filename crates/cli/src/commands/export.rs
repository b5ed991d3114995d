use std::path::{Path, PathBuf};

use anyhow::Context;
use coseg_export::{ExportOptions, LabelNames, Layout};
use coseg_store::{Dataset, Location};

#[derive(Debug, clap::Args)]
pub struct ExportArgs {
    /// A result with predicted labels: a job's output folder (every `final/<category>`), or
    /// one dataset (`coseg cosegment --out`, a job's `final/<category>`).
    result: String,
    /// Folder for `<category>/<shape>.seg`, `<category>/<shape>.ply` and `labels.json`.
    #[arg(long)]
    out: PathBuf,
    /// The label file layout (default: COSEG's for meshes, ShapeNet part's for clouds).
    #[arg(long, value_enum)]
    layout: Option<Layout>,
    /// Part names in label order, e.g. `back,seat,legs,arms`.
    #[arg(long, conflicts_with = "names_file")]
    names: Option<String>,
    /// A file of `id name` lines naming the labels.
    #[arg(long)]
    names_file: Option<PathBuf>,
    /// Do not write coloured PLY files.
    #[arg(long)]
    no_ply: bool,
    /// The predicted segmentation to export, when shapes have several.
    #[arg(long)]
    segmentation: Option<String>,
    /// How the faces no sampled point landed on get their label.
    #[arg(long, value_enum, default_value_t)]
    transfer: coseg_eval::FaceTransfer,
    /// A dataset whose ground truth names its parts: without `--names`, each label is named
    /// after the true part it matches, marked as matched (default: a job output's own
    /// `dataset/`, where its input had named ground truth, as Labeled PSB and synthetic shapes do).
    #[arg(long)]
    names_from: Option<String>,
}

/// The datasets of a result: the folder itself, or each `final/<category>` of a job's output.
pub(crate) fn datasets(result: &str) -> anyhow::Result<Vec<Location>> {
    let at = Location::existing(result)?;
    if at.exists("_manifest.json")? {
        return Ok(vec![at]);
    }
    let finals = Path::new(result).join("final");
    let mut out = Vec::new();
    if finals.is_dir() {
        let mut dirs: Vec<PathBuf> = std::fs::read_dir(&finals)
            .with_context(|| format!("{}: cannot list", finals.display()))?
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.join("_manifest.json").is_file())
            .collect();
        dirs.sort();
        for dir in dirs {
            out.push(Location::parse(&dir.display().to_string())?);
        }
    }
    if out.is_empty() {
        anyhow::bail!("{result}: neither a dataset (no _manifest.json) nor a job output (no final/<category>)");
    }
    Ok(out)
}

pub fn run(args: ExportArgs) -> anyhow::Result<()> {
    let names = match (&args.names, &args.names_file) {
        (Some(list), _) => LabelNames::from_list(list),
        (None, Some(file)) => {
            let text = std::fs::read_to_string(file).with_context(|| format!("{}: cannot read", file.display()))?;
            LabelNames::parse(&text, &file.display().to_string())?
        }
        (None, None) => LabelNames::default(),
    };
    let own_dataset = Path::new(&args.result).join("dataset");
    let truth = args
        .names_from
        .clone()
        .or_else(|| own_dataset.join(coseg_store::MANIFEST).is_file().then(|| own_dataset.display().to_string()));
    let options = ExportOptions {
        layout: args.layout,
        names,
        segmentation: args.segmentation.clone(),
        ply: !args.no_ply,
        transfer: args.transfer,
        truth,
    };
    println!("| category | shapes | label | name | elements | shapes with it |\n|---|---|---|---|---|---|");
    for at in datasets(&args.result)? {
        let data = Dataset::open(&at)?;
        for category in coseg_export::export(&data, &args.out, &options)? {
            for label in &category.labels {
                println!(
                    "| {} | {} | {} | {} | {} | {} |",
                    category.category,
                    category.shapes,
                    label.id,
                    label
                        .name
                        .as_deref()
                        .map_or("–".to_string(), |n| coseg_export::shown_name(n, label.name_matched)),
                    label.elements,
                    label.shapes
                );
            }
        }
    }
    println!("written under {}", args.out.display());
    Ok(())
}
