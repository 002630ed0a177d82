//! Integration tests: whole runs of the built-in scenario, the recording they
//! produce, and the command line.

mod cli;
mod e2e;
mod sim;
