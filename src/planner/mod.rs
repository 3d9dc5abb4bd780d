//! The paper's planner (section 3): from a [`Scenario`](crate::scenario::Scenario) to a plan.
//!
//! Stages, each in its own module: grid map and obstacle inflation, Hybrid A* for the
//! formation center, swarm-A* per UAV (Algorithm 1), waypoint reallocation (Algorithm 2),
//! safe corridors (3.3), and distributed trajectory optimization (3.4).
//!
//! # Layout
//! - [`pipeline`]: the stages top to bottom — [`plan`] a scenario, or only [`search`].
//! - [`plan`]: the plan's data and errors; [`metrics`]: what it is judged by (with
//!   [`clearance`], segments' distances to obstacles).
//! - [`map`] (with its [`distance`] transform), [`hybrid_astar`], [`swarm_astar`], [`cohesion`], [`realloc`], [`corridor`]:
//!   the search half; [`formation`] and [`align`]: its hand-over to the optimizer.
//! - [`optimize`]: the QPs, the separation schemes and their diagnosis.
//! - [`reference`]: the curve a drone flies through a trajectory's samples.
//! - [`parallel`]: per-UAV work on worker threads.
//! - [`svg`], [`figures`]: drawings.

pub mod align;
pub mod clearance;
pub mod cohesion;
pub mod corridor;
pub mod distance;
pub mod figures;
pub mod formation;
pub mod geometry;
pub mod hybrid_astar;
pub mod map;
pub mod metrics;
pub mod optimize;
pub mod parallel;
pub mod pipeline;
pub mod plan;
pub mod realloc;
pub mod reference;
pub mod svg;
pub mod swarm_astar;
pub mod trajectory;

pub use pipeline::{plan, search};
pub use plan::{DronePlan, Plan, PlanError, SearchResult};
