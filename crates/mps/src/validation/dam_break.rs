//! Collapse of a water column against a wall (Martin & Moyce 1952, n² = 2): the surge front.

use serde::{Deserialize, Serialize};

use super::{interpolate, largest_fluid_body};
use crate::error::{MpsError, Result};
use crate::params::{CheckedParams, SolverParams, check_range};
use crate::particles::{ParticleKind, Particles};
use crate::scenario::Scenario;
use crate::simulation::{RunStats, Simulation};

/// Martin & Moyce (1952), Table 2, n² = 2, as shipped in `data/martin_moyce_1952_n2.csv` (a copy of the
/// shared data): T = t √(2g/a) and Z = x_front / a.
const MARTIN_MOYCE_N2_CSV: &str = include_str!("../../data/martin_moyce_1952_n2.csv");

/// The (T, Z) points of `MARTIN_MOYCE_N2_CSV`, parsed (comment and header lines skipped).
pub fn martin_moyce_n2() -> Vec<(f64, f64)> {
    MARTIN_MOYCE_N2_CSV
        .lines()
        .filter_map(|line| {
            let (t, z) = line.split_once(',')?;
            Some((t.trim().parse().ok()?, z.trim().parse().ok()?))
        })
        .collect()
}

/// The dimensionless times T of the experimental points that the comparison uses.
pub const COMPARED_T: std::ops::RangeInclusive<f64> = 1.0..=3.0;

/// The dam-break case. Lengths in m, times in s.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DamBreakCase {
    /// Column width a (m). Default 0.146.
    pub column_width: f64,
    /// Column height (m). Default 0.292 (2a).
    pub column_height: f64,
    /// Tank width between the wall surfaces (m). Default 0.584 (4a).
    pub width: f64,
    /// Height of the tank walls (m). Default 0.584.
    pub tank_height: f64,
    /// Simulated time (s). Default 0.3 (T ≈ 3.5).
    pub end_time: f64,
    /// Interval between front samples (s). Default 0.002.
    pub sample_interval: f64,
    /// Gate-release lag: the numerical T is shifted by this before it is compared with the experiment
    /// (Z_num(T_exp − shift) against Z_exp). Default 0.175, the shift commonly used with this data.
    pub time_shift: f64,
}

impl Default for DamBreakCase {
    fn default() -> Self {
        Self {
            column_width: 0.146,
            column_height: 0.292,
            width: 0.584,
            tank_height: 0.584,
            end_time: 0.3,
            sample_interval: 0.002,
            time_shift: 0.175,
        }
    }
}

/// One sample of the surge front.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct FrontSample {
    /// Time (s).
    pub t: f64,
    /// Front position (m): the largest x of the connected body.
    pub x: f64,
    /// Dimensionless time T = t √(2g/a).
    #[serde(rename = "T")]
    pub t_star: f64,
    /// Dimensionless front Z = x / a.
    #[serde(rename = "Z")]
    pub z: f64,
}

/// One experimental point and the simulation beside it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct FrontComparison {
    /// Experimental T.
    #[serde(rename = "T")]
    pub t_star: f64,
    /// Experimental Z.
    pub z_experiment: f64,
    /// Simulated Z at T − shift.
    pub z_simulation: f64,
}

/// What the dam-break case measured.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DamBreakReport {
    /// The front series.
    pub front: Vec<FrontSample>,
    /// Comparison points, 1 ≤ T ≤ 3.
    pub comparison: Vec<FrontComparison>,
    /// Mean of |Z_sim − Z_exp| / Z_exp over the comparison points; NaN (null in JSON) when the run
    /// ends before the last of them ([`DamBreakCase::comparison_end_time`]).
    pub mean_relative_deviation: f64,
    /// The time shift used.
    pub time_shift: f64,
    /// The shift of T in [0, 1] (steps of 0.001) that minimises the mean relative deviation: the
    /// experiment's gate-release lag is not known, and this says how much of the deviation a pure
    /// time offset explains. A measurement, not the comparison: `mean_relative_deviation` uses the
    /// fixed `time_shift`. Only shifts at which the front series covers every comparison point
    /// count; NaN when none does.
    pub fitted_time_shift: f64,
    /// The mean relative deviation at `fitted_time_shift`.
    pub deviation_at_fitted_shift: f64,
    /// Fluid particles at the start.
    pub fluid_initial: usize,
    /// Fluid particles in the domain at the end.
    pub fluid_final: usize,
    /// Fluid particles that left the domain.
    pub particles_lost: usize,
    /// Particles of all kinds.
    pub particles_total: usize,
    /// Solver counters.
    pub stats: RunStats,
    /// Wall time of the run (s).
    pub wall_seconds: f64,
}

impl DamBreakCase {
    /// The simulated time (s) that `mean_relative_deviation` needs: the front series must reach the
    /// last experimental T of [`COMPARED_T`], less `time_shift`. (`gravity` in m/s².)
    pub fn comparison_end_time(&self, gravity: f64) -> f64 {
        let last = martin_moyce_n2()
            .into_iter()
            .map(|(t, _)| t)
            .filter(|t| COMPARED_T.contains(t))
            .fold(f64::NAN, f64::max);
        (last - self.time_shift) / (2.0 * gravity / self.column_width).sqrt()
    }

    /// Checks the case's own fields.
    pub fn validate(&self) -> Result<()> {
        check_range("column_width", self.column_width, 0.0, 10.0, true)?;
        check_range("column_height", self.column_height, 0.0, 10.0, true)?;
        check_range("width", self.width, self.column_width, 100.0, true)?;
        check_range("tank_height", self.tank_height, 0.0, 100.0, true)?;
        check_range("end_time", self.end_time, 0.0, 100.0, true)?;
        check_range(
            "sample_interval",
            self.sample_interval,
            0.0,
            self.end_time,
            true,
        )?;
        check_range("time_shift", self.time_shift, -10.0, 10.0, false)
    }

    /// Tank walls at x = 0, x = width, bottom at y = 0; water on the lattice points of
    /// (0, a] × (0, column height].
    pub fn scenario(&self, params: &CheckedParams) -> Result<Scenario> {
        self.validate()?;
        let l0 = params.particle_spacing;
        let eps = 1e-9 * l0;
        let columns = (self.width / l0).round() as i64;
        let wall_top = (self.tank_height / l0).round() as i64;
        if (self.column_width / l0) < 1.0 || (self.column_height / l0) < 1.0 {
            return Err(MpsError::parameter(
                "particle_spacing",
                format!(
                    "too coarse: the column of {} m × {} m holds no fluid at l0 = {l0:.5} m (l0 must not \
                     exceed the column's smaller side)",
                    self.column_width, self.column_height
                ),
            ));
        }
        super::tank(
            params,
            columns,
            wall_top,
            |x, y| x <= self.column_width + eps && y <= self.column_height + eps,
            4.0 * self.column_height,
        )
    }

    /// Runs the case; `progress` is called with the simulated time after each step.
    pub fn run(
        &self,
        params: &SolverParams,
        mut progress: impl FnMut(f64),
    ) -> Result<DamBreakReport> {
        let params = &params.clone().check()?;
        let scenario = self.scenario(params)?;
        let a = self.column_width;
        let time_scale = (2.0 * params.gravity / a).sqrt();
        let l0 = params.particle_spacing;
        let fluid_initial = scenario.particles.count(ParticleKind::Fluid);
        let particles_total = scenario.particles.len();
        let started = std::time::Instant::now();
        let mut sim = Simulation::new(scenario, params.clone())?;
        let connect = params.radius_number_density * l0;
        let front_of = |p: &Particles| {
            largest_fluid_body(p, connect)
                .iter()
                .map(|&i| p.x[i])
                .fold(f64::MIN, f64::max)
        };
        let sample = |t: f64, x: f64| FrontSample {
            t,
            x,
            t_star: t * time_scale,
            z: x / a,
        };
        let mut front = vec![sample(0.0, front_of(sim.particles()))];
        let mut next_sample = self.sample_interval;
        sim.run_until(self.end_time, |sim| {
            if sim.time() >= next_sample - 1e-12 {
                // A serial search between two steps' parallel loops.
                let x = crate::parallel::serial(|| front_of(sim.particles()));
                front.push(sample(sim.time(), x));
                next_sample += self.sample_interval;
            }
            progress(sim.time());
            true
        })?;
        let ts: Vec<f64> = front.iter().map(|s| s.t_star).collect();
        let zs: Vec<f64> = front.iter().map(|s| s.z).collect();
        let experiment = martin_moyce_n2();
        let (comparison, mean_relative_deviation) = compare(&experiment, &ts, &zs, self.time_shift);
        let (fitted_time_shift, deviation_at_fitted_shift) = (0..=1000)
            .map(|k| {
                let shift = k as f64 * 1e-3;
                (shift, compare(&experiment, &ts, &zs, shift).1)
            })
            .filter(|(_, deviation)| deviation.is_finite())
            .fold((f64::NAN, f64::INFINITY), |best, candidate| {
                if candidate.1 < best.1 {
                    candidate
                } else {
                    best
                }
            });
        let counts = sim.particles().counts();
        Ok(DamBreakReport {
            front,
            comparison,
            mean_relative_deviation,
            time_shift: self.time_shift,
            fitted_time_shift,
            deviation_at_fitted_shift,
            fluid_initial,
            fluid_final: counts.fluid,
            particles_lost: counts.outside,
            particles_total,
            stats: sim.stats(),
            wall_seconds: started.elapsed().as_secs_f64(),
        })
    }
}

/// The `experiment`'s points (T, Z) with 1 ≤ T ≤ 3 beside the simulated front (T, Z) = (`ts`, `zs`) read at
/// T − `shift`, and the mean of |Z_sim − Z_exp| / Z_exp over them. The points are those the front
/// series covers; the mean is NaN unless it covers all of them (a run that ends before the last
/// point's T − shift would otherwise be judged on its first points alone).
fn compare(
    experiment: &[(f64, f64)],
    ts: &[f64],
    zs: &[f64],
    shift: f64,
) -> (Vec<FrontComparison>, f64) {
    let comparison: Vec<FrontComparison> = experiment
        .iter()
        .filter(|(t, _)| COMPARED_T.contains(t))
        .filter_map(|&(t, z)| {
            interpolate(ts, zs, t - shift).map(|z_sim| FrontComparison {
                t_star: t,
                z_experiment: z,
                z_simulation: z_sim,
            })
        })
        .collect();
    let points = experiment
        .iter()
        .filter(|(t, _)| COMPARED_T.contains(t))
        .count();
    let deviation = if comparison.is_empty() || comparison.len() < points {
        f64::NAN
    } else {
        comparison
            .iter()
            .map(|c| (c.z_simulation - c.z_experiment).abs() / c.z_experiment)
            .sum::<f64>()
            / comparison.len() as f64
    };
    (comparison, deviation)
}

#[cfg(test)]
mod tests {
    #[test]
    fn a_front_that_lags_by_a_constant_is_found_by_the_fitted_shift() {
        // The experiment itself, delayed by 0.3 in T: deviation 0 at a shift of 0.3.
        let points = super::martin_moyce_n2();
        let ts: Vec<f64> = points.iter().map(|p| p.0 - 0.3).collect();
        let zs: Vec<f64> = points.iter().map(|p| p.1).collect();
        let (comparison, deviation) = super::compare(&points, &ts, &zs, 0.3);
        assert_eq!(comparison.len(), 11);
        assert!(deviation < 1e-12, "{deviation}");
        assert!(super::compare(&points, &ts, &zs, 0.175).1 > 0.02);
    }

    #[test]
    fn a_front_series_that_ends_early_gives_no_deviation() {
        // The experiment itself as the front, cut off at T = 2.5: the points up to there are
        // listed, but a mean over them alone would pass for the comparison over 1 ≤ T ≤ 3.
        let points = super::martin_moyce_n2();
        let (ts, zs): (Vec<f64>, Vec<f64>) = points.iter().filter(|p| p.0 <= 2.5).copied().unzip();
        let (comparison, deviation) = super::compare(&points, &ts, &zs, 0.0);
        assert!(
            !comparison.is_empty() && comparison.len() < 11,
            "{comparison:?}"
        );
        assert!(deviation.is_nan(), "{deviation}");
        let case = super::DamBreakCase::default();
        // T = 2.98 (the last point) − 0.175, at √(2g/a) = 11.59 /s.
        let needed = case.comparison_end_time(9.81);
        assert!(
            (needed - 2.805 / (2.0 * 9.81 / 0.146f64).sqrt()).abs() < 1e-12,
            "{needed}"
        );
        assert!(needed < case.end_time);
    }

    #[test]
    fn reference_table_has_all_fifteen_points() {
        let points = super::martin_moyce_n2();
        assert_eq!(points.len(), 15);
        assert_eq!(points[0], (0.41, 1.11));
        assert_eq!(points[14], (3.33, 4.11));
    }
}
