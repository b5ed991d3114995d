pub mod cosegment;
pub mod env;
pub mod eval;
pub mod ingest;
pub mod prior;
pub mod run;
pub mod synth;
