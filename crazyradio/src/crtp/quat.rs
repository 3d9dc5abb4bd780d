//! Orientation quaternions and the firmware's 32-bit "smallest three" compression
//! (crazyflie-firmware `quatcompress.h`, used by full-state setpoints and packed poses).
//!
//! Layout of the `u32`, high bits first: 2 bits index of the largest-magnitude component
//! (x=0, y=1, z=2, w=3), then for each other component in ascending index order a sign bit and
//! a 9-bit magnitude `round(511 · |q_k| · √2)`. The largest component is sent positive (q and
//! −q are the same rotation), so a sign bit is set when q_k's sign differs from the largest's.

use super::CrtpError;

/// A rotation as a unit quaternion, components in cflib's and the firmware's order x, y, z, w.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Quaternion {
    pub x: f64,
    pub y: f64,
    pub z: f64,
    pub w: f64,
}

impl Quaternion {
    pub const IDENTITY: Quaternion = Quaternion {
        x: 0.0,
        y: 0.0,
        z: 0.0,
        w: 1.0,
    };

    pub fn new(x: f64, y: f64, z: f64, w: f64) -> Self {
        Self { x, y, z, w }
    }

    /// The rotation by `yaw` radians about +Z.
    pub fn from_yaw(yaw: f64) -> Self {
        let (s, c) = (yaw / 2.0).sin_cos();
        Self::new(0.0, 0.0, s, c)
    }

    pub fn to_array(self) -> [f64; 4] {
        [self.x, self.y, self.z, self.w]
    }

    pub fn from_array(q: [f64; 4]) -> Self {
        Self::new(q[0], q[1], q[2], q[3])
    }

    pub fn norm(self) -> f64 {
        self.to_array().iter().map(|c| c * c).sum::<f64>().sqrt()
    }

    /// |q · p|: 1 when both are the same rotation (q and −q included).
    pub fn abs_dot(self, other: Quaternion) -> f64 {
        let (a, b) = (self.to_array(), other.to_array());
        a.iter().zip(b).map(|(a, b)| a * b).sum::<f64>().abs()
    }
}

const MAG_MASK: u32 = (1 << 9) - 1;

/// Compresses `q` as `quatcompress.h` does. Like cflib, `q` is normalized first (in f64), so
/// a slightly off-unit quaternion from a mocap system encodes the rotation it means.
///
/// Ties for the largest magnitude go to the lowest index, as in the firmware's strict `>`.
pub fn compress(q: Quaternion) -> Result<u32, CrtpError> {
    let c = q.to_array();
    if c.iter().any(|v| !v.is_finite()) {
        return Err(CrtpError::NotFinite {
            field: "quaternion",
        });
    }
    let norm = q.norm();
    if !(norm > 1e-9 && norm.is_finite()) {
        return Err(CrtpError::ZeroQuaternion);
    }
    let n = c.map(|v| v / norm);
    let mut largest = 0;
    for i in 1..4 {
        if n[i].abs() > n[largest].abs() {
            largest = i;
        }
    }
    let negate = n[largest] < 0.0;
    // Computed as cflib does (1/√2 as 1/sqrt(2) in f64), so vectors match bit for bit.
    let sqrt1_2 = 1.0 / 2f64.sqrt();
    let mut comp = largest as u32;
    for (i, &v) in n.iter().enumerate() {
        if i != largest {
            let negbit = u32::from((v < 0.0) ^ negate);
            // The second-largest component is at most 1/√2, so the magnitude fits 9 bits;
            // the clamp only guards against rounding right at that bound.
            let mag = ((f64::from(MAG_MASK) * (v.abs() / sqrt1_2) + 0.5) as u32).min(MAG_MASK);
            comp = (comp << 10) | (negbit << 9) | mag;
        }
    }
    Ok(comp)
}

/// Decompresses as `quatdecompress` does: rebuild the three small components, then the
/// largest as √(1 − Σ squares), positive. A code whose three components already exceed unit
/// length (which no unit quaternion compresses to) is an error rather than a NaN.
pub fn decompress(comp: u32) -> Result<Quaternion, CrtpError> {
    let largest = (comp >> 30) as usize;
    let mut rest = comp;
    let mut q = [0.0f64; 4];
    let mut sum_squares = 0.0;
    for i in (0..4).rev() {
        if i != largest {
            let mag = rest & MAG_MASK;
            let negbit = (rest >> 9) & 1;
            rest >>= 10;
            let v = std::f64::consts::FRAC_1_SQRT_2 * f64::from(mag) / f64::from(MAG_MASK);
            q[i] = if negbit == 1 { -v } else { v };
            sum_squares += q[i] * q[i];
        }
    }
    if sum_squares > 1.0 {
        return Err(CrtpError::BadCompressedQuaternion(comp));
    }
    q[largest] = (1.0 - sum_squares).sqrt();
    Ok(Quaternion::from_array(q))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn identity_compresses_to_index_three_and_zeros() {
        // w is the largest (index 3 in the top bits), the rest are zero.
        assert_eq!(compress(Quaternion::IDENTITY).unwrap(), 3 << 30);
        assert_eq!(decompress(3 << 30).unwrap(), Quaternion::IDENTITY);
    }

    #[test]
    fn hand_worked_example() {
        // 90° about z: (0, 0, √½, √½). z and w tie; the strict `>` keeps the first, z (2).
        let h = std::f64::consts::FRAC_1_SQRT_2;
        let comp = compress(Quaternion::new(0.0, 0.0, h, h)).unwrap();
        // x: 0, y: 0, w: +511 → 2 << 30 | 0 << 20 | 0 << 10 | 511
        assert_eq!(comp, (2 << 30) | 511);
        let back = decompress(comp).unwrap();
        assert!((back.z - h).abs() < 1e-9 && (back.w - h).abs() < 1e-9);
        // −q is the same rotation. As in the firmware, its zero components get the sign bit
        // (0 < 0 is false, XOR the negated largest), which decodes to −0: the same rotation.
        let neg = compress(Quaternion::new(0.0, 0.0, -h, -h)).unwrap();
        assert_eq!(neg, comp | (1 << 29) | (1 << 19));
        assert_eq!(decompress(neg).unwrap(), back);
    }

    #[test]
    fn rejects_zero_nan_and_impossible_codes() {
        assert_eq!(
            compress(Quaternion::new(0.0, 0.0, 0.0, 0.0)),
            Err(CrtpError::ZeroQuaternion)
        );
        assert!(matches!(
            compress(Quaternion::new(f64::NAN, 0.0, 0.0, 1.0)),
            Err(CrtpError::NotFinite { .. })
        ));
        // Three components of magnitude 511 are each 1/√2: squares sum to 1.5.
        let code = (3 << 30) | (511 << 20) | (511 << 10) | 511;
        assert_eq!(
            decompress(code),
            Err(CrtpError::BadCompressedQuaternion(code))
        );
    }
}
