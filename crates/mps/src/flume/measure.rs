//! [`FlumeRun::result`]: the gauges' series, the crests and the overtopped particles turned into
//! the run's H, L, C, d, B and Q, per run and per measured wave (the rules are in the flume
//! module's docs).

use super::*;

/// The circular mean, modulo `period`, of the `entries` (sorted times, s) from `from` on; `None`
/// when there are none or their phases cancel.
fn burst_phase(entries: &[f64], from: f64, period: f64) -> Option<f64> {
    let omega = 2.0 * std::f64::consts::PI / period;
    let (mut c, mut s) = (0.0, 0.0);
    for &e in &entries[entries.partition_point(|&e| e < from)..] {
        c += (omega * e).cos();
        s += (omega * e).sin();
    }
    (c.hypot(s) > 1e-9).then(|| s.atan2(c).rem_euclid(2.0 * std::f64::consts::PI) / omega)
}

/// The window start within half a `period` of `nominal` that puts `phase` (mod `period`) in the
/// middle of the window.
fn centred_start(nominal: f64, phase: f64, period: f64) -> f64 {
    let offset = (phase - 0.5 * period - nominal).rem_euclid(period);
    nominal
        + if offset >= 0.5 * period {
            offset - period
        } else {
            offset
        }
}

impl FlumeRun {
    /// The overtopping of each measured wave period (see [`PerWave`]), with `first_crest` the
    /// first counted crest's arrival at the toe gauge and `hl` the run's H L.
    fn per_wave(&self, first_crest: Option<f64>, hl: f64) -> PerWave {
        let m = self.case.measurement;
        let t = self.period;
        let (anchor, anchor_name) = match first_crest {
            Some(arrival) => (arrival, "toe crest"),
            // A validated case has a wave, so the estimate exists.
            None => (
                self.case.first_crest_estimate().unwrap_or(0.0),
                "linear theory",
            ),
        };
        let nominal = anchor - 0.25 * t + f64::from(m.skip_waves) * t;
        let end = self.simulation.time();
        let entries: &[f64] = self.counter.as_ref().map_or(&[], |c| &c.entries);
        // Centre the windows on the overtopping: the circular mean of the entry times (mod T) of
        // the measured part, half a period from the windows' edges, so that one wave's spill is
        // not cut in two. The first window moves by less than half a period from the nominal.
        let (first, anchor_name) = match burst_phase(entries, nominal - 0.5 * t, t) {
            Some(phase) => (centred_start(nominal, phase, t), "overtopping phase"),
            None => (nominal, anchor_name),
        };
        let entered_before = |time: f64| entries.partition_point(|&e| e < time);
        let b: Vec<usize> = (0..m.waves as usize)
            .map(|k| first + k as f64 * t)
            .take_while(|start| start + t <= end + 1e-9)
            .map(|start| entered_before(start + t) - entered_before(start))
            .collect();
        let area = self.geometry_info.area_per_particle;
        let volumes: Vec<f64> = b.iter().map(|&n| n as f64 * area).collect();
        let relative: Vec<f64> = volumes.iter().map(|v| v / hl).collect();
        PerWave {
            waves_requested: m.waves,
            skip_waves: m.skip_waves,
            waves: b.len(),
            period: t,
            first_window_start: first,
            anchor: anchor_name.to_string(),
            b,
            q: Spread::of(&volumes),
            q_over_hl: Spread::of(&relative),
            volumes,
        }
    }

    /// Measures the run so far (B, d, Q, H, L, C and the rest).
    pub fn result(&self) -> FlumeResult {
        let case = &self.case;
        let params = &case.solver.params;
        let (l0, h, g) = (params.particle_spacing, case.flume.depth, params.gravity);
        let (a, t) = (self.amplitude, self.period);
        let l_linear = wavemaker::linear_wavelength(t, h, g);
        let c_linear = l_linear / t;
        let h_piston = wavemaker::piston_wave_height(a, t, h, g);
        let rule = CrestRule::for_wave(t, h_piston, h, l0, (g, c_linear, SAMPLE_INTERVAL));
        let c_max = fastest_wave(t, h, g);
        let reflector = reflector(case);
        let time = &self.series.time;
        let ramp_end = case.wave.ramp_periods * t;
        let c_group = wavemaker::linear_group_velocity(t, h, g);
        let (all, early): (Vec<_>, Vec<_>) = self
            .gauges
            .iter()
            .zip(&self.series.strip)
            .map(|(gauge, strip)| rule.crests(time, strip, gauge.x))
            .unzip();
        let toe_x = self.gauges[2].x;
        let first_at_toe = all[2].first().map(|c| (c.arrival, toe_x));
        let mut reports = Vec::new();
        for (k, ((gauge, all), early_crests)) in self.gauges.iter().zip(all).zip(early).enumerate()
        {
            let window_end = match first_at_toe {
                _ if k == 2 => f64::INFINITY,
                Some((t_toe, x_toe)) => t_toe + (2.0 * reflector - x_toe - gauge.x) / c_max,
                None => (2.0 * reflector - gauge.x) / c_max,
            };
            reports.push(GaugeReport {
                name: gauge.name.to_string(),
                x: gauge.x,
                window_end: window_end.min(case.solver.end_time),
                crests: all.into_iter().filter(|c| c.time <= window_end).collect(),
                early_crests,
                harmonic: if k < 2 {
                    // From the arrival of the first full (post-ramp) wave, whose front travels
                    // at the group velocity, to the end of the gauge's window.
                    let from = ramp_end + gauge.x / c_group;
                    let to = window_end.min(case.solver.end_time);
                    harmonic_fit(time, &self.series.strip[k], t, from, to)
                } else {
                    None
                },
            });
        }
        // H from the wave gauges' crests with a trough before them.
        let mut heights: Vec<(f64, bool)> = Vec::new();
        for report in reports.iter().take(2) {
            for c in report.crests.iter().filter(|c| c.has_trough) {
                let ramped = c.trough_time - report.x / c_linear >= ramp_end;
                heights.push((c.elevation - c.trough_before, ramped));
            }
        }
        let full: Vec<f64> = heights.iter().filter(|h| h.1).map(|h| h.0).collect();
        let used: Vec<f64> = if full.is_empty() {
            heights.iter().map(|h| h.0).collect()
        } else {
            full
        };
        let h_measured = !used.is_empty();
        let wave_h = if h_measured {
            used.iter().sum::<f64>() / used.len() as f64
        } else {
            h_piston
        };
        let fits: Vec<_> = reports.iter().filter_map(|r| r.harmonic).collect();
        let mean_of = |f: fn(&gauges::HarmonicFit) -> f64| {
            (!fits.is_empty()).then(|| fits.iter().map(f).sum::<f64>() / fits.len() as f64)
        };
        let h_harmonic = mean_of(|f| f.height);
        let harmonic_residual_rms = mean_of(|f| f.residual_rms);
        // C from the crests' travel between g1 and g2, at plausible speeds only.
        let measured = crest_celerity(
            &reports[0].crests,
            &reports[1].crests,
            reports[1].x - reports[0].x,
            (0.5 * c_linear, c_max),
        );
        let c_measured = measured.is_some();
        let celerity = measured.unwrap_or(c_linear);
        let wave_l = celerity * t;
        let toe = &reports[2];
        let d = toe.crests.len();
        let b = self.counter.as_ref().map_or(0, |c| c.count());
        let area = self.geometry_info.area_per_particle;
        let hl = wave_h * wave_l;
        let q_of = |b: usize, d: usize| {
            if b > 0 && d > 0 {
                let q = b as f64 / d as f64 * area;
                (q, q / hl)
            } else {
                (0.0, 0.0)
            }
        };
        let (q, q_over_hl) = q_of(b, d);
        let per_wave = case
            .measurement
            .is_on()
            .then(|| self.per_wave(toe.crests.first().map(|c| c.arrival), hl));
        let single_window = per_wave
            .as_ref()
            .map(|_| SingleWindow { b, d, q, q_over_hl });
        // With waves measured one by one, the headline figures are theirs.
        let (b, d, q, q_over_hl) = match &per_wave {
            Some(w) => {
                let (b, d) = (w.b.iter().sum(), w.waves);
                let (q, q_over_hl) = q_of(b, d);
                (b, d, q, q_over_hl)
            }
            None => (b, d, q, q_over_hl),
        };
        let b_series = {
            let bs = self.b_series();
            let mut out: Vec<[f64; 2]> = Vec::new();
            let mut last = 0usize;
            for (k, &count) in bs.iter().enumerate() {
                if count != last {
                    out.push([time[k], count as f64]);
                    last = count;
                }
            }
            out
        };
        let stats = self.simulation.stats();
        let particles = self.simulation.particles();
        let left = particles.count(ParticleKind::Outside);
        let total = particles.len();
        let bw = &case.breakwater;
        FlumeResult {
            overtopping: Overtopping {
                b,
                d,
                q,
                q_over_hl,
                area_per_particle: area,
                quantum_q_over_hl: l0 * l0 / hl,
                overtopped: b > 0,
                waves_hit: d > 0,
                b_series,
                crest_times: toe.crests.iter().map(|c| c.arrival).collect(),
                per_wave,
                single_window,
            },
            waves: Waves {
                h: wave_h,
                l: wave_l,
                c: celerity,
                t,
                amplitude: a,
                l_linear,
                h_piston_theory: h_piston,
                steepness: wave_h / wave_l,
                h_measured,
                c_measured,
                heights: used,
                h_harmonic,
                harmonic_residual_rms,
                strip_width: 5.0 * l0,
                crest_threshold: rule.threshold,
                gauges: reports,
                absorption: self.absorber.as_ref().map(|a| AbsorptionReport {
                    gain: a.gain(),
                    calibration: a.calibration(),
                    largest_correction: a.largest_correction(),
                }),
            },
            structure: Structure {
                kind: bw.kind.as_str().to_string(),
                tan_theta: if bw.kind == BreakwaterKind::None {
                    0.0
                } else {
                    bw.tan_theta()
                },
                slope_length: bw.slope_length,
                toe_depth: bw.toe_depth,
                crest_height: bw.crest_height,
                toe_x: case.flume.breakwater_x,
                reservoir: self.geometry_info.reservoir,
            },
            particles: ParticleReport {
                fluid: self.geometry_info.fluid,
                wall: self.geometry_info.wall,
                dummy: self.geometry_info.dummy,
                left_domain: left,
                departures: self.simulation.departures().to_vec(),
                total,
            },
            run: RunReport {
                end_time: self.simulation.time(),
                steps: stats.steps,
                dt_min: if stats.steps > 0 { stats.dt_min } else { 0.0 },
                dt_max: stats.dt_max,
                max_courant: stats.max_courant,
                redone_steps: stats.redone_steps,
                wall_seconds: self.wall_seconds,
                particle_steps_per_second: total as f64 * stats.steps as f64
                    / self.wall_seconds.max(1e-9),
                ppe_iterations_per_step: stats.ppe_iterations as f64 / (stats.steps.max(1)) as f64,
                stage_seconds: stats.stage_seconds,
                threads: rayon::current_num_threads(),
                solver_version: crate::SOLVER_VERSION.to_string(),
            },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_overtopping_phase_is_a_circular_mean() {
        let t = 3.0;
        // Bursts around 1.0 s into each period, and around the wrap (2.9 and 0.1 s).
        let around_one = [1.9, 2.0, 2.1, 4.8, 5.0, 5.2, 7.95, 8.05];
        assert!((burst_phase(&around_one, 0.0, t).unwrap() - 2.0).abs() < 0.02);
        let wrapping = [2.9, 3.1, 5.9, 6.1];
        let phase = burst_phase(&wrapping, 0.0, t).unwrap();
        assert!(phase < 1e-9 || (t - phase) < 1e-9, "{phase}");
        // Entries before `from` do not count; none, or cancelling ones, give no phase.
        assert!((burst_phase(&[0.5, 4.0, 7.0], 1.0, t).unwrap() - 1.0).abs() < 1e-9);
        assert_eq!(burst_phase(&[], 0.0, t), None);
        assert_eq!(burst_phase(&[0.0, 1.5], 0.0, t), None);
    }

    #[test]
    fn windows_are_centred_on_the_phase_within_half_a_period() {
        let t = 3.0;
        for (nominal, phase) in [
            (4.95, 2.0),
            (4.95, 0.2),
            (4.95, 2.9),
            (10.0, 1.0),
            (1.0, 2.5),
        ] {
            let start = centred_start(nominal, phase, t);
            assert!(
                (start - nominal).abs() <= 0.5 * t + 1e-12,
                "{nominal} {phase}: {start}"
            );
            let middle = (start + 0.5 * t).rem_euclid(t);
            let gap = (middle - phase).abs();
            assert!(gap < 1e-9 || (t - gap) < 1e-9, "{nominal} {phase}: {start}");
        }
    }
}
