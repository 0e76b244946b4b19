//! Angle helpers: wrapping to (-pi, pi] and picking the equivalent target nearest to the current
//! angle (angles stay unwrapped in the plant and in predictions).

use std::f64::consts::{PI, TAU};

/// Wrap an angle to (-pi, pi].
pub fn wrap_angle(a: f64) -> f64 {
    // Angles already in range are returned bit-exact: reducing them would lose precision near 0.
    if a > -PI && a <= PI {
        return a;
    }
    let r = a.rem_euclid(TAU);
    if r > PI { r - TAU } else { r }
}

/// The representative `target + 2 pi k` nearest to `current`.
pub fn nearest_equivalent(target: f64, current: f64) -> f64 {
    let k = ((current - target) / TAU).round();
    target + TAU * k
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wrap_angle_maps_into_half_open_interval() {
        assert_eq!(wrap_angle(PI), PI);
        assert_eq!(wrap_angle(-PI), PI);
        assert_eq!(wrap_angle(0.3), 0.3);
        assert_eq!(wrap_angle(1e-20), 1e-20);
        assert!((wrap_angle(3.0 * PI) - PI).abs() < 1e-12);
        assert!((wrap_angle(1.5 * PI) + 0.5 * PI).abs() < 1e-12);
        assert!((wrap_angle(-1.5 * PI) - 0.5 * PI).abs() < 1e-12);
        assert!((wrap_angle(7.0) - (7.0 - TAU)).abs() < 1e-12);
        assert!((wrap_angle(-100.0) - (-100.0 + 32.0 * PI)).abs() < 1e-12);
        for i in -200..200 {
            let a = 0.173 * i as f64;
            let w = wrap_angle(a);
            assert!(w > -PI && w <= PI, "wrap_angle({a}) = {w}");
            let k = (a - w) / TAU;
            assert!(
                (k - k.round()).abs() < 1e-9,
                "wrap_angle({a}) = {w} not equivalent"
            );
        }
        assert!(wrap_angle(f64::NAN).is_nan());
    }

    #[test]
    fn nearest_equivalent_picks_closest_representative() {
        let goal = -0.5 * PI;
        assert!((nearest_equivalent(goal, 3.0) - 1.5 * PI).abs() < 1e-12);
        assert!((nearest_equivalent(goal, -1.0) - goal).abs() < 1e-12);
        assert!((nearest_equivalent(goal, 20.0) - (goal + 3.0 * TAU)).abs() < 1e-12);
        assert!((nearest_equivalent(0.1, -12.0) - (0.1 - 2.0 * TAU)).abs() < 1e-12);
        for i in -100..100 {
            let current = 0.37 * i as f64;
            let t = nearest_equivalent(1.0, current);
            assert!((t - current).abs() <= PI + 1e-12);
            let k = (t - 1.0) / TAU;
            assert!((k - k.round()).abs() < 1e-9);
        }
    }
}
