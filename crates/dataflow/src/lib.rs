//! The whole-repository job (`coseg run pipelines/<job>.toml`): built-in data or an input
//! collection → one prior per category → overlapping batches co-segmented → stitched into
//! one label space per category → evaluated where ground truth exists.
//!
//! Every stage writes its output under a key derived from its inputs and configuration, in
//! one atomic step, and a rerun skips what exists: an interrupted job resumes where it
//! stopped and never redoes a finished batch. The stages run one after the other in this
//! process for now; the timely dataflow and cluster mode of issue 5 are not wired yet.
//!
//! ```no_run
//! let job = coseg_dataflow::Job::from_file("pipelines/demo.toml".as_ref())?;
//! let summary = coseg_dataflow::run(&job, None, &mut |event| println!("{event:?}"))?;
//! for c in &summary.categories {
//!     println!("{}: {} batches, consistency {:.3}", c.category, c.batches, c.consistency);
//! }
//! # Ok::<(), coseg_dataflow::JobError>(())
//! ```

mod job;
mod run;

pub use job::{BatchStage, CosegStage, InputStage, Job, PriorStage, SynthStage};
pub use run::{CategorySummary, JobEvent, JobSummary, run};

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
    Store(#[from] coseg_store::StoreError),
}
