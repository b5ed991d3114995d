use coseg_store::{Dataset, Location};

#[derive(Debug, clap::Args)]
pub struct VoteArgs {
    /// Two or more results over the same shapes: job outputs (every `final/<category>`), e.g.
    /// the runs of `coseg benchmark --seeds` (`DIR/seed-S/run`), or `final/<category>` datasets.
    #[arg(required = true, num_args = 2..)]
    results: Vec<String>,
    /// Where the vote goes: `OUT/final/<category>`, one dataset per category, which `coseg
    /// eval --pred` and `coseg export` read as they read a job's.
    #[arg(long)]
    out: String,
    /// How each point's label is made of the results' matched labels.
    #[arg(long, value_enum, default_value_t)]
    method: coseg_dataflow::VoteMethod,
    /// The job the results are runs of (each result then a run folder, as `coseg benchmark
    /// --seeds` writes them): the vote's labels are merged where every run's own prior says two
    /// are one part, as the job's `[vote] merge` does (or `coseg benchmark --seeds`' vote, for a
    /// job without `[vote]`); a voted job's runs of other poolings or starts (`seeds/4-kmeans15`)
    /// count their seed's prior (`seeds/4`). Without it nothing is merged.
    #[arg(long)]
    job: Option<std::path::PathBuf>,
    /// Leave the points the results dispute as voted: by default a point fewer than half of
    /// the results give the vote's label takes the label of its valley-bounded region's
    /// undisputed points, as a job's `[vote] settle` does.
    #[arg(long)]
    keep_disputed: bool,
}

/// The folder name of a `final/<category>` location.
fn folder(at: &Location) -> String {
    at.url().trim_end_matches('/').rsplit('/').next().unwrap_or_default().to_string()
}

pub fn run(args: VoteArgs) -> anyhow::Result<()> {
    let results: Vec<Vec<Location>> =
        args.results.iter().map(|r| super::export::datasets(r)).collect::<anyhow::Result<_>>()?;
    let out = Location::parse(&args.out)?;
    let job = args.job.as_deref().map(coseg_dataflow::Job::from_file).transpose()?;
    println!(
        "| category | shapes | results | medoid | agreement with the vote, per result | shapes they agree on least | merged | points settled |\n|---|---|---|---|---|---|---|---|"
    );
    for first in &results[0] {
        let name = folder(first);
        let category = Dataset::open(first)?.categories().into_iter().next().unwrap_or_else(|| name.clone());
        let mut locations = vec![first.clone()];
        for (r, result) in results.iter().enumerate().skip(1) {
            let at = result
                .iter()
                .find(|l| folder(l) == name)
                .or_else(|| (result.len() == 1).then(|| &result[0]))
                .ok_or_else(|| anyhow::anyhow!("{}: no final/{name}, which the first result has", args.results[r]))?;
            locations.push(at.clone());
        }
        // A job whose `[vote]` says `merge = false` merges nothing; one without `[vote]` (the
        // runs of `coseg benchmark --seeds`) merges as that benchmark's vote does.
        let merging = job.as_ref().filter(|job| job.vote.as_ref().is_none_or(|v| v.merge));
        let runs_of_job =
            merging.map(|job| coseg_dataflow::RunsOfJob::find(job, &args.results, &category)).transpose()?;
        let final_at = out.child(&format!("final/{name}"));
        let voted = coseg_dataflow::vote_results(&locations, &category, &final_at, args.method)?;
        let merged = match (merging, &runs_of_job) {
            (Some(job), Some(runs)) => super::describe_merges(&runs.merge_vote(job, &category, &final_at)?.merges),
            _ if job.is_some() => "– (the job's `[vote] merge = false`)".to_string(),
            _ => "– (no --job)".to_string(),
        };
        let settled = if args.keep_disputed {
            "– (--keep-disputed)".to_string()
        } else {
            coseg_dataflow::settle_voted(&final_at, &locations, &category)?.changed.to_string()
        };
        let agreement: Vec<String> = voted.agreement.iter().map(|a| format!("{a:.3}")).collect();
        println!(
            "| {category} | {} | {} | {} | {} | {} | {merged} | {settled} |",
            voted.shapes,
            locations.len(),
            args.results[voted.medoid],
            agreement.join(" / "),
            coseg_model::describe_confidences(&coseg_model::least_confident(voted.shape_agreement))
        );
    }
    println!("written under {}", out.url());
    Ok(())
}
