//! Benchmark runner for whole-job figures that criterion does not measure well: end-to-end
//! ingest time and peak memory as a collection grows.
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

use anyhow::{Context, bail};
use clap::{Parser, Subcommand};
use coseg_geometry::{Shape, sample_shape};
use coseg_ingest::{Format, IngestOptions, ingest};
use coseg_store::Location;

#[derive(Parser)]
#[command(about = "coseg benchmark runner")]
struct Args {
    #[command(subcommand)]
    command: Bench,
}

/// One set scored by the co-segmentation loss under one prior.
#[derive(clap::Args)]
struct ScoredSet {
    /// The category's trained prior.
    #[arg(long)]
    prior: String,
    /// The dataset holding the shapes.
    #[arg(long)]
    data: String,
    #[arg(long)]
    category: String,
    /// The co-segmentation preset whose loss scores them.
    #[arg(long)]
    config: PathBuf,
    /// The prior is of another category, as a job's `[prior] category` gives it.
    #[arg(long)]
    another_category: bool,
}

impl ScoredSet {
    /// The prior, the dataset and the preset, its K raised to the labellings' largest label
    /// (every labelling scored at one K).
    fn load<'a>(
        &self,
        labellings: impl IntoIterator<Item = &'a coseg_store::Labelling>,
    ) -> anyhow::Result<(coseg_prior::TrainedPrior, coseg_store::Dataset, coseg_cosegment::CosegConfig)> {
        let runtime = coseg_nn::Runtime::cpu_or_all_cores(None);
        let mut prior = coseg_prior::TrainedPrior::load(&Location::existing(&self.prior)?, runtime.device)?;
        if self.another_category {
            // What the job does with a cross-category prior: it serves the job's category.
            prior.metadata.category = self.category.clone();
        }
        let dataset = coseg_store::Dataset::open(&Location::existing(&self.data)?)?;
        let mut config = coseg_cosegment::CosegConfig::from_file(&self.config)?;
        let most = labellings.into_iter().flat_map(|rows| rows.iter().flat_map(|(_, l)| l.iter())).max().copied();
        config.k = config.k.max(most.map_or(0, |m| m as usize + 1));
        Ok((prior, dataset, config))
    }
}

#[derive(Subcommand)]
enum Bench {
    /// This host's sgemm GFLOP/s (1 and 2 threads, through libtorch), memory copy GB/s and
    /// libtorch numerics fingerprint: the calibration every report starts with, so that
    /// figures from two hosts can be read side by side.
    Host,
    /// Meshes per second per core: 2,048 points from a 30k-face mesh.
    Sampling {
        #[arg(long, default_value_t = 30_000)]
        faces: usize,
        #[arg(long, default_value_t = 20)]
        repeat: usize,
    },
    /// Ingest of the Labeled PSB meshes in ../shared/data, end to end.
    LpsbIngest {
        #[arg(long, default_value = "../shared/data/labeled_psb")]
        data: PathBuf,
    },
    /// Peak memory of ingesting synthetic collections of growing size (one process each).
    IngestMemory {
        #[arg(long, value_delimiter = ',', default_value = "250,500,1000")]
        shapes: Vec<usize>,
    },
    /// Time to compute one shape's grouping plan (FPS, ball queries, interpolation) for a preset.
    Grouping {
        #[arg(long, default_value = "configs/prior-authors.toml")]
        preset: PathBuf,
        #[arg(long, default_value_t = 10)]
        repeat: usize,
    },
    /// One prior training step (forward + backward + Adam) of a batch, per preset: time,
    /// samples per second and peak memory (each preset in its own process).
    PriorStep {
        #[arg(
            long,
            value_delimiter = ',',
            default_value = "configs/prior-fast.toml,configs/prior-authors.toml,configs/prior-paper.toml"
        )]
        presets: Vec<PathBuf>,
        #[arg(long, default_value_t = 16)]
        batch: usize,
        /// Distinct shapes per batch, one row per value: the batch (every sample of another
        /// shape, as in the authors' code) and a preset's `shapes_per_batch`.
        #[arg(long, value_delimiter = ',', default_value = "16,4")]
        shapes: Vec<usize>,
        /// Timed epochs (of 4 steps each, after a warm-up epoch); the median is reported.
        #[arg(long, default_value_t = 3)]
        epochs: usize,
    },
    /// (internal) Time prior steps of one preset and print `ms_per_step peak_kib plan_ms`.
    PriorStepOnce { preset: PathBuf, batch: usize, shapes: usize, epochs: usize },
    /// Co-segmentation: seconds per optimisation step, whole-run seconds and peak memory (each
    /// configuration in its own process).
    CosegStep {
        /// `prior preset:coseg preset:shapes:epochs` per run.
        #[arg(
            long,
            value_delimiter = ',',
            default_value = "configs/prior-authors.toml:configs/coseg-authors.toml:6:3,configs/prior-fast.toml:configs/coseg-fast.toml:6:3,configs/prior-fast.toml:configs/coseg-fast.toml:20:30"
        )]
        runs: Vec<String>,
    },
    /// The co-segmentation loss of fixed labellings of one set under one prior (truth, a
    /// run's labels, the truth permuted per shape…): lower than the truth's means the
    /// objective, not the search, is what a wrong labelling comes from.
    GroupLoss {
        #[command(flatten)]
        set: ScoredSet,
        /// `NAME=DATASET[#SEGMENTATION]` per labelling (the segmentation may be left out when
        /// the dataset has one per shape); only the shapes every labelling has are scored.
        #[arg(long, required = true)]
        labels: Vec<String>,
        /// Also score these labellings with each shape's labels permuted (seeded per shape):
        /// the same parts, no longer consistent.
        #[arg(long)]
        permuted: Vec<String>,
    },
    /// Fixed labels of one set moved region by region while the co-segmentation loss falls
    /// (`coseg_cosegment::descend_over_regions`), written as a dataset of `predicted` labels.
    RegionDescent {
        #[command(flatten)]
        set: ScoredSet,
        /// The labels to start from, `DATASET[#SEGMENTATION]`.
        #[arg(long)]
        labels: String,
        /// Where the labels after the descent are written (a dataset; `coseg eval --pred`).
        #[arg(long)]
        out: PathBuf,
        #[arg(long, default_value_t = 10)]
        sweeps: usize,
    },
    /// (internal) One co-segmentation run; prints `s_per_step total_s steps peak_kib`.
    CosegOnce { prior: PathBuf, config: PathBuf, shapes: usize, epochs: usize },
    /// (internal) Ingest one folder and print the peak resident memory.
    IngestOnce { input: PathBuf, out: PathBuf },
    /// The whole job (`coseg run`: ingest, plan, batches, stitch, eval) on synthetic categories
    /// of growing size (generated beforehand) with a given prior and few steps: total time,
    /// time per shape and peak memory per process, for one process and for `processes`
    /// processes on loopback (one worker each).
    JobScale {
        #[arg(long, value_delimiter = ',', default_value = "20,200,2000")]
        shapes: Vec<usize>,
        #[arg(long, default_value_t = 2)]
        processes: usize,
        #[arg(long, default_value = "crates/prior/tests/fixtures/prior-tiny.toml")]
        prior: PathBuf,
        #[arg(long, default_value = "configs/coseg-fast.toml")]
        coseg: PathBuf,
        #[arg(long, default_value_t = 2)]
        epochs: usize,
        #[arg(long, default_value_t = 8)]
        batch: usize,
        #[arg(long, default_value_t = 3)]
        overlap: usize,
    },
}

fn peak_rss_kib() -> anyhow::Result<u64> {
    let status = std::fs::read_to_string("/proc/self/status").context("reading /proc/self/status")?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:")).context("no VmHWM in /proc/self/status")?;
    Ok(line.split_whitespace().nth(1).context("malformed VmHWM")?.parse()?)
}

#[cfg(target_os = "linux")]
#[global_allocator]
static ALLOCATOR: coseg_nn::TensorAllocator = coseg_nn::TensorAllocator;

fn main() -> anyhow::Result<()> {
    let command = Args::parse().command;
    let internal = matches!(command, Bench::PriorStepOnce { .. } | Bench::CosegOnce { .. } | Bench::IngestOnce { .. });
    // Every report starts with the host it ran on (the internal steps print numbers that
    // their parent parses, and the parent has printed the host already).
    if !internal {
        println!("{}", coseg_bench::HostFigures::measure().lines());
    }
    match command {
        Bench::Host => {}
        Bench::Sampling { faces, repeat } => {
            let shape = Shape::Mesh(coseg_bench::sphere_mesh(faces));
            let start = Instant::now();
            for seed in 0..repeat as u64 {
                sample_shape(&shape, 2048, seed)?;
            }
            let per = start.elapsed().as_secs_f64() / repeat as f64;
            println!("sampling: {faces} faces → 2048 points: {:.1} ms/mesh, {:.1} meshes/s/core", per * 1e3, 1.0 / per);
        }
        Bench::LpsbIngest { data } => {
            if !data.is_dir() {
                bail!("{}: not found (pass --data)", data.display());
            }
            let out = tempfile::tempdir()?;
            let start = Instant::now();
            let summary = ingest(
                Format::LabeledPsb,
                &data,
                &Location::parse(out.path().to_str().context("temp path")?)?,
                &IngestOptions::default(),
                &mut |_| {},
            )?;
            let secs = start.elapsed().as_secs_f64();
            println!(
                "lpsb-ingest: {} meshes × 2048 points in {secs:.2} s ({:.1} shapes/s, {} threads), peak RSS {} MiB",
                summary.shapes,
                summary.shapes as f64 / secs,
                rayon_threads(),
                peak_rss_kib()? / 1024
            );
        }
        Bench::IngestMemory { shapes } => {
            let exe = std::env::current_exe()?;
            println!("| shapes | ingest s | peak RSS MiB |\n|---|---|---|");
            for n in shapes {
                let dir = tempfile::tempdir()?;
                let options =
                    coseg_synth::SynthOptions { categories: vec![coseg_synth::Category::Chair], shapes: n, seed: 0 };
                coseg_synth::generate(dir.path(), &options)?;
                let start = Instant::now();
                let output = Command::new(&exe)
                    .args(["ingest-once"])
                    .arg(dir.path().join("coseg/chair"))
                    .arg(dir.path().join("out"))
                    .output()?;
                if !output.status.success() {
                    bail!("ingest of {n} shapes failed: {}", String::from_utf8_lossy(&output.stderr));
                }
                let kib: u64 = String::from_utf8_lossy(&output.stdout).trim().parse()?;
                println!("| {n} | {:.1} | {} |", start.elapsed().as_secs_f64(), kib / 1024);
            }
        }
        Bench::Grouping { preset, repeat } => {
            let config = coseg_prior::PriorConfig::from_file(&preset)?;
            let mesh = coseg_bench::sphere_mesh(30_000);
            let points = sample_shape(&Shape::Mesh(mesh), config.points, 1)?.points;
            let start = Instant::now();
            for _ in 0..repeat {
                coseg_prior::GroupingPlan::compute(&points, &config)?;
            }
            let per = start.elapsed().as_secs_f64() / repeat as f64;
            println!("grouping ({}): {:.1} ms per shape of {} points", config.name, per * 1e3, config.points);
        }
        Bench::PriorStep { presets, batch, shapes, epochs } => {
            let exe = std::env::current_exe()?;
            println!(
                "| preset | batch | shapes in it | fwd+bwd+Adam ms/step | samples/s | grouping ms/shape (once) | peak RSS MiB |\n|---|---|---|---|---|---|---|"
            );
            for preset in presets {
                for &distinct in &shapes {
                    let output = Command::new(&exe)
                        .arg("prior-step-once")
                        .arg(&preset)
                        .args([batch.to_string(), distinct.to_string(), epochs.to_string()])
                        .output()?;
                    if !output.status.success() {
                        bail!("{}: {}", preset.display(), String::from_utf8_lossy(&output.stderr));
                    }
                    let text = String::from_utf8_lossy(&output.stdout);
                    let f: Vec<f64> = text.split_whitespace().map(str::parse).collect::<Result<_, _>>()?;
                    let [ms, kib, plan_ms] = f[..] else { bail!("unexpected output {text}") };
                    println!(
                        "| {} | {batch} | {distinct} | {ms:.0} | {:.1} | {plan_ms:.1} | {:.0} |",
                        preset.display(),
                        batch as f64 / (ms / 1e3),
                        kib / 1024.0
                    );
                }
            }
        }
        Bench::PriorStepOnce { preset, batch, shapes, epochs } => {
            let (ms, plan_ms) = coseg_bench::prior_step(&preset, batch, shapes, epochs)?;
            println!("{ms} {} {plan_ms}", peak_rss_kib()?);
        }
        Bench::CosegStep { runs } => {
            let exe = std::env::current_exe()?;
            println!(
                "| prior | coseg | shapes | epochs | steps | s/step | total s | peak RSS MiB |\n|---|---|---|---|---|---|---|---|"
            );
            for run in runs {
                let parts: Vec<&str> = run.split(':').collect();
                let [prior, config, shapes, epochs] = parts[..] else {
                    bail!("--runs entry '{run}': prior:coseg:shapes:epochs")
                };
                let output = Command::new(&exe).args(["coseg-once", prior, config, shapes, epochs]).output()?;
                if !output.status.success() {
                    bail!("{run}: {}", String::from_utf8_lossy(&output.stderr));
                }
                let text = String::from_utf8_lossy(&output.stdout);
                let f: Vec<f64> = text.split_whitespace().map(str::parse).collect::<Result<_, _>>()?;
                let [per_step, total, steps, kib] = f[..] else { bail!("unexpected output {text}") };
                println!(
                    "| {prior} | {config} | {shapes} | {epochs} | {steps} | {per_step:.2} | {total:.1} | {:.0} |",
                    kib / 1024.0
                );
            }
        }
        Bench::CosegOnce { prior, config, shapes, epochs } => {
            let (per_step, total, steps) = coseg_bench::coseg_run(&prior, &config, shapes, epochs)?;
            println!("{per_step} {total} {steps} {}", peak_rss_kib()?);
        }
        Bench::IngestOnce { input, out } => {
            ingest_once(&input, &out)?;
            println!("{}", peak_rss_kib()?);
        }
        Bench::GroupLoss { set, labels, permuted } => group_loss(&set, &labels, &permuted)?,
        Bench::RegionDescent { set, labels, out, sweeps } => region_descent(&set, &labels, &out, sweeps)?,
        Bench::JobScale { shapes, processes, prior, coseg, epochs, batch, overlap } => {
            let settings = coseg_bench::JobSettings { prior, coseg, epochs, batch, overlap };
            job_scale(&shapes, processes, &settings)?;
        }
    }
    Ok(())
}

/// One labelling per shape of a category, from `NAME=DATASET[#SEGMENTATION]`.
fn read_labelling(spec: &str, category: &str) -> anyhow::Result<(String, coseg_store::Labelling)> {
    let (name, rest) =
        spec.split_once('=').with_context(|| format!("--labels {spec}: expected NAME=DATASET[#SEGMENTATION]"))?;
    Ok((name.to_string(), coseg_store::Dataset::read_labelling_at(rest, category)?))
}

fn group_loss(set: &ScoredSet, specs: &[String], permuted: &[String]) -> anyhow::Result<()> {
    let category = set.category.as_str();
    let mut labellings = specs.iter().map(|s| read_labelling(s, category)).collect::<anyhow::Result<Vec<_>>>()?;
    for name in permuted {
        let (_, rows) = labellings
            .iter()
            .find(|(n, _)| n == name)
            .with_context(|| format!("--permuted {name}: no --labels of that name"))?;
        let k = rows.iter().flat_map(|(_, l)| l.iter()).max().map_or(1, |&m| m as usize + 1);
        let rows = rows
            .iter()
            .map(|(id, labels)| {
                let mut perm: Vec<i32> = (0..k as i32).collect();
                coseg_geometry::SeededRng::new(coseg_geometry::derive_seed(0, id)).shuffle(&mut perm);
                (id.clone(), labels.iter().map(|&l| perm[l as usize]).collect())
            })
            .collect();
        labellings.push((format!("{name}, permuted per shape"), rows));
    }
    let (prior, dataset, config) = set.load(labellings.iter().map(|(_, rows)| rows))?;
    // Scored on the shapes every labelling has.
    let common: Vec<String> = labellings[0]
        .1
        .iter()
        .map(|(id, _)| id.clone())
        .filter(|id| labellings.iter().all(|(_, rows)| rows.iter().any(|(other, _)| other == id)))
        .collect();
    println!("group-loss: {category}, {} shapes, K = {}, preset {}", common.len(), config.k, config.name);
    println!("| labelling | total | group | max rank | min pair rank | completeness | labels the prior gives back |");
    println!("|---|---|---|---|---|---|---|");
    for (name, rows) in &labellings {
        let rows: Vec<(String, Vec<i32>)> = rows.iter().filter(|(id, _)| common.contains(id)).cloned().collect();
        let score = coseg_cosegment::labeling_loss(&prior, &dataset, &config, category, &rows)?;
        let t = score.loss;
        println!(
            "| {name} | {:.4} | {:.4} | {:.4} | {:.4} | {:.4} | {:.3} |",
            t.total, t.group, t.max_rank, t.min_pair_rank, t.completeness, score.kept
        );
    }
    Ok(())
}

fn region_descent(set: &ScoredSet, labels: &str, out: &Path, sweeps: usize) -> anyhow::Result<()> {
    let category = set.category.as_str();
    let rows = coseg_store::Dataset::read_labelling_at(labels, category)?;
    let (prior, dataset, config) = set.load([&rows])?;
    let start = Instant::now();
    let descent = coseg_cosegment::descend_over_regions(
        &prior,
        &dataset,
        &config,
        category,
        &rows,
        sweeps,
        |sweep, moved, loss| {
            println!(
                "sweep {sweep}: {moved} shapes moved a region, loss {loss:.4} ({:.1} s)",
                start.elapsed().as_secs_f64()
            );
        },
    )?;
    for m in &descent.log {
        println!("move: shape {}, {} points, {} -> {}, {:+.4}", m.shape, m.points, m.from, m.to, m.change);
    }
    println!(
        "loss {:.4} -> {:.4}, {} moves in {} sweeps",
        descent.before, descent.after, descent.moves, descent.sweeps
    );
    let ids: Vec<String> = descent.labels.iter().map(|(id, _)| id.clone()).collect();
    let name = dataset.category(category)?.name.clone();
    let shapes = dataset.read_shapes_of(&name, &ids)?;
    let mut writer = coseg_store::DatasetWriter::create(&Location::parse(&out.display().to_string())?)?;
    for (id, labels) in &descent.labels {
        let shape = shapes.iter().find(|s| &s.shape_id == id).context("shape")?;
        writer.add_shape(shape.clone())?;
        writer.add_segmentation(coseg_store::SegmentationRecord {
            category: shape.category.clone(),
            shape_id: id.clone(),
            segmentation_id: "descent".into(),
            kind: coseg_store::SegmentationKind::Predicted,
            point_labels: labels.clone(),
            element_labels: None,
            label_names: None,
            provenance: None,
        })?;
    }
    writer.commit(coseg_store::Manifest::default())?;
    Ok(())
}

/// `coseg run` of `job` as `processes` processes; wall seconds and the largest peak RSS (KiB).
/// With `one_core`, the (single) process is pinned to core 0, so it sees one core and gives
/// libtorch one thread: the per-process baseline for how a job scales with processes.
fn timed_job(
    coseg: &Path,
    job: &Path,
    out: &Path,
    processes: usize,
    threads: usize,
    one_core: bool,
) -> anyhow::Result<(f64, u64)> {
    let dir = tempfile::tempdir()?;
    let hosts = dir.path().join("hosts");
    let ports: Vec<u16> = {
        let listeners: Vec<std::net::TcpListener> =
            (0..processes).map(|_| std::net::TcpListener::bind("127.0.0.1:0")).collect::<Result<_, _>>()?;
        listeners.iter().map(|l| l.local_addr().map(|a| a.port())).collect::<Result<_, _>>()?
    };
    std::fs::write(&hosts, ports.iter().map(|p| format!("127.0.0.1:{p}\n")).collect::<String>())?;
    let start = Instant::now();
    let children: Vec<_> = (0..processes)
        .map(|i| {
            let mut command = Command::new("/usr/bin/time");
            command.args(["-f", "peak_kib %M"]);
            if one_core {
                command.args(["taskset", "-c", "0"]);
            }
            command.arg(coseg).arg("run").arg(job).arg("--out").arg(out);
            command.args(["-w", &threads.to_string()]);
            if processes > 1 {
                command.args(["-n", &processes.to_string(), "-p", &i.to_string(), "-h"]).arg(&hosts);
            }
            command.stdout(std::process::Stdio::piped()).stderr(std::process::Stdio::piped()).spawn()
        })
        .collect::<Result<_, _>>()?;
    let mut peak = 0u64;
    for child in children {
        let output = child.wait_with_output()?;
        let err = String::from_utf8_lossy(&output.stderr);
        if !output.status.success() {
            bail!("{}: {err}", job.display());
        }
        let kib = err.lines().filter_map(|l| l.strip_prefix("peak_kib ")).filter_map(|v| v.trim().parse().ok()).next();
        peak = peak.max(kib.unwrap_or(0));
    }
    Ok((start.elapsed().as_secs_f64(), peak))
}

fn job_scale(shapes: &[usize], processes: usize, settings: &coseg_bench::JobSettings) -> anyhow::Result<()> {
    let coseg = std::env::current_exe()?.with_file_name("coseg");
    if !coseg.exists() {
        bail!("{} not found: cargo build --release -p coseg-cli", coseg.display());
    }
    let dir = tempfile::tempdir()?;
    // One prior, trained once on 20 synthetic chairs, given to every job below.
    let prior_job = settings.write_job(dir.path(), "prior", 20, None, None)?;
    let prior_out = dir.path().join("prior-out");
    let (prior_s, _) = timed_job(&coseg, &prior_job, &prior_out, 1, 1, false)?;
    let given = std::path::PathBuf::from(
        coseg_store::RunLayout::parse(&prior_out.display().to_string())?
            .prior(&coseg_store::CategoryKey::of("chair"))
            .url(),
    );
    println!("prior: trained in {prior_s:.1} s (20 synthetic chairs, {})", settings.prior.display());
    println!(
        "| shapes | processes × workers | batches | total s | s per shape | peak RSS per process MiB |\n|---|---|---|---|---|---|"
    );
    for &n in shapes {
        // The category exists before the job, as a repository's would: generated untimed.
        let raw = dir.path().join(format!("raw-{n}"));
        let options = coseg_synth::SynthOptions { categories: vec![coseg_synth::Category::Chair], shapes: n, seed: 0 };
        coseg_synth::generate(&raw, &options)?;
        let job = settings.write_job(dir.path(), &format!("scale-{n}"), n, Some(&given), Some(&raw))?;
        let (mut all_cores, mut one_core) = (0.0, 0.0);
        // One process with one worker (with the job's `[compute] threads_per_task`, 1 unless
        // set: before it, libtorch got every core here); the same pinned to one core
        // (how much one process does on one core: the baseline a cluster scales from); one
        // process with one worker per process of the cluster run; and the cluster run itself.
        for (p, w, pinned) in [(1, 1, false), (1, 1, true), (1, processes, false), (processes, 1, false)] {
            let out = dir.path().join(format!("out-{n}-{p}-{w}-{pinned}"));
            let (secs, kib) = timed_job(&coseg, &job, &out, p, w, pinned)?;
            let layout = coseg_store::RunLayout::parse(&out.display().to_string())?;
            let summary = coseg_dataflow::JobSummary::read(&layout)?
                .ok_or_else(|| anyhow::anyhow!("{}: no summary", out.display()))?;
            let batches = summary.categories.first().map_or(0, |c| c.batches);
            let speedup = match (p, w, pinned) {
                (1, 1, false) => {
                    all_cores = secs;
                    String::new()
                }
                (1, 1, true) => {
                    one_core = secs;
                    String::new()
                }
                (1, _, _) => format!(" ({:.2}× over 1 × 1)", all_cores / secs),
                _ => format!(" ({:.2}× over 1 × 1, {:.2}× over 1 × 1 on one core)", all_cores / secs, one_core / secs),
            };
            let setting = if pinned { format!("{p} × {w}, one core") } else { format!("{p} × {w}") };
            println!(
                "| {n} | {setting} | {batches} | {secs:.1}{speedup} | {:.3} | {:.0} |",
                secs / n as f64,
                kib as f64 / 1024.0
            );
            std::fs::remove_dir_all(&out)?;
        }
    }
    Ok(())
}

fn ingest_once(input: &Path, out: &Path) -> anyhow::Result<()> {
    let location = Location::parse(out.to_str().context("non-UTF-8 path")?)?;
    ingest(Format::Coseg, input, &location, &IngestOptions::default(), &mut |_| {})?;
    Ok(())
}

fn rayon_threads() -> usize {
    std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1)
}
