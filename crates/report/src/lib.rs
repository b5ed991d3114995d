//! A static HTML report of a job's result (`coseg report RUN --out DIR`), for the people who
//! must look at it: per category a gallery of the segmented shapes rendered from several
//! views (PNG, drawn on the CPU), the metric table, the loss curves of the co-segmentation
//! batches and of the prior's training, and the stitching agreement of every overlap, low
//! ones flagged.
//!
//! ```
//! use coseg_report::render::{Drawable, View, render};
//!
//! let cloud = Drawable::Points { points: vec![[0.0, 0.0, 0.0], [0.3, 0.2, 0.1]], labels: vec![0, 1] };
//! let image = render(&cloud, View { azimuth: 30.0, elevation: 20.0 }, 64);
//! assert!(image.drawn_pixels() > 0);
//! let png = image.png()?;
//! assert_eq!(&png[1..4], b"PNG");
//! # Ok::<(), coseg_report::ReportError>(())
//! ```
pub mod render;

use std::path::Path;

use coseg_cosegment::BatchResultFile;
use coseg_dataflow::{JobSummary, StitchFile};
use coseg_geometry::{Normalization, Shape};
use coseg_prior::Checkpoint;
use coseg_store::{CategoryKey, Dataset, RunLayout, SegmentationKind, ShapeRecord};
use serde::Serialize;

use render::{Drawable, VIEWS, render};

#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    #[error("{run}: not a job output ({why})")]
    NotARun { run: String, why: String },
    #[error("{file}: cannot write: {source}")]
    Io {
        file: String,
        #[source]
        source: std::io::Error,
    },
    #[error("cannot encode PNG: {0}")]
    Png(String),
    #[error(transparent)]
    Store(#[from] coseg_store::StoreError),
    #[error(transparent)]
    Job(#[from] coseg_dataflow::JobError),
    #[error(transparent)]
    Prior(#[from] coseg_prior::PriorError),
    #[error(transparent)]
    Cosegment(#[from] coseg_cosegment::CosegError),
    #[error(transparent)]
    Model(#[from] coseg_model::ModelError),
    #[error(transparent)]
    Eval(#[from] coseg_eval::EvalError),
    /// The page's template failed: a bug in coseg (the template is built in).
    #[error("internal error (a bug in coseg, please report it): the report's template: {0}")]
    Template(String),
}

#[derive(Debug, Clone, PartialEq)]
pub struct ReportOptions {
    /// Pixels per image side.
    pub size: usize,
    /// Shapes drawn per category (the gallery of a category of thousands stays readable).
    pub max_shapes: usize,
}

impl Default for ReportOptions {
    fn default() -> Self {
        Self { size: 220, max_shapes: 24 }
    }
}

/// What a report holds.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ReportSummary {
    pub categories: usize,
    pub images: usize,
    /// Shapes drawn from their sampled points because their source could not be read.
    pub drawn_as_points: usize,
}

fn write_file(file: &Path, bytes: &[u8]) -> Result<(), ReportError> {
    let io = |source| ReportError::Io { file: file.display().to_string(), source };
    if let Some(dir) = file.parent() {
        std::fs::create_dir_all(dir).map_err(io)?;
    }
    std::fs::write(file, bytes).map_err(|source| ReportError::Io { file: file.display().to_string(), source })
}

/// The shape drawn with its labels: the source mesh with labels carried back to its faces
/// where the source can be read, else the sampled points.
fn drawable(shape: &ShapeRecord, labels: &[i32]) -> (Drawable, bool) {
    let normalization = Normalization { center: shape.center, scale: shape.scale };
    if let Ok(geometry) = coseg_ingest::read_source_geometry(&shape.source_uri)
        && let Ok(faces) = coseg_eval::element_labels(shape, &geometry, labels, coseg_eval::FaceTransfer::default())
    {
        match geometry {
            Shape::Mesh(mesh) => {
                let vertices = mesh.vertices().iter().map(|&v| normalization.apply(v)).collect();
                let labels = mesh.triangle_face().iter().map(|&f| faces[f as usize]).collect();
                return (Drawable::Mesh { vertices, triangles: mesh.triangles().to_vec(), labels }, true);
            }
            Shape::Cloud(cloud) => {
                let points = cloud.points.iter().map(|&p| normalization.apply(p)).collect();
                return (Drawable::Points { points, labels: faces }, true);
            }
        }
    }
    (Drawable::Points { points: shape.points.clone(), labels: labels.to_vec() }, false)
}

/// A line chart of one or more series (each a value per epoch), laid out for the template's
/// SVG: coordinates here, markup there.
#[derive(Debug, Serialize)]
struct Chart {
    title: &'static str,
    width: f64,
    height: f64,
    pad: f64,
    high: String,
    low: String,
    epochs: usize,
    series: Vec<ChartSeries>,
    legend: Vec<String>,
}

#[derive(Debug, Serialize)]
struct ChartSeries {
    colour: String,
    /// `x,y x,y …` for the polyline.
    points: String,
    /// A marker per epoch, so that a one-epoch curve still shows.
    markers: Vec<(String, String)>,
}

fn chart(title: &'static str, series: &[(String, Vec<f64>)]) -> Chart {
    let (width, height, pad) = (420.0, 180.0, 30.0);
    let values: Vec<f64> = series.iter().flat_map(|(_, v)| v.iter().copied()).filter(|v| v.is_finite()).collect();
    let lo = values.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = values.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let span = if hi > lo { hi - lo } else { 1.0 };
    let longest = series.iter().map(|(_, v)| v.len()).max().unwrap_or(1);
    let drawn = if values.is_empty() { &[][..] } else { series };
    let series = drawn
        .iter()
        .enumerate()
        .map(|(i, (_, v))| {
            let [r, g, b] = coseg_ingest::formats::ply::label_colour(i as i32);
            let markers: Vec<(String, String)> = v
                .iter()
                .enumerate()
                .filter(|(_, y)| y.is_finite())
                .map(|(x, y)| {
                    let px = pad + (width - 2.0 * pad) * x as f64 / (longest.max(2) - 1) as f64;
                    let py = height - pad - (height - 2.0 * pad) * (y - lo) / span;
                    (format!("{px:.1}"), format!("{py:.1}"))
                })
                .collect();
            let points = markers.iter().map(|(x, y)| format!("{x},{y}")).collect::<Vec<_>>().join(" ");
            ChartSeries { colour: format!("rgb({r},{g},{b})"), points, markers }
        })
        .collect();
    Chart {
        title,
        width,
        height,
        pad,
        high: format!("{hi:.4}"),
        low: format!("{lo:.4}"),
        epochs: longest,
        series,
        legend: drawn.iter().map(|(name, _)| name.clone()).collect(),
    }
}

fn number(value: Option<f64>) -> String {
    value.map_or("–".to_string(), |x| format!("{x:.4}"))
}

/// One category as the page shows it.
#[derive(Debug, Serialize)]
struct CategoryPage {
    name: String,
    key: String,
    warnings: Vec<String>,
    shapes: usize,
    batches: usize,
    batches_reused: usize,
    /// Batches whose mirror-image labels were made one (`merge_mirrored`).
    mirrored_batches: usize,
    labels_used: usize,
    consistency: String,
    low_overlaps: usize,
    ri_error: String,
    accuracy: String,
    miou: String,
    shape_count: usize,
    gallery: Vec<ShapeTile>,
    /// Each label of the category's final labels in the images' colour, named after the true
    /// part it matches where the run's dataset names its parts.
    labels: Vec<LabelKey>,
    labels_named: bool,
    overlaps: Vec<OverlapRow>,
    charts: Vec<Chart>,
    prior_trained: bool,
    model: Option<ModelPage>,
    vote: Option<VotePage>,
}

/// How the seeds' runs were voted (`[vote]`), as the page shows it.
#[derive(Debug, Serialize)]
struct VotePage {
    /// Per run: its name (seed, and pooling when not the preset's), its agreement with the
    /// vote, its own 1 − RI.
    runs: Vec<(String, String, String)>,
    medoid: String,
    /// How each point's label was made of the runs' (`[vote] method`), in words.
    method: &'static str,
    /// The shapes the runs agree on least, lowest first, with the share of their labels that
    /// are the vote's.
    least_agreed: Vec<(String, String)>,
    /// Labels merged after the vote because every seed's prior gives the two back as one
    /// part (`[vote] merge`), each as "label F into I".
    merges: Vec<String>,
    /// With `[vote] kmeans_starts`: each start and how far its runs agree shape by shape, the
    /// voted one marked; empty without.
    starts: String,
}

/// What the category model (`[model]`) did, as the page shows it.
#[derive(Debug, Serialize)]
struct ModelPage {
    trained_on: usize,
    agreement: String,
    labelled: usize,
    mean_confidence: String,
    least_confident: Vec<(String, String)>,
    refined: usize,
}

#[derive(Debug, Serialize)]
struct LabelKey {
    label: i32,
    colour: String,
    /// Matched against the ground truth, not learnt.
    matched_name: Option<String>,
}

#[derive(Debug, Serialize)]
struct ShapeTile {
    id: String,
    /// The images' paths relative to the page, one per view.
    images: Vec<String>,
    parts: usize,
    /// Drawn from the sampled points (the source could not be read).
    sampled: bool,
    /// Labelled by the category model, with this confidence (not by a batch).
    by_model: Option<String>,
}

#[derive(Debug, Serialize)]
struct OverlapRow {
    a: usize,
    b: usize,
    shared_shapes: usize,
    shared_points: usize,
    agreement: String,
    low: bool,
}

/// The gallery of a category: each shape drawn from every view into `out/images/<key>/`
/// (reading its source mesh and writing PNGs: the report's only I/O besides reading the run);
/// with the category's shape count and the labels its shapes use, in order.
fn draw_gallery(
    data: &Dataset,
    category: &str,
    key: &CategoryKey,
    out: &Path,
    options: &ReportOptions,
    report: &mut ReportSummary,
) -> Result<(usize, Vec<ShapeTile>, Vec<i32>), ReportError> {
    let labels: std::collections::HashMap<String, (Vec<i32>, Option<f64>)> = data
        .read_segmentations(category)?
        .into_iter()
        .filter(|s| s.kind == SegmentationKind::Predicted)
        .map(|s| {
            let confidence = s.model_confidence();
            (s.shape_id, (s.point_labels, confidence))
        })
        .collect();
    let shapes = data.read_shapes(category)?;
    let mut tiles = Vec::new();
    for shape in shapes.iter().take(options.max_shapes) {
        let Some((l, confidence)) = labels.get(&shape.shape_id) else { continue };
        let (drawable, from_source) = drawable(shape, l);
        if !from_source {
            report.drawn_as_points += 1;
        }
        let mut images = Vec::with_capacity(VIEWS.len());
        for (v, view) in VIEWS.iter().enumerate() {
            let rel = format!("images/{key}/{}-{v}.png", shape.shape_id);
            write_file(&out.join(&rel), &render(&drawable, *view, options.size).png()?)?;
            report.images += 1;
            images.push(rel);
        }
        let mut used: Vec<i32> = l.clone();
        used.sort_unstable();
        used.dedup();
        tiles.push(ShapeTile {
            id: shape.shape_id.clone(),
            images,
            parts: used.len(),
            sampled: !from_source,
            by_model: confidence.map(|c| number(Some(c))),
        });
    }
    let mut used: Vec<i32> = labels.values().flat_map(|(l, _)| l.iter().copied()).collect();
    used.sort_unstable();
    used.dedup();
    Ok((shapes.len(), tiles, used))
}

/// Everything the page shows of one category of the run, its gallery drawn.
fn category_page(
    layout: &RunLayout,
    run: &str,
    c: &coseg_dataflow::CategorySummary,
    out: &Path,
    options: &ReportOptions,
    report: &mut ReportSummary,
) -> Result<CategoryPage, ReportError> {
    let key = CategoryKey::of(&c.category);
    let final_at = layout.final_labels(&key);
    let data = Dataset::open(&final_at)?;
    let category = data.categories().into_iter().next().ok_or_else(|| ReportError::NotARun {
        run: run.to_string(),
        why: format!("{} holds no category", final_at.url()),
    })?;
    let (shape_count, gallery, used) = draw_gallery(&data, &category, &key, out, options, report)?;
    let matched = coseg_eval::matched_part_names(&data, &Dataset::open(&layout.dataset())?, &category, None)?;
    let labels: Vec<LabelKey> = used
        .into_iter()
        .map(|label| {
            let [r, g, b] = coseg_ingest::formats::ply::label_colour(label);
            LabelKey { label, colour: format!("rgb({r},{g},{b})"), matched_name: matched.get(&label).cloned() }
        })
        .collect();
    // A voted category's batches, prior and model are its medoid seed's run's (the run whose
    // labels the vote is in); the job's own folder holds none of them.
    let made_by = match &c.vote {
        Some(vote) => RunLayout::new(layout.seed_run(&vote.medoid.folder())),
        None => layout.clone(),
    };
    let stitch = StitchFile::read(&made_by.final_labels(&key))?;
    let overlaps = stitch
        .iter()
        .flat_map(|s| &s.overlaps)
        .map(|o| OverlapRow {
            a: o.a,
            b: o.b,
            shared_shapes: o.shared_shapes,
            shared_points: o.shared_points,
            agreement: number(Some(o.agreement)),
            low: o.low,
        })
        .collect();
    let mut curves = Vec::new();
    for (i, k) in stitch.iter().flat_map(|s| &s.batch_keys).enumerate() {
        let Some(batch) = BatchResultFile::read(&made_by.batch(&key, k))? else { continue };
        curves.push((format!("batch {i}"), batch.result.epoch_losses.iter().map(|t| t.total).collect()));
    }
    let mut charts = vec![chart("co-segmentation loss per epoch", &curves)];
    let training = Checkpoint::read_metadata(&made_by.prior(&key))?;
    if let Some(training) = &training {
        charts.push(chart("prior training loss per epoch", &[("prior".to_string(), training.epoch_losses.clone())]));
    }
    if let Some(model) = coseg_model::ModelFile::read(&made_by.model(&key))? {
        let losses = model.training.epoch_losses.clone();
        charts.push(chart("category model's distillation loss per epoch", &[("model".to_string(), losses)]));
    }
    let model = c.model.as_ref().map(|m| ModelPage {
        trained_on: m.trained_on,
        agreement: number(Some(m.agreement)),
        labelled: m.labelled,
        mean_confidence: number(m.mean_confidence),
        least_confident: m.least_confident.iter().map(|(id, c)| (id.clone(), number(Some(*c)))).collect(),
        refined: m.refined,
    });
    Ok(CategoryPage {
        name: c.category.clone(),
        key: key.to_string(),
        warnings: c.warnings.clone(),
        shapes: c.shapes,
        batches: c.batches,
        batches_reused: c.batches_reused,
        mirrored_batches: c.mirrored_batches,
        labels_used: c.labels_used,
        consistency: number(Some(c.consistency)),
        low_overlaps: c.low_overlaps,
        ri_error: number(c.ri_error),
        accuracy: number(c.accuracy),
        miou: number(c.miou),
        shape_count,
        gallery,
        labels_named: labels.iter().any(|l| l.matched_name.is_some()),
        labels,
        overlaps,
        charts,
        prior_trained: training.is_some(),
        model,
        vote: c.vote.as_ref().map(|v| VotePage {
            runs: v
                .runs
                .iter()
                .zip(&v.agreement)
                .zip(&v.ri_errors)
                .map(|((run, &agreement), &ri_error)| (run.to_string(), number(Some(agreement)), number(ri_error)))
                .collect(),
            medoid: v.medoid.to_string(),
            method: match v.method {
                coseg_dataflow::VoteMethod::Majority => "the label most runs gave it",
                coseg_dataflow::VoteMethod::DawidSkene => {
                    "its most likely part given every run's label (Dawid and Skene's estimate, which learns from \
                     all points how each run names each part)"
                }
                coseg_dataflow::VoteMethod::ShapeMedoid => {
                    "the label of the run that agrees most with the others on its shape, each shape's parts one \
                     run's, named as Dawid and Skene's estimate names its points"
                }
            },
            least_agreed: v.least_agreed.iter().map(|(id, a)| (id.clone(), number(Some(*a)))).collect(),
            merges: c.merges.iter().map(ToString::to_string).collect(),
            starts: coseg_dataflow::VoteStart::describe_all(&v.starts),
        }),
    })
}

/// The page's markup: the template (`templates/report.html`, escaping every value) filled
/// with what was gathered. No I/O.
fn markup(run: &str, size: usize, categories: &[CategoryPage]) -> Result<String, ReportError> {
    let mut env = minijinja::Environment::new();
    let template = |e: minijinja::Error| ReportError::Template(e.to_string());
    env.add_template("report.html", include_str!("../templates/report.html")).map_err(template)?;
    env.get_template("report.html")
        .and_then(|t| t.render(minijinja::context! { run, size, categories }))
        .map_err(template)
}

/// Writes `out/index.html` and its images for the job output at `run`.
pub fn write_report(run: &str, out: &Path, options: &ReportOptions) -> Result<ReportSummary, ReportError> {
    let layout = RunLayout::parse(run)?;
    let summary = JobSummary::read(&layout)?.ok_or_else(|| ReportError::NotARun {
        run: run.to_string(),
        why: "no summary.json; has the job finished?".into(),
    })?;
    let mut report = ReportSummary { categories: 0, images: 0, drawn_as_points: 0 };
    let mut pages = Vec::with_capacity(summary.categories.len());
    for c in &summary.categories {
        pages.push(category_page(&layout, run, c, out, options, &mut report)?);
        report.categories += 1;
    }
    write_file(&out.join("index.html"), markup(run, options.size, &pages)?.as_bytes())?;
    Ok(report)
}

#[cfg(test)]
mod markup_tests {
    use super::*;

    #[test]
    fn every_value_on_the_page_is_escaped() {
        let page = CategoryPage {
            name: "<script>alert(1)</script>".into(),
            key: "x".into(),
            warnings: vec!["COLLAPSED: \"a\" & <b>".into()],
            shapes: 1,
            batches: 1,
            batches_reused: 0,
            mirrored_batches: 1,
            labels_used: 1,
            consistency: number(Some(1.0)),
            low_overlaps: 0,
            ri_error: number(None),
            accuracy: number(None),
            miou: number(None),
            shape_count: 1,
            gallery: vec![ShapeTile {
                id: "a<b".into(),
                images: vec!["images/x/a.png".into()],
                parts: 1,
                sampled: true,
                by_model: Some(number(Some(0.5))),
            }],
            labels: vec![
                LabelKey { label: 0, colour: "rgb(1,2,3)".into(), matched_name: Some("back<rest".into()) },
                LabelKey { label: 1, colour: "rgb(4,5,6)".into(), matched_name: None },
            ],
            labels_named: true,
            overlaps: Vec::new(),
            charts: vec![chart("co-segmentation loss per epoch", &[("batch 0".into(), vec![1.0, 0.5])])],
            prior_trained: false,
            model: Some(ModelPage {
                trained_on: 2,
                agreement: number(Some(0.9)),
                labelled: 1,
                mean_confidence: number(Some(0.5)),
                least_confident: vec![("a<b".into(), number(Some(0.5)))],
                refined: 3,
            }),
            vote: Some(VotePage {
                runs: vec![("seed 4".into(), number(Some(0.9)), number(None))],
                medoid: "seed 4 (mean pooling)".into(),
                method: "the label most runs gave it",
                least_agreed: vec![("c&d".into(), number(Some(0.6)))],
                merges: vec!["label 4 into 3".into()],
                starts: "the preset's start 0.8000, a K-means start of 15 epochs 0.9000 (voted)".into(),
            }),
        };
        let html = markup("out/<run>", 64, &[page]).unwrap();
        assert!(!html.contains("<script>alert"), "{html}");
        assert!(
            html.contains("Labels: <span style=\"color:rgb(1,2,3)\">&#9632;</span> 0 back&lt;rest, <span style=\"color:rgb(4,5,6)\">&#9632;</span> 1 (names: the true part each label matches"),
            "{html}"
        );
        assert!(html.contains("&lt;script&gt;alert(1)&lt;"), "{html}");
        assert!(html.contains("In 1 of 1 batches two labels were each other's mirror image"), "{html}");
        assert!(html.contains("&amp; &lt;b&gt;") && html.contains("a&lt;b") && html.contains("&lt;run&gt;"));
        assert!(html.contains("<polyline") && html.contains("(sampled points)") && html.contains("given, not trained"));
        assert_eq!(html.matches("<img ").count(), 1);
        assert!(
            html.contains("labelled by the model, confidence 0.5000")
                && html.contains("least confident: a&lt;b (0.5000)"),
            "{html}"
        );
        assert!(
            html.contains("The vote then merged label 4 into 3: every seed's prior gives the two back as one part"),
            "{html}"
        );
        assert!(
            html.contains("each point took the label most runs gave it, in the labels of seed 4 (mean pooling)'s run")
                && html.contains("seed 4 0.9000 / –.")
                && html.contains("The runs agree least on c&amp;d (0.6000)")
                && html.contains(
                    "shape by shape are voted (and listed here): the preset&#x27;s start 0.8000, a K-means start of \
                     15 epochs 0.9000 (voted)."
                ),
            "{html}"
        );
    }
}
