//! Speed of the whole planner (search + trajectory optimization) on the paper's scenarios,
//! swarm16 and swarm50, and of the optimizer alone against the horizon L for four UAVs.
//!
//! `cargo bench --bench plan -- --warm-up-time 1 --measurement-time 3`
//!
//! The whole plan is timed twice: by the wall clock and by the process's CPU time (the
//! simultaneous rounds run on one thread per core). `optimize_threads` times swarm16's
//! optimization stage on one thread and on every core, for the parallel speed-up.

use std::hint::black_box;

use cpu_time::ProcessTime;
use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use formation_gs::planner;
use formation_gs::planner::geometry::{CenterPose, Rect, Vec2, rotation};
use formation_gs::planner::optimize::{DroneProblem, FormationProblem, OptimizeSettings, optimize};
use formation_gs::scenario::{Scenario, Weights};

fn scenario(name: &str) -> Scenario {
    Scenario::load(format!(
        "{}/config/scenarios/{name}.toml",
        env!("CARGO_MANIFEST_DIR")
    ))
    .unwrap()
}

fn whole_plan(c: &mut Criterion) {
    let mut group = c.benchmark_group("plan");
    for name in ["narrow-aisle", "circumvent", "lab-square"] {
        let sc = scenario(name);
        group.bench_function(name, |b| b.iter(|| planner::plan(black_box(&sc)).unwrap()));
    }
    group.sample_size(10);
    for name in ["swarm16", "swarm50"] {
        let sc = scenario(name);
        // Timing a failure would be meaningless: say so instead.
        match planner::plan(&sc) {
            Ok(_) => {
                group.bench_function(name, |b| b.iter(|| planner::plan(black_box(&sc)).unwrap()));
            }
            Err(e) => eprintln!("plan/{name}: not benchmarked, planning fails: {e}"),
        }
    }
    group.finish();
}

/// The same plans timed by the process's CPU time (every thread's): on a machine shared
/// with busy neighbours this is the plan's cost, where the wall clock also counts the time
/// it waited for a core.
fn whole_plan_cpu(c: &mut Criterion) {
    let mut group = c.benchmark_group("plan_process_cpu");
    group.sample_size(10);
    for name in ["narrow-aisle", "circumvent", "lab-square", "swarm16"] {
        let sc = scenario(name);
        if let Err(e) = planner::plan(&sc) {
            eprintln!("plan_process_cpu/{name}: not benchmarked, planning fails: {e}");
            continue;
        }
        group.bench_function(name, |b| {
            b.iter_custom(|iters| {
                let start = ProcessTime::now();
                for _ in 0..iters {
                    black_box(planner::plan(black_box(&sc)).unwrap());
                }
                start.elapsed()
            })
        });
    }
    group.finish();
}

/// Four UAVs in a 2 m square flying 60 m while turning a quarter turn, over L steps in
/// open space (one corridor), so only L changes between sizes.
fn open_field(samples: usize) -> FormationProblem {
    let shape = vec![
        Vec2::new(0.0, 0.0),
        Vec2::new(2.0, 0.0),
        Vec2::new(2.0, 2.0),
        Vec2::new(0.0, 2.0),
    ];
    let (from, to) = (Vec2::new(10.0, 10.0), Vec2::new(70.0, 40.0));
    let headings = (std::f64::consts::FRAC_PI_2, std::f64::consts::PI);
    let last = samples - 1;
    let center: Vec<CenterPose> = (0..samples)
        .map(|k| {
            let u = k as f64 / last as f64;
            let s = u * u * (3.0 - 2.0 * u);
            let p = from + (to - from) * s;
            CenterPose {
                x: p.x,
                y: p.y,
                heading: headings.0 + (headings.1 - headings.0) * s,
            }
        })
        .collect();
    let f_c = shape.iter().sum::<Vec2>() / 4.0;
    let whole = Rect::new(Vec2::new(0.0, 0.0), Vec2::new(80.0, 50.0));
    let drones = shape
        .iter()
        .enumerate()
        .map(|(i, f)| {
            let path: Vec<Vec2> = center
                .iter()
                .map(|c| c.position() + rotation(c.heading - headings.0) * (f - f_c))
                .collect();
            DroneProblem {
                id: i as u32 + 1,
                start: path[0],
                goal: path[last],
                corridors: vec![whole; samples],
                path,
            }
        })
        .collect();
    FormationProblem {
        dt: 0.2,
        a_max: 3.0,
        r_safe: 0.4,
        flight_margin: 0.0,
        weights: Weights::default(),
        shape,
        start_heading: headings.0,
        center,
        drones,
        obstacles: None,
    }
}

fn horizon_scaling(c: &mut Criterion) {
    let mut group = c.benchmark_group("optimize_horizon");
    group.sample_size(10);
    for l in [100usize, 200, 400, 800] {
        let problem = open_field(l + 1);
        group.bench_with_input(BenchmarkId::from_parameter(l), &problem, |b, p| {
            b.iter(|| optimize(black_box(p), &OptimizeSettings::default()).unwrap())
        });
    }
    group.finish();
}

/// swarm16's optimization stage (the search done once) on one worker thread and on one per
/// core: the parallel rounds' speed-up.
fn optimize_threads(c: &mut Criterion) {
    let mut group = c.benchmark_group("optimize_threads");
    group.sample_size(10);
    let sc = scenario("swarm16");
    let Ok(result) = planner::search(&sc) else {
        eprintln!("optimize_threads: swarm16's search fails");
        return;
    };
    let problem = planner::pipeline::problem_for(&sc, &result.aligned);
    for threads in [1usize, 0] {
        let settings = OptimizeSettings {
            threads,
            ..OptimizeSettings::default()
        };
        let name = if threads == 1 {
            "swarm16/1"
        } else {
            "swarm16/all"
        };
        group.bench_function(name, |b| {
            b.iter(|| optimize(black_box(&problem), &settings).unwrap())
        });
    }
    group.finish();
}

criterion_group!(
    benches,
    whole_plan,
    whole_plan_cpu,
    horizon_scaling,
    optimize_threads
);
criterion_main!(benches);
