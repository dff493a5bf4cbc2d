//! Neighbour search: a uniform cell grid with a counting sort by cell, and the O(N²) oracle.
//!
//! The list is stored in compressed rows (`offsets`, `indices`): the neighbours of particle `i` are
//! `indices[offsets[i]..offsets[i + 1]]`, in the order in which the cells are scanned, so the order —
//! and every sum taken over it — is the same for any number of threads.

use rayon::prelude::*;

/// Particles per parallel task in the neighbour build. Fixed, so that the layout never depends on the
/// number of threads.
const CHUNK: usize = 256;

/// Neighbour lists of all particles for one search radius, with the cell grid that built them.
#[derive(Debug, Clone, Default)]
pub struct NeighbourList {
    /// Search radius (m): every pair with 0 < r < radius (and no other) is listed.
    pub radius: f64,
    /// Row offsets, length `n + 1`.
    pub offsets: Vec<u32>,
    /// Neighbour indices.
    pub indices: Vec<u32>,
    grid: CellGrid,
    /// Each task's neighbour counts and lists, kept so that their buffers are reused.
    blocks: Vec<(Vec<u32>, Vec<u32>)>,
    /// Neighbours listed before each task's, and in all.
    block_start: Vec<u32>,
}

impl NeighbourList {
    /// Neighbours of particle `i`.
    #[inline(always)]
    pub fn of(&self, i: usize) -> &[u32] {
        &self.indices[self.offsets[i] as usize..self.offsets[i + 1] as usize]
    }

    /// Number of particles the list was built for.
    pub fn len(&self) -> usize {
        self.offsets.len().saturating_sub(1)
    }

    /// True when built for no particle.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The same lists for the particles renumbered so that particle `order[a]` is now `a`: row
    /// `a` is the old row `order[a]`, its entries renumbered, in the same order. The cell grid is
    /// left as it was: only [`Self::rebuild`] reads it.
    pub fn permute(&mut self, order: &[u32]) {
        debug_assert_eq!(order.len(), self.len());
        let mut rank = vec![0u32; order.len()];
        for (a, &o) in order.iter().enumerate() {
            rank[o as usize] = a as u32;
        }
        let mut offsets = Vec::with_capacity(self.offsets.len());
        let mut indices = Vec::with_capacity(self.indices.len());
        offsets.push(0);
        for &o in order {
            indices.extend(self.of(o as usize).iter().map(|&j| rank[j as usize]));
            offsets.push(indices.len() as u32);
        }
        self.offsets = offsets;
        self.indices = indices;
    }

    /// Rebuilds the list for the particles at (`x`, `y`) for which `active[i]` is true; inactive
    /// particles get an empty list and appear in no other list.
    pub fn rebuild(&mut self, x: &[f64], y: &[f64], active: &[bool], radius: f64) {
        self.rebuild_for(x, y, active, active, radius);
    }

    /// [`Self::rebuild`] that lists the neighbours only of the active particles for which
    /// `listed[i]` is true: the others get an empty list but still appear in the lists of their
    /// neighbours. Every listed particle's list is the same as [`Self::rebuild`]'s.
    pub fn rebuild_for(
        &mut self,
        x: &[f64],
        y: &[f64],
        active: &[bool],
        listed: &[bool],
        radius: f64,
    ) {
        debug_assert!(radius > 0.0);
        debug_assert_eq!(listed.len(), active.len());
        self.radius = radius;
        self.grid.rebuild(x, y, active, radius);
        let grid = &self.grid;
        let r2 = radius * radius;
        let n = x.len();
        let tasks = n.div_ceil(CHUNK);
        if self.blocks.len() < tasks {
            self.blocks.resize_with(tasks, Default::default);
        }
        self.blocks[..tasks]
            .par_iter_mut()
            .enumerate()
            .for_each(|(c, block)| {
                // Filled as locals and put back: the lengths that every push updates then live on
                // this thread's stack, not in a cache line shared with the neighbouring blocks.
                let (mut counts, mut found) = std::mem::take(block);
                let start = c * CHUNK;
                let end = (start + CHUNK).min(n);
                counts.clear();
                found.clear();
                let mut kept = 0;
                for i in start..end {
                    let before = kept;
                    if active[i] && listed[i] {
                        let (xi, yi) = (x[i], y[i]);
                        // Room for every candidate, so that the filter can write each one and
                        // keep those within reach without a branch.
                        let candidates = grid.candidates(xi, yi);
                        let needed = kept + candidates;
                        if found.len() < needed {
                            // The capacity kept from earlier steps, or twice it when that is short.
                            let capacity = found.capacity();
                            let wanted = if needed <= capacity {
                                capacity
                            } else {
                                needed.max(2 * capacity)
                            };
                            found.resize(wanted, 0);
                        }
                        grid.for_each_candidate_row(xi, yi, |js, xs, ys| {
                            for ((&j, &xj), &yj) in js.iter().zip(xs).zip(ys) {
                                let (dx, dy) = (xj - xi, yj - yi);
                                found[kept] = j;
                                kept += usize::from(dx * dx + dy * dy < r2 && j != i as u32);
                            }
                        });
                    }
                    counts.push((kept - before) as u32);
                }
                found.truncate(kept);
                *block = (counts, found);
            });
        // Join the tasks' lists.
        let blocks = &self.blocks[..tasks];
        crate::parallel::join_offsets(
            &mut self.offsets,
            &mut self.block_start,
            blocks,
            &|(counts, found)| (counts, found.len()),
        );
        crate::parallel::join_parts(&mut self.indices, blocks, &|(_, found)| found);
    }
}

/// Uniform grid of square cells of side ≥ the search radius; particles sorted by cell (counting sort,
/// stable in particle index).
#[derive(Debug, Clone, Default)]
struct CellGrid {
    origin: [f64; 2],
    inverse_cell: f64,
    columns: usize,
    rows: usize,
    /// `cell_start[c]..cell_start[c + 1]` indexes `sorted` for cell `c`.
    cell_start: Vec<u32>,
    sorted: Vec<u32>,
    /// Positions in `sorted` order, so that a scan of a row of cells reads contiguous memory.
    sorted_x: Vec<f64>,
    sorted_y: Vec<f64>,
    cell_of: Vec<u32>,
}

impl CellGrid {
    /// The loops over particles run in parallel; the counting sort's histogram, prefix sums and
    /// scatter run on one thread (in [`crate::parallel::serial`]). Every step is exact, so the grid
    /// is the same for any number of threads.
    fn rebuild(&mut self, x: &[f64], y: &[f64], active: &[bool], cell: f64) {
        let n = x.len();
        // Bounding box of the active particles (a minimum or maximum is exact in any order).
        let none = [f64::MAX, f64::MAX, f64::MIN, f64::MIN];
        let [x0, y0, x1, y1] = (0..n)
            .into_par_iter()
            .with_min_len(CHUNK)
            .filter(|&i| active[i])
            .fold(
                || none,
                |[x0, y0, x1, y1], i| [x0.min(x[i]), y0.min(y[i]), x1.max(x[i]), y1.max(y[i])],
            )
            .reduce(
                || none,
                |a, b| {
                    [
                        a[0].min(b[0]),
                        a[1].min(b[1]),
                        a[2].max(b[2]),
                        a[3].max(b[3]),
                    ]
                },
            );
        let [x0, y0, x1, y1] = if x0 > x1 { [0.0; 4] } else { [x0, y0, x1, y1] };
        self.origin = [x0, y0];
        self.inverse_cell = 1.0 / cell;
        self.columns = ((x1 - x0) * self.inverse_cell) as usize + 1;
        self.rows = ((y1 - y0) * self.inverse_cell) as usize + 1;
        let cells = self.columns * self.rows;
        let mut cell_of = std::mem::take(&mut self.cell_of);
        cell_of.clear();
        cell_of.resize(n, u32::MAX);
        cell_of
            .par_chunks_mut(CHUNK)
            .enumerate()
            .for_each(|(c, out)| {
                let start = c * CHUNK;
                for (k, cell) in out.iter_mut().enumerate() {
                    let i = start + k;
                    if active[i] {
                        *cell = self.cell_index(x[i], y[i]) as u32;
                    }
                }
            });
        self.cell_of = cell_of;
        crate::parallel::serial(|| {
            counting_sort(&self.cell_of, cells, &mut self.cell_start, &mut self.sorted)
        });
        let sorted = &self.sorted;
        for (out, coordinate) in [(&mut self.sorted_x, x), (&mut self.sorted_y, y)] {
            out.clear();
            out.resize(sorted.len(), 0.0);
            out.par_chunks_mut(CHUNK)
                .zip(sorted.par_chunks(CHUNK))
                .for_each(|(out, indices)| {
                    for (o, &i) in out.iter_mut().zip(indices) {
                        *o = coordinate[i as usize];
                    }
                });
        }
    }

    #[inline(always)]
    fn cell_coords(&self, x: f64, y: f64) -> (usize, usize) {
        let cx = (((x - self.origin[0]) * self.inverse_cell) as usize).min(self.columns - 1);
        let cy = (((y - self.origin[1]) * self.inverse_cell) as usize).min(self.rows - 1);
        (cx, cy)
    }

    #[inline(always)]
    fn cell_index(&self, x: f64, y: f64) -> usize {
        let (cx, cy) = self.cell_coords(x, y);
        cy * self.columns + cx
    }

    /// Number of particles in the 3 × 3 cells around (x, y).
    #[inline(always)]
    fn candidates(&self, x: f64, y: f64) -> usize {
        let mut total = 0;
        self.for_each_candidate_row(x, y, |js, _, _| total += js.len());
        total
    }

    /// Calls `f(indices, xs, ys)` for each row of the 3 × 3 cells around (x, y), bottom to top, with
    /// the particles of those three cells and their positions.
    #[inline(always)]
    fn for_each_candidate_row(&self, x: f64, y: f64, mut f: impl FnMut(&[u32], &[f64], &[f64])) {
        let (cx, cy) = self.cell_coords(x, y);
        let x_lo = cx.saturating_sub(1);
        let x_hi = (cx + 1).min(self.columns - 1);
        for row in cy.saturating_sub(1)..=(cy + 1).min(self.rows - 1) {
            // Cells of one row are contiguous in `sorted`.
            let first = self.cell_start[row * self.columns + x_lo] as usize;
            let last = self.cell_start[row * self.columns + x_hi + 1] as usize;
            f(
                &self.sorted[first..last],
                &self.sorted_x[first..last],
                &self.sorted_y[first..last],
            );
        }
    }
}

/// Stable counting sort of the indices i by `keys[i]` into `buckets` buckets (`u32::MAX`: i is
/// left out): `sorted[start[b]..start[b + 1]]` receives, in increasing order, the indices with key
/// b. Shared by the cell grid, the multigrid's grouping of aggregates and the envelope's ordering.
pub(crate) fn counting_sort(
    keys: &[u32],
    buckets: usize,
    start: &mut Vec<u32>,
    sorted: &mut Vec<u32>,
) {
    start.clear();
    start.resize(buckets + 1, 0);
    for &key in keys {
        if key != u32::MAX {
            start[key as usize + 1] += 1;
        }
    }
    for b in 0..buckets {
        start[b + 1] += start[b];
    }
    sorted.clear();
    sorted.resize(start[buckets] as usize, 0);
    // `start[b]` serves as bucket b's cursor, which ends where b + 1 starts; shifting the cursors
    // up by one restores the starts.
    for (i, &key) in keys.iter().enumerate() {
        if key != u32::MAX {
            let slot = &mut start[key as usize];
            sorted[*slot as usize] = i as u32;
            *slot += 1;
        }
    }
    start.copy_within(..buckets, 1);
    start[0] = 0;
}

/// The O(N²) oracle: for each active particle, every other active particle with 0 < r < radius,
/// by increasing index.
pub fn naive_neighbours(x: &[f64], y: &[f64], active: &[bool], radius: f64) -> Vec<Vec<u32>> {
    let r2 = radius * radius;
    (0..x.len())
        .map(|i| {
            if !active[i] {
                return Vec::new();
            }
            (0..x.len())
                .filter(|&j| {
                    let (dx, dy) = (x[j] - x[i], y[j] - y[i]);
                    j != i && active[j] && dx * dx + dy * dy < r2
                })
                .map(|j| j as u32)
                .collect()
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::{NeighbourList, counting_sort};

    #[test]
    fn a_permuted_list_is_the_list_of_the_permuted_particles() {
        // A jittered 9 × 7 lattice, one particle inactive.
        let (mut x, mut y) = (Vec::new(), Vec::new());
        for k in 0..63 {
            let jitter = ((k * 37) % 11) as f64 * 0.01;
            x.push((k % 9) as f64 + jitter);
            y.push((k / 9) as f64 - jitter);
        }
        let mut active = vec![true; 63];
        active[20] = false;
        let mut list = NeighbourList::default();
        list.rebuild(&x, &y, &active, 2.1);
        // Reversed, with the odd particles first.
        let order: Vec<u32> = (0..63u32)
            .rev()
            .filter(|k| k % 2 == 1)
            .chain((0..63).rev().filter(|k| k % 2 == 0))
            .collect();
        list.permute(&order);
        let moved = |v: &[f64]| order.iter().map(|&o| v[o as usize]).collect::<Vec<_>>();
        let moved_active: Vec<bool> = order.iter().map(|&o| active[o as usize]).collect();
        let mut rebuilt = NeighbourList::default();
        rebuilt.rebuild(&moved(&x), &moved(&y), &moved_active, 2.1);
        let sets = |l: &NeighbourList| {
            (0..63)
                .map(|i| {
                    let mut js = l.of(i).to_vec();
                    js.sort_unstable();
                    js
                })
                .collect::<Vec<_>>()
        };
        assert_eq!(sets(&list), sets(&rebuilt));
        let inactive = order.iter().position(|&o| o == 20).unwrap();
        assert!(list.of(inactive).is_empty());
        assert!(list.indices.len() > 63 * 8, "{}", list.indices.len());
    }

    #[test]
    fn counting_sort_is_stable_and_leaves_out_unkeyed_indices() {
        let keys = [2, u32::MAX, 0, 2, 1, 0, u32::MAX, 2];
        let (mut start, mut sorted) = (vec![7; 3], vec![7; 11]);
        counting_sort(&keys, 4, &mut start, &mut sorted);
        assert_eq!(start, [0, 2, 3, 6, 6]);
        assert_eq!(sorted, [2, 5, 4, 0, 3, 7]);
    }
}
