//! The correction stage: the pressure gradient's velocity and position correction, and particle
//! shifting.

use super::*;

impl Simulation {
    /// u = u* − (Δt/ρ)⟨∇p⟩ with the minimum-pressure gradient (Koshizuka, Nobe & Oka 1998) of the
    /// pressure clipped at 0; r = r* + Δt (u − u*).
    ///
    /// Returns the step's Courant number (see [`RunStats::max_courant`]).
    pub(super) fn correct(&mut self, dt: f64) -> f64 {
        let grad = self.radii.gradient;
        let nd_re = self.radii.number_density.re;
        let cached = &self.work.pair_weight;
        let factor = dt / self.params.density;
        let p = &self.particles;
        let clipped = &mut self.work.clipped;
        clipped.clear();
        clipped.extend(p.pressure.iter().map(|&q| q.max(0.0)));
        let list = &self.neighbours;
        let (new_vx, new_vy) = (&mut self.work.new_vx, &mut self.work.new_vy);
        let clipped = &*clipped;
        let scheme = self.params.numerics.pressure_gradient;
        let minimum_weight = self.params.numerics.minimum_weight;
        let full_minimum_at_walls = self.params.numerics.full_minimum_at_walls;
        let corrected = scheme == PressureGradient::Corrected;
        let minima = &mut self.work.minimum;
        if corrected {
            // Every pressure carrier's minimum first: the pair term reads both ends'.
            minima.resize(p.len(), 0.0);
            minima
                .par_iter_mut()
                .enumerate()
                .with_min_len(MIN_TASK)
                .for_each(|(i, m)| {
                    *m = if p.kind[i].has_pressure() {
                        let at = Positions { x: &p.x, y: &p.y };
                        let carries = |j: usize| p.kind[j].has_pressure();
                        neighbourhood_minimum(at, i, list.of(i), &grad, clipped, carries)
                    } else {
                        0.0
                    };
                });
        }
        let minima = &*minima;
        new_vx
            .par_iter_mut()
            .zip(new_vy.par_iter_mut())
            .enumerate()
            .with_min_len(MIN_TASK)
            .for_each(|(i, (ux, uy))| {
                if p.kind[i] != ParticleKind::Fluid {
                    return;
                }
                let at = Positions { x: &p.x, y: &p.y };
                let carries_pressure = |j: usize| p.kind[j].has_pressure();
                let own = &cached[list.offsets[i] as usize..list.offsets[i + 1] as usize];
                let weights = Weights::cached_or_computed(grad.re, nd_re, own);
                let neighbours = list.of(i);
                // The gradient's reference: the neighbourhood's minimum p̂_i, or with a weight
                // θ < 1 the blend p_i − θ (p_i − p̂_i) (at θ = 1 the minimum itself, bit for bit),
                // unless `full_minimum_at_walls` and a wall or dummy particle is within re (found
                // in the same pass over the neighbours as the minimum).
                let minimum = || {
                    if minimum_weight == 1.0 {
                        return neighbourhood_minimum(
                            at,
                            i,
                            neighbours,
                            &grad,
                            clipped,
                            carries_pressure,
                        );
                    }
                    let is_wall =
                        |j: usize| full_minimum_at_walls && p.kind[j] != ParticleKind::Fluid;
                    let (m, next_to_wall) = neighbourhood_minimum_and_any(
                        at,
                        i,
                        neighbours,
                        &grad,
                        clipped,
                        carries_pressure,
                        is_wall,
                    );
                    if next_to_wall {
                        m
                    } else {
                        clipped[i] - minimum_weight * (clipped[i] - m)
                    }
                };
                let [gx, gy] = match scheme {
                    PressureGradient::Minimum => {
                        let m = minimum();
                        gradient_with(
                            at,
                            i,
                            neighbours,
                            weights,
                            &grad,
                            clipped,
                            m,
                            carries_pressure,
                        )
                    }
                    PressureGradient::CorrectiveMatrix => {
                        let m = minimum();
                        matrix_gradient_with(
                            at,
                            i,
                            neighbours,
                            weights,
                            &grad,
                            clipped,
                            m,
                            carries_pressure,
                        )
                    }
                    PressureGradient::Corrected => corrected_gradient_with(
                        at,
                        i,
                        neighbours,
                        weights,
                        &grad,
                        clipped,
                        minima,
                        carries_pressure,
                    ),
                };
                *ux = -factor * gx;
                *uy = -factor * gy;
            });
        let fastest = move_fluid(&mut self.particles, |i| {
            [dt * new_vx[i], dt * new_vy[i], new_vx[i], new_vy[i]]
        });
        fastest.sqrt() * dt / self.params.particle_spacing
    }

    /// Fickian particle shifting ([`Shifting::Fickian`]) at the corrected positions; returns the
    /// Courant number of the shifted velocities.
    pub(super) fn shift(&mut self, dt: f64) -> f64 {
        let l0 = self.params.particle_spacing;
        let coefficient = self.params.numerics.shifting_coefficient * l0 * dt;
        let nd = self.radii.number_density;
        let (re, re2, cap) = (nd.re, nd.re * nd.re, SHIFT_CAP * l0);
        let p = &self.particles;
        let list = &self.neighbours;
        let surface = &self.work.surface;
        let shift = &mut self.work.shift;
        shift.resize(p.len(), [0.0; 4]);
        shift
            .par_iter_mut()
            .enumerate()
            .with_min_len(MIN_TASK)
            .for_each(|(i, out)| {
                *out = [0.0; 4];
                if p.kind[i] != ParticleKind::Fluid {
                    return;
                }
                let d = coefficient * p.vx[i].hypot(p.vy[i]);
                if d == 0.0 {
                    return;
                }
                let (mut gx, mut gy, mut cx, mut cy) = (0.0, 0.0, 0.0, 0.0);
                let mut near_surface = surface[i];
                let (mut ux, mut uy) = ([0.0; 2], [0.0; 2]);
                let at = Positions { x: &p.x, y: &p.y };
                for &j in list.of(i) {
                    let j = j as usize;
                    let (dx, dy, r2) = at.offset(i, j);
                    if r2 >= re2 || r2 == 0.0 {
                        continue;
                    }
                    let r = r2.sqrt();
                    let f = re / (r2 * r);
                    gx += f * dx;
                    gy += f * dy;
                    cx += dx;
                    cy += dy;
                    if p.kind[j] == ParticleKind::Fluid {
                        near_surface |= surface[j];
                        let w = weight(r, re) / r2;
                        let (dux, duy) = (p.vx[j] - p.vx[i], p.vy[j] - p.vy[i]);
                        ux[0] += dux * dx * w;
                        ux[1] += dux * dy * w;
                        uy[0] += duy * dx * w;
                        uy[1] += duy * dy * w;
                    }
                }
                let (mut sx, mut sy) = (-d * gx / nd.n0, -d * gy / nd.n0);
                if near_surface {
                    // Only along the surface: the normal points away from the neighbours' centroid.
                    let c = cx.hypot(cy);
                    if c > 0.0 {
                        let (nx, ny) = (-cx / c, -cy / c);
                        let along = sx * nx + sy * ny;
                        sx -= along * nx;
                        sy -= along * ny;
                    }
                }
                let length = sx.hypot(sy);
                if length > cap {
                    sx *= cap / length;
                    sy *= cap / length;
                }
                // ∇u with the number density's radius and constants, whose weights these are.
                let k = DIM / nd.n0;
                *out = [
                    sx,
                    sy,
                    k * (ux[0] * sx + ux[1] * sy),
                    k * (uy[0] * sx + uy[1] * sy),
                ];
            });
        let shift = &*shift;
        move_fluid(&mut self.particles, |i| shift[i]).sqrt() * dt / l0
    }
}

/// Adds `change(i)` = [Δx, Δy, Δu_x, Δu_y] to every fluid particle (the pressure correction,
/// the shifting) and returns the largest |u|² of the fluid after it, in the same pass (a maximum
/// is exact in any order).
pub(super) fn move_fluid(p: &mut Particles, change: impl Fn(usize) -> [f64; 4] + Sync) -> f64 {
    let (xs, ys, vxs, vys) = (&mut p.x, &mut p.y, &mut p.vx, &mut p.vy);
    let kind = &p.kind;
    xs.par_iter_mut()
        .zip(ys.par_iter_mut())
        .zip(vxs.par_iter_mut().zip(vys.par_iter_mut()))
        .enumerate()
        .with_min_len(MIN_TASK)
        .map(|(i, ((x, y), (vx, vy)))| {
            if kind[i] != ParticleKind::Fluid {
                return 0.0;
            }
            let [dx, dy, dvx, dvy] = change(i);
            *vx += dvx;
            *vy += dvy;
            *x += dx;
            *y += dy;
            *vx * *vx + *vy * *vy
        })
        .reduce(|| 0.0, f64::max)
}
