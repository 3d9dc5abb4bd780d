//! What the flight tests share: the repository root, the lab-square plan (planned once per
//! test binary) and the lab config in `config/lab.toml`.

use std::path::Path;
use std::sync::OnceLock;

use formation_gs::flight::LabConfig;
use formation_gs::planner::plan::{Plan, plan};
use formation_gs::scenario::Scenario;

pub fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

pub fn lab_square() -> Plan {
    static PLAN: OnceLock<Plan> = OnceLock::new();
    PLAN.get_or_init(|| {
        let scenario = Scenario::load(root().join("config/scenarios/lab-square.toml")).unwrap();
        plan(&scenario).unwrap()
    })
    .clone()
}

pub fn lab() -> LabConfig {
    LabConfig::load(root().join("config/lab.toml")).unwrap()
}
