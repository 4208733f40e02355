//! Steering ratio: the map between steering-wheel angle (what the steering
//! angle sensor reports) and front road-wheel angle (what the model needs).
//!
//! Real racks are not linear, so the configuration gives a table of
//! `[steering_wheel_deg, road_wheel_deg]` pairs for left turns, starting at
//! `[0, 0]`; right turns mirror it. Between entries the map is linear; beyond
//! the last entry it holds the lock value.

/// A validated, strictly increasing table, in radians.
#[derive(Debug, Clone, PartialEq)]
pub struct SteeringTable {
    /// `(steering_wheel_rad, road_wheel_rad)`, first entry `(0, 0)`.
    points: Vec<(f64, f64)>,
}

/// Why a table was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SteeringTableError {
    #[error("needs at least two entries, the first being [0, 0]")]
    TooShort,
    #[error("first entry must be [0, 0]")]
    NotFromZero,
    #[error("entry {index} is not finite")]
    NotFinite { index: usize },
    #[error("entry {index} does not increase in both columns over the entry before it")]
    NotIncreasing { index: usize },
}

impl SteeringTable {
    /// Builds the table from degree pairs as written in the configuration.
    pub fn from_degrees(pairs: &[[f64; 2]]) -> Result<Self, SteeringTableError> {
        if pairs.len() < 2 {
            return Err(SteeringTableError::TooShort);
        }
        for (index, pair) in pairs.iter().enumerate() {
            if !pair[0].is_finite() || !pair[1].is_finite() {
                return Err(SteeringTableError::NotFinite { index });
            }
        }
        if pairs[0] != [0.0, 0.0] {
            return Err(SteeringTableError::NotFromZero);
        }
        for (index, w) in pairs.windows(2).enumerate() {
            if w[1][0] <= w[0][0] || w[1][1] <= w[0][1] {
                return Err(SteeringTableError::NotIncreasing { index: index + 1 });
            }
        }
        Ok(Self {
            points: pairs
                .iter()
                .map(|p| (p[0].to_radians(), p[1].to_radians()))
                .collect(),
        })
    }

    /// Largest road-wheel angle the table reaches.
    pub fn max_road_wheel_rad(&self) -> f64 {
        self.points.last().map_or(0.0, |p| p.1)
    }

    /// Largest steering-wheel angle in the table.
    pub fn max_steering_wheel_rad(&self) -> f64 {
        self.points.last().map_or(0.0, |p| p.0)
    }

    /// Road-wheel angle for a steering-wheel angle (both signed, left positive).
    pub fn road_wheel_from_steering_wheel(&self, steering_wheel_rad: f64) -> f64 {
        interpolate(&self.points, steering_wheel_rad, |p| p.0, |p| p.1)
    }

    /// Steering-wheel angle for a road-wheel angle (inverse map).
    pub fn steering_wheel_from_road_wheel(&self, road_wheel_rad: f64) -> f64 {
        interpolate(&self.points, road_wheel_rad, |p| p.1, |p| p.0)
    }
}

fn interpolate(
    points: &[(f64, f64)],
    x: f64,
    key: impl Fn(&(f64, f64)) -> f64,
    value: impl Fn(&(f64, f64)) -> f64,
) -> f64 {
    let magnitude = x.abs();
    let mut result = points.last().map_or(0.0, &value);
    for w in points.windows(2) {
        let (x0, x1) = (key(&w[0]), key(&w[1]));
        if magnitude <= x1 {
            let t = (magnitude - x0) / (x1 - x0);
            result = value(&w[0]) + t * (value(&w[1]) - value(&w[0]));
            break;
        }
    }
    result.copysign(x)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn table() -> SteeringTable {
        SteeringTable::from_degrees(&[[0.0, 0.0], [90.0, 6.0], [540.0, 36.0]])
            .unwrap_or_else(|e| panic!("{e}"))
    }

    #[test]
    fn interpolates_both_ways_and_mirrors() {
        let t = table();
        // 45 deg of wheel is half of the first segment: 3 deg.
        let rwa = t.road_wheel_from_steering_wheel(45f64.to_radians());
        assert!((rwa.to_degrees() - 3.0).abs() < 1e-12);
        // 315 deg is half-way along the second segment: 6 + 15 = 21 deg.
        let rwa = t.road_wheel_from_steering_wheel(-315f64.to_radians());
        assert!((rwa.to_degrees() + 21.0).abs() < 1e-12);
        let swa = t.steering_wheel_from_road_wheel(-21f64.to_radians());
        assert!((swa.to_degrees() + 315.0).abs() < 1e-9);
        // Beyond the table: lock.
        let rwa = t.road_wheel_from_steering_wheel(700f64.to_radians());
        assert!((rwa.to_degrees() - 36.0).abs() < 1e-12);
    }

    #[test]
    fn refuses_bad_tables() {
        assert_eq!(
            SteeringTable::from_degrees(&[[0.0, 0.0]]),
            Err(SteeringTableError::TooShort)
        );
        assert_eq!(
            SteeringTable::from_degrees(&[[1.0, 0.0], [2.0, 1.0]]),
            Err(SteeringTableError::NotFromZero)
        );
        assert_eq!(
            SteeringTable::from_degrees(&[[0.0, 0.0], [90.0, 6.0], [80.0, 7.0]]),
            Err(SteeringTableError::NotIncreasing { index: 2 })
        );
        assert_eq!(
            SteeringTable::from_degrees(&[[0.0, 0.0], [f64::NAN, 6.0]]),
            Err(SteeringTableError::NotFinite { index: 1 })
        );
    }
}
