//! The explicit stage: gravity and viscosity (the Laplacian of the velocity), the move to the
//! predicted positions, and the collision guard.

use super::*;

impl Simulation {
    /// u* = u + Δt (ν ∇²u + g) and r* = r + Δt u* for fluid; walls follow their motion.
    ///
    /// The viscous Laplacian uses the neighbour list of the previous step's predicted positions with the
    /// current distances (pairs that came within reach since then have w ≈ 0 and are left out).
    pub(super) fn explicit_stage(&mut self, t0: f64, t1: f64, dt: f64) {
        let lap = self.radii.laplacian;
        let nu = self.params.kinematic_viscosity;
        let g = self.params.gravity;
        let p = &self.particles;
        let list = &self.neighbours;
        let (new_vx, new_vy) = (&mut self.work.new_vx, &mut self.work.new_vy);
        new_vx.resize(p.len(), 0.0);
        new_vy.resize(p.len(), 0.0);
        new_vx
            .par_iter_mut()
            .zip(new_vy.par_iter_mut())
            .enumerate()
            .with_min_len(MIN_TASK)
            .for_each(|(i, (ux, uy))| {
                if p.kind[i] != ParticleKind::Fluid {
                    return;
                }
                let [lx, ly] = if nu > 0.0 {
                    let at = Positions { x: &p.x, y: &p.y };
                    laplacian_vector(at, i, list.of(i), &lap, (&p.vx, &p.vy), |_| true)
                } else {
                    [0.0, 0.0]
                };
                *ux = p.vx[i] + dt * nu * lx;
                *uy = p.vy[i] + dt * (nu * ly - g);
            });
        let p = &mut self.particles;
        let moves = &mut self.work.moves;
        moves.clear();
        moves.extend(self.motions.iter().map(|m| {
            let (d0, d1) = (m.displacement(t0), m.displacement(t1));
            ([d1[0] - d0[0], d1[1] - d0[1]], m.velocity(t1))
        }));
        let moves = &*moves;
        let (xs, ys, vxs, vys) = (&mut p.x, &mut p.y, &mut p.vx, &mut p.vy);
        xs.par_iter_mut()
            .zip(ys.par_iter_mut())
            .zip(vxs.par_iter_mut().zip(vys.par_iter_mut()))
            .enumerate()
            .with_min_len(MIN_TASK)
            .for_each(|(i, ((x, y), (vx, vy)))| match p.kind[i] {
                ParticleKind::Fluid => {
                    *vx = new_vx[i];
                    *vy = new_vy[i];
                    *x += dt * *vx;
                    *y += dt * *vy;
                }
                ParticleKind::Wall | ParticleKind::Dummy if p.group[i] != STATIC => {
                    let (delta, velocity) = moves[p.group[i] as usize - 1];
                    *x += delta[0];
                    *y += delta[1];
                    *vx = velocity[0];
                    *vy = velocity[1];
                }
                _ => {}
            });
    }

    /// Collision guard: fluid pairs closer than α_c l0 and approaching exchange momentum with
    /// restitution e (equal masses), and the position moves with the velocity change.
    pub(super) fn collisions(&mut self, dt: f64) {
        let limit = self.params.collision_distance * self.params.particle_spacing;
        if limit <= 0.0 {
            return;
        }
        let limit2 = limit * limit;
        let factor = 0.5 * (1.0 + self.params.restitution);
        let p = &self.particles;
        let list = &self.neighbours;
        let (new_vx, new_vy) = (&mut self.work.new_vx, &mut self.work.new_vy);
        new_vx
            .par_iter_mut()
            .zip(new_vy.par_iter_mut())
            .enumerate()
            .with_min_len(MIN_TASK)
            .for_each(|(i, (ux, uy))| {
                let (mut vx, mut vy) = (p.vx[i], p.vy[i]);
                if p.kind[i] == ParticleKind::Fluid {
                    for &j in list.of(i) {
                        let j = j as usize;
                        let (dx, dy) = (p.x[j] - p.x[i], p.y[j] - p.y[i]);
                        let d2 = dx * dx + dy * dy;
                        if d2 < limit2 && d2 > 0.0 {
                            let d = d2.sqrt();
                            let approach =
                                ((p.vx[i] - p.vx[j]) * dx + (p.vy[i] - p.vy[j]) * dy) / d;
                            if approach > 0.0 {
                                let change = factor * approach / d;
                                vx -= change * dx;
                                vy -= change * dy;
                            }
                        }
                    }
                }
                *ux = vx;
                *uy = vy;
            });
        let p = &mut self.particles;
        let (xs, ys, vxs, vys) = (&mut p.x, &mut p.y, &mut p.vx, &mut p.vy);
        let kind = &p.kind;
        xs.par_iter_mut()
            .zip(ys.par_iter_mut())
            .zip(vxs.par_iter_mut().zip(vys.par_iter_mut()))
            .enumerate()
            .with_min_len(MIN_TASK)
            .for_each(|(i, ((x, y), (vx, vy)))| {
                if kind[i] == ParticleKind::Fluid {
                    *x += dt * (new_vx[i] - *vx);
                    *y += dt * (new_vy[i] - *vy);
                    *vx = new_vx[i];
                    *vy = new_vy[i];
                }
            });
    }
}
