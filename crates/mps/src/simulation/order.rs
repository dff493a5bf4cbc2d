//! The particle storage sorted by place ([`SolverParams::reorder_steps`]).
//!
//! The flume is built row by row, so the particles above and below one are a whole row of the
//! flume away in memory, and as the water moves the storage order drifts further from the
//! particles' places. Every neighbour sum, the pressure matrix's rows and the multigrid's
//! pairing (which visits the unknowns in index order) follow the storage order.

use super::*;
use crate::neighbours::counting_sort;

impl Simulation {
    /// Renumbers the particles column by column of square cells of side re_max (bottom to top
    /// within a column, by the old index within a cell); particles outside the domain go last, in
    /// their old order. The neighbour list and the carried multigrid's map follow, so the step
    /// that comes next takes the same sums in a new order. Serial and exact: the same order for
    /// any number of threads.
    pub(super) fn sort_by_place(&mut self) {
        let started = Instant::now();
        let p = &self.particles;
        let n = p.len();
        let inverse_cell = 1.0 / self.params.re_max();
        let active = |i: usize| p.kind[i].is_active();
        let [mut x0, mut y0, mut x1, mut y1] = [f64::MAX, f64::MAX, f64::MIN, f64::MIN];
        for i in (0..n).filter(|&i| active(i)) {
            [x0, y0] = [x0.min(p.x[i]), y0.min(p.y[i])];
            [x1, y1] = [x1.max(p.x[i]), y1.max(p.y[i])];
        }
        let columns = ((x1 - x0) * inverse_cell) as usize + 1;
        let rows = ((y1 - y0) * inverse_cell) as usize + 1;
        // Each active particle's cell; those outside share one bucket after every cell.
        let outside = (columns * rows) as u32;
        let keys: Vec<u32> = (0..n)
            .map(|i| {
                if !active(i) {
                    return outside;
                }
                let column = (((p.x[i] - x0) * inverse_cell) as usize).min(columns - 1);
                let row = (((p.y[i] - y0) * inverse_cell) as usize).min(rows - 1);
                (column * rows + row) as u32
            })
            .collect();
        let (mut start, mut order) = (Vec::new(), Vec::new());
        counting_sort(&keys, outside as usize + 1, &mut start, &mut order);
        self.particles.permute(&order);
        self.neighbours.permute(&order);
        let carried = &mut self.work.hierarchy.unknown;
        if carried.len() == n {
            *carried = order.iter().map(|&o| carried[o as usize]).collect();
        }
        self.stats.stage_seconds.neighbours += started.elapsed().as_secs_f64();
    }
}
