pub mod env;
pub mod ingest;
pub mod prior;
pub mod synth;
