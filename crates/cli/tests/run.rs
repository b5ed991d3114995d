//! `coseg run` end to end on a tiny job: every stage, the summary, a rerun that reuses every
//! finished batch, a job killed mid-way (SIGKILL) that resumes to the same final labels, two
//! processes on loopback that give the one-process labels, and `--add`.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

mod common;
use common::{coseg, ok, ok_with_log, walk};
use coseg_cosegment::BatchResultFile;
use coseg_dataflow::{JobSummary, StitchFile};
use coseg_store::{CategoryKey, RunLayout};
use std::path::Path;

fn job(dir: &Path) -> std::path::PathBuf {
    job_with(dir, "")
}

/// The tiny job with `batches` lines appended to its `[batches]` table.
fn job_with(dir: &Path, batches: &str) -> std::path::PathBuf {
    let text = common::tiny_job_text(&dir.join("job"), 10, batches);
    let file = dir.join("tiny.toml");
    std::fs::write(&file, text).unwrap();
    file
}

/// The run's layout at `out` (the paths the job writes, as the job names them).
fn layout(out: &Path) -> RunLayout {
    RunLayout::parse(out.to_str().unwrap()).unwrap()
}

/// The chair category's stitch record.
fn stitch(out: &Path) -> StitchFile {
    StitchFile::read(&layout(out).final_labels(&CategoryKey::of("chair"))).unwrap().unwrap()
}

/// A chair batch's `cosegment.json`.
fn batch_result(out: &Path, key: &str) -> BatchResultFile {
    BatchResultFile::read(&layout(out).batch(&CategoryKey::of("chair"), key)).unwrap().unwrap()
}

/// The stitched labels, shape by shape (the shapes table names the job's own folder, so
/// files differ between output locations; labels must not).
fn final_labels(out: &Path) -> Vec<(String, Vec<i32>)> {
    let ds = coseg_store::Dataset::open(&layout(out).final_labels(&CategoryKey::of("chair"))).unwrap();
    ds.read_segmentations("chair").unwrap().into_iter().map(|s| (s.shape_id, s.point_labels)).collect()
}

#[test]
fn a_job_runs_reuses_its_batches_and_resumes_after_a_kill() {
    let dir = tempfile::tempdir().unwrap();
    let file = job(dir.path());
    let text = ok(&["run", file.to_str().unwrap()]);
    assert!(text.contains("| chair | 10 | 3 (0) |"), "{text}");
    let summary = JobSummary::read(&layout(&dir.path().join("job"))).unwrap().unwrap();
    let chair = &summary.categories[0];
    assert!(chair.ri_error.is_some() && chair.consistency > 0.0, "{summary:?}");
    assert_eq!(stitch(&dir.path().join("job")).overlaps.len(), 2, "a chain of 3 batches has 2 overlaps");
    let first = final_labels(&dir.path().join("job"));

    // A rerun recomputes no batch and gives the same labels.
    let again = ok(&["run", file.to_str().unwrap()]);
    assert!(again.contains("| chair | 10 | 3 (3) |"), "{again}");
    assert_eq!(final_labels(&dir.path().join("job")), first);

    // --out elsewhere, killed once its first batch is written, then rerun: it resumes.
    let other = dir.path().join("other");
    let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_coseg"))
        .args(["run", file.to_str().unwrap(), "--out", other.to_str().unwrap()])
        .spawn()
        .unwrap();
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(300);
    while !walk(&other.join("batches")).iter().any(|p| p.ends_with("cosegment.json")) {
        assert!(std::time::Instant::now() < deadline, "no batch finished in time");
        if child.try_wait().unwrap().is_some() {
            break;
        }
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    let _ = child.kill();
    let _ = child.wait();
    let resumed = ok(&["run", file.to_str().unwrap(), "--out", other.to_str().unwrap()]);
    let reused: usize = resumed
        .lines()
        .find(|l| l.starts_with("| chair"))
        .unwrap()
        .split('(')
        .nth(1)
        .unwrap()
        .split(')')
        .next()
        .unwrap()
        .parse()
        .unwrap();
    assert!(reused >= 1, "{resumed}");
    assert_eq!(final_labels(&other), first, "resumed run equals the uninterrupted one");

    // A plan that cannot be stitched is refused before any batch runs.
    let bad = std::fs::read_to_string(&file).unwrap().replace("overlap = 2", "overlap = 5");
    std::fs::write(dir.path().join("bad.toml"), bad).unwrap();
    let out = coseg(&["run", dir.path().join("bad.toml").to_str().unwrap()]);
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("overlap < size"),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );

    // A given prior is used as it is: no prior data, no training, the same labels.
    let trained = "format = \"components\"\npath = \"{out}/raw/components/{category}\"";
    let text = std::fs::read_to_string(&file).unwrap();
    assert!(text.contains(trained));
    let given = text.replace(trained, &format!("given = \"{}/job/priors/{{category}}\"", dir.path().display()));
    std::fs::write(dir.path().join("given.toml"), &given).unwrap();
    let given_out = dir.path().join("given-out");
    let reused = ok(&["run", dir.path().join("given.toml").to_str().unwrap(), "--out", given_out.to_str().unwrap()]);
    assert!(reused.contains("| chair | 10 | 3 (0) |"), "{reused}");
    assert!(!given_out.join("prior-data").exists() && !given_out.join("priors").exists());
    assert_eq!(final_labels(&given_out), first, "the same prior gives the same labels");
    let missing = given.replace(&format!("{}/job/priors", dir.path().display()), "/nonexistent/priors");
    std::fs::write(dir.path().join("missing.toml"), missing).unwrap();
    let out = coseg(&["run", dir.path().join("missing.toml").to_str().unwrap(), "--out", given_out.to_str().unwrap()]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && err.contains("/nonexistent/priors/chair"), "{err}");
}

/// The stitch record's per-batch maps.
fn maps(out: &Path) -> Vec<Vec<usize>> {
    stitch(out).maps
}

/// Each batch's co-segmentation losses per epoch, in batch order: finer than labels (a
/// collapsed tiny job labels alike whatever it computed), and they differ with libtorch's
/// thread count.
fn batch_losses(out: &Path) -> Vec<Vec<f64>> {
    let keys = stitch(out).batch_keys;
    keys.iter().map(|key| batch_result(out, key).result.epoch_losses.iter().map(|l| l.total).collect()).collect()
}

fn free_ports(n: usize) -> Vec<u16> {
    let listeners: Vec<std::net::TcpListener> =
        (0..n).map(|_| std::net::TcpListener::bind("127.0.0.1:0").unwrap()).collect();
    listeners.iter().map(|l| l.local_addr().unwrap().port()).collect()
}

#[test]
fn one_or_two_workers_in_one_or_two_processes_give_the_same_labels() {
    let dir = tempfile::tempdir().unwrap();
    // Shapes ordered by their global descriptor, so that path is covered too.
    let file = job_with(dir.path(), r#"order = "descriptor""#);
    // A prior whose MSG encoder sees the points alone, so that with `-w 2` the one
    // category's prior trains on two threads, the idle worker's core running that encoder.
    let tiny = concat!(env!("CARGO_MANIFEST_DIR"), "/../prior/tests/fixtures/prior-tiny.toml");
    let points_alone = dir.path().join("prior-tiny-points-alone.toml");
    let preset = std::fs::read_to_string(tiny).unwrap().replace("[msg]\n", "[msg]\nindicator = false\n");
    std::fs::write(&points_alone, preset).unwrap();
    let text = std::fs::read_to_string(&file).unwrap();
    assert!(text.contains("/crates/prior/tests/fixtures/prior-tiny.toml"));
    let text = text.replace(
        &format!("{}/../../crates/prior/tests/fixtures/prior-tiny.toml", env!("CARGO_MANIFEST_DIR")),
        points_alone.to_str().unwrap(),
    );
    std::fs::write(&file, text).unwrap();
    let file = file.to_str().unwrap();
    let one = dir.path().join("one");
    let single = ok_with_log(&["run", file, "--out", one.to_str().unwrap(), "-w", "2", "--log", "coseg_dataflow=info"]);
    assert!(single.contains("| chair | 10 | 3 (0) |"), "{single}");
    assert!(single.contains("second_thread=true"), "{single}");
    // One worker computes what each of two does (libtorch's thread count is the job's, not
    // the host's cores over the workers), and its prior, trained on one thread, is the same.
    let lone = dir.path().join("lone");
    let alone = ok_with_log(&["run", file, "--out", lone.to_str().unwrap(), "-w", "1", "--log", "coseg_dataflow=info"]);
    assert!(alone.contains("second_thread=false"), "{alone}");
    assert_eq!(final_labels(&lone), final_labels(&one), "1 worker gives the labels of 2");
    assert_eq!(batch_losses(&lone), batch_losses(&one), "1 worker computes what 2 do");

    let hosts = dir.path().join("hosts");
    let ports = free_ports(2);
    std::fs::write(&hosts, ports.iter().map(|p| format!("127.0.0.1:{p}\n")).collect::<String>()).unwrap();
    let two = dir.path().join("two");
    let children: Vec<_> = (0..2)
        .map(|i| {
            std::process::Command::new(env!("CARGO_BIN_EXE_coseg"))
                .args(["run", file, "--out", two.to_str().unwrap(), "-n", "2", "-p", &i.to_string()])
                .args(["-h", hosts.to_str().unwrap(), "--connect-timeout", "60"])
                .stdout(std::process::Stdio::piped())
                .stderr(std::process::Stdio::piped())
                .spawn()
                .unwrap()
        })
        .collect();
    for child in children {
        let out = child.wait_with_output().unwrap();
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        // Every process reports the whole job.
        let text = String::from_utf8_lossy(&out.stdout);
        assert!(text.contains("| chair | 10 | 3 (0) |"), "{text}");
    }
    assert_eq!(final_labels(&two), final_labels(&one), "2 processes give the labels of 1");
    assert_eq!(maps(&two), maps(&one));
    assert_eq!(batch_losses(&two), batch_losses(&one), "2 processes compute what 1 does");

    // A process whose peer never comes gives up with a clear error instead of hanging.
    let lonely = coseg(&["run", file, "--out", two.to_str().unwrap(), "-n", "2", "-p", "1"]);
    assert!(String::from_utf8_lossy(&lonely.stderr).contains("need --hostfile"));
    let out = coseg(&["run", file, "-n", "2", "-p", "1", "-h", hosts.to_str().unwrap(), "--connect-timeout", "1"]);
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("not every process connected within 1 s"),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

#[test]
fn a_rerun_with_other_inputs_makes_them_again_and_says_why() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("job");
    let write = |name: &str, shapes: usize, input_extra: &str| {
        let text = common::tiny_job_text(&out, shapes, "");
        let text = text.replace("points = 256\n[prior]", &format!("points = 256\n{input_extra}\n[prior]"));
        let file = dir.path().join(name);
        std::fs::write(&file, text).unwrap();
        file.to_str().unwrap().to_string()
    };
    let six = write("six.toml", 6, "");
    let first = ok_with_log(&["run", &six]);
    for line in ["synth: done (not made yet)", "ingest: done (not made yet)", "prior chair: done (not made yet)"] {
        assert!(first.contains(line), "{line}:\n{first}");
    }
    let again = ok_with_log(&["run", &six]);
    for stage in ["synth", "ingest", "prior chair"] {
        assert!(again.contains(&format!("{stage}: reused")), "{stage}:\n{again}");
    }
    assert!(again.contains("| chair | 6 | 2 (2) |"), "{again}");
    // The input files written again with the same bytes (a copy of the data, new modification
    // times): the same inputs, nothing made again.
    let raw = common::walk(&out.join("raw/coseg"));
    assert!(!raw.is_empty());
    for at in raw {
        let bytes = std::fs::read(&at).unwrap();
        std::fs::write(&at, bytes).unwrap();
        let file = std::fs::File::options().write(true).open(&at).unwrap();
        file.set_modified(std::time::UNIX_EPOCH + std::time::Duration::from_secs(86_400)).unwrap();
    }
    let copied = ok_with_log(&["run", &six]);
    for stage in ["synth", "ingest", "prior chair"] {
        assert!(copied.contains(&format!("{stage}: reused")), "{stage}:\n{copied}");
    }

    // More shapes: the data is generated and ingested again, the prior retrained, and the
    // labels cover every shape.
    let eight = write("eight.toml", 8, "");
    let text = ok_with_log(&["run", &eight]);
    assert!(text.contains("synth: done (its inputs changed: shapes 6 → 8)"), "{text}");
    // Six meshes, their six label files and the set's part_names.txt.
    assert!(text.contains("ingest: done (its inputs changed: files 13 files"), "{text}");
    assert!(text.contains("prior chair: done (its inputs changed: data"), "{text}");
    assert!(text.contains("| chair | 8 |"), "{text}");
    assert_eq!(final_labels(&out).len(), 8);

    // Other points per shape: ingested again (the tiny prior then refuses them, by name).
    let points = write("points.toml", 8, "").replace("eight", "points");
    let text = std::fs::read_to_string(dir.path().join("eight.toml")).unwrap().replace("points = 256", "points = 512");
    std::fs::write(&points, text).unwrap();
    let refused = coseg(&["run", &points]);
    let stderr = String::from_utf8_lossy(&refused.stderr);
    assert!(stderr.contains("ingest: done (its inputs changed: points 256 → 512)"), "{stderr}");
    assert!(!refused.status.success() && stderr.contains("has 512 points"), "{stderr}");

    // Only some categories: ingested again.
    let only = write("only.toml", 8, r#"categories = ["chair"]"#);
    let text = ok_with_log(&["run", &only]);
    assert!(text.contains("ingest: done (its inputs changed: categories all → chair; points 512 → 256)"), "{text}");
    assert!(text.contains("synth: reused"), "{text}");
    // A batch's key holds its dataset's inputs: recomputed, though the chairs are the same.
    assert!(text.contains("| chair | 8 | 2 (0) |"), "{text}");
}

/// The tiny job over six of the generator's chairs and six of its tables, ingesting `category`.
fn one_of_two_categories(out: &Path, category: &str) -> String {
    common::tiny_job_text(out, 6, "")
        .replace("categories = [\"chair\"]", "categories = [\"chair\", \"table\"]")
        .replace("points = 256\n", &format!("points = 256\ncategories = [\"{category}\"]\n"))
}

/// One category of a folder that holds two (as the MeshCNN jobs each take one set of a folder
/// of three, and the PSB's prior data one category of many): the dataset and the prior data
/// are made from that category's files alone, and a change to the other's is no reason to
/// make either again.
#[test]
fn a_change_to_another_categorys_files_makes_nothing_again() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("job");
    let text = one_of_two_categories(&out, "chair").replace(
        "format = \"components\"\npath = \"{out}/raw/components/{category}\"",
        "format = \"coseg\"\npath = \"{out}/raw/coseg\"\ngeometric_parts = [3]",
    );
    let file = dir.path().join("one.toml");
    std::fs::write(&file, &text).unwrap();
    let job = file.to_str().unwrap();
    let first = ok_with_log(&["run", job]);
    assert!(first.contains("| chair | 6 | 2 (0) |"), "{first}");
    let prior_data = coseg_store::Dataset::open(
        &RunLayout::parse(out.to_str().unwrap()).unwrap().prior_data(&CategoryKey::of("chair")),
    )
    .unwrap();
    assert_eq!(prior_data.categories(), vec!["chair".to_string()], "the prior's data holds its category only");

    // A table's labels changed: nothing the chairs are made from.
    let relabel = |category: &str| {
        let seg = out.join("raw/coseg").join(category).join("gt/0.seg");
        let labels = std::fs::read_to_string(&seg).unwrap();
        let first = labels.lines().next().unwrap().to_string();
        let other = if first.trim() == "1" { "2" } else { "1" };
        std::fs::write(&seg, labels.replacen(&first, other, 1)).unwrap();
    };
    relabel("table");
    let again = ok_with_log(&["run", job]);
    for stage in ["ingest", "prior chair"] {
        assert!(again.contains(&format!("{stage}: reused")), "{stage}:\n{again}");
    }
    assert!(again.contains("| chair | 6 | 2 (2) |"), "{again}");

    // A chair's labels changed: the dataset is made again, and the prior's data, which holds
    // the chairs' records (their cuts, and the labels training leaves out).
    relabel("chair");
    let changed = ok_with_log(&["run", job]);
    assert!(changed.contains("ingest: done (its inputs changed: files 13 files by content"), "{changed}");
    assert!(changed.contains("prior chair: done (its inputs changed: data"), "{changed}");
}

#[test]
fn seeds_set_by_the_job_retrain_the_prior_and_recompute_the_batches_under_their_own_keys() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("job");
    let write = |name: &str, seeded: bool| {
        let mut text = common::tiny_job_text(&out, 6, "");
        if seeded {
            text = text
                .replace("epochs = 1\n[cosegment]", "epochs = 1\nseed = 5\n[cosegment]")
                .replace("epochs = 2\n[batches]", "epochs = 2\nseed = 5\n[batches]");
        }
        let file = dir.path().join(name);
        std::fs::write(&file, text).unwrap();
        file.to_str().unwrap().to_string()
    };
    let (plain, seeded) = (write("plain.toml", false), write("seeded.toml", true));
    ok_with_log(&["run", &plain]);
    let text = ok_with_log(&["run", &seeded]);
    assert!(text.contains("prior chair: done (its inputs changed: preset"), "{text}");
    assert!(text.contains("| chair | 6 | 2 (0) |"), "{text}");
    let again = ok_with_log(&["run", &seeded]);
    assert!(again.contains("prior chair: reused") && again.contains("| chair | 6 | 2 (2) |"), "{again}");

    let given = common::tiny_job_text(&out, 6, "").replace(
        "format = \"components\"\npath = \"{out}/raw/components/{category}\"",
        "given = \"{out}/priors/{category}\"\nseed = 5",
    );
    let file = dir.path().join("given.toml");
    std::fs::write(&file, given).unwrap();
    let refused = coseg(&["run", file.to_str().unwrap()]);
    let stderr = String::from_utf8_lossy(&refused.stderr);
    assert!(!refused.status.success() && stderr.contains("given.toml") && stderr.contains("[prior] seed"), "{stderr}");
}

/// A category without inconsistent segmentations of its own is co-segmented with another
/// category's prior (`[prior] category`, as the COSEG tele-aliens and MeshCNN vases jobs do),
/// trained by the job or given.
#[test]
fn a_cross_category_prior_co_segments_the_other_category() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("job");
    let text = one_of_two_categories(&out, "table")
        .replace("{out}/raw/components/{category}\"", "{out}/raw/components/chair\"\ncategory = \"chair\"");
    let file = dir.path().join("cross.toml");
    std::fs::write(&file, &text).unwrap();
    let summary = ok(&["run", file.to_str().unwrap()]);
    assert!(summary.contains("| table | 6 | 2 (0) |"), "{summary}");

    // The same prior given: checked against the category it was trained on.
    let given = text
        .replace("format = \"components\"\n", "")
        .replace(
            "path = \"{out}/raw/components/chair\"",
            &format!("given = \"{}\"", out.join("priors/table").display()),
        )
        .replace(&format!("out = \"{}\"", out.display()), &format!("out = \"{}\"", dir.path().join("given").display()))
        .replace("path = \"{out}/raw/coseg\"", &format!("path = \"{}\"", out.join("raw/coseg").display()));
    let file = dir.path().join("given.toml");
    std::fs::write(&file, &given).unwrap();
    let summary = ok(&["run", file.to_str().unwrap()]);
    assert!(summary.contains("| table | 6 | 2 (0) |"), "{summary}");
    let wrong = given.replace("category = \"chair\"", "category = \"table\"");
    std::fs::write(&file, wrong).unwrap();
    let err = common::coseg(&["run", file.to_str().unwrap()]);
    let stderr = String::from_utf8_lossy(&err.stderr);
    assert!(!err.status.success() && stderr.contains("a prior of 'chair', not of 'table'"), "{stderr}");
    // The stage is named once.
    assert!(stderr.contains("error: stage prior table: ") && !stderr.contains("stage prior: "), "{stderr}");
}

#[test]
fn a_category_named_with_spaces_capitals_and_accents_is_filed_under_one_key() {
    let dir = tempfile::tempdir().unwrap();
    let raw = dir.path().join("raw");
    ok(&["synth", "--out", raw.to_str().unwrap(), "--categories", "chair", "--shapes", "6"]);
    let name = "Four Leg Sièges";
    let key = "four-leg-si-ges";
    common::copy_tree(&raw.join("coseg/chair"), &dir.path().join("input").join(name));
    // `{category}` in a job's paths is the key.
    common::copy_tree(&raw.join("components/chair"), &dir.path().join("components").join(key));
    let out = dir.path().join("job");
    let text = common::tiny_job_text(&out, 6, "")
        .replace("[synth]\ncategories = [\"chair\"]\nshapes = 6\n", "")
        .replace("{out}/raw/coseg", &dir.path().join("input").display().to_string())
        .replace("{out}/raw/components", &dir.path().join("components").display().to_string());
    let file = dir.path().join("named.toml");
    std::fs::write(&file, text).unwrap();
    let summary = ok(&["run", file.to_str().unwrap()]);
    assert!(summary.contains(&format!("| {name} | 6 | 2 (0) |")), "{summary}");
    for folder in ["dataset/shapes", "prior-data", "priors", "plans", "batches", "final"] {
        let entries: Vec<String> = std::fs::read_dir(out.join(folder))
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        assert_eq!(entries, vec![key.to_string()], "{folder}");
    }
    let final_at = coseg_store::Location::parse(out.join("final").join(key).to_str().unwrap()).unwrap();
    let labels = coseg_store::Dataset::open(&final_at).unwrap().read_segmentations(name).unwrap();
    assert_eq!(labels.len(), 6);

    let exported = dir.path().join("exported");
    ok(&["export", out.to_str().unwrap(), "--out", exported.to_str().unwrap()]);
    assert!(exported.join(key).join("labels.json").is_file(), "{:?}", walk(&exported));
    let report = dir.path().join("report");
    ok(&["report", out.to_str().unwrap(), "--out", report.to_str().unwrap()]);
    let html = std::fs::read_to_string(report.join("index.html")).unwrap();
    assert!(html.contains(name), "the report names the category as its data does");
    assert!(html.contains("prior training loss"), "the report finds the prior under the key");
    assert!(walk(&report.join("images").join(key)).len() >= 6);
}

#[test]
fn added_shapes_join_as_new_batches_and_old_labels_keep_their_ids() {
    let dir = tempfile::tempdir().unwrap();
    let file = job(dir.path());
    let file = file.to_str().unwrap();
    let out = dir.path().join("job");
    ok(&["run", file]);
    let (before, old_maps) = (final_labels(&out), maps(&out));

    // Four more chairs of the same generator (ids 10..13) in the job's input layout.
    let add_dir = common::synth_chairs_from(dir.path(), 10, 14);
    let extra = dir.path().join("extra");
    let text = ok(&["run", file, "--add", add_dir.to_str().unwrap()]);
    // 3 old batches reused, 4 new shapes in 2 new batches of 3 new + 2 old shapes.
    assert!(text.contains("| chair | 14 | 5 (3) |"), "{text}");
    let after = final_labels(&out);
    let new_maps = maps(&out);
    assert_eq!(&new_maps[..3], &old_maps[..], "old batches keep their maps into the category's labels");
    let (mut same, mut total) = (0, 0);
    for (id, labels) in &before {
        let now = &after.iter().find(|(i, _)| i == id).unwrap().1;
        same += labels.iter().zip(now).filter(|(a, b)| a == b).count();
        total += labels.len();
    }
    assert!(same as f64 >= 0.99 * total as f64, "old shapes keep their labels: {same}/{total}");
    assert_eq!(after.len(), 14);

    // Adding the same folder again changes nothing.
    let again = ok(&["run", file, "--add", add_dir.to_str().unwrap()]);
    assert!(again.contains("| chair | 14 | 5 (5) |"), "{again}");
    assert_eq!(final_labels(&out), after);

    // Two more chairs put in the folder since: added the next time it is, not left out by
    // the ingest of what it held before.
    common::synth_chairs_from(dir.path(), 14, 16);
    let more = ok(&["run", file, "--add", add_dir.to_str().unwrap()]);
    assert!(more.contains("| chair | 16 |"), "{more}");
    let after = final_labels(&out);
    assert_eq!(after.len(), 16);

    // An added chair changed in place (another chair's mesh and labels under its name): its
    // batches describe what it was, so the add is refused by name and nothing is lost.
    for (sub, ext) in [("shapes", "off"), ("gt", "seg")] {
        std::fs::copy(extra.join(format!("coseg/chair/{sub}/15.{ext}")), add_dir.join(format!("chair/{sub}/10.{ext}")))
            .unwrap();
    }
    let changed = coseg(&["run", file, "--add", add_dir.to_str().unwrap()]);
    let err = String::from_utf8_lossy(&changed.stderr);
    assert!(!changed.status.success() && err.contains("shape '10' of chair has changed since it joined"), "{err}");
    assert_eq!(final_labels(&out), after, "a refused add loses nothing");
    for (sub, ext) in [("shapes", "off"), ("gt", "seg")] {
        std::fs::remove_file(add_dir.join(format!("chair/{sub}/10.{ext}"))).unwrap();
    }

    // A shape whose id the category already has from another file is refused by name.
    let clash = dir.path().join("clash/chair");
    for (sub, ext) in [("shapes", "off"), ("gt", "seg")] {
        std::fs::create_dir_all(clash.join(sub)).unwrap();
        std::fs::copy(extra.join(format!("coseg/chair/{sub}/13.{ext}")), clash.join(format!("{sub}/3.{ext}"))).unwrap();
    }
    let refused = coseg(&["run", file, "--add", dir.path().join("clash").to_str().unwrap()]);
    let err = String::from_utf8_lossy(&refused.stderr);
    assert!(!refused.status.success() && err.contains("shape '3' of chair is already in the job"), "{err}");
    assert_eq!(final_labels(&out), after, "a refused add loses nothing");
}

/// The tiny job with `warm` as its `[cosegment]` warm-start line.
fn warm_job(dir: &Path, name: &str, warm: &str) -> std::path::PathBuf {
    let text = common::tiny_job_text(&dir.join("job"), 10, "");
    let text = text.replace("epochs = 2\n[batches]", &format!("epochs = 2\n{warm}\n[batches]"));
    assert!(text.contains(warm));
    let file = dir.join(name);
    std::fs::write(&file, text).unwrap();
    file
}

#[test]
fn warm_started_batches_start_from_batch_zero_and_share_its_label_space() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("job");
    // Without fine-tuning, every batch labels its shapes with batch 0's classifier: the
    // overlaps agree on every point, whatever the classifier learnt.
    let frozen = warm_job(dir.path(), "frozen.toml", "warm_start = { epochs = 0 }");
    let text = ok(&["run", frozen.to_str().unwrap()]);
    assert!(text.contains("| chair | 10 | 3 (0) |"), "{text}");
    let first = stitch(&out);
    for overlap in &first.overlaps {
        assert_eq!(overlap.agreement, 1.0, "{overlap:?}");
    }
    assert_eq!(first.consistency, 1.0);
    let keys = first.batch_keys;
    assert!(batch_result(&out, &keys[0]).result.init.is_none());
    let batch_zero = layout(&out).batch(&CategoryKey::of("chair"), &keys[0]);
    for key in &keys[1..] {
        let init = batch_result(&out, key).result.init.unwrap();
        assert_eq!(init, batch_zero.url(), "batch {key} starts from batch 0");
    }

    // Fine-tuning them instead keeps batch 0 (its key does not depend on the others) and
    // recomputes only the warm-started batches.
    let tuned = warm_job(dir.path(), "tuned.toml", "warm_start = { epochs = 1 }");
    let text = ok(&["run", tuned.to_str().unwrap()]);
    assert!(text.contains("| chair | 10 | 3 (1) |"), "{text}");
    let tuned_keys = stitch(&out).batch_keys;
    assert_eq!(tuned_keys[0], keys[0]);
    assert_ne!(tuned_keys[1], keys[1]);
}

/// A category whose meshes are all the job has: `[prior] geometric_parts` trains its prior
/// on label-free cuts of them (the same job without it has nothing to train on).
#[test]
fn a_prior_trains_on_geometric_cuts_of_meshes_no_person_segmented() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("job");
    let write = |name: &str, cuts: &str| {
        let text = common::tiny_job_text(&out, 6, "").replace(
            "format = \"components\"\npath = \"{out}/raw/components/{category}\"",
            &format!(
                "format = \"meshes\"\npath = \"{{out}}/raw/coseg/{{category}}/shapes\"\ncategory = \"shapes\"{cuts}"
            ),
        );
        let file = dir.path().join(name);
        std::fs::write(&file, text).unwrap();
        file.to_str().unwrap().to_string()
    };
    let bare = coseg(&["run", &write("bare.toml", "")]);
    let stderr = String::from_utf8_lossy(&bare.stderr);
    assert!(!bare.status.success() && stderr.contains("--geometric-parts"), "{stderr}");
    let text = ok_with_log(&["run", &write("cut.toml", "\ngeometric_parts = [3, 5]")]);
    assert!(text.contains("| chair | 6 | 2 (0) |"), "{text}");
    let data = coseg_store::Dataset::open(
        &RunLayout::parse(out.to_str().unwrap()).unwrap().prior_data(&CategoryKey::of("chair")),
    )
    .unwrap();
    let cuts = data.read_segmentations("shapes").unwrap();
    assert_eq!(cuts.len(), 6 * 2);
    assert!(cuts.iter().all(|s| s.kind == coseg_store::SegmentationKind::Geometric));
}

/// Categories of one job with other part counts: `[cosegment] k` per category gives each
/// category's batches its own K, and a category the table does not name stops the job
/// naming it.
#[test]
fn each_category_co_segments_with_its_own_k() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("job");
    let write = |name: &str, k: &str| {
        let text = common::tiny_job_text(&out, 5, "")
            .replace("categories = [\"chair\"]", "categories = [\"chair\", \"table\"]")
            .replace("k = 3\n", &format!("k = {k}\n"));
        let file = dir.path().join(name);
        std::fs::write(&file, text).unwrap();
        file.to_str().unwrap().to_string()
    };
    let missing = coseg(&["run", &write("missing.toml", "{ chair = 3 }")]);
    let stderr = String::from_utf8_lossy(&missing.stderr);
    assert!(
        !missing.status.success() && stderr.contains("[cosegment] k = { chair = 3 } gives no K for category 'table'"),
        "{stderr}"
    );
    ok(&["run", &write("each.toml", "{ Chair = 4, table = 2 }")]);
    let layout = RunLayout::parse(out.to_str().unwrap()).unwrap();
    for (category, k) in [("chair", 4), ("table", 2)] {
        let key = CategoryKey::of(category);
        let stitched = StitchFile::read(&layout.final_labels(&key)).unwrap().unwrap();
        for batch_key in &stitched.batch_keys {
            let batch = BatchResultFile::read(&layout.batch(&key, batch_key)).unwrap().unwrap();
            assert_eq!((batch.result.k, &batch.provenance["k"]), (k, &serde_json::json!(k)), "{category}");
        }
    }
}
