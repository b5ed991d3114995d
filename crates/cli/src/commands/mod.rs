pub mod env;
pub mod ingest;
pub mod synth;
