//! Property tests of the search stage on random maps: rasterization matches the exact shapes;
//! swarm-A* paths are collision-free, 8-connected without corner cutting, and run start → goal;
//! the reallocated paths are equally long; every corridor is obstacle-free with the safe
//! distance, contains its point, and overlaps the next.

use formation_gs::planner::geometry::Vec2;
use formation_gs::planner::map::GridMap;
use formation_gs::planner::plan::{self, PlanError};
use formation_gs::scenario::{
    Circle, DroneSpec, FormationSpec, MapSpec, PlannerParams, RectObstacle, Scenario,
};
use proptest::prelude::*;

/// A random map: 24–40 m a side, a grid of 0.5 or 1 m, up to seven discs and four boxes.
fn map_spec() -> impl Strategy<Value = MapSpec> {
    (
        24.0..40.0_f64,
        24.0..40.0_f64,
        prop_oneof![Just(0.5), Just(1.0)],
    )
        .prop_flat_map(|(w, h, res)| {
            let circle = (2.0..w - 2.0, 2.0..h - 2.0, 0.5..3.5_f64).prop_map(|(x, y, r)| Circle {
                center: [x, y],
                radius: r,
            });
            let rect = (0.0..w - 2.0, 0.0..h - 2.0, 0.5..8.0_f64, 0.5..8.0_f64).prop_map(
                |(x, y, dx, dy)| RectObstacle {
                    min: [x, y],
                    max: [x + dx, y + dy],
                },
            );
            (
                proptest::collection::vec(circle, 0..7),
                proptest::collection::vec(rect, 0..4),
            )
                .prop_map(move |(circles, rects)| MapSpec {
                    width: w,
                    height: h,
                    resolution: res,
                    circles,
                    rects,
                })
        })
}

/// A scenario on a random map: a formation of two or three UAVs 1.5 m apart, its start in the
/// lower left, its goal in the upper right. Obstacles that would cover a start or goal are
/// dropped (the property is about searching, not about validation).
fn scenario() -> impl Strategy<Value = Scenario> {
    (map_spec(), 2usize..4, 0.0..std::f64::consts::TAU).prop_map(|(mut map, n, heading)| {
        let shape: Vec<[f64; 2]> = (0..n).map(|i| [1.5 * i as f64, 0.0]).collect();
        let starts: Vec<[f64; 2]> = shape.iter().map(|f| [2.0 + f[0], 2.5 + f[1]]).collect();
        let goals: Vec<[f64; 2]> = shape
            .iter()
            .map(|f| [map.width - 6.0 + f[0], map.height - 2.5 + f[1]])
            .collect();
        let keep = |p: [f64; 2], near: f64| move |o: &dyn Fn([f64; 2]) -> f64| o(p) > near;
        let ends: Vec<[f64; 2]> = starts.iter().chain(&goals).copied().collect();
        // Keep each end (and the center's ends) well clear, so the instance is about the search.
        let mut centers = vec![mean(&starts), mean(&goals)];
        centers.extend(ends);
        map.circles.retain(|c| {
            centers.iter().all(|&p| {
                keep(p, 1.5)(&|q| (q[0] - c.center[0]).hypot(q[1] - c.center[1]) - c.radius)
            })
        });
        map.rects.retain(|r| {
            centers.iter().all(|&p| {
                keep(p, 1.5)(&|q| {
                    let dx = (r.min[0] - q[0]).max(q[0] - r.max[0]).max(0.0);
                    let dy = (r.min[1] - q[1]).max(q[1] - r.max[1]).max(0.0);
                    dx.hypot(dy)
                })
            })
        });
        Scenario {
            name: "random".into(),
            map,
            formation: FormationSpec {
                shape,
                start_heading: heading,
                goal_heading: heading,
            },
            drones: starts
                .iter()
                .zip(&goals)
                .enumerate()
                .map(|(i, (s, g))| DroneSpec {
                    id: i as u32 + 1,
                    start: *s,
                    goal: *g,
                })
                .collect(),
            planner: PlannerParams {
                turning_radius: Some(1.5),
                ..PlannerParams::default()
            },
        }
    })
}

fn mean(points: &[[f64; 2]]) -> [f64; 2] {
    let n = points.len() as f64;
    [
        points.iter().map(|p| p[0]).sum::<f64>() / n,
        points.iter().map(|p| p[1]).sum::<f64>() / n,
    ]
}

fn v(p: [f64; 2]) -> Vec2 {
    Vec2::new(p[0], p[1])
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    #[test]
    fn grid_cells_are_free_exactly_when_their_centers_keep_the_inflation(spec in map_spec()) {
        let map = GridMap::new(&spec, 0.4);
        for j in 0..map.ny {
            for i in 0..map.nx {
                let c = map.cell_center((i, j));
                let exact = map.clearance(c);
                prop_assert_eq!(
                    map.is_free((i, j)),
                    map.on_map(c) && exact >= map.inflation,
                    "cell {:?} at {:?}, clearance {}", (i, j), c, exact
                );
            }
        }
    }

    #[test]
    fn searched_paths_and_corridors_keep_their_promises(s in scenario()) {
        prop_assert!(s.validate().is_ok(), "{:?}", s.validate());
        let result = match plan::search(&s) {
            Ok(r) => r,
            // Random clutter may wall the goal off; that must be a clean error, never a panic.
            Err(PlanError::Unreachable { .. } | PlanError::CenterUnreachable { .. }) => {
                return Ok(());
            }
            Err(e) => return Err(TestCaseError::fail(format!("{e}"))),
        };
        let map = &result.map;
        let d = s.planner.safe_distance;

        for (drone, path) in s.drones.iter().zip(&result.paths_search) {
            prop_assert_eq!(path[0], v(drone.start));
            prop_assert_eq!(*path.last().unwrap(), v(drone.goal));
            for w in path.windows(2) {
                let (a, b) = (map.cell_of(w[0]).unwrap(), map.cell_of(w[1]).unwrap());
                let (di, dj) = (a.0.abs_diff(b.0), a.1.abs_diff(b.1));
                prop_assert!(di <= 1 && dj <= 1 && di + dj > 0, "not one grid move: {a:?} → {b:?}");
                if di == 1 && dj == 1 {
                    // No corner cutting: both cells beside a diagonal move are usable.
                    let ends = [map.cell_of(v(drone.start)).unwrap(), map.cell_of(v(drone.goal)).unwrap()];
                    for side in [(a.0, b.1), (b.0, a.1)] {
                        prop_assert!(map.is_free(side) || ends.contains(&side), "cut corner at {side:?}");
                    }
                }
                prop_assert!(map.segment_clear(w[0], w[1], d), "segment {:?} → {:?} not clear", w[0], w[1]);
            }
        }

        let a = &result.aligned;
        let len = a.center.len();
        prop_assert!(a.paths.iter().all(|p| p.len() == len));
        prop_assert!(a.corridors.iter().all(|c| c.len() == len));
        prop_assert_eq!(a.center[0].heading, s.formation.start_heading);
        for (drone, (path, boxes)) in s.drones.iter().zip(a.paths.iter().zip(&a.corridors)) {
            prop_assert_eq!(path[0], v(drone.start));
            prop_assert_eq!(*path.last().unwrap(), v(drone.goal));
            for (k, (&q, r)) in path.iter().zip(boxes).enumerate() {
                prop_assert!(map.clearance(q) >= d, "drone {} point {k} too close", drone.id);
                prop_assert!(r.contains(q), "drone {} corridor {k} misses its point", drone.id);
                prop_assert!(map.bounds().contains(r.min) && map.bounds().contains(r.max));
                prop_assert!(
                    map.rect_clearance(r) >= d,
                    "drone {} corridor {k} {:?} only {} from an obstacle", drone.id, r, map.rect_clearance(r)
                );
                if k + 1 < len {
                    prop_assert!(r.intersection(&boxes[k + 1]).is_some(), "drone {} corridors {k}, {} disjoint", drone.id, k + 1);
                }
            }
        }
    }
}
