//! Where the fastest fluid particle is, which sets Δt through the Courant number: the study's
//! case 8 (reflective, l = 0.6, h' = 0.05, hc = 0.04) at a chosen spacing, run to a chosen time.
//! Prints, for every window of `window` seconds, the steps taken, the mean Δt, the fastest fluid
//! particle of the window (its speed, place, number density against the fluid's median at the
//! start, and the Courant number |u| Δt / l0), and the most fluid particles of one step faster
//! than the fastest a crest travels, √(g (h + H)) with H = 0.8 h (a wave about to break).
//! `cargo run --release -p overtop-mps --example fastest -- [spacing (m), default 0.005] [time (s), default 8] [window (s), default 0.5] [solver settings as JSON, e.g. '{"numerics": {"pressure_gradient": "minimum"}}']`

use overtop_mps::{ParticleKind, SolverParams};

mod common;

fn main() {
    let mut args = std::env::args().skip(1);
    let (spacing, time) = common::spacing_and_time(&mut args, 8.0);
    let window: f64 = args.next().map_or(0.5, |w| w.parse().expect("window (s)"));
    let mut params: SolverParams = args.next().map_or_else(SolverParams::default, |json| {
        serde_json::from_str(&json).expect("solver settings (JSON)")
    });
    params.particle_spacing = spacing;
    common::on_threads(1, || measure(params, time, window));
}

/// The fastest particle of a window.
#[derive(Default, Clone, Copy)]
struct Window {
    steps: usize,
    dt_sum: f64,
    speed: f64,
    at: [f64; 2],
    time: f64,
    dt: f64,
    density: f64,
    faster_than_crests: usize,
    /// Σ Δt that the Courant rule would give over the particles away from the free surface
    /// (n ≥ β n_median) alone, and over those with n ≥ n_median / 2 (not spray).
    dt_interior_sum: f64,
    dt_not_spray_sum: f64,
}

fn measure(params: SolverParams, time: f64, window: f64) {
    let spacing = params.particle_spacing;
    let crest_speed = (params.gravity * 1.8 * 0.2f64).sqrt();
    let case = overtop_mps::bench::flume_case_8(time, &params);
    let mut run = overtop_mps::flume::FlumeRun::new(&case.check().expect("case")).expect("flume");
    let mut windows: Vec<Window> = Vec::new();
    let (mut last, mut median) = (0.0, 0.0);
    run.run(|r| {
        let sim = r.simulation();
        let (t, p) = (sim.time(), sim.particles());
        let fluid: Vec<usize> = (0..p.len())
            .filter(|&i| p.kind[i] == ParticleKind::Fluid)
            .collect();
        if median == 0.0 {
            median = common::fluid_median_density(p);
        }
        let dt = t - last;
        last = t;
        let w = common::window_at(&mut windows, t, window);
        w.steps += 1;
        w.dt_sum += dt;
        let mut faster = 0;
        let (mut interior, mut not_spray) = (0.0f64, 0.0f64);
        for &i in &fluid {
            let speed = p.vx[i].hypot(p.vy[i]);
            faster += usize::from(speed > crest_speed);
            let n = p.number_density[i] / median;
            if n >= params.surface_beta {
                interior = interior.max(speed);
            }
            if n >= 0.5 {
                not_spray = not_spray.max(speed);
            }
            if speed > w.speed {
                *w = Window {
                    speed,
                    at: [p.x[i], p.y[i]],
                    time: t,
                    dt,
                    density: p.number_density[i] / median,
                    ..*w
                };
            }
        }
        w.faster_than_crests = w.faster_than_crests.max(faster);
        let courant_dt = |speed: f64| (params.courant * spacing / speed).min(params.dt_max);
        w.dt_interior_sum += courant_dt(interior);
        w.dt_not_spray_sum += courant_dt(not_spray);
        true
    })
    .expect("run");
    println!(
        "case 8, l0 = {spacing} m; fastest crest {crest_speed:.2} m/s; per window: steps, mean Δt, \
         the fastest fluid particle (|u|, where, when, n/n_median, Courant), most particles of one \
         step faster than the fastest crest | the steps the Courant rule would take over the \
         particles with n ≥ β n_median, and over those with n ≥ n_median / 2"
    );
    let (mut taken, mut interior, mut not_spray) = (0, 0.0, 0.0);
    for (k, w) in windows.iter().enumerate() {
        println!(
            "{:5.2}-{:5.2} s {:6} steps, Δt {:.3} ms | {:.2} m/s at ({:.3}, {:.3}) m, t = {:.3} s, \
             n {:.2}, Courant {:.2} | {} | {:.0}, {:.0}",
            k as f64 * window,
            (k + 1) as f64 * window,
            w.steps,
            1e3 * w.dt_sum / w.steps.max(1) as f64,
            w.speed,
            w.at[0],
            w.at[1],
            w.time,
            w.density,
            w.speed * w.dt / spacing,
            w.faster_than_crests,
            w.dt_sum * w.steps as f64 / w.dt_interior_sum,
            w.dt_sum * w.steps as f64 / w.dt_not_spray_sum,
        );
        taken += w.steps;
        // The window's simulated time over the mean Δt the other rule would take.
        interior += w.dt_sum * w.steps as f64 / w.dt_interior_sum;
        not_spray += w.dt_sum * w.steps as f64 / w.dt_not_spray_sum;
    }
    println!(
        "{taken} steps taken; at the Courant rule over n ≥ β n_median about {interior:.0}, over n ≥ n_median / 2 about {not_spray:.0}"
    );
}
