//! Active wave absorption at the piston paddle (issue 16, item 1): the paddle's motion is
//! corrected from the surface elevation measured in front of it, so that waves reflected by the
//! structure leave the flume through the paddle instead of being reflected again, and a run can
//! last many wave periods without the standing wave between paddle and structure building up.
//!
//! The method is the linear absorption of Schäffer & Klopman (2000), as in DualSPHysics' AWAS:
//! the paddle moves with its prescribed (generating) velocity U_T plus
//!
//!   ΔU(t) = −G (η_m − η_T),
//!
//! with η_m the elevation measured at the paddle and η_T the elevation the generated wave alone
//! would have there; what is left, η_m − η_T, is the wave arriving from the flume, which the
//! paddle takes in by moving with it. Here:
//! * **Gain.** G = ω / F(kh), with F = H / S Biesel's piston transfer at the wave's frequency: the
//!   velocity amplitude with which the paddle makes (or takes in) a wave of unit amplitude. It
//!   tends to Schäffer & Klopman's shallow-water gain √(g/h) as kh → 0 (7.0 1/s in 0.2 m of water;
//!   6.67 1/s at T = 2 s).
//! * **The paddle's own wave, fitted.** The gauge, a few l0 from the face, reads the paddle's
//!   near field besides Biesel's progressive wave, and the MPS paddle need not make exactly
//!   Biesel's wave. So until a reflection can first be back (2 x_r / c_max, with x_r the
//!   reflector and c_max the fastest wave of the flume's windows) the absorber only fits what the
//!   gauge reads as c + α y + β y_q ([`Calibration`]), and then takes η_T = α y + β y_q as the
//!   generated wave and G / α as the gain. In the validation case (`tests/absorption.rs`:
//!   T = 2 s, A = 0.03 m, l0 = 0.02 m) the fit gives α = 0.98 and β = 0.31 (`numerics.6`), and
//!   a fit over the running paddle's windows read its reflection as 20 % of the arriving wave;
//!   with Biesel's target alone (α = 1, β = 0), 29 %; a reflecting paddle, 107 %. Measured on a
//!   returning finite train instead, where the paddle makes nothing to tell apart
//!   (`tests/absorption.rs`, `numerics.8`), it sends back 9 ± 5 % per replicate and 3 % in
//!   their mean, against 89 % for a reflecting paddle.
//! * **Gauge.** The hat gauge of the flume ([`super::gauges::hat_elevations`]) of half-width
//!   d = [`GAUGE_OFFSET`] l0, centred d in front of the moving paddle face (its weight vanishes at
//!   the face), read after every step. η_T there is U_T(t − x_g / c) / G, the generated wave's
//!   delay to the gauge at the linear celerity c.
//! * **Timing.** What the gauge reads now reaches the paddle d / c later; ΔU uses the mean of
//!   η_m − η_T over the last 2 d / c, whose lag d / c cancels that lead.
//! * **Offsets and drift.** The mean of η_m − η_T over the last period is taken off (it holds the
//!   gauge's bias at the face and slow changes of the mean level, not waves: a period's mean of a
//!   periodic wave is zero), and the correction's displacement X_c relaxes to zero over
//!   [`DRIFT_PERIODS`] periods (ΔU −= X_c / τ). |X_c| is kept within [`STROKE_RESERVE`] paddle
//!   amplitudes, the room the flume leaves behind the paddle for it.
//!
//! Linear theory throughout: a steep wave's harmonics and set-down are taken as reflected waves
//! in part; the mean-removal and the drift relaxation keep the paddle near its stroke.

use std::collections::VecDeque;

use serde::{Deserialize, Serialize};

use super::wavemaker::{PistonWaveMaker, linear_wavenumber, piston_wave_height};
use crate::scenario::BoundaryMotion;

/// The default room for the correction (`wave.stroke_reserve`), in paddle amplitudes A: the
/// flume's floor reaches (1 + this) A behind the paddle's rest face. Taking in a returning wave
/// of the made wave's height needs one more stroke, A, and the correction's offsets and the
/// returning wave's harmonics need more: 2 from `numerics.9`, 1 before. Measured
/// (`tests/absorption.rs`, `numerics.9`, A = 0.03 m, T = 2 s, l0 = 0.02 m): once the scheme let
/// the wave come back with its full height (|R| 14–15 mm against 6–7.5 mm with `numerics.8`),
/// a reserve of one A held the correction at its bound and the paddle sent back 0.11 ± 0.04 of
/// a returning train (0.100 in the replicates' mean K); with two A it reaches at most 1.4–1.7 A
/// and sends back 0.029 ± 0.006 (0.006 in the mean K).
pub const STROKE_RESERVE: f64 = 2.0;

/// Half-width of the paddle's gauge and its distance from the face, in particle spacings.
pub const GAUGE_OFFSET: f64 = 4.0;

/// Periods over which the correction's displacement relaxes back to zero.
pub const DRIFT_PERIODS: f64 = 5.0;

/// A piston paddle that can be steered: its prescribed motion plus a correction whose velocity
/// is set between steps ([`BoundaryMotion::steer`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SteeredPaddle {
    /// The prescribed (generating) motion.
    pub wave: PistonWaveMaker,
    from: f64,
    offset: f64,
    velocity: f64,
}

impl SteeredPaddle {
    /// The paddle of `wave`, not yet corrected.
    pub fn new(wave: PistonWaveMaker) -> Self {
        Self {
            wave,
            from: 0.0,
            offset: 0.0,
            velocity: 0.0,
        }
    }

    /// The correction's displacement X_c (m) at time `t`.
    pub fn correction(&self, t: f64) -> f64 {
        self.offset + self.velocity * (t - self.from)
    }
}

impl BoundaryMotion for SteeredPaddle {
    fn displacement(&self, t: f64) -> [f64; 2] {
        [self.wave.position(t) + self.correction(t), 0.0]
    }

    fn velocity(&self, t: f64) -> [f64; 2] {
        [self.wave.speed(t) + self.velocity, 0.0]
    }

    fn steer(&mut self, t: f64, extra_velocity: [f64; 2]) {
        self.offset = self.correction(t);
        self.from = t;
        self.velocity = extra_velocity[0];
    }
}

/// What the paddle's gauge reads of the wave the paddle makes, fitted before anything can come
/// back: η ≈ c + α y + β y_q, with y = U_T(t − x_g/c) / G the elevation of Biesel's wave and
/// y_q = ω X_T(t − x_g/c) / G its quadrature (the near field in phase with the displacement).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct Calibration {
    /// α: the wave the paddle makes over Biesel's (the MPS paddle loses some of its push).
    pub in_phase: f64,
    /// β: the quadrature part over Biesel's height.
    pub quadrature: f64,
    /// The end of the fit (s): when a reflection could first be back at the paddle.
    pub until: f64,
    /// Steps in the fit.
    pub samples: usize,
    /// False when the fit was unusable (no wave yet, or α outside [0.2, 2]) and α = 1, β = 0
    /// were taken instead.
    pub fitted: bool,
}

/// The absorption controller: from the elevation in front of the paddle to its correction
/// velocity (see the module docs).
#[derive(Debug, Clone)]
pub struct Absorber {
    gain: f64,
    celerity: f64,
    omega: f64,
    gauge_offset: f64,
    smoothing: f64,
    period: f64,
    relaxation: f64,
    limit: f64,
    calibrate_until: f64,
    normal: [[f64; 3]; 3],
    rhs: [f64; 3],
    samples: usize,
    calibration: Option<Calibration>,
    /// (time s, η_m − η_T m) over the last period.
    history: VecDeque<(f64, f64)>,
    largest_correction: f64,
}

impl Absorber {
    /// The absorber of `wave`'s paddle in water of `depth` (m), at particle spacing `l0` (m),
    /// that fits what its gauge reads of the paddle's own wave until `calibrate_until` (s), the
    /// earliest return of a reflection, and keeps its correction within `reserve` paddle
    /// amplitudes ([`STROKE_RESERVE`] by default).
    pub fn new(
        wave: &PistonWaveMaker,
        depth: f64,
        gravity: f64,
        l0: f64,
        calibrate_until: f64,
        reserve: f64,
    ) -> Self {
        let (a, t) = (wave.amplitude, wave.period);
        let omega = 2.0 * std::f64::consts::PI / t;
        let transfer = piston_wave_height(a, t, depth, gravity) / (2.0 * a);
        let celerity = omega / linear_wavenumber(t, depth, gravity);
        let gauge_offset = GAUGE_OFFSET * l0;
        Self {
            gain: omega / transfer,
            celerity,
            omega,
            gauge_offset,
            smoothing: 2.0 * gauge_offset / celerity,
            period: t,
            relaxation: 1.0 / (DRIFT_PERIODS * t),
            limit: reserve * a,
            calibrate_until,
            normal: [[0.0; 3]; 3],
            rhs: [0.0; 3],
            samples: 0,
            calibration: None,
            history: VecDeque::new(),
            largest_correction: 0.0,
        }
    }

    /// The gauge's half-width and its distance in front of the paddle face (m).
    pub fn gauge_offset(&self) -> f64 {
        self.gauge_offset
    }

    /// Biesel's gain G = ω / F(kh) (1/s); the absorber steers with G / α.
    pub fn gain(&self) -> f64 {
        self.gain
    }

    /// The fit of the paddle's own wave, once made.
    pub fn calibration(&self) -> Option<Calibration> {
        self.calibration
    }

    /// The largest |X_c| (m) so far.
    pub fn largest_correction(&self) -> f64 {
        self.largest_correction
    }

    /// The correction velocity (m/s) from time `t` on, given the elevation `eta` (m) the gauge
    /// read at `gauge_x` (m) and the correction's displacement `correction` (m) so far: 0 while
    /// the paddle's own wave is being fitted.
    pub fn velocity(
        &mut self,
        wave: &PistonWaveMaker,
        t: f64,
        gauge_x: f64,
        eta: f64,
        correction: f64,
    ) -> f64 {
        self.largest_correction = self.largest_correction.max(correction.abs());
        let delayed = t - gauge_x / self.celerity;
        let basis = [
            1.0,
            wave.speed(delayed) / self.gain,
            self.omega * wave.position(delayed) / self.gain,
        ];
        if t <= self.calibrate_until {
            for r in 0..3 {
                self.rhs[r] += basis[r] * eta;
                for c in 0..3 {
                    self.normal[r][c] += basis[r] * basis[c];
                }
            }
            self.samples += 1;
            return 0.0;
        }
        let fit = *self.calibration.get_or_insert_with(|| {
            let solved = super::gauges::solve_small(self.normal, self.rhs)
                .filter(|x| (0.2..=2.0).contains(&x[1]) && x[2].is_finite());
            Calibration {
                in_phase: solved.map_or(1.0, |x| x[1]),
                quadrature: solved.map_or(0.0, |x| x[2]),
                until: self.calibrate_until,
                samples: self.samples,
                fitted: solved.is_some(),
            }
        });
        let target = fit.in_phase * basis[1] + fit.quadrature * basis[2];
        self.history.push_back((t, eta - target));
        while self
            .history
            .front()
            .is_some_and(|&(first, _)| first < t - self.period)
        {
            self.history.pop_front();
        }
        let mean = |from: f64| {
            let (sum, n) = self
                .history
                .iter()
                .rev()
                .take_while(|&&(time, _)| time > from)
                .fold((0.0, 0usize), |(s, n), &(_, e)| (s + e, n + 1));
            sum / n.max(1) as f64
        };
        let arriving = mean(t - self.smoothing) - mean(f64::NEG_INFINITY);
        let v = -self.gain / fit.in_phase * arriving - self.relaxation * correction;
        let outward =
            (correction >= self.limit && v > 0.0) || (correction <= -self.limit && v < 0.0);
        if outward { 0.0 } else { v }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn wave() -> PistonWaveMaker {
        PistonWaveMaker {
            amplitude: 0.03,
            period: 2.0,
            ramp_periods: 1.0,
            periods: None,
        }
    }

    #[test]
    fn a_steered_paddle_stays_continuous_and_adds_its_velocity() {
        let mut p = SteeredPaddle::new(wave());
        assert_eq!(p.displacement(1.3), wave().displacement(1.3));
        p.steer(1.0, [0.1, 0.0]);
        let before = p.displacement(2.0)[0];
        p.steer(2.0, [-0.3, 0.0]);
        assert!((p.displacement(2.0)[0] - before).abs() < 1e-15);
        assert!((p.correction(2.0) - 0.1).abs() < 1e-15);
        assert!((p.correction(2.5) - (0.1 - 0.15)).abs() < 1e-15);
        assert!((p.velocity(2.5)[0] - (wave().speed(2.5) - 0.3)).abs() < 1e-15);
    }

    #[test]
    fn the_gain_is_the_inverse_piston_transfer_and_the_shallow_water_limit() {
        let a = Absorber::new(&wave(), 0.2, 9.81, 0.02, 3.0, STROKE_RESERVE);
        assert!((a.gain() - 6.775).abs() < 0.001, "{}", a.gain());
        let long = PistonWaveMaker {
            period: 60.0,
            ..wave()
        };
        let shallow = Absorber::new(&long, 0.2, 9.81, 0.02, 3.0, STROKE_RESERVE).gain();
        assert!(
            (shallow / (9.81f64 / 0.2).sqrt() - 1.0).abs() < 1e-3,
            "{shallow}"
        );
    }

    #[test]
    fn the_generated_wave_alone_asks_for_no_correction() {
        // A gauge that reads 80 % of Biesel's wave, a near field and a constant bias, fitted in
        // the first 3 s, leaves the paddle alone; once it also reads an arriving wave the paddle
        // moves against that wave's elevation with the gain G / α.
        let w = wave();
        let mut quiet = Absorber::new(&w, 0.2, 9.81, 0.02, 3.0, STROKE_RESERVE);
        let mut arriving = quiet.clone();
        let (x_g, dt) = (0.08, 1e-3);
        let (c, g) = (quiet.celerity, quiet.gain);
        let omega = 2.0 * std::f64::consts::PI / w.period;
        let made = |t: f64| {
            let delayed = t - x_g / c;
            0.8 * w.speed(delayed) / g + 0.1 * omega * w.position(delayed) / g - 0.004
        };
        let (mut v_quiet, mut worst) = (0.0f64, 0.0f64);
        for k in 0..8000 {
            let t = k as f64 * dt;
            v_quiet = v_quiet.max(quiet.velocity(&w, t, x_g, made(t), 0.0).abs());
            let wave_in = if t > 3.0 {
                0.01 * (omega * t).sin()
            } else {
                0.0
            };
            let v = arriving.velocity(&w, t, x_g, made(t) + wave_in, 0.0);
            // What the paddle should take in: the arriving wave as it will be at the face.
            let at_face = 0.01 * (omega * (t - 0.5 * arriving.smoothing)).sin();
            if t > 5.0 {
                worst = worst.max((v + g / 0.8 * at_face).abs());
            }
        }
        let fit = quiet.calibration().unwrap();
        assert!(fit.fitted && fit.samples == 3001, "{fit:?}");
        assert!((fit.in_phase - 0.8).abs() < 1e-9 && (fit.quadrature - 0.1).abs() < 1e-9);
        assert!(v_quiet < 1e-9, "{v_quiet}");
        assert!(worst < 0.02 * g / 0.8 * 0.01, "{worst}");
        // The correction stops at its stroke reserve.
        let limit = STROKE_RESERVE * w.amplitude;
        // No fit (nothing read before 0 s): Biesel's wave is the target, and the gauge reads it.
        let mut held = Absorber::new(&w, 0.2, 9.81, 0.02, 0.0, STROKE_RESERVE);
        let biesel = |t: f64| w.speed(t - x_g / c) / g;
        for k in 1..3000 {
            let t = k as f64 * dt;
            held.velocity(&w, t, x_g, biesel(t), limit);
        }
        // A trough arriving would pull the paddle further out: it stays; a crest pushes it back.
        let (mut out, mut back) = (held.clone(), held);
        let (mut v_out, mut v_back) = (0.0, 0.0);
        for k in 3000..3200 {
            let t = k as f64 * dt;
            v_out = out.velocity(&w, t, x_g, biesel(t) - 0.01, limit);
            v_back = back.velocity(&w, t, x_g, biesel(t) + 0.01, limit);
        }
        assert_eq!(v_out, 0.0);
        assert!(v_back < -0.5 * g * 0.01, "{v_back}");
    }
}
