//! rhplan — a receding-horizon planner for a side-slipping unmanned surface
//! vessel, after Stilwell, Gadre & Kurdila, "A receding horizon approach to
//! generating dynamically feasible plans for vehicles that operate over large
//! areas": a fast-marching level set Q is the cost-to-go on a (possibly
//! wrong) map; short, dynamically feasible trajectories are optimized with
//! Hooke–Jeeves with Q as terminal cost; the *matching condition* decides
//! when Q must be recomputed. Everything streams to the Rerun viewer.
//!
//! Four layers, each importing only from those below it:
//! 1. the core — [`grid`], [`rng`], [`vehicle`], [`sensor`], [`map`],
//!    [`levelset`], [`planner`], [`sim`] — is pure: no files, no Rerun; a
//!    run is a [`sim::Simulation`] of a [`sim::Setup`] and [`sim::Maps`];
//! 2. the scenario layer — [`config`], [`generate`], [`batch`], [`npy`],
//!    [`budget`], [`input`], [`output`] — reads scenario files and pictures
//!    into a setup and maps, estimates what a run of them will cost, and
//!    writes files whole;
//! 3. the recording layer — [`paths`] (the contract), [`viz`] (writing) and
//!    [`rrd`] (reading) — is the only Rerun code;
//! 4. [`app`] is the command line's application layer (one function per
//!    subcommand), which the `rhplan` binary only dispatches to.
#![warn(missing_docs)]

pub mod app;
pub mod batch;
pub mod budget;
pub mod config;
pub mod generate;
pub mod geo;
pub mod grid;
pub mod input;
pub mod levelset;
pub mod map;
pub mod npy;
pub mod output;
pub mod paths;
pub mod planner;
pub mod rng;
pub mod rrd;
pub mod sensor;
pub mod sim;
#[cfg(test)]
mod testkit;
pub mod vehicle;
pub mod viz;
