//! # overtop-mps
//!
//! A 2D MPS (Moving Particle Semi-implicit; Koshizuka & Oka 1996) solver for free-surface flows, built
//! for numerical wave flumes. Pure, synchronous and deterministic: the same input gives bit-identical
//! output for any number of rayon threads (every sum runs in a fixed order).
//!
//! Layout: [`particles`] (structure of arrays), [`neighbours`] (cell grid + the O(N²) oracle),
//! [`kernel`] (weight, n0, λ), [`operators`] (number density, gradient, divergence, Laplacian),
//! [`linear`] (the pressure solvers), [`simulation`] (the semi-implicit step), [`scenario`] (initial
//! states and moving boundaries) and [`validation`] (still water, dam break).
//!
//! ## Measured choices
//!
//! **Source term.** Both PPE sources were run on the two validation cases (l0 = 0.02 m still water,
//! 0.8 m × 0.2 m, 3 s; dam break a = 0.146 m, l0 = a/45; Courant 0.2, Δt ≤ 2 ms, the default
//! `auto` pressure solver):
//!
//! | source | bottom p mean vs ρgh | gauge p std | one-particle p std | surface (strip) | dam-break deviation |
//! |---|---|---|---|---|---|
//! | `pnd` (γ = 0.2) | +5.76 % | 122.1 Pa | 142.6 Pa | 1.20 l0 | 5.83 % (at Δt ≤ 1 ms, CG) |
//! | `mixed` (γ = 0.01) | +2.24 % | 305.9 Pa | 345.4 Pa | 0.80 l0 | 4.94 % (5.03 % with the multigrid solver) |
//!
//! `mixed` has the right mean pressure and the flatter surface, so it is the default; `pnd` is
//! quieter at a point but 5.8 % off hydrostatic. (With `numerics.3`, whose envelope solve differed
//! only by round-off, the still-water figures were +5.51 % / 127.7 Pa and +2.02 % / 299.0 Pa: the
//! particles' jitter at rest carries round-off into these means.) Both show the MPS "thermal" particle jitter at rest
//! (RMS velocity ≈ 0.08 m/s after 2 s at l0 = 0.02 m, whatever Δt between 0.2 and 4 ms).
//!
//! **Time step.** Δt = min(C l0/|u|max, Δt_max) with C = 0.2 and Δt_max = 2 ms. Δt_max = 1 ms
//! doubled the flume's cost for no measured gain (case 8: B = 8, 10, 12 at 1, 2, 4 ms, within the
//! ± 2-particle scatter of the solver choice); 4 ms let fluid escape the dam-break tank.
//!
//! **Pressure solver.** [`PressureSolver::Auto`] (default) picks, every 50 steps, the cheaper by
//! estimated cost ([`linear::envelope_cost`], [`linear::conjugate_gradient_cost`]) of two
//! solvers: the envelope (skyline) Cholesky over the unknowns ordered by x, narrow
//! and the faster in the long, shallow flume, its factor cut into two slabs and a border
//! ([`linear::split_envelope`]) that two threads factor at once; and the conjugate gradient
//! preconditioned by aggregation multigrid ([`linear::multigrid`]: double pairwise aggregation,
//! W-cycle, Jacobi smoothing, the coarsest level of ≤ 300 unknowns factored), the faster in square
//! tanks and in the flume from l0 = 0.005 m, run on a [`linear::team`] of threads (one fork per
//! solve, spin barriers between its loops). The Jacobi and block incomplete Cholesky
//! preconditioners and faer's sparse Cholesky stay selectable. What each costs on the dam-break
//! and flume matrices, and on one and two threads, is in `docs/performance.md` ("The pressure
//! solvers compared"). The
//! step's short serial parts between its parallel loops run under [`parallel::serial`], which keeps
//! rayon's other threads spinning so that the next loop does not wait 20–30 µs for one to wake;
//! the joins of per-task pieces (neighbour lists, PPE rows) and the floating-cluster flood run in
//! parallel. A one-thread step allocates nothing once its buffers have grown.
//!
//! **Dam break.** With the corrective-matrix gradient (`numerics.7`) the front runs ahead of
//! Martin & Moyce by a constant ≈ 0.15 in T after the conventional gate-lag shift of 0.175: mean
//! relative deviation 7.14 / 7.50 / 7.72 / 8.00 % at a/32, a/45, a/64, a/90. Fitting the shift
//! instead (0.313–0.331) leaves 0.67 / 0.80 / 0.63 / 0.65 %: the front's shape is the
//! experiment's at every spacing, its origin in time is the experiment's unknown lag. With
//! `numerics.6`'s minimum-pressure gradient the conventional shift gave 4.36 / 4.94 / 5.20 /
//! 5.25 % and the fitted one (0.276–0.289) 1.69 / 1.32 / 1.04 / 1.08 %: a slower front of a less
//! exact shape (the plain gradient gives about half the pressure force at the front's cut
//! neighbourhood).
//!
pub mod bench;
pub mod error;
pub mod flume;
pub mod kernel;
pub mod linear;
pub mod neighbours;
pub mod operators;
pub mod parallel;
pub mod params;
pub mod particles;
pub mod scenario;
pub mod simulation;
pub mod stats;
pub mod validation;

pub use error::{MpsError, Result};
pub use params::{
    CheckedParams, Divergence, Laplacian, Numerics, PressureGradient, PressureSolver, Shifting,
    SolverParams, SourceTerm,
};
pub use particles::{ParticleCounts, ParticleKind, Particles};
pub use scenario::{BoundaryMotion, Domain, Scenario};
pub use simulation::{Departure, RunStats, Simulation, StageTimes};

/// Version of the solver's numerics. Part of every result and of the spec hash: bump it whenever a
/// change can alter results.
///
/// `numerics.9`: the pressure gradient's reference weighs the neighbourhood's minimum by
/// θ = 0.3 (`numerics.minimum_weight`; p_ref = p_i − θ (p_i − p̂_i)) away from walls, keeps the
/// full minimum for a fluid particle with a wall or dummy particle within re
/// (`numerics.full_minimum_at_walls`), and the collision guard acts from 0.8 l0 instead of 0.5
/// (`collision_distance`). The minimum's push, (p_i − p̂_i) C_i Σ r_ij / r² w, was where the
/// wave lost its height. Measured against `numerics.8` from one binary before the switch
/// ([`validation::wave`], section "Session 23"; mean ± sd over replicates): the gentle wave's
/// height from 1 to 4.5 m −2.4 ± 1.7 % against −11.9 ± 1.8 % at l0 = 0.01 m and −7.2 ± 3.5 %
/// against −21.3 ± 6.5 % at 0.02 m, its celerity within 1.6 % of linear theory; case 8's wave
/// −18.6, −17.2 % against −16.5, −12.9 % at 0.02 m, celerity −3.3, −3.6 % of cnoidal against
/// −4.8, −4.9 %, and at 0.01 m −25.1, −34.9 % against −17.6, −27.0 % (it steepens to H/h 0.78
/// and breaks with either scheme); the study's case 8 B 23.0 ± 1.5 against 24.2 ± 2.4 at
/// 0.02 m, within the spread at 0.01 and 0.005 m, 9–13 % fewer steps at 0.01 m and 16–34 % at
/// 0.005 m at a lower Courant number, nothing lost; still water and the dam break as before
/// (−2.7 against −2.9 %, 7.2–7.4 against 7.3–7.5 %). Every result changes. With the wave kept,
/// the absorbing paddle (`wave.absorption`) needs more room: its correction's bound,
/// `wave.stroke_reserve`, is 2 paddle amplitudes instead of 1 ([`flume::absorption::STROKE_RESERVE`]:
/// a returning train is sent back by 0.029 ± 0.006 instead of the 0.11 ± 0.04 that the bound of
/// one amplitude gives with `numerics.9`'s full-height wave; `numerics.8` with it: 0.09 ± 0.05).
/// [`params::SolverParams::numerics_8`] (in a spec `{"collision_distance": 0.5, "numerics":
/// {"minimum_weight": 1, "full_minimum_at_walls": false}}`, and with absorption
/// `"wave": {"stroke_reserve": 1}`) gives `numerics.8`'s results bit for bit. A canonical spec
/// stored by `numerics.8` names its `collision_distance` (0.5) but not the two `numerics`
/// fields (at their defaults then); resubmitted as it is it would get θ = 0.3 with the narrow
/// guard, which loses the flume (1 023 particles of the study's case 8 at 0.02 m), so that
/// combination is refused ([`params::WEAK_MINIMUM_WEIGHT`]) with an error that names the
/// `numerics` above.
///
/// `numerics.8`: the flume's paddle has its foot ([`flume::geometry::PADDLE_FOOT`],
/// `flume.paddle_foot` now defaults to true): one wall particle half a spacing over the bottom
/// closes the corner under the paddle's face, where water slipped under the paddle and was thrown
/// out of the flume at fine resolutions (2–3 particles in every 0.01 m run of figures 7 and 10,
/// 5–8 in the 8 s case-8 runs at 0.005 m; none with the foot). Measured with `numerics.7` and
/// the foot before the switch: B within the replicates' spread at 0.02 and 0.01 m, the gentle
/// wave's decay 0.069 ± 0.025 against 0.074 ± 0.045 1/m, the largest Courant number of case 8
/// 0.25–0.27 against 0.37–0.49 at 0.02 m. It costs the gentle wave some height at 0.01 m: −15.1 ±
/// 3.2 % from 1 to 4.5 m against −8.5 ± 3.5 % without it (fitted decay 0.036 ± 0.006 against
/// 0.030 ± 0.005 1/m; four replicates each, measured after the switch), so that wave no longer
/// meets issue 15's 10 % at that spacing. Flume results change (B by −7 … +11 particles over the
/// study's 36 runs, where three replicates of a point span up to 10); the dam break and still
/// water do not.
/// `flume.paddle_foot: false` gives `numerics.7`'s results bit for bit.
///
/// `numerics.7`: the pressure gradient takes the corrective matrix of Khayyer & Gotoh (2011)
/// ([`PressureGradient::CorrectiveMatrix`]): exact for a linear pressure on the free surface's
/// half neighbourhoods, where the plain gradient gave about half the force. The wave keeps its
/// height (the gentle wave's decay 0.074 ± 0.045 1/m instead of 0.38 ± 0.14 at l0 = 0.02 m;
/// −9.3 % instead of −60 % from 1 to 4.5 m at 0.01 m), case 8 reaches the structure 15 % higher
/// and overtops about 4 times as much at l0 = 0.02 m, and the dam-break front runs further ahead
/// of Martin & Moyce (7.5 % at the conventional lag, 0.7 % at the fitted one). Every result
/// changes; `solver.numerics.pressure_gradient: "minimum"` gives `numerics.6`'s bit for bit.
///
/// `numerics.6`: the PPE's conjugate gradient stops at a relative residual of 1e-6 instead of
/// 1e-8 ([`params::PRESSURE_TOLERANCE`]: 27 % fewer iterations at 40 k unknowns, the
/// validations within the spread of replicates; 1e-5 made the gentle wave decay faster).
/// Results that the conjugate gradient computes change at the level of round-off (the dam
/// break; the flume from l0 = 0.005 m, where `auto` leaves the envelope solver); those of the
/// envelope solver do not. `solver.pressure_tolerance: 1e-8` gives `numerics.5`'s results bit
/// for bit.
///
/// `numerics.5`: every wall particle of the flume gets its full dummy support (before, the wall
/// particles at concave corners — the paddle's bottom corner, the end wall, the reflective front
/// face's foot — lacked one or two dummies, and under the transmissive plate's foot several); the
/// toe gauge's counter starts when the first wave of the paddle can arrive, so a start-up
/// disturbance no longer counts in d; the gauges weigh the water with a hat instead of a box; a
/// step that ends above `courant_limit` (0.5) is taken again with half the Δt; spray above the
/// side walls stays in the domain (its top is at four times their height). Flume results change;
/// the dam break and still water do not.
pub const SOLVER_VERSION: &str = concat!("overtop-mps ", env!("CARGO_PKG_VERSION"), "+numerics.9");
