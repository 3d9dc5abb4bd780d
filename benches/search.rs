//! The whole search stage — grid map, Hybrid A*, swarm-A* for every UAV, reallocation and
//! safe corridors (`plan::search`) — on each shipped scenario. Goals: under 5 ms for each
//! paper scenario, under 100 ms for swarm16.
//!
//! `cargo bench --bench search -- --warm-up-time 1 --measurement-time 3`

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use formation_gs::planner::plan;
use formation_gs::scenario::Scenario;

fn search(c: &mut Criterion) {
    let mut group = c.benchmark_group("search");
    for name in ["narrow-aisle", "circumvent", "lab-square", "swarm16"] {
        let path = format!(
            "{}/config/scenarios/{name}.toml",
            env!("CARGO_MANIFEST_DIR")
        );
        let scenario = Scenario::load(&path).expect("shipped scenario");
        if name == "swarm16" {
            group.sample_size(20);
        }
        group.bench_function(name, |b| {
            b.iter(|| plan::search(black_box(&scenario)).expect("searchable"))
        });
    }
    group.finish();
}

criterion_group!(benches, search);
criterion_main!(benches);
