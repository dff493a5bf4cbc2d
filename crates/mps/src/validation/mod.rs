//! Validation cases that the solver must pass (DESIGN §2.4). Each is code that carries its reference
//! data and returns the numbers it compares, so tests, the CLI and benchmarks print the same figures.

pub mod dam_break;
pub mod still_water;
pub mod wave;

use crate::error::Result;
use crate::neighbours::NeighbourList;
use crate::params::SolverParams;
use crate::particles::{ParticleKind, Particles};
use crate::scenario::{Domain, LatticeSampler, Scenario, tank_solid_depth};

/// The validation tank (still water, the dam break): walls at x = 0 and x = `columns` l0 and a
/// bottom at y = 0, each with its full support of wall and dummy particles, the side walls
/// `wall_rows` l0 high; water on the lattice points where `water(x, y)`. The domain leaves
/// `headroom` (m) above the walls, so that splashes stay in it.
pub(crate) fn tank(
    params: &SolverParams,
    columns: i64,
    wall_rows: i64,
    water: impl Fn(f64, f64) -> bool,
    headroom: f64,
) -> Result<Scenario> {
    let l0 = params.particle_spacing;
    let sampler = LatticeSampler {
        l0,
        re_max: params.re_max(),
    };
    let layers = (params.re_max() / l0).ceil() as i64;
    let width = columns as f64 * l0;
    let (columns_range, rows_range) = ((-layers, columns + layers), (-layers, wall_rows));
    sampler.check_capacity(columns_range, rows_range)?;
    let mut particles = Particles::new();
    sampler.sample(
        &mut particles,
        columns_range,
        rows_range,
        |x, y| tank_solid_depth(x, y, 0.0, width, 0.0, l0),
        water,
        crate::particles::STATIC,
    );
    let margin = (layers + 1) as f64 * l0;
    let domain = Domain {
        x_min: -margin,
        x_max: width + margin,
        y_min: -margin,
        y_max: wall_rows as f64 * l0 + headroom,
    };
    Ok(Scenario {
        particles,
        domain,
        motions: Vec::new(),
    })
}

/// Time-mean and standard deviation of a sample.
pub fn mean_std(samples: &[f64]) -> (f64, f64) {
    if samples.is_empty() {
        return (f64::NAN, f64::NAN);
    }
    let n = samples.len() as f64;
    let mean = samples.iter().sum::<f64>() / n;
    let var = samples.iter().map(|s| (s - mean).powi(2)).sum::<f64>() / n;
    (mean, var.sqrt())
}

/// Fluid particles of the largest connected body: particles linked by chains of pairs closer than
/// `radius` (m). Returns their indices (ascending). Flying droplets and spray fall outside it.
pub fn largest_fluid_body(particles: &Particles, radius: f64) -> Vec<usize> {
    let fluid: Vec<bool> = particles
        .kind
        .iter()
        .map(|&k| k == ParticleKind::Fluid)
        .collect();
    let mut list = NeighbourList::default();
    list.rebuild(&particles.x, &particles.y, &fluid, radius);
    let n = particles.len();
    let mut label = vec![u32::MAX; n];
    let mut best: (usize, u32) = (0, u32::MAX);
    let mut next = 0u32;
    let mut stack = Vec::new();
    for start in 0..n {
        if !fluid[start] || label[start] != u32::MAX {
            continue;
        }
        let mut size = 0;
        label[start] = next;
        stack.push(start);
        while let Some(i) = stack.pop() {
            size += 1;
            for &j in list.of(i) {
                if label[j as usize] == u32::MAX {
                    label[j as usize] = next;
                    stack.push(j as usize);
                }
            }
        }
        if size > best.0 {
            best = (size, next);
        }
        next += 1;
    }
    (0..n).filter(|&i| label[i] == best.1 && fluid[i]).collect()
}

/// Linear interpolation of the series (xs ascending, ys) at `x`; `None` outside its range.
pub fn interpolate(xs: &[f64], ys: &[f64], x: f64) -> Option<f64> {
    if xs.is_empty() || x < xs[0] || x > xs[xs.len() - 1] {
        return None;
    }
    let k = xs.partition_point(|&v| v < x);
    if k == 0 {
        return Some(ys[0]);
    }
    let (x0, x1, y0, y1) = (xs[k - 1], xs[k], ys[k - 1], ys[k]);
    Some(if x1 == x0 {
        y1
    } else {
        y0 + (y1 - y0) * (x - x0) / (x1 - x0)
    })
}
