//! Level-set benchmarks (filled in by the performance work).
use criterion::{criterion_group, criterion_main, Criterion};
use rhplan::grid::Grid;
use rhplan::levelset::{fast_marching, Order};

fn uniform(c: &mut Criterion) {
    for n in [512usize, 1024] {
        let slow = Grid::new(n, n, 1.0, 1.0);
        c.bench_function(&format!("fmm_uniform_{n}"), |b| {
            b.iter(|| fast_marching(&slow, (n / 2, n / 2), Order::Second))
        });
    }
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(10);
    targets = uniform
}
criterion_main!(benches);
