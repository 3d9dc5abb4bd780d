//! Planar geometry shared by every planner stage: points, axis-aligned rectangles, the center
//! path's poses, and the formation rotation R(η).

use nalgebra::{Matrix2, Vector2};
use serde::{Deserialize, Serialize};

/// A point or vector in the plane, metres.
pub type Vec2 = Vector2<f64>;

/// An axis-aligned rectangle; as a corridor it serializes as `[xmin, ymin, xmax, ymax]`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(from = "[f64; 4]", into = "[f64; 4]")]
pub struct Rect {
    pub min: Vec2,
    pub max: Vec2,
}

impl Rect {
    pub fn new(min: Vec2, max: Vec2) -> Self {
        Self { min, max }
    }

    /// Whether `p` lies in the closed rectangle.
    pub fn contains(&self, p: Vec2) -> bool {
        p.x >= self.min.x && p.x <= self.max.x && p.y >= self.min.y && p.y <= self.max.y
    }

    /// The intersection of two rectangles, if they share at least a point.
    pub fn intersection(&self, other: &Rect) -> Option<Rect> {
        let min = self.min.sup(&other.min);
        let max = self.max.inf(&other.max);
        (min.x <= max.x && min.y <= max.y).then_some(Rect { min, max })
    }
}

impl From<[f64; 4]> for Rect {
    fn from(r: [f64; 4]) -> Self {
        Rect::new(Vec2::new(r[0], r[1]), Vec2::new(r[2], r[3]))
    }
}

impl From<Rect> for [f64; 4] {
    fn from(r: Rect) -> Self {
        [r.min.x, r.min.y, r.max.x, r.max.y]
    }
}

/// A point of the formation center's path: position and the formation's heading ω, rad.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CenterPose {
    pub x: f64,
    pub y: f64,
    pub heading: f64,
}

impl CenterPose {
    pub fn position(&self) -> Vec2 {
        Vec2::new(self.x, self.y)
    }
}

/// The rotation R(η) = [[cos η, −sin η], [sin η, cos η]].
pub fn rotation(eta: f64) -> Matrix2<f64> {
    let (s, c) = eta.sin_cos();
    Matrix2::new(c, -s, s, c)
}
