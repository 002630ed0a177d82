//! What a recording weighs, by layer ([`rhplan::viz::weigh`]).

use rhplan::viz::weigh::{by_layer, weigh};

/// Prints the layers of the recording `RHPLAN_WEIGH` names, heaviest first:
/// `RHPLAN_WEIGH=x.rrd cargo test --release --test it weigh_a_recording --
/// --ignored --nocapture`.
#[test]
#[ignore]
fn weigh_a_recording() {
    let path = std::env::var("RHPLAN_WEIGH").expect("RHPLAN_WEIGH names a recording");
    let paths = weigh(std::path::Path::new(&path)).unwrap();
    let layers = by_layer(&paths);
    let total: u64 = layers.values().map(|w| w.bytes).sum();
    let mut rows: Vec<_> = layers.into_iter().collect();
    rows.sort_by_key(|(_, w)| std::cmp::Reverse(w.bytes));
    println!("{path}: {:.1} MB in chunks", total as f64 / 1e6);
    for (layer, w) in rows.iter().take(25) {
        println!(
            "{:>10.3} MB {:>6} chunks  {layer}",
            w.bytes as f64 / 1e6,
            w.chunks
        );
    }
    let mut heavy: Vec<_> = paths.iter().collect();
    heavy.sort_by_key(|(_, w)| std::cmp::Reverse(w.bytes));
    for (p, w) in heavy.iter().take(12) {
        println!(
            "{:>10.3} MB {:>6} chunks  {p}",
            w.bytes as f64 / 1e6,
            w.chunks
        );
    }
}
