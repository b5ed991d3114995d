//! Every shipped job file reads, names presets that exist and published tables that ship; the
//! benchmark jobs find their category (and their prior's) in `../shared/data`, or generate
//! them (`[synth]`).
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use coseg_dataflow::Job;
use coseg_ingest::discover;
use coseg_tests::{repo_root, shared_data};

fn job_files(dir: &str) -> Vec<std::path::PathBuf> {
    let mut files: Vec<_> = std::fs::read_dir(repo_root().join(dir))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "toml"))
        .collect();
    files.sort();
    files
}

#[test]
fn shipped_jobs_read_and_benchmarks_find_their_data() {
    let root = repo_root();
    let published: Vec<String> = coseg_eval::published_tables().into_iter().map(|t| t.id).collect();
    let benchmarks = job_files("pipelines/benchmarks");
    let names: Vec<String> = benchmarks.iter().map(|p| p.file_stem().unwrap().to_string_lossy().into_owned()).collect();
    assert_eq!(
        names,
        [
            "coseg-chairs",
            "coseg-tele-aliens",
            "lpsb-airplane",
            "lpsb-chair",
            "lpsb-table",
            "meshcnn-aliens",
            "meshcnn-chairs-sample",
            "meshcnn-chairs",
            "meshcnn-vases-sample",
            "meshcnn-vases",
            "shapenet-cap",
            "synth-chairs-batches",
            "synth-chairs-model",
            "synth-chairs-sample"
        ]
    );
    for file in job_files("pipelines").into_iter().chain(benchmarks.iter().cloned()) {
        let job = Job::from_file(&file).unwrap_or_else(|e| panic!("{}: {e}", file.display()));
        assert!(root.join(&job.cosegment.config).is_file(), "{}: {:?}", file.display(), job.cosegment.config);
        assert!(root.join(&job.prior.config).is_file(), "{}: {:?}", file.display(), job.prior.config);
        for id in &job.evaluate.published {
            assert!(published.contains(id), "{}: no published table '{id}'", file.display());
        }
    }
    if shared_data("").is_none() {
        return;
    }
    for file in &benchmarks {
        let job = Job::from_file(file).unwrap();
        // Built-in data: the job generates its shapes and its prior's.
        if job.synth.is_some() {
            continue;
        }
        let input = root.join(&job.input.path);
        let shapes = discover(job.input.format, &input).unwrap();
        for category in &job.input.categories {
            let n = shapes.iter().filter(|s| &s.category == category).count();
            assert!(n >= 5, "{}: {n} shapes of '{category}' in {}", file.display(), input.display());
        }
        let coseg_dataflow::PriorSource::Train { format, path, geometric_parts } = &job.prior.source else {
            panic!("{}: a benchmark trains its prior", file.display())
        };
        let prior_shapes = discover(*format, &root.join(path)).unwrap();
        let prior_category = job.prior.category.as_deref().unwrap();
        // A prior never learns the labels it is scored against: one that reads the scored
        // shapes themselves trains on their label-free cuts, and their labels are ground truth,
        // which prior training never takes (`parts_of_inconsistent_segmentations_only`).
        let reads_scored_shapes = *format == job.input.format
            && path == &job.input.path
            && job.input.categories.iter().any(|c| c == prior_category);
        if reads_scored_shapes {
            assert!(!geometric_parts.is_empty(), "{}: a prior of the scored shapes without cuts", file.display());
        }
        assert!(prior_shapes.iter().any(|s| s.category == prior_category), "{}", file.display());
        // A prior whose shapes are not the scored meshes trains on them turned about the up
        // axis (another collection's frame; bench/README.md, session 34); one of the scored
        // meshes themselves (their cuts, or people's segmentations of the same ids: the PSB
        // and the Labeled PSB) is not turned.
        let same_meshes = reads_scored_shapes
            || job.input.categories.iter().all(|category| {
                category.eq_ignore_ascii_case(prior_category)
                    && shapes.iter().filter(|s| &s.category == category).all(|scored| {
                        prior_shapes
                            .iter()
                            .any(|p| p.category.eq_ignore_ascii_case(prior_category) && p.shape_id == scored.shape_id)
                    })
            });
        assert_eq!(job.prior.turn.is_none(), same_meshes, "{}: [prior] turn", file.display());
    }
}
