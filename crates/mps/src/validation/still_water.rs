//! Still water in a tank: hydrostatic bottom pressure, a flat surface, no particle lost.

use serde::{Deserialize, Serialize};

use super::mean_std;
use crate::error::{MpsError, Result};
use crate::flume::gauges::strip_elevations;
use crate::params::{CheckedParams, SolverParams, check_range};
use crate::particles::{ParticleKind, Particles};
use crate::scenario::Scenario;
use crate::simulation::{RunStats, Simulation};

/// The still-water case. Lengths in m, times in s.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct StillWaterCase {
    /// Tank width between the wall surfaces (m). Default 0.8.
    pub width: f64,
    /// Water depth h above the bottom wall (m). Default 0.2.
    pub depth: f64,
    /// Simulated time (s). Default 3.0.
    pub end_time: f64,
    /// Samples are taken from this time on, after the start-up transient (s). Default 1.0.
    pub sample_after: f64,
    /// Width of the strips of the surface gauge (m). Default 0.1.
    pub surface_strip_width: f64,
}

impl Default for StillWaterCase {
    fn default() -> Self {
        Self {
            width: 0.8,
            depth: 0.2,
            end_time: 3.0,
            sample_after: 1.0,
            surface_strip_width: 0.1,
        }
    }
}

/// What the still-water case measured.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StillWaterReport {
    /// Time-mean pressure of the bottom gauge (Pa): the bottom wall particles of the middle quarter.
    pub bottom_pressure_mean: f64,
    /// Standard deviation over time of the bottom gauge pressure (Pa).
    pub bottom_pressure_std: f64,
    /// Standard deviation over time of the single wall particle at the bottom centre (Pa).
    pub bottom_pressure_point_std: f64,
    /// ρ g h (Pa).
    pub hydrostatic_pressure: f64,
    /// (mean − ρgh) / ρgh.
    pub bottom_pressure_relative_error: f64,
    /// Largest deviation of the surface elevation from h over the run (m). The elevation at a gauge x_g
    /// is the water area of the strip |x − x_g| < w/2 over its width w = `surface_strip_width` (fluid
    /// particles × l0² / w), the smoother of the two gauges of DESIGN §3.2; gauges stand every w from
    /// the centre of the tank out to the walls.
    pub surface_max_deviation: f64,
    /// The same as a multiple of l0.
    pub surface_max_deviation_over_l0: f64,
    /// Largest distance of any column's top particle (columns one l0 wide) from h over the run (m):
    /// the coarse gauge, which also sees single particles jittering at the surface.
    pub surface_top_particle_max_deviation: f64,
    /// Fluid particles at the start.
    pub fluid_initial: usize,
    /// Fluid particles in the domain at the end.
    pub fluid_final: usize,
    /// Fluid particles that left the domain.
    pub particles_lost: usize,
    /// Solver counters.
    pub stats: RunStats,
    /// Wall time of the run (s).
    pub wall_seconds: f64,
}

impl StillWaterCase {
    /// Checks the case's own fields.
    pub fn validate(&self) -> Result<()> {
        check_range("width", self.width, 0.0, 100.0, true)?;
        check_range("depth", self.depth, 0.0, 10.0, true)?;
        check_range("end_time", self.end_time, 0.0, 1000.0, true)?;
        check_range("sample_after", self.sample_after, 0.0, 1000.0, false)?;
        check_range(
            "surface_strip_width",
            self.surface_strip_width,
            0.0,
            100.0,
            true,
        )?;
        // The bounds that join two fields name the one the command line sets, and the other.
        if self.end_time <= self.sample_after {
            return Err(MpsError::parameter(
                "end_time",
                format!(
                    "must be greater than sample_after = {} s, where the time means start; got {}",
                    self.sample_after, self.end_time
                ),
            ));
        }
        if self.width < self.surface_strip_width {
            return Err(MpsError::parameter(
                "width",
                format!(
                    "must be at least surface_strip_width = {} m, the surface gauges' strip; got {}",
                    self.surface_strip_width, self.width
                ),
            ));
        }
        Ok(())
    }

    /// Tank of the case: walls at x = 0 and x = width, bottom at y = 0, walls 2 h high; water on the
    /// lattice points of (0, width) × (0, h].
    pub fn scenario(&self, params: &CheckedParams) -> Result<Scenario> {
        self.validate()?;
        let l0 = params.particle_spacing;
        let columns = (self.width / l0).round() as i64;
        let rows = (self.depth / l0).round() as i64;
        // The bottom gauge spans the middle quarter of the width: four columns put a wall particle
        // in it.
        if rows < 1 || columns < 4 {
            return Err(MpsError::parameter(
                "particle_spacing",
                format!(
                    "too coarse: the tank of {} m × {} m needs at least 4 particles across (the bottom \
                     gauge spans its middle quarter) and 1 deep; l0 = {l0} m gives {columns} × {rows}",
                    self.width, self.depth
                ),
            ));
        }
        let depth = rows as f64 * l0;
        super::tank(
            params,
            columns,
            2 * rows,
            |_, y| y <= depth + 1e-9 * l0,
            2.0 * depth,
        )
    }

    /// Runs the case; `progress` is called with the simulated time after each step.
    pub fn run(
        &self,
        params: &SolverParams,
        mut progress: impl FnMut(f64),
    ) -> Result<StillWaterReport> {
        let params = &params.clone().check()?;
        let scenario = self.scenario(params)?;
        let l0 = params.particle_spacing;
        let rows = (self.depth / l0).round() as i64;
        let depth = rows as f64 * l0;
        let width = (self.width / l0).round() * l0;
        let p = &scenario.particles;
        let on_bottom =
            |i: usize, p: &Particles| p.kind[i] == ParticleKind::Wall && p.y[i].abs() < 0.5 * l0;
        let gauge: Vec<usize> = (0..p.len())
            .filter(|&i| on_bottom(i, p) && (p.x[i] - 0.5 * width).abs() <= 0.125 * width + 1e-9)
            .collect();
        let centre = *gauge
            .iter()
            .min_by(|&&a, &&b| {
                let (da, db) = ((p.x[a] - 0.5 * width).abs(), (p.x[b] - 0.5 * width).abs());
                da.total_cmp(&db).then(a.cmp(&b))
            })
            .ok_or_else(|| MpsError::InvalidScenario("no bottom wall particle".into()))?;
        let fluid_initial = p.count(ParticleKind::Fluid);
        let started = std::time::Instant::now();
        let mut sim = Simulation::new(scenario, params.clone())?;
        let (mut gauge_series, mut point_series) = (Vec::new(), Vec::new());
        let (mut surface_max_deviation, mut top_max_deviation) = (0.0f64, 0.0f64);
        let columns = (width / l0).round() as usize + 1;
        let mut tops = vec![f64::MIN; columns];
        let strip_width = self.surface_strip_width;
        let reach = ((0.5 * width - 0.5 * l0) / strip_width - 0.5)
            .floor()
            .max(0.0) as i64;
        let gauges: Vec<f64> = (-reach..=reach)
            .map(|k| 0.5 * width + k as f64 * strip_width)
            .collect();
        let mut elevations = Vec::with_capacity(gauges.len());
        sim.run_until(self.end_time, |sim| {
            let p = sim.particles();
            if sim.time() >= self.sample_after {
                let mean = gauge.iter().map(|&i| p.pressure[i]).sum::<f64>() / gauge.len() as f64;
                gauge_series.push(mean);
                point_series.push(p.pressure[centre]);
            }
            tops.fill(f64::MIN);
            for i in 0..p.len() {
                if p.kind[i] == ParticleKind::Fluid {
                    let c = ((p.x[i] / l0).round().max(0.0) as usize).min(columns - 1);
                    tops[c] = tops[c].max(p.y[i]);
                }
            }
            for &top in tops.iter().filter(|&&t| t > f64::MIN) {
                top_max_deviation = top_max_deviation.max((top - depth).abs());
            }
            strip_elevations(p, &gauges, strip_width, l0 * l0, depth, &mut elevations);
            for &eta in &elevations {
                surface_max_deviation = surface_max_deviation.max(eta.abs());
            }
            progress(sim.time());
            true
        })?;
        let (mean, std) = mean_std(&gauge_series);
        let (_, point_std) = mean_std(&point_series);
        let hydrostatic = params.density * params.gravity * depth;
        let counts = sim.particles().counts();
        Ok(StillWaterReport {
            bottom_pressure_mean: mean,
            bottom_pressure_std: std,
            bottom_pressure_point_std: point_std,
            hydrostatic_pressure: hydrostatic,
            bottom_pressure_relative_error: (mean - hydrostatic) / hydrostatic,
            surface_max_deviation,
            surface_max_deviation_over_l0: surface_max_deviation / l0,
            surface_top_particle_max_deviation: top_max_deviation,
            fluid_initial,
            fluid_final: counts.fluid,
            particles_lost: counts.outside,
            stats: sim.stats(),
            wall_seconds: started.elapsed().as_secs_f64(),
        })
    }
}
