//! Integration tests: whole runs of the built-in scenario, the recording they
//! produce, and the command line.

mod cli;
mod debugger;
mod decode;
mod diff;
mod e2e;
mod figures;
mod fork;
mod geo;
mod grids;
mod layers;
mod levelset_incr;
mod longriver;
mod pictures;
mod properties;
mod reliability;
mod signals;
mod sim;
mod sweep;
mod theorem;
mod triage;
mod viewer;
mod weigh;
mod workflow;
