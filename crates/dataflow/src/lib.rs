//! The whole-repository job (`coseg run pipelines/<job>.toml`): built-in data or an input
//! collection → one prior per category → overlapping batches co-segmented → stitched into
//! one label space per category → evaluated where ground truth exists; with `[model]`, a
//! category model distilled from the stitched labels labels the shapes no batch holds.
//!
//! The job is one timely dataflow whose epochs are its stages; the tasks of a stage (a
//! category's prior, a batch) are spread over the workers of all the job's processes
//! ([`Cluster`]). Every stage writes its output under a key derived from its inputs and
//! configuration, in one atomic step, and a rerun skips what exists: an interrupted job (a
//! killed process takes the whole timely cluster down) resumes where it stopped and never
//! redoes a finished batch. Input stages (built-in data, ingest, a prior's data and training)
//! record their inputs and are made again when the job asks for other ones; every task
//! computes with the job's `[compute] threads_per_task`, so labels do not depend on the
//! cluster's shape.
//!
//! ```no_run
//! use std::sync::Arc;
//! use coseg_dataflow::{Cluster, Job, RunOptions};
//!
//! let job = Job::from_file("pipelines/demo.toml".as_ref())?;
//! let options = RunOptions { cluster: Cluster { threads: 2, ..Cluster::default() }, ..RunOptions::default() };
//! let summary = coseg_dataflow::run(&job, &options, Arc::new(|event| println!("{event:?}")))?;
//! for c in &summary.categories {
//!     println!("{}: {} batches, consistency {:.3}", c.category, c.batches, c.consistency);
//! }
//! # Ok::<(), coseg_dataflow::JobError>(())
//! ```

mod benchmark;
mod cluster;
pub mod files;
mod inputs;
mod job;
mod run;
mod stages;
mod vote;

pub use benchmark::{
    AlsoScore, AlsoScored, BenchmarkCategory, BenchmarkReport, CategorySpread, SeededBenchmark, Spread, VoteRunScore,
    VotedScore, run_benchmark,
};
pub use cluster::Cluster;
pub use coseg_stitch::ensemble::VoteMethod;
pub use files::{JobSummary, StitchFile};
pub use inputs::StageOutcome;
pub use job::{
    BatchStage, ComputeStage, CosegStage, EvaluateStage, InputStage, Job, ModelStage, PartCount, PriorSource,
    PriorStage, ShapeOrder, SynthStage, VoteRun, VoteStage,
};
pub use run::{JobEvent, RunOptions, run};
pub use stages::{CategorySummary, ModelSummary, VoteStart, VoteSummary};
pub use vote::{RunsOfJob, SETTLING_COST, Settled, Voted, settle_voted, vote_results};

#[derive(Debug, thiserror::Error)]
pub enum JobError {
    #[error("{file}: {message}")]
    Job { file: String, message: String },
    #[error("{file}: cannot read: {source}")]
    Io {
        file: String,
        #[source]
        source: std::io::Error,
    },
    #[error("cluster: {0}")]
    Cluster(String),
    /// A worker's error, as text (it crossed threads or processes).
    #[error("{0}")]
    Failed(String),
    #[error("stage {stage}: {message}")]
    Stage { stage: String, message: String },
    #[error(transparent)]
    Ingest(#[from] coseg_ingest::IngestError),
    #[error(transparent)]
    Synth(#[from] coseg_synth::SynthError),
    #[error(transparent)]
    Prior(#[from] coseg_prior::PriorError),
    #[error(transparent)]
    Cosegment(#[from] coseg_cosegment::CosegError),
    #[error(transparent)]
    Stitch(#[from] coseg_stitch::StitchError),
    #[error(transparent)]
    Eval(#[from] coseg_eval::EvalError),
    #[error(transparent)]
    Model(#[from] coseg_model::ModelError),
    #[error(transparent)]
    Store(#[from] coseg_store::StoreError),
}
