//! The piston wave maker and the linear wave theory it is compared with.

use std::f64::consts::PI;

use crate::scenario::BoundaryMotion;

/// A piston paddle: x_p(t) = A r(t) sin(2πt/T) with the ramp r(t) = ½(1 − cos(π t / t_r)) for
/// t < t_r = `ramp_periods` · T and 1 afterwards. The cosine ramp is smooth, so the paddle starts from
/// rest without a jump in velocity; the velocity is the exact derivative of the displacement.
/// With `periods` = N the train is finite: r ramps down the same way over the last t_r before
/// t = N T, and the paddle rests at x = 0 from then on.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PistonWaveMaker {
    /// Paddle amplitude A (m): half the stroke.
    pub amplitude: f64,
    /// Period T (s).
    pub period: f64,
    /// Ramp length in periods (0 for none).
    pub ramp_periods: f64,
    /// Periods the paddle moves for in all, its ramps included (at least twice `ramp_periods`);
    /// `None`: it runs on.
    pub periods: Option<f64>,
}

impl PistonWaveMaker {
    /// Ramp factor r(t) and its time derivative.
    pub fn ramp(&self, t: f64) -> (f64, f64) {
        let t_ramp = self.ramp_periods * self.period;
        if let Some(n) = self.periods {
            let stop = n * self.period;
            if t >= stop {
                return (0.0, 0.0);
            }
            let down = stop - t_ramp;
            if t > down {
                let phase = PI * (t - down) / t_ramp;
                return (0.5 * (1.0 + phase.cos()), -0.5 * PI / t_ramp * phase.sin());
            }
        }
        if t >= t_ramp.max(0.0) {
            return (1.0, 0.0);
        }
        if t <= 0.0 {
            return (0.0, 0.0);
        }
        let phase = PI * t / t_ramp;
        (0.5 * (1.0 - phase.cos()), 0.5 * PI / t_ramp * phase.sin())
    }

    /// Paddle position x_p(t) (m).
    pub fn position(&self, t: f64) -> f64 {
        let omega = 2.0 * PI / self.period;
        self.amplitude * self.ramp(t).0 * (omega * t).sin()
    }

    /// Paddle velocity dx_p/dt (m/s).
    pub fn speed(&self, t: f64) -> f64 {
        let omega = 2.0 * PI / self.period;
        let (r, dr) = self.ramp(t);
        self.amplitude * (dr * (omega * t).sin() + r * omega * (omega * t).cos())
    }
}

impl BoundaryMotion for PistonWaveMaker {
    fn displacement(&self, t: f64) -> [f64; 2] {
        [self.position(t), 0.0]
    }

    fn velocity(&self, t: f64) -> [f64; 2] {
        [self.speed(t), 0.0]
    }
}

/// Wave number k (1/m) of linear theory, ω² = g k tanh(k h), by Newton's method from the
/// shallow/deep-water blend of Eckart.
pub fn linear_wavenumber(period: f64, depth: f64, gravity: f64) -> f64 {
    let omega = 2.0 * PI / period;
    let k0 = omega * omega / gravity;
    // Eckart (1952): within 5 % everywhere, so Newton converges in a few steps.
    let mut k = k0 / (k0 * depth).tanh().sqrt();
    for _ in 0..50 {
        let th = (k * depth).tanh();
        let f = gravity * k * th - omega * omega;
        let df = gravity * (th + k * depth * (1.0 - th * th));
        let dk = f / df;
        k -= dk;
        if dk.abs() < 1e-14 * k {
            break;
        }
    }
    k
}

/// Wavelength L (m) of linear theory.
pub fn linear_wavelength(period: f64, depth: f64, gravity: f64) -> f64 {
    2.0 * PI / linear_wavenumber(period, depth, gravity)
}

/// Group velocity c_g (m/s) of linear theory, c_g = (c / 2)(1 + 2kh / sinh 2kh): the speed at
/// which a wave train's front and energy travel.
pub fn linear_group_velocity(period: f64, depth: f64, gravity: f64) -> f64 {
    let k = linear_wavenumber(period, depth, gravity);
    let c = 2.0 * PI / period / k;
    let kh2 = 2.0 * k * depth;
    0.5 * c * (1.0 + kh2 / kh2.sinh())
}

/// The complete elliptic integrals K(m) and E(m) of parameter m ∈ [0, 1), by the arithmetic-geometric
/// mean (Abramowitz & Stegun 17.6).
pub fn elliptic_k_e(m: f64) -> (f64, f64) {
    let (mut a, mut b) = (1.0f64, (1.0 - m).sqrt());
    let (mut sum, mut power) = (0.5 * m, 0.5);
    for _ in 0..64 {
        if (a - b).abs() <= 1e-15 * a {
            break;
        }
        let c = 0.5 * (a - b);
        (a, b) = (0.5 * (a + b), (a * b).sqrt());
        power *= 2.0;
        sum += power * c * c;
    }
    let k = std::f64::consts::FRAC_PI_2 / a;
    (k, k * (1.0 - sum))
}

/// A cnoidal wave of first order (Korteweg & de Vries 1895, in the form of Wiegel 1960):
/// L = K(m) √(16 m h³ / (3 H)), c = √(g h) [1 + H/(m h) (1 − m/2 − 3E/(2K))], with the parameter m
/// that gives L / c = T (bisection). Returns (c m/s, L m, m); `None` for H or h not positive.
/// The theory of the study's steep, long waves in shallow water (Ursell number H L² / h³ ≳ 26).
pub fn cnoidal_wave(height: f64, depth: f64, period: f64, gravity: f64) -> Option<(f64, f64, f64)> {
    if !(height > 0.0 && depth > 0.0 && period > 0.0) {
        return None;
    }
    let wave = |m: f64| {
        let (k, e) = elliptic_k_e(m);
        let length = k * (16.0 * m * depth.powi(3) / (3.0 * height)).sqrt();
        let c =
            (gravity * depth).sqrt() * (1.0 + height / (m * depth) * (1.0 - 0.5 * m - 1.5 * e / k));
        (length, c)
    };
    // L / c grows with m from 0 to infinity over (0, 1).
    let (mut lo, mut hi) = (1e-9, 1.0 - 1e-15);
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        let (length, c) = wave(mid);
        if c > 0.0 && length / c > period {
            hi = mid;
        } else {
            lo = mid;
        }
    }
    let m = 0.5 * (lo + hi);
    let (length, c) = wave(m);
    (c > 0.0).then_some((c, length, m))
}

/// Wave height H (m) of linear piston wave-maker theory (Biesel 1951): H / S = 2 (cosh 2kh − 1) /
/// (sinh 2kh + 2kh) with the stroke S = 2A.
pub fn piston_wave_height(amplitude: f64, period: f64, depth: f64, gravity: f64) -> f64 {
    let kh2 = 2.0 * linear_wavenumber(period, depth, gravity) * depth;
    2.0 * amplitude * 2.0 * (kh2.cosh() - 1.0) / (kh2.sinh() + kh2)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn elliptic_integrals_and_the_cnoidal_wave() {
        // A&S table 17.1: K(0.5) = 1.854075, E(0.5) = 1.350644; K(0) = E(0) = π/2.
        let (k, e) = elliptic_k_e(0.5);
        assert!((k - 1.854_074_677).abs() < 1e-8 && (e - 1.350_643_881).abs() < 1e-8);
        let (k, e) = elliptic_k_e(0.0);
        assert!((k - PI / 2.0).abs() < 1e-14 && (e - PI / 2.0).abs() < 1e-14);
        // The study's case 8 as the flume measures it (H = 67.6 mm mean over 1–4.5 m, T = 3 s):
        // L / c = T, and the Ursell number H L² / h³ is 16 m K² / 3.
        let (g, h, big_h, t) = (9.81, 0.2, 0.0676, 3.0);
        let (c, length, m) = cnoidal_wave(big_h, h, t, g).unwrap();
        assert!((length / c - t).abs() < 1e-9, "{c} {length}");
        let (k, _) = elliptic_k_e(m);
        let ursell = big_h * length * length / h.powi(3);
        assert!((ursell - 16.0 * m * k * k / 3.0).abs() < 1e-6 * ursell);
        assert!((c - 1.513).abs() < 0.001, "{c}");
        // A long wave tends to the solitary wave, c → √(g h) (1 + H / 2h), from below and slowly
        // (the term 3E / 2K falls as 1 / ln(1 − m)).
        let solitary = (g * h).sqrt() * (1.0 + 0.02 / (2.0 * h));
        let (c5, _, _) = cnoidal_wave(0.02, h, 5.0, g).unwrap();
        let (c8, _, m) = cnoidal_wave(0.02, h, 8.0, g).unwrap();
        assert!(m > 0.999 && m < 1.0 - 1e-12, "{m}");
        assert!(
            c5 < c8 && c8 < solitary && 1.0 - c8 / solitary < 0.02,
            "{c5} {c8} {solitary}"
        );
    }

    #[test]
    fn group_velocity_between_its_limits() {
        // Shallow water (T = 10 s in 0.2 m): c_g → c → √(g h); deep water: c_g → c / 2.
        let (g, h) = (9.81, 0.2);
        let shallow = linear_group_velocity(10.0, h, g);
        assert!((shallow / (g * h).sqrt() - 1.0).abs() < 0.01, "{shallow}");
        let deep = linear_group_velocity(0.3, h, g);
        let c = linear_wavelength(0.3, h, g) / 0.3;
        assert!((deep / c - 0.5).abs() < 1e-3, "{deep} {c}");
    }

    #[test]
    fn velocity_is_the_derivative_of_the_displacement() {
        let paddle = PistonWaveMaker {
            amplitude: 0.2,
            period: 3.0,
            ramp_periods: 1.0,
            periods: None,
        };
        for i in 0..200 {
            let t = i as f64 * 0.037;
            let h = 1e-6;
            let numeric = (paddle.position(t + h) - paddle.position(t - h)) / (2.0 * h);
            assert!(
                (numeric - paddle.speed(t)).abs() < 1e-7,
                "t = {t}: {numeric} vs {}",
                paddle.speed(t)
            );
        }
    }

    #[test]
    fn ramp_starts_at_rest_and_reaches_full_amplitude() {
        let paddle = PistonWaveMaker {
            amplitude: 0.1,
            period: 2.0,
            ramp_periods: 1.0,
            periods: None,
        };
        assert_eq!(paddle.position(0.0), 0.0);
        assert_eq!(paddle.speed(0.0), 0.0);
        assert_eq!(paddle.ramp(-1.0), (0.0, 0.0));
        assert!((paddle.ramp(1.0).0 - 0.5).abs() < 1e-15);
        // After the ramp the motion is the plain sine: crest of x_p at t = T (1 + 1/4).
        assert!((paddle.position(2.5) - 0.1).abs() < 1e-12);
        assert!((paddle.speed(2.5)).abs() < 1e-12);
        let unramped = PistonWaveMaker {
            ramp_periods: 0.0,
            ..paddle
        };
        assert!((unramped.position(0.5) - 0.1).abs() < 1e-12);
        assert!((unramped.speed(0.0) - 0.1 * PI).abs() < 1e-12);
    }

    #[test]
    fn a_finite_train_ramps_down_and_rests_at_the_rest_position() {
        let train = PistonWaveMaker {
            amplitude: 0.1,
            period: 2.0,
            ramp_periods: 1.0,
            periods: Some(4.0),
        };
        let running = PistonWaveMaker {
            periods: None,
            ..train
        };
        // The same motion until the ramp down starts at (4 − 1) T = 6 s.
        for t in [0.3, 1.7, 2.5, 4.0, 5.9, 6.0] {
            assert_eq!(train.position(t), running.position(t), "t = {t}");
            assert_eq!(train.speed(t), running.speed(t), "t = {t}");
        }
        // Then smoothly down: the velocity is the displacement's derivative throughout, and
        // from t = N T = 8 s the paddle rests at its rest position.
        let h = 1e-6;
        for t in [6.0 + 1e-3, 6.5, 7.0, 7.5, 8.0 - 1e-3] {
            let slope = (train.position(t + h) - train.position(t - h)) / (2.0 * h);
            assert!(
                (slope - train.speed(t)).abs() < 1e-7,
                "t = {t}: {slope} {}",
                train.speed(t)
            );
        }
        assert!(train.position(7.999_999).abs() < 1e-9 && train.speed(7.999_999).abs() < 1e-6);
        for t in [8.0, 9.3, 100.0] {
            assert_eq!((train.position(t), train.speed(t)), (0.0, 0.0), "t = {t}");
        }
        assert!(train.ramp(7.0).0 > 0.49 && train.ramp(7.0).0 < 0.51);
    }

    #[test]
    fn dispersion_relation_limits() {
        let (g, h) = (9.81, 0.2);
        for period in [0.5, 1.0, 3.0, 10.0] {
            let k = linear_wavenumber(period, h, g);
            let omega = 2.0 * PI / period;
            assert!((g * k * (k * h).tanh() - omega * omega).abs() < 1e-10);
        }
        // Shallow water: L → T √(gh).
        let l = linear_wavelength(60.0, h, g);
        assert!((l / (60.0 * (g * h).sqrt()) - 1.0).abs() < 1e-3, "{l}");
        // Deep water: L → g T² / 2π.
        let l = linear_wavelength(0.3, h, g);
        assert!((l / (g * 0.09 / (2.0 * PI)) - 1.0).abs() < 1e-6, "{l}");
    }

    #[test]
    fn biesel_limits() {
        let (g, h) = (9.81, 0.2);
        // Shallow water: H/S → kh; deep water: H/S → 2.
        let (a, t) = (0.05, 60.0);
        let kh = linear_wavenumber(t, h, g) * h;
        assert!((piston_wave_height(a, t, h, g) / (2.0 * a) / kh - 1.0).abs() < 1e-3);
        let deep = piston_wave_height(a, 0.2, h, g) / (2.0 * a);
        assert!((deep - 2.0).abs() < 1e-3, "{deep}");
    }
}
