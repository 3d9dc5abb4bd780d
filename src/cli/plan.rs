//! `formation-gs plan SCENARIO [--json FILE] [--svg FILE]`: plan a scenario, print a summary
//! (horizon, stage times, cohesion with the scenario's α2 and with plain A*), and write the
//! plan as JSON and the search stage as SVG.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context as _;

use crate::planner::cohesion;
use crate::planner::figures;
use crate::planner::plan::{self, Plan};
use crate::planner::svg;
use crate::scenario::Scenario;

/// Arguments of `plan`.
#[derive(Debug, clap::Args)]
pub struct PlanArgs {
    /// Scenario file (TOML, or JSON when it ends in .json).
    pub scenario: PathBuf,
    /// Write the plan as JSON to this file.
    #[arg(long, value_name = "FILE")]
    pub json: Option<PathBuf>,
    /// Write a drawing of the map, corridors and paths to this SVG file.
    #[arg(long, value_name = "FILE")]
    pub svg: Option<PathBuf>,
    /// Write the paper-style figures of the optimized plan into this directory:
    /// NAME-trajectories.svg (figs. 7/9) and NAME-errors.svg (figs. 8/10).
    #[arg(long, value_name = "DIR")]
    pub figures: Option<PathBuf>,
    /// Stop after the search stage (paths and corridors, no trajectory optimization).
    #[arg(long)]
    pub search_only: bool,
}

pub fn run(args: PlanArgs) -> anyhow::Result<ExitCode> {
    let scenario = Scenario::load(&args.scenario)?;
    let file = args.scenario.display().to_string();
    let result = plan::search(&scenario).with_context(|| format!("{file}: cannot plan"))?;
    let comparison = cohesion::compare(&scenario, &result)
        .with_context(|| format!("{file}: cannot run the plain-A* comparison"))?;
    let plan: Plan = if args.search_only {
        Plan::from_search(&scenario, &result)
    } else {
        plan::plan_from(&scenario, result).with_context(|| format!("{file}: cannot plan"))?
    };

    let alpha2 = scenario.planner.weights.alpha2;
    println!(
        "{}: {} drones, L = {} ({:.2} s at Δt = {} s)",
        plan.scenario,
        plan.drones.len(),
        plan.horizon(),
        plan.horizon() as f64 * plan.dt,
        plan.dt
    );
    if let Some(m) = &plan.metrics
        && let Some(from) = m.horizon_repaired_from
    {
        let reason = m.horizon_repair_reason.as_deref().unwrap_or("not recorded");
        println!("horizon repaired: the searched L = {from} was infeasible ({reason})");
    }
    let stages: Vec<String> = plan
        .timing_ms
        .iter()
        .map(|(k, v)| format!("{k} {v:.2}"))
        .collect();
    println!("timing (ms): {}", stages.join(", "));
    let n = comparison.alpha2.obstacles();
    println!(
        "cohesion (obstacles passed by every UAV on the center's side): α2 = {alpha2}: {}/{n}, α2 = 0 (plain A*): {}/{n}",
        n - comparison.alpha2.split_count(),
        n - comparison.plain.split_count(),
    );
    for (label, c) in [
        (format!("α2 = {alpha2}"), &comparison.alpha2),
        ("α2 = 0".to_owned(), &comparison.plain),
    ] {
        let names = c.split_names(scenario.map.circles.len());
        if !names.is_empty() {
            println!("  split with {label}: {}", names.join(", "));
        }
    }

    if let Some(m) = &plan.metrics {
        println!(
            "min separation {:.3} m, min obstacle clearance {:.3} m, max |a| {:.3} m/s²",
            m.min_separation, m.min_obstacle_clearance, m.max_abs_accel
        );
        for p in &m.pairs {
            println!(
                "  pair {}-{}: position error {:.4} ± {:.4} m, angle error {:.3} ± {:.3}°",
                p.i, p.j, p.pos_err_mean, p.pos_err_std, p.ang_err_mean_deg, p.ang_err_std_deg
            );
        }
    }
    if let Some(dir) = &args.figures
        && let Some((trajectories, errors)) = figures::plan_figures(&plan, &scenario)
    {
        std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
        for (suffix, svg) in [("trajectories", trajectories), ("errors", errors)] {
            let path = dir.join(format!("{}-{suffix}.svg", plan.scenario));
            std::fs::write(&path, svg)
                .with_context(|| format!("cannot write {}", path.display()))?;
            println!("wrote {}", path.display());
        }
    }
    if let Some(path) = &args.json {
        let text = serde_json::to_string_pretty(&plan).context("serializing the plan")?;
        std::fs::write(path, text + "\n")
            .with_context(|| format!("cannot write {}", path.display()))?;
        println!("wrote {}", path.display());
    }
    if let Some(path) = &args.svg {
        let caption = format!(
            "cohesion: α2 = {alpha2} keeps {}/{n} obstacles on the center's side; plain A* {}/{n}",
            n - comparison.alpha2.split_count(),
            n - comparison.plain.split_count(),
        );
        std::fs::write(path, svg::render(&plan, Some(&caption)))
            .with_context(|| format!("cannot write {}", path.display()))?;
        println!("wrote {}", path.display());
    }
    Ok(ExitCode::SUCCESS)
}
