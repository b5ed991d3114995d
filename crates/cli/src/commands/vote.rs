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
}

/// The folder name of a `final/<category>` location.
fn folder(at: &Location) -> String {
    at.url().trim_end_matches('/').rsplit('/').next().unwrap_or_default().to_string()
}

pub fn run(args: VoteArgs) -> anyhow::Result<()> {
    let results: Vec<Vec<Location>> =
        args.results.iter().map(|r| super::export::datasets(r)).collect::<anyhow::Result<_>>()?;
    let out = Location::parse(&args.out)?;
    println!(
        "| category | shapes | results | medoid | agreement with the vote, per result | shapes they agree on least |\n|---|---|---|---|---|---|"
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
        let voted =
            coseg_dataflow::vote_results(&locations, &category, &out.child(&format!("final/{name}")), args.method)?;
        let agreement: Vec<String> = voted.agreement.iter().map(|a| format!("{a:.3}")).collect();
        println!(
            "| {category} | {} | {} | {} | {} | {} |",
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
