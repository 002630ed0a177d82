//! rhplan — a receding-horizon planner for a side-slipping unmanned surface
//! vessel, after Stilwell, Gadre & Kurdila, "A receding horizon approach to
//! generating dynamically feasible plans for vehicles that operate over large
//! areas": a fast-marching level set Q is the cost-to-go on a (possibly
//! wrong) map; short, dynamically feasible trajectories are optimized with
//! Hooke–Jeeves with Q as terminal cost; the *matching condition* decides
//! when Q must be recomputed. Everything streams to the Rerun viewer.
//!
//! The core ([`sim`] and below) is pure; [`viz`] is the only module that
//! talks to Rerun; [`app`] is the command line's application layer (one
//! function per subcommand), which the `rhplan` binary only dispatches to.
#![warn(missing_docs)]

pub mod app;
pub mod batch;
pub mod cli;
pub mod config;
pub mod generate;
pub mod grid;
pub mod levelset;
pub mod map;
pub mod npy;
pub mod planner;
pub mod rng;
pub mod rrd;
pub mod sensor;
pub mod sim;
pub mod vehicle;
pub mod viz;
