//! Which fluid particles are kicked, and by what: the study's case 8 (reflective, l = 0.6,
//! h' = 0.05, hc = 0.04) at a chosen spacing, run to a chosen time. A particle's kick in a step
//! is the change of its velocity less gravity's, |u_new − u_old − g Δt|: what the pressure, the
//! viscosity and the collision guard gave it. Prints, for every window of `window` seconds, the
//! steps, how many kicks exceeded `threshold` m/s and what their particles had about them (a
//! free-surface flag, a wall or dummy neighbour, a pressure above 3 ρ g h, a neighbour nearer
//! than the collision distance), and the largest kick of the window with its particle's state.
//! `cargo run --release -p overtop-mps --example kicks -- [spacing (m), default 0.01] [time (s), default 8] [window (s), default 0.5] [threshold (m/s), default 0.3] [solver settings as JSON]`

use overtop_mps::{ParticleKind, SolverParams};

mod common;

fn main() {
    let mut args = std::env::args().skip(1);
    let spacing: f64 = args
        .next()
        .map_or(0.01, |s| s.parse().expect("spacing (m)"));
    let time: f64 = args.next().map_or(8.0, |t| t.parse().expect("time (s)"));
    let window: f64 = args.next().map_or(0.5, |w| w.parse().expect("window (s)"));
    let threshold: f64 = args
        .next()
        .map_or(0.3, |w| w.parse().expect("threshold (m/s)"));
    let mut params: SolverParams = args.next().map_or_else(SolverParams::default, |json| {
        serde_json::from_str(&json).expect("solver settings (JSON)")
    });
    params.particle_spacing = spacing;
    common::on_threads(1, || measure(params, time, window, threshold));
}

/// The largest kick of a window and the particle's state after it.
#[derive(Default, Clone, Copy)]
struct Kick {
    size: f64,
    time: f64,
    dt: f64,
    id: u32,
    at: [f64; 2],
    speed_before: f64,
    speed_after: f64,
    density: f64,
    pressure: f64,
    neighbour_pressure: f64,
    nearest: f64,
    surface: bool,
    wall: bool,
}

#[derive(Default, Clone, Copy)]
struct Window {
    steps: usize,
    kicks: usize,
    surface: usize,
    wall: usize,
    high_pressure: usize,
    close: usize,
    largest: Kick,
}

fn measure(params: SolverParams, time: f64, window: f64, threshold: f64) {
    let l0 = params.particle_spacing;
    let g = params.gravity;
    let collision = params.collision_distance * l0;
    let case = overtop_mps::bench::flume_case_8(time, &params);
    // ρ g h of the flume's still water.
    let pressure_scale = params.density * g * case.flume.depth;
    let mut run = overtop_mps::flume::FlumeRun::new(&case.check().expect("case")).expect("flume");
    let mut windows: Vec<Window> = Vec::new();
    let (mut last, mut median) = (0.0, 0.0);
    // Velocity of each particle (by id) after the last step.
    let mut before: Vec<[f64; 2]> = Vec::new();
    run.run(|r| {
        let sim = r.simulation();
        let (t, p) = (sim.time(), sim.particles());
        let (list, surface) = (sim.neighbours(), sim.surface());
        if before.is_empty() {
            before = vec![[0.0; 2]; p.len()];
            median = common::fluid_median_density(p);
        }
        let dt = t - last;
        last = t;
        let w = common::window_at(&mut windows, t, window);
        w.steps += 1;
        for i in 0..p.len() {
            let id = p.id[i] as usize;
            let [ux, uy] = before[id];
            before[id] = [p.vx[i], p.vy[i]];
            if p.kind[i] != ParticleKind::Fluid {
                continue;
            }
            let size = (p.vx[i] - ux).hypot(p.vy[i] - uy + g * dt);
            if size <= threshold && size <= w.largest.size {
                continue;
            }
            let neighbours = list.of(i);
            let wall = neighbours
                .iter()
                .any(|&j| matches!(p.kind[j as usize], ParticleKind::Wall | ParticleKind::Dummy));
            let neighbour_pressure = neighbours
                .iter()
                .map(|&j| p.pressure[j as usize])
                .fold(0.0, f64::max);
            let nearest = neighbours
                .iter()
                .map(|&j| (p.x[j as usize] - p.x[i]).hypot(p.y[j as usize] - p.y[i]))
                .fold(f64::INFINITY, f64::min);
            let surface = surface.get(i).copied().unwrap_or(false);
            if size > threshold {
                w.kicks += 1;
                w.surface += usize::from(surface);
                w.wall += usize::from(wall);
                w.high_pressure +=
                    usize::from(p.pressure[i].max(neighbour_pressure) > 3.0 * pressure_scale);
                w.close += usize::from(nearest < collision);
            }
            if size > w.largest.size {
                w.largest = Kick {
                    size,
                    time: t,
                    dt,
                    id: p.id[i],
                    at: [p.x[i], p.y[i]],
                    speed_before: ux.hypot(uy),
                    speed_after: p.vx[i].hypot(p.vy[i]),
                    density: p.number_density[i] / median,
                    pressure: p.pressure[i],
                    neighbour_pressure,
                    nearest,
                    surface,
                    wall,
                };
            }
        }
        true
    })
    .expect("run");
    println!(
        "case 8, l0 = {l0} m; a kick is |u_new - u_old - g dt| > {threshold} m/s; ρ g h = {pressure_scale:.0} Pa. \
         Per window: steps | kicks, of which on the free surface, beside a wall, with p or a \
         neighbour's p > 3 ρ g h, with a neighbour nearer than the collision distance | the \
         largest kick: size, |u| before -> after, Δt, particle, where, n/n_median, p, largest \
         neighbour p, nearest neighbour / l0, surface, wall"
    );
    for (k, w) in windows.iter().enumerate() {
        let c = &w.largest;
        println!(
            "{:5.2}-{:5.2} s {:5} steps | {:5} kicks: {:4} surface, {:4} wall, {:4} high p, {:4} close | \
             {:.2} m/s ({:.2} -> {:.2}), Δt {:.2} ms, #{} at ({:.3}, {:.3}) m, t {:.3} s, n {:.2}, \
             p {:.0} Pa, neighbour p {:.0} Pa, nearest {:.2} l0, surface {}, wall {}",
            k as f64 * window,
            (k + 1) as f64 * window,
            w.steps,
            w.kicks,
            w.surface,
            w.wall,
            w.high_pressure,
            w.close,
            c.size,
            c.speed_before,
            c.speed_after,
            1e3 * c.dt,
            c.id,
            c.at[0],
            c.at[1],
            c.time,
            c.density,
            c.pressure,
            c.neighbour_pressure,
            c.nearest / l0,
            c.surface,
            c.wall,
        );
    }
}
