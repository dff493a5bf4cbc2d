//! Wave propagation in an empty flume: does the wave keep the height it was made with?
//!
//! The flume of the study without a breakwater (piston paddle, vertical end wall), gauges every
//! `gauge_spacing` from `first_gauge` to one metre before the end wall. Each gauge is read over
//! its own window, from the arrival of the first full (post-ramp) wave — ramp end + x / c_g, its
//! front travelling at the linear group velocity — to the return of the first disturbance
//! reflected by the end wall, (2 L − x) / c_fast with c_fast = √(g (h + H)) (the fastest a crest
//! travels). Within it a least-squares fit at the forcing frequency
//! ([`crate::flume::gauges::harmonic_fit`], on the hat strip gauge) gives H(x) and the phase
//! φ(x) = k x; from them
//! * the **decay**: δ of H(x) ≈ H₀ e^(−δ x) over the gauges from 1 to 4.5 m (the stretch of the
//!   study's flume before the toe), and the measured change of H from 1 m to 4.5 m;
//! * the **celerity** C = ω / k, k the slope of the unwrapped φ(x) over those gauges;
//!
//! beside the theories: Biesel's piston transfer for H at the paddle, linear dispersion for L and
//! C, and the Ursell number U = H L² / h³ of the measured wave, which says which theory applies
//! (U < 10 linear, up to 26 Stokes, whose celerity is linear theory's to second order, above that
//! cnoidal: the study's case 8, U ≈ 145 as measured and 260 as made, is a cnoidal wave, whose
//! first-order celerity ([`wavemaker::cnoidal_wave`]) lies between the linear c and the solitary
//! wave's √(g (h + H))).
//!
//! ## The figures of `numerics.5`'s scheme (`overtop validate wave`; the `minimum` gradient)
//!
//! | wave | l0 | H at 1 m (of Biesel) | H at 4.5 m | change | decay | C (against linear) |
//! |---|---|---|---|---|---|---|
//! | gentle, A = 0.02 m, T = 1.5 s (U = 4–7, linear) | 0.02 m | 14.8 mm (58 %) | 1.4 mm | −91 % | 0.60 1/m | 1.429 m/s (+8.5 %) |
//! | gentle | 0.01 m | 19.5 mm (77 %) | 7.8 mm | −60 % | 0.25 1/m | 1.357 m/s (+3.1 %) |
//! | case 8, A = 0.2 m, T = 3 s (U = 145, cnoidal), 16 m flume | 0.02 m | 94.0 mm (77 %) | 47.2 mm | −50 % | 0.19 1/m | 1.518 m/s (+10 %; cnoidal 1.513: +0.3 %) |
//! | case 8 (U = 154) | 0.01 m | 96.7 mm (80 %) | 50.6 mm | −48 % | 0.18 1/m | 1.493 m/s (+8.2 %; cnoidal 1.525: −2.1 %) |
//!
//! Case 8 at 0.01 m (498 s on two threads with `numerics.5` before the spray ceiling; 568 s
//! since, same figures): 2 particles leave the flume through the paddle's bottom corner, at
//! t = 5.0 and 5.1 s, found at (−0.26, −0.003) and (−0.23, −0.05) m, behind the paddle's wall
//! layers and below the floor (not yet traced further); the largest Courant number is 0.42.
//!
//! The celerity targets of issue 15 (within 5 % of the theory that applies) are met for case 8
//! at 0.02 and 0.01 m (cnoidal) and for the gentle wave at 0.01 m, not for the gentle wave at
//! 0.02 m.
//!
//! **The first harmonic is not the height of a steep wave.** Each gauge also reports the mean
//! crest-to-trough height of the whole periods in its window (`crest_to_trough`, and
//! `crest_to_trough_change` over the stretch). For the gentle wave, a linear one, the two agree
//! up to the gauge's noise; for case 8 they do not: its first harmonic falls 50 % from 1 to
//! 4.5 m at l0 = 0.02 m while the second-harmonic ratio grows from 0.31 to 0.58, and its
//! crest-to-trough height falls 24 % (107 → 81 mm); at l0 = 0.01 m the first harmonic falls 48 %
//! and the crest-to-trough height 3.9 % (111.6 → 107.3 mm, steepening to 131.6 mm at 2 m). A
//! steep shallow wave made by a sinusoidal piston moves its energy into its harmonics; the
//! height targets of issue 15 are judged on the crest-to-trough height for a cnoidal wave:
//! case 8 meets the 0.01 m target (≤ 10 %) and misses the 0.02 m one (≤ 20 %) by 4 points.
//!
//! **Replicates** (`solver.replicate`, the fluid moved by ≤ 10⁻⁶ l0): the gentle wave at
//! l0 = 0.02 m is ruled by chaos. Five runs of each scheme (replicates 0–4; mean ± standard
//! deviation):
//!
//! | scheme (l0 = 0.02 m) | decay 1–4.5 m (1/m) | H at 1 m / Biesel | H at 4.5 m | C vs linear | largest Courant |
//! |---|---|---|---|---|---|
//! | default (`mixed` source, γ = 0.01) | 0.38 ± 0.14 | 0.62 ± 0.05 | 5.7 ± 2.7 mm | +8.7 ± 5.0 % | 0.44 |
//! | `pnd` source (γ = 0.2) | 0.34 ± 0.11 | 0.73 ± 0.11 | 6.0 ± 2.3 mm | +6.1 ± 2.8 % | 0.07 |
//! | Fickian shifting, A = 0.2 | 0.28 ± 0.09 | 0.70 ± 0.14 | 6.8 ± 3.6 mm | +10.9 ± 4.7 % | 0.23 |
//! | restitution 1 (elastic collision guard) | 0.43 ± 0.15 | 0.67 ± 0.08 | 4.8 ± 1.6 mm | +7.7 ± 7.2 % | 0.31 |
//!
//! One run moves the decay anywhere from 0.26 to 0.60 1/m; no scheme differs from the default by
//! more than its spread, and none comes near the target (0.064 1/m for −20 %). A 15 mm wave is
//! three quarters of a particle spacing high at this l0: the gauge's noise (fit residual
//! 3 mm) is of its order. Case 8 is resolved and hardly chaotic (two replicates each):
//!
//! | scheme (case 8, l0 = 0.02 m) | decay of the first harmonic (1/m) | crest to trough, 1 → 4.5 m | C vs cnoidal |
//! |---|---|---|---|
//! | default | 0.186, 0.214 | −24 %, −24 % | +0.3 %, −0.1 % |
//! | `pnd` source | 0.180, 0.202 | −11 %, −26 % | +0.3 %, +1.4 % |
//! | Fickian shifting, A = 0.2 | 0.212, 0.223 | −25 % (one run) | −2.2 %, −1.1 % |
//! | restitution 1 | 0.196 (one run) | — | −0.5 % |
//!
//! The other validations with the options (l0 = 0.02 m still water, 3 s; dam break a/45):
//! Fickian shifting A = 0.2: bottom pressure +2.49 % (default +2.24 %), gauge std 362 Pa (306),
//! dam-break deviation 3.76 % with the conventional lag (default 4.94 %), 2.12 % at the fitted
//! one (1.32 %); it costs about 17 % per step in the dam break (15.2 against 13.0 ms on one
//! thread), which also takes 11 % more steps. With A = 2 (Skillen et al.'s) the velocity carried
//! with the shift (u += δr·∇u) feeds on itself and the flume blows up (all fluid lost); without
//! that velocity term A = 2 gives decay 0.55 1/m in the gentle wave. The `pnd` source is 5.8 %
//! off hydrostatic in still water (the target is 5 %), so it cannot be the default. The corrected
//! (CMPS) gradient fails still water: +141 % bottom pressure, dam break 40.6 % — with each
//! particle's own neighbourhood minimum, (p_i − p̂_i) + (p_j − p̂_j) is nearly constant in a
//! linear field and the pair sum of a constant cancels on the lattice, so the gradient of a
//! hydrostatic field is lost; its pair forces do cancel (tested). Without the collision guard
//! (`collision_distance` 0 or 0.3) the flume blows up. So the default stays `numerics.5`'s:
//! no option wins on the wave case, and the option that helps the dam break (shifting) is
//! within the wave case's spread (until `numerics.7`, below).
//!
//! **The corrective matrix** (`numerics.pressure_gradient = "corrective_matrix"`, Khayyer &
//! Gotoh 2011: the minimum-pressure gradient with d/n0 replaced by the inverse of each particle's
//! moment matrix Σ w r_ij ⊗ r_ij / r², [`crate::operators::matrix_gradient_with`]) is what wins.
//! On a free surface a particle has half a neighbourhood, and the plain gradient gives about half
//! the pressure force there (54.5 % off on a jittered block, tested); the wave's crest is such a
//! surface. It is the default from `numerics.7`. Measured with `numerics.6`'s binary (`overtop
//! validate wave`, `--solver-json`, replicates 0–4; mean ± standard deviation; two threads):
//!
//! | scheme | wave, l0 | decay 1–4.5 m (1/m) | H change 1 → 4.5 m | H at 1 m / Biesel | C vs theory | largest Courant | wall |
//! |---|---|---|---|---|---|---|---|
//! | default (`minimum`) | gentle, 0.02 m | 0.38 ± 0.14 | −64 ± 19 % | 0.62 ± 0.05 | +8.7 ± 5.0 % | 0.44 | 16 s |
//! | corrective matrix | gentle, 0.02 m | 0.074 ± 0.045 | −18 ± 17 % (+2 … −45) | 0.81 ± 0.09 | +3.8 ± 0.8 % | 0.15 | 16 s |
//! | corrective matrix + shifting A = 0.2 | gentle, 0.02 m | 0.074 ± 0.030 | −20 ± 10 % | 0.89 ± 0.05 | +3.5 ± 0.6 % | 0.07 | 18 s |
//! | default | gentle, 0.01 m | 0.25 (one run) | −60 % | 0.77 | +3.1 % | — | 186 s |
//! | corrective matrix | gentle, 0.01 m | 0.031 (replicate 0) | −9.3 % | 0.90 | +3.5 % | 0.10 | 78 s |
//! | default | case 8, 0.02 m (2 runs) | 0.200 ± 0.020 | crest to trough −24.1 ± 0.4 % | 0.78 | +0.1 ± 0.2 % (cnoidal) | 0.24 | 31 s |
//! | corrective matrix | case 8, 0.02 m (2 runs) | 0.186 ± 0.002 | crest to trough −13.5 ± 3.6 % | 0.87 | −4.4 ± 0.1 % (cnoidal) | 0.49 | 37 s |
//! | default (`numerics.5`) | case 8, 0.01 m | 0.18 | crest to trough −3.9 % | 0.80 | −2.1 % (cnoidal) | 0.42 | 568 s |
//! | corrective matrix | case 8, 0.01 m (replicate 0) | 0.19 | crest to trough −34.5 % (127 → 162 mm at 2 m → 83 mm) | 0.88 | −5.0 % (cnoidal) | 0.48 | 681 s* |
//! | corrective matrix + paddle foot (`numerics.8`) | case 8, 0.01 m (replicate 0) | 0.19 | crest to trough −17.6 % (121 → 154 mm at 2 m → 100 mm) | 0.87 | −5.9 % (cnoidal) | 0.37 | 388 s |
//!
//! (* on a busy machine.)
//!
//! **The paddle's foot** (`flume.paddle_foot`, the default from `numerics.8`; `overtop validate
//! wave --no-paddle-foot` leaves it out). Measured before the switch, with the
//! corrective matrix, l0 = 0.02 m, both columns from one binary on 18 Dec 2026, replicates 0–4 of
//! the gentle wave and 0–2 of case 8 with the foot, 0–1 without):
//!
//! | paddle | wave | decay 1–4.5 m (1/m) | H change 1 → 4.5 m | crest to trough | C vs theory | largest Courant |
//! |---|---|---|---|---|---|---|
//! | without foot | gentle | 0.074 ± 0.045 | −18 ± 17 % | −17 ± 14 % | +3.8 ± 0.8 % | 0.06–0.15 |
//! | foot | gentle | 0.069 ± 0.025 | −21 ± 4 % | −23 ± 13 % | +4.5 ± 1.4 % | 0.05–0.07 |
//! | without foot | case 8 | 0.186 ± 0.002 | −50 ± 2 % | −13.5 ± 3.6 % | −4.4 ± 0.1 % (cnoidal) | 0.37–0.49 |
//! | foot | case 8 | 0.193 ± 0.006 | −50 ± 1 % | −17.0 ± 4.3 % | −4.8 ± 0.2 % (cnoidal) | 0.25–0.27 |
//!
//! The foot moves the wave by less than the replicates spread, and takes the largest Courant
//! number down: that was the paddle's corner, where the lost particles came from. So it is the
//! default from `numerics.8`, and the rows "foot" are that default's.
//!
//! After the switch, the gentle wave at l0 = 0.01 m (one `numerics.8` binary, replicates 0–3
//! each) showed what the foot costs there:
//!
//! | paddle | wave | decay 1–4.5 m (1/m) | H change 1 → 4.5 m | crest to trough | C vs theory | largest Courant | lost |
//! |---|---|---|---|---|---|---|---|
//! | without foot | gentle, 0.01 m | 0.030 ± 0.005 | −8.5 ± 3.5 % | −9.1 ± 4.3 % | +3.1 ± 0.3 % | 0.09–0.44 | 0, 1, 0, 0 |
//! | foot | gentle, 0.01 m | 0.036 ± 0.006 | −15.1 ± 3.2 % | −15.3 ± 2.4 % | +2.9 ± 0.2 % | 0.08–0.12 | 0 |
//!
//! Both arrive at 1 m with 23.2–23.4 mm (92 % of Biesel). The fitted decay differs by one
//! standard deviation, the height change between the two end gauges by two.
//!
//! **The change by the fit, and the measurement's own bias** (session 18). The two end gauges
//! carry their own noise: one gauge's H scatters by about ±1 mm (±4 %) about the exponential
//! through its neighbours at l0 = 0.01 m. So the report also gives `h_change_fitted`,
//! e^(−δ · 3.5 m) − 1 from the exponential fit over all eight gauges of the stretch, with δ's
//! standard error from the fit's residuals (`decay_standard_error`). And it gives
//! `h_change_linear`: the change that a lossless linear wave from the same paddle motion reads
//! through the same windows ([`WaveCase::linear_heights`]). That is +1.3 % for the gentle wave,
//! because the 4.5 m gauge's two periods sit close behind the train's front. The same runs as
//! the table above (replicates 0–3, `numerics.8`, one binary):
//!
//! | paddle | two end gauges | by the fit (per replicate) | by the fit, mean ± sd | δ ± its standard error (replicate 0) |
//! |---|---|---|---|---|
//! | without foot | −8.5 ± 3.5 % | −10.2, −10.5, −11.8, −8.0 % | −10.1 ± 1.6 % | 0.031 ± 0.006 1/m |
//! | foot | −15.1 ± 3.2 % | −9.7, −11.5, −12.5, −13.9 % | −11.9 ± 1.8 % | 0.029 ± 0.011 1/m |
//!
//! By the fit the foot costs 1.8 ± 1.2 points, not 6.6. Neither paddle meets issue 15's 10 % at
//! 0.01 m on average: without the foot 2 of 4 replicates meet it, and with the foot 1 of 4. The
//! targets' tests judge a linear wave by the fit from session 18 on. At l0 = 0.02 m the
//! gentle wave (replicates 0–4, foot) falls −20.0, −18.8, −16.0, −19.3 and −32.5 % by the fit
//! (−21.3 ± 6.5 %), and by the end gauges −17.7, −19.3, −16.7, −22.8 and −26.8 %. The foot
//! stays the default for what it keeps: no particle goes under the paddle in any run of the
//! study.
//!
//! **The higher-order Laplacian** (`numerics.laplacian = "higher_order"`, Khayyer & Gotoh 2010,
//! with the lattice scale of [`crate::kernel::LatticeConstants::higher_order_scale`]; session
//! 18, against the default from one binary; `numerics.8` otherwise) loses on both waves, so it
//! stays an option:
//!
//! | Laplacian | gentle, 0.01 m: by the fit (replicates 0–3) | δ (1/m) | C vs linear | case 8, 0.02 m, 16 m flume: crest to trough (replicates 0–1) | C vs cnoidal | largest Courant (case 8) | still water, bottom p | dam break (a/45) |
//! |---|---|---|---|---|---|---|---|---|
//! | standard | −9.7, −11.5, −12.5, −13.9 % (−11.9 ± 1.8 %) | 0.036 ± 0.006 | +2.7 … +3.1 % | −16.5, −12.9 % | −4.8, −4.9 % | 0.27, 0.26 | −2.9 % | 7.50 % |
//! | higher order | −18.6, −11.5, −13.3, −18.6 % (−15.5 ± 3.6 %) | 0.048 ± 0.012 | +1.8 … +3.3 % | −22.7, −20.7 % | −5.2, −4.7 % | 0.49, 0.47 | −2.6 % | 7.64 % |
//!
//! Its pair weight re/r³ grows eight times faster than w = re/r − 1 as a pair closes from l0 to
//! l0/2, so the PPE's rows lean on the closest pairs, and the largest Courant number of case 8
//! doubles. It costs more per step: in the dam break (one thread, side by side) 0.82 against
//! 0.74 ms of assembly and 4.15 against 3.81 ms of solve per step, with 3 % more steps.
//!
//! **Session 19: shifting, viscosity, the solver, and the wave at l0 = 0.005 m** (one
//! `numerics.8` binary; by the fit; mean ± standard deviation over the replicates named):
//!
//! | run | gentle, 0.01 m | gentle, 0.02 m | case 8, 0.02 m: crest to trough, first harmonic, largest Courant |
//! |---|---|---|---|
//! | default | −11.9 ± 1.8 % (0–3) | −21.3 ± 6.5 % (0–4) | −17.0 ± 4.3 %, −49.1 ± 1.1 %, 0.25–0.27 (0–2) |
//! | Fickian shifting, A = 0.2 | −11.2 ± 2.1 % (0–7) | −17.5 ± 5.8 % (0–4) | −18.4 ± 3.9 %, −48.3 ± 1.0 %, 0.32–0.48 (0–2) |
//! | ν = 0 | −15.6, −11.6 % (0–1) | | |
//! | conjugate gradient to 1e-6 instead of the envelope | −11.2, −11.7 % (0–1; default −9.7, −11.5) | | |
//!
//! Shifting moves nothing beyond the replicates' spread (the dam break 7.12 % against 7.50 %,
//! still water −3.03 % against −2.93 %, replicate 0 each) and costs about 17 % more per step in
//! the dam break with a higher Courant number in case 8, so it stays an option. Viscosity is
//! not what the wave loses (bottom friction of a laminar boundary layer would take 1 % over the
//! stretch), and neither is the solver's residual at 0.01 m. At
//! l0 = 0.005 m (about 96 000 fluid particles in the 12 m flume, 22–29 minutes a run on one
//! thread) the gentle wave falls by −11.5, −5.9 and −8.8 % (replicates 0–2: −8.8 ± 2.8 %), and by
//! −7.3 % for replicate 0 with the conjugate gradient to 1e-8 instead of 1e-6; its celerity is
//! +1.5 … +2.0 % against linear theory. So by the fit the change goes −21.3, −11.9 and −8.8 % at
//! 0.02, 0.01 and 0.005 m: it shrinks with the spacing, more slowly than in proportion to it,
//! and the replicates scatter no less at 0.005 m. Each 0.005 m run takes 54–69 steps again for
//! the Courant limit (Δt down to 3e-5 s; its largest Courant number 0.49–0.50 at t = 0.5–6.2 s),
//! and loses nothing.
//!
//! **Session 20: the step, the collision guard, the surface threshold and the Laplacian's reach**
//! (the gentle wave at l0 = 0.01 m, `numerics.8`, replicates 0 and 1, by the fit; the default
//! gives −9.7 and −11.5 %, and −11.9 ± 1.8 % over replicates 0–3): half the largest Δt
//! (`dt_max` 1 ms instead of 2; the gentle wave's Δt is always `dt_max`) −12.2, −11.1 %;
//! restitution 1 instead of 0.2 −13.1, −10.7 %; `surface_beta` 0.95 instead of 0.97 −16.5,
//! −10.7 %; `radius_laplacian` 3.1 instead of 2.1 −13.9, −16.3 % (its largest Courant number
//! 0.21–0.27 instead of 0.10, three times the wall time). None comes out better than the
//! default, so the loss of the gentle wave is neither the time step's nor the collision guard's.
//!
//! **Session 22: the corrective matrix's conditioning, the source's γ, a consistent gradient,
//! and whether the windows mix later waves** (l0 = 0.01 m, `numerics.8`, one binary, by the
//! fit; the default gives −9.7 and −11.5 % for replicates 0 and 1). None of these is kept:
//! * The smallest eigenvalue of the corrective matrix's moment matrix clipped to 0.3 of the full
//!   lattice's n0/d (a flat free surface has 0.5, a fluid corner 0.35, and a particle resting on
//!   the surface with all its neighbours below it 0.15, whose correction multiplies the normal
//!   gradient by 6.7): the gentle wave (replicate 0) −13.9 %, and 24.1 mm at 1 m (default
//!   23.0 mm). Case 8 at 0.01 m over 8 s took 6 536 steps (replicates of the default took
//!   6 711–6 995), with B 124 (113–121) and a largest Courant number of 0.28 (0.29): a few per
//!   cent of the steps at most, against the 57 % more that the kicks cost. So the near-singular
//!   corrections are not what kicks the broken wave's particles.
//! * The mixed source's γ at 0.003 instead of 0.01: −13.0 and −9.4 %. At 0.05: −12.7 and −12.3 %.
//! * A consistent corrective-matrix gradient, with the particle's own pressure as the reference
//!   instead of the neighbourhood's minimum: the flume blows up, 23 546 of its particles lost.
//!   With Fickian shifting (A = 0.2) it blows up the same way (23 538 lost). The minimum pressure
//!   is what keeps the particles apart.
//! * **The loss is spatial: the windows do not mix in later waves.** A gauge's window runs from
//!   the group's front to the reflection's return, so the 1 m gauge averages the waves made over
//!   6 s and the 4.5 m gauge those made over the first 3 s. A wave made higher later would then
//!   read as a decay. So the heights were fitted period by period, following the group
//!   (t − x/c_g). The first full period falls from 23.3 to 19.9 mm between 1 and 4.5 m (−14.5 %)
//!   for replicate 0, and from 24.0 to 19.7 mm (−17.9 %) for replicate 1. The lossless linear
//!   wave rises 25.9 → 26.6 mm through the same windows. At 1 m the three periods read 23.3, 23.5
//!   and 22.6 mm: the paddle makes a steady wave, and the wave loses its height as it travels.
//!
//! As an equivalent viscosity (Lamb's energy decay 4 ν k², an order of magnitude only at
//! kh = 0.64), the decay of 0.036 1/m at 0.01 m and the group velocity of 1.17 m/s make
//! ν ≈ 2·10⁻³ m²/s, two thousand times water's. That is about 4 |u| l0 for the wave's orbital
//! velocity of 0.05 m/s. At 0.02 and 0.005 m it is about 4·10⁻³ and 1.5·10⁻³ m²/s.
//!
//! Case 8 at 0.01 m, replicate 1: crest to trough −27.0 % (replicate 0: −17.6 %), first
//! harmonic −49.4 %, celerity −5.1 % against cnoidal, largest Courant 0.40, nothing lost.
//!
//! Case 8 at 0.01 m steepens further with the corrective matrix: its
//! crest-to-trough height reaches 162 mm at 2 m, H/h = 0.81, above the 0.78 at which a solitary
//! wave breaks, and falls after; `numerics.5`'s wave lost height before it steepened that far.
//! So the ≤ 10 % target is not met there, by a wave that breaks (two particles also leave behind
//! the paddle, the first at t = 0.83 s).
//!
//! The gentle wave at l0 = 0.02 m is three quarters to one spacing high and still chaotic with
//! the corrective matrix (the height change of one run lies anywhere from +2 to −45 %; 3 of 5
//! replicates meet −20 %), but its decay falls fivefold and its first harmonic arrives with 81 %
//! instead of 62 % of Biesel's height. At 0.01 m the gentle wave meets the ≤ 10 % target and
//! case 8 at 0.02 m the ≤ 20 % one. The other validations (replicates 0–4 or 0–3, l0 = 0.02 m
//! still water 3 s, dam break a/45): still water −2.86 ± 0.09 % bottom pressure (default
//! +2.81 ± 0.33 %), gauge std 259 ± 63 Pa (331 ± 28); dam break 7.53 ± 0.23 % with the
//! conventional lag of 0.175 (default 4.95 ± 0.33 %) but 0.70 ± 0.07 % at its fitted lag, 0.320
//! (default 1.39 ± 0.15 % at 0.272): the front has the experiment's shape better and runs
//! further ahead of it, as the stronger push at the front's truncated neighbourhood would make it
//! (shifting on top: 7.06 ± 0.12 %, 0.68 ± 0.09 % fitted). Case 8 of the study at l0 = 0.02 m
//! (`overtop run --case 8`, replicates 0–2): B 15.0 ± 1.0 reflective, 9.7 ± 1.5 transmissive
//! (default 4.0 ± 1.0 and 0.3 ± 0.6), the measured H 0.111 ± 0.004 and 0.110 ± 0.002 m (default
//! 0.096 ± 0.002, 0.100 ± 0.003; Biesel 0.121 m), nothing lost, 1–5 % more wall time per run (7.4 against 7.1 s reflective, 10.5 against
//! 10.4 s transmissive, two threads). Where the moment matrix is near singular the plain
//! gradient is taken ([`crate::operators::MOMENT_DETERMINANT_FLOOR`], 0.01 of the full lattice's
//! determinant); a floor of 0.1 gives the gentle wave's decay 0.058 ± 0.028 1/m (replicates
//! 0–4), within the spread of 0.01's.
//!
//! **Session 23: the minimum pressure's weight, a wider collision guard, and the corrective
//! matrix's divergence** (one `numerics.8` binary, 24 Dec 2026; by the fit; mean ± standard
//! deviation over the replicates named; the default's bits did not change, so its figures above
//! stand where this session did not rerun them).
//!
//! `numerics.minimum_weight` θ blends the gradient's reference between the neighbourhood's
//! minimum (θ = 1, the default) and the particle's own pressure (θ = 0, which blows up, as
//! session 22 found): p_ref = p_i − θ (p_i − p̂_i). The term that θ scales,
//! θ (p_i − p̂_i) C_i Σ r_ij / r² w, pushes each particle away from its crowded side. It keeps
//! the particles apart, and it is where the wave's energy goes: at θ = 0.5 the gentle wave loses
//! 3 points less, and at θ = 0.3 with the collision guard at 0.8 l0 instead of 0.5
//! (`collision_distance`, which then keeps the particles apart) it loses nothing measurable.
//! θ = 0.3 alone blows up (23 075 particles lost), θ = 0.4 alone gives −8.5 % (replicate 0),
//! θ = 0.8 −9.7 % (the default's). θ = 0 with the guard at 0.8 l0 keeps the dam break (7.73 %)
//! but still water reads +4.41 % with a gauge std of 858 Pa, near its 5 % bound.
//!
//! | run | default | θ = 0.5 | θ = 0.3, guard 0.8 l0 |
//! |---|---|---|---|
//! | gentle wave, 0.01 m, replicates 0–3 | −9.7, −11.5, −12.5, −13.9 % (−11.9 ± 1.8 %) | −6.7, −10.4, −7.8, −10.8 % (−8.9 ± 2.0 %) | −0.9, +3.3, −2.4, +2.3 % (+0.6 ± 2.7 %) |
//! | gentle wave, 0.02 m, replicates 0–4 | −20.0, −18.8, −16.0, −19.3, −32.5 % (−21.3 ± 6.5 %) | −7.7, −19.8, −15.6, −23.4, −15.5 % (−16.4 ± 5.9 %) | −7.4, −3.2, −1.6, −6.7, +0.4 % (−3.7 ± 3.3 %) |
//! | same: mean H (Biesel 25.4 mm), celerity against linear | 19.3, 20.4 mm (replicates 0–1), +3.0 … +6.1 % | 20.5–21.8 mm, +2.4 … +4.1 % | 23.4–24.7 mm, −0.6 … +0.5 % |
//! | case 8 wave, 0.02 m, 16 m flume: crest to trough 1 → 4.5 m | −16.5, −12.9 % (replicates 0–1) | −10.3, −16.0, −19.2 % (0–2) | −23.2, −12.3 % (0–1) |
//! | same: celerity against cnoidal | −4.8, −4.9 % | **−5.1, −5.9, −6.7 %** | −2.1, −2.3 % |
//! | case 8 of the study, reflective (l = 0.6, h' = 0.05, hc = 0.04 m), 0.02 m, replicates 0–5: B | 26, 22, 22, 27, 22, 26 (24.2 ± 2.4) | 23, 26, 20, 29, 21, 28 (24.5 ± 3.7) | **18, 18, 16, 21, 22, 18 (18.8 ± 2.2)** |
//! | same: H, steps, largest Courant | 0.1116 ± 0.0008 m, 4 100–4 245, 0.23–0.45 | 0.1089 ± 0.0025 m, 4 107–4 239, 0.24–0.31 | 0.1089 ± 0.0021 m, 4 039–4 103, 0.21–0.23 |
//! | same, 0.01 m, replicates 0–2 (default 0–3): B | 113–121 | 103, 108, 124 | 106, 112, 107 |
//! | same: H, steps, largest Courant | 0.110 m, 6 711–6 995, 0.29 | 0.113, 0.110, 0.116 m, 7 020–8 142, 0.32–0.43 | 0.110, 0.107, 0.106 m, 6 142–6 192, 0.22–0.23 |
//! | same, 0.005 m, 8 s: B, steps, wall (one thread) | 506–553, 13 602–17 253, 1 352–1 871 s | | 510, 11 255 (none redone, largest Courant 0.50), 1 376 s beside other runs; **6 particles lost** |
//! | case 8, transmissive (default plate), 0.02 m, replicates 0–3: B | 8, 12, 2, 11 | 12, 15, 15, 6 | |
//! | still water (0.02 m, 3 s), replicates 0–2: bottom pressure | −2.93, −2.81, −2.81 % | −1.94 % (0) | −1.66, −1.69, −1.68 % |
//! | same: gauge std | 356, 204, 270 Pa | 458 Pa | 509, 413, 435 Pa |
//! | dam break a/45, replicates 0–2: conventional lag | 7.50, 7.29, 7.49 % | **8.03, 7.51, 7.90 %** | 7.07, 6.58, 6.58 % |
//! | same: at the fitted lag | 0.80, 0.71, 0.67 % (0.31–0.32 s) | 1.09, 0.86, 1.08 % (0.33 s) | 0.70, 0.68, 0.70 % (0.30–0.31 s) |
//!
//! The guard at 0.8 l0 alone (θ = 1) gives the study's case 8 at 0.02 m B 21.5 ± 1.4 and H
//! 0.1122 ± 0.0020 m (replicates 0–5), and the dam break 7.61 %, still water −3.28 %.
//!
//! So θ = 0.3 with the guard at 0.8 l0 keeps the gentle wave's height at both spacings (issue
//! 15's 10 % and 20 % met by every replicate but one at 0.02 m), brings the celerities within
//! 2.3 % of their theories, takes 0.7 points off the dam break and 1.2 off still water's
//! hydrostatic error (at 1.6 times its gauge noise), and takes fewer steps at a lower Courant
//! number. But it lowers the study's B at 0.02 m by 22 %, beyond six replicates' spread (each
//! option alone by 0 and 11 %), and at 0.01 m by 7 %. B then grows by 1.45 times from 0.02 to
//! 0.01 m, where the default's grows by 1.21 times: the overtopping converges no better. At
//! 0.005 m (8 s) it takes 11 255 steps, a third fewer than the default, and B is 510 (the
//! default's 506–553), but six particles leave the flume: the bottom row next to the paddle
//! (ids 3132–3137, one after the other from t = 0.33 to 1.24 s, found 2.5 cm below the floor at
//! x = −0.003 … 0.042 m, falling at 0.55 m/s). Next to a wall the minimum's push is what keeps
//! the fluid off it, and at θ = 0.3 it no longer does under the moving paddle's foot. So it is
//! not made the default: issue 15 asks that no particle leave in any run of the study.
//!
//! **Keeping the full minimum next to walls** (`numerics.full_minimum_at_walls`: θ = 1 for a
//! fluid particle with a wall or dummy particle within the gradient's radius, θ = 0.3 elsewhere,
//! the guard at 0.8 l0):
//!
//! | run | default | θ = 0.3 everywhere, guard 0.8 l0 | θ = 0.3 away from walls, guard 0.8 l0 |
//! |---|---|---|---|
//! | gentle wave, 0.01 m | −11.9 ± 1.8 % (0–3) | +0.6 ± 2.7 % (0–3) | −2.6, −0.0, −2.6, −4.2 % (−2.4 ± 1.7 %) |
//! | gentle wave, 0.02 m, replicates 0–4 | −21.3 ± 6.5 % | −3.7 ± 3.3 % | −3.1, −7.2, −6.8, −6.1, −12.6 % (−7.2 ± 3.5 %) |
//! | same: mean H, celerity against linear | 19.3, 20.4 mm, +3.0 … +6.1 % | 23.4–24.7 mm, −0.6 … +0.5 % | 22.3–25.1 mm, −0.6 … +0.9 % |
//! | case 8 wave, 0.02 m: crest to trough, celerity against cnoidal | −16.5, −12.9 %; −4.8, −4.9 % | −23.2, −12.3 %; −2.1, −2.3 % | −18.6, −17.2 %; −3.3, −3.6 % |
//! | case 8 wave, 0.01 m, replicates 0–1: crest to trough, celerity against cnoidal | −17.6, −27.0 %; −5.9, −5.1 % | | **−25.1, −34.9 %**; −4.1, −3.9 % (155 and 150 mm at 1.5 m, H/h 0.78, then breaking) |
//! | study's case 8, 0.02 m, replicates 0–5: B | 24.2 ± 2.4 | 18.8 ± 2.2 | 22, 22, 22, 25, 25, 22 (23.0 ± 1.5) |
//! | same: H, steps, largest Courant | 0.1116 m, 4 100–4 245, 0.23–0.45 | 0.1089 m, 4 039–4 103, 0.21–0.23 | 0.1113 ± 0.0029 m, 4 052–4 089, 0.21–0.23 |
//! | same, 0.01 m, replicates 0–2 (default 0–3): B, H, steps, largest Courant | 113–121, 0.110 m, 6 711–6 995, 0.29 | 106, 112, 107; 0.108 m; 6 142–6 192; 0.22–0.23 | 116, 119, 111; 0.112 m; 6 095–6 152; 0.22–0.23 |
//! | same, 0.005 m, 8 s: B, steps, lost | 506–553, 13 602–17 253, 0 | 510, 11 255, **6** | 519, 11 425 (none redone), **0**; largest Courant 0.35 (default 0.50), H 0.114 m (0.111) |
//! | still water, replicates 0–2: bottom pressure, gauge std | −2.93, −2.81, −2.81 %; 356, 204, 270 Pa | −1.66, −1.69, −1.68 %; 509, 413, 435 Pa | −2.73, −2.62, −2.65 %; 438, 207, 236 Pa |
//! | dam break a/45, replicates 0–2 | 7.50, 7.29, 7.49 % | 7.07, 6.58, 6.58 % | 7.21, 7.44, 7.37 % |
//!
//! So with the full minimum kept next to walls, θ = 0.3 and the guard at 0.8 l0 keep the gentle
//! wave's height at both spacings (issue 15's 10 % met by all four replicates at 0.01 m and 20 %
//! by all five at 0.02 m), bring both waves' celerities within 3.6 % of their theories, keep
//! case 8's crest-to-trough height within 20 % at 0.02 m, leave the study's B within the
//! default's spread at 0.02, 0.01 and 0.005 m, lose nothing at 0.005 m, and take 9–13 % fewer
//! steps at 0.01 m and 16–34 % fewer at 0.005 m, at a lower Courant number. Still water and the
//! dam break read as with the default (the dam break's 5 % is met by neither). Case 8's wave at
//! 0.01 m, which breaks after 1.5–2 m with either scheme, loses 8 points more of its
//! crest-to-trough height by 4.5 m (issue 15's 10 % is met by neither). It is the candidate for
//! the next default. It is not switched here: the switch changes every result (a
//! new `solver_version`, `numerics.9`) and wants `overtop reproduce` run beside it, and this
//! session measured it last.
//!
//! θ = 0.5 alone takes 3 points off the gentle wave's loss at 0.01 m (all four replicates
//! better, which then meet 10 % on average, two of four each) and leaves B where it was, but it
//! costs the dam break 0.4 points and moves case 8's celerity just outside 5 % of cnoidal theory
//! (whose value rises with the higher wave it measures: replicate 0 the same 1.460 m/s against
//! 1.537 instead of 1.534).
//!
//! `numerics.divergence = "corrective_matrix"` takes the mixed source's ∇·u* with the
//! corrective matrix, exact for a linear velocity field next to the free surface (tested), where
//! the standard sum reads the wave's divergence-free strain as a divergence. It makes the gentle
//! wave at 0.01 m worse: −14.2 and −15.6 % (replicates 0 and 1, against −9.7 and −11.5 %), and
//! it arrives lower (22.0 and 20.6 mm mean H). It stays an option.
//!
//! **`numerics.9`: the candidate made the default** (session 24, 25 Dec 2026). In session 23's
//! tables above, "default" is `numerics.8` and "θ = 0.3 away from walls, guard 0.8 l0" is
//! `numerics.9`. Weighed before the switch: it wins the gentle wave at both spacings (issue 15's
//! targets met, where `numerics.8` met neither), both celerities, still water and the dam break
//! by a little, keeps B within the spread and loses nothing, and takes fewer steps at a lower
//! Courant number. It loses one figure: case 8's wave at 0.01 m, which keeps more of its height
//! early, steepens to H/h 0.78 by 1.5 m and breaks, and then arrives at 4.5 m lower than
//! `numerics.8`'s (−25.1, −34.9 % against −17.6, −27.0 %). A wave that breaks in a constant
//! depth loses its height to the breaking, which no scheme should prevent; `numerics.8`'s kept
//! more at 4.5 m because it reached the breaking height later. Issue 15's 10 % for that wave is
//! met by neither, and stays an ignored test.
//!
//! Checked after the switch, from the `numerics.9` binary: the study's case 8 at 0.02 m
//! (replicate 0) gives 4 083 steps and B 22, session 23's candidate figures; the spec fragment
//! `{"collision_distance": 0.5, "numerics": {"minimum_weight": 1, "full_minimum_at_walls":
//! false}}` ([`crate::params::SolverParams::numerics_8`]) gives `numerics.8`'s 4 245 steps, B 26
//! and H 0.11258 m. θ = 0.3 with the guard at 0.5 l0 (the full minimum next to walls), which a
//! canonical spec stored by `numerics.8` would get, loses 1 023 particles of that run and counts
//! B = 321; it is refused ([`crate::params::WEAK_MINIMUM_WEIGHT`]).
//!
use serde::{Deserialize, Serialize};

use crate::error::{MpsError, Result};
use crate::flume::gauges::{HarmonicFit, fastest_crest_speed, harmonic_fit, hat_elevations};
use crate::flume::{
    BreakwaterKind, FlumeCase, PistonWaveMaker, SAMPLE_INTERVAL, geometry, wavemaker,
};
use crate::params::{SolverParams, check_range};
use crate::scenario::Scenario;
use crate::simulation::{Departure, RunStats, Simulation};

/// The wave-propagation case. Lengths in m, times in s.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct WaveCase {
    /// Paddle amplitude A (m). Default 0.02 (a gentle wave).
    pub amplitude: f64,
    /// Period T (s). Default 1.5.
    pub period: f64,
    /// Still-water depth h (m). Default 0.2, the study's.
    pub depth: f64,
    /// Flume length L from the paddle to the end wall (m), long enough that the end wall's
    /// reflection comes back to 4.5 m after two full periods there. Default 12.
    pub flume_length: f64,
    /// Simulated time (s); `None`: until the 4.5 m gauge has seen two full periods (or its window
    /// closes).
    pub end_time: Option<f64>,
    /// Start-up ramp of the paddle (periods). Default 1, the flume's.
    pub ramp_periods: f64,
    /// The first gauge (m). Default 1.
    pub first_gauge: f64,
    /// Distance between gauges (m). Default 0.5.
    pub gauge_spacing: f64,
    /// The paddle with its foot (`flume.paddle_foot`). Default true, the flume's default from
    /// `numerics.8`; false measures the paddle without it.
    pub paddle_foot: bool,
}

impl Default for WaveCase {
    fn default() -> Self {
        Self {
            amplitude: 0.02,
            period: 1.5,
            depth: 0.2,
            flume_length: 12.0,
            end_time: None,
            ramp_periods: 1.0,
            first_gauge: 1.0,
            gauge_spacing: 0.5,
            paddle_foot: true,
        }
    }
}

/// The far end of the stretch over which the decay and the celerity are measured (m): the
/// study's flume up to its breakwater toe at 5 m.
pub const DECAY_TO: f64 = 4.5;

/// One gauge's reading.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct WaveGauge {
    /// Position (m).
    pub x: f64,
    /// The fit over the gauge's window; `None` when the window is shorter than a period.
    pub fit: Option<HarmonicFit>,
    /// Mean crest-to-trough height (m) over the whole periods in the window (the highest less
    /// the lowest elevation in each): the height of a nonlinear wave, whose energy the first
    /// harmonic alone does not hold; `None` without a whole period.
    #[serde(default)]
    pub crest_to_trough: Option<f64>,
    /// The height (m) that a lossless linear wave from the same paddle motion reads through the
    /// same window ([`WaveCase::linear_heights`]): what the gauge would show if the flume lost
    /// nothing, start-up front included.
    #[serde(default)]
    pub linear_height: Option<f64>,
}

/// Mean over the whole periods of length `period` from `from` to `to` of max η − min η.
fn crest_to_trough(times: &[f64], eta: &[f64], period: f64, from: f64, to: f64) -> Option<f64> {
    let periods = ((to - from) / period + 1e-9).floor() as usize;
    let heights: Vec<f64> = (0..periods)
        .filter_map(|k| {
            let (a, b) = (from + k as f64 * period, from + (k + 1) as f64 * period);
            let inside = times.iter().zip(eta).filter(|&(&t, _)| t >= a && t < b);
            let (lo, hi) = inside.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), (_, &e)| {
                (lo.min(e), hi.max(e))
            });
            (hi >= lo).then_some(hi - lo)
        })
        .collect();
    (!heights.is_empty()).then(|| heights.iter().sum::<f64>() / heights.len() as f64)
}

/// What the wave case measured, and the theories beside it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct WaveReport {
    /// The gauges, paddle outward.
    pub gauges: Vec<WaveGauge>,
    /// Biesel's piston wave height (m).
    pub h_piston_theory: f64,
    /// Linear-theory wavelength (m) and celerity (m/s), and the group velocity (m/s).
    pub l_linear: f64,
    /// Linear celerity (m/s).
    pub c_linear: f64,
    /// Linear group velocity (m/s).
    pub c_group: f64,
    /// √(g (h + H)) with Biesel's H (m/s): the solitary wave's celerity.
    pub c_solitary: f64,
    /// Ursell number H L² / h³ of the paddle's wave (Biesel's H, the linear L).
    pub ursell: f64,
    /// Mean fitted H over the gauges from 1 to [`DECAY_TO`] (m): the wave whose celerity is
    /// measured.
    pub h_mean: Option<f64>,
    /// Ursell number of that wave (the linear L).
    pub ursell_measured: Option<f64>,
    /// The theory that applies by the measured wave's Ursell number (the paddle's without one):
    /// `linear` below 10, `stokes` up to 26, `cnoidal` above.
    pub theory: String,
    /// First-order cnoidal celerity (m/s) of the measured wave ([`wavemaker::cnoidal_wave`]).
    pub c_cnoidal: Option<f64>,
    /// The celerity of the theory that applies (m/s): linear (Stokes adds nothing at second
    /// order), or cnoidal.
    pub c_theory: f64,
    /// H at the first gauge from 1 m on that has a fit (m), and where.
    pub h_first: Option<(f64, f64)>,
    /// H at the last gauge up to [`DECAY_TO`] that has a fit (m), and where.
    pub h_last: Option<(f64, f64)>,
    /// (H_last − H_first) / H_first: the wave's change of height over the stretch.
    pub h_change: Option<f64>,
    /// Decay rate δ (1/m) of the exponential fit of H(x) over the stretch.
    pub decay_per_metre: Option<f64>,
    /// The standard error of δ (1/m) from the fit's residuals: the gauges' scatter about the
    /// exponential (with three gauges or more).
    #[serde(default)]
    pub decay_standard_error: Option<f64>,
    /// The change of H over the stretch by that fit, e^(−δ (x_last − x_first)) − 1: the same
    /// quantity as `h_change`, from every gauge of the stretch instead of its two ends (whose
    /// own noise, about ±1 mm a gauge for the gentle wave at l0 = 0.01 m, moves `h_change` by
    /// several per cent).
    #[serde(default)]
    pub h_change_fitted: Option<f64>,
    /// The change from the same first to last gauge of the lossless linear wave through the
    /// same windows: the measurement's own bias (positive: the far gauge's short window, close
    /// behind the wave train's front, reads its overshoot).
    #[serde(default)]
    pub h_change_linear: Option<f64>,
    /// The change of the crest-to-trough height over the stretch, first to last gauge.
    #[serde(default)]
    pub crest_to_trough_change: Option<f64>,
    /// Celerity ω / k from the phase growth over the stretch (m/s).
    pub celerity: Option<f64>,
    /// (celerity − c_linear) / c_linear.
    pub celerity_vs_linear: Option<f64>,
    /// (celerity − c_theory) / c_theory.
    pub celerity_vs_theory: Option<f64>,
    /// Fluid particles that left the domain.
    pub particles_lost: usize,
    /// Where and when they left (the first 100).
    pub departures: Vec<Departure>,
    /// Solver counters.
    pub stats: RunStats,
    /// Wall time (s).
    pub wall_seconds: f64,
}

impl WaveCase {
    /// The flume case this wave runs in (no breakwater; `params` for the solver).
    pub fn flume_case(&self, params: &SolverParams) -> Result<FlumeCase> {
        let mut case = FlumeCase::default();
        case.wave.amplitude = Some(self.amplitude);
        case.wave.period = Some(self.period);
        case.wave.ramp_periods = self.ramp_periods;
        case.breakwater.kind = BreakwaterKind::None;
        case.flume.length = self.flume_length;
        case.flume.depth = self.depth;
        case.flume.breakwater_x = self.flume_length;
        case.flume.wall_height = case.flume.wall_height.max(3.0 * self.depth);
        case.flume.paddle_foot = self.paddle_foot;
        case.solver.params = params.clone();
        case.solver.end_time = self.end_time(params.gravity);
        Ok(case)
    }

    /// The gauges' positions (m).
    pub fn gauge_positions(&self) -> Vec<f64> {
        let last = self.flume_length - 1.0;
        let count = ((last - self.first_gauge) / self.gauge_spacing + 1e-9).floor() as usize + 1;
        (0..count)
            .map(|k| self.first_gauge + k as f64 * self.gauge_spacing)
            .collect()
    }

    /// The window [from, to] of a gauge at `x` (s).
    fn window(&self, x: f64, gravity: f64) -> (f64, f64) {
        let (t, h) = (self.period, self.depth);
        let c_group = wavemaker::linear_group_velocity(t, h, gravity);
        let c_linear = wavemaker::linear_wavelength(t, h, gravity) / t;
        let height = wavemaker::piston_wave_height(self.amplitude, t, h, gravity);
        let c_fast = fastest_crest_speed(h, height, gravity, c_linear);
        (
            self.ramp_periods * t + x / c_group,
            (2.0 * self.flume_length - x) / c_fast,
        )
    }

    /// The paddle's motion: the flume's piston, running to the end.
    fn paddle(&self) -> PistonWaveMaker {
        PistonWaveMaker {
            amplitude: self.amplitude,
            period: self.period,
            ramp_periods: self.ramp_periods,
            periods: None,
        }
    }

    /// The first-harmonic height (m) each gauge would read, through its window up to `end` (s),
    /// of the lossless linear wave the paddle's motion makes: its displacement (ramp included)
    /// by Fourier components, each turned into a progressive wave by Biesel's piston transfer
    /// and its own wave number (Dean & Dalrymple 1991, §6; the evanescent modes, gone within a
    /// depth or two of the paddle, left out), summed at the gauge and fitted as the flume's
    /// readings are. `None` where the window is shorter than a period.
    pub fn linear_heights(&self, gravity: f64, end: f64) -> Vec<Option<f64>> {
        use std::f64::consts::PI;
        let (t, h) = (self.period, self.depth);
        let paddle = self.paddle();
        // One record of 6 × end, the motion tapered to rest over (2, 3) × end: what the
        // record's periodicity wraps round reaches no gauge before `end`.
        let span = 6.0 * end.max(t);
        let taper = |s: f64| {
            let u = ((s - 2.0 * end) / end).clamp(0.0, 1.0);
            0.5 * (1.0 + (PI * u).cos())
        };
        let step = t / 64.0;
        let samples = (span / step).ceil() as usize;
        let omega0 = 2.0 * PI / t;
        let components: Vec<(f64, f64, [f64; 2])> = (1..)
            .map(|m| 2.0 * PI * m as f64 / span)
            .take_while(|&w| w <= 4.0 * omega0)
            .map(|w| {
                let (mut re, mut im) = (0.0, 0.0);
                for n in 0..samples {
                    let s = n as f64 * step;
                    let x = paddle.position(s) * taper(s);
                    let (sin, cos) = (w * s).sin_cos();
                    re += x * cos;
                    im -= x * sin;
                }
                let period = 2.0 * PI / w;
                let k = wavemaker::linear_wavenumber(period, h, gravity);
                // Biesel's H / S: the wave's amplitude per displacement amplitude, a quarter
                // period ahead of the displacement (in phase with the paddle's velocity).
                let transfer = wavemaker::piston_wave_height(0.5, period, h, gravity);
                let scale = 2.0 * step / span * transfer;
                (w, k, [-im * scale, re * scale])
            })
            .collect();
        self.gauge_positions()
            .into_iter()
            .map(|x| {
                let (from, to) = self.window(x, gravity);
                let to = to.min(end);
                if to - from < t {
                    return None;
                }
                let times: Vec<f64> = (0..)
                    .map(|j| from + j as f64 * SAMPLE_INTERVAL)
                    .take_while(|&s| s <= to + 1e-9)
                    .collect();
                let eta: Vec<f64> = times
                    .iter()
                    .map(|&s| {
                        components
                            .iter()
                            .map(|&(w, k, [a, b])| {
                                let (sin, cos) = (w * s - k * x).sin_cos();
                                a * cos - b * sin
                            })
                            .sum()
                    })
                    .collect();
                harmonic_fit(&times, &eta, t, from, to).map(|f| f.height)
            })
            .collect()
    }

    /// The simulated time (s): given, or until the [`DECAY_TO`] gauge has two periods in its
    /// window (or the window closes).
    pub fn end_time(&self, gravity: f64) -> f64 {
        self.end_time.unwrap_or_else(|| {
            let (from, to) = self.window(DECAY_TO, gravity);
            (from + 2.0 * self.period).min(to).max(from + self.period)
        })
    }

    /// Checks the case's own fields (the flume checks the rest when it is built).
    pub fn validate(&self) -> Result<()> {
        check_range("gauge_spacing", self.gauge_spacing, 0.0, 10.0, true)?;
        check_range("first_gauge", self.first_gauge, 0.0, 10.0, true)?;
        if self.flume_length < DECAY_TO + 1.5 {
            return Err(MpsError::parameter(
                "flume_length",
                format!(
                    "must be at least {} m (gauges to {DECAY_TO} m and one metre to the end wall), got {}",
                    DECAY_TO + 1.5,
                    self.flume_length
                ),
            ));
        }
        Ok(())
    }

    /// Runs the case; `progress` is called with the simulated time after each step.
    pub fn run(&self, params: &SolverParams, mut progress: impl FnMut(f64)) -> Result<WaveReport> {
        self.validate()?;
        let case = self.flume_case(params)?.check()?;
        let g = params.gravity;
        let (t, h, a) = (self.period, self.depth, self.amplitude);
        let geometry = geometry::build(&case)?;
        let area = geometry.area_per_particle();
        let l0 = params.particle_spacing;
        let scenario = Scenario {
            particles: geometry.particles,
            domain: geometry.domain,
            motions: vec![Box::new(self.paddle())],
        };
        let started = std::time::Instant::now();
        let mut sim = Simulation::new(scenario, case.params())?;
        let xs = self.gauge_positions();
        let (mut times, mut series) = (Vec::new(), vec![Vec::new(); xs.len()]);
        let mut next_sample = 0.0;
        let mut out = Vec::with_capacity(xs.len());
        let mut sample = |sim: &Simulation, times: &mut Vec<f64>, series: &mut Vec<Vec<f64>>| {
            hat_elevations(sim.particles(), &xs, 5.0 * l0, area, h, &mut out);
            times.push(sim.time());
            for (s, &e) in series.iter_mut().zip(&out) {
                s.push(e);
            }
        };
        sample(&sim, &mut times, &mut series);
        sim.run_until(case.solver.end_time, |sim| {
            if sim.time() >= next_sample - 1e-12 {
                sample(sim, &mut times, &mut series);
                next_sample = ((sim.time() / SAMPLE_INTERVAL).floor() + 1.0) * SAMPLE_INTERVAL;
            }
            progress(sim.time());
            true
        })?;
        let linear = self.linear_heights(g, sim.time());
        let gauges: Vec<WaveGauge> = xs
            .iter()
            .zip(&series)
            .zip(linear)
            .map(|((&x, eta), linear_height)| {
                let (from, to) = self.window(x, g);
                let to = to.min(sim.time());
                WaveGauge {
                    x,
                    fit: harmonic_fit(&times, eta, t, from, to),
                    crest_to_trough: crest_to_trough(&times, eta, t, from, to),
                    linear_height,
                }
            })
            .collect();
        let l_linear = wavemaker::linear_wavelength(t, h, g);
        let c_linear = l_linear / t;
        let h_piston = wavemaker::piston_wave_height(a, t, h, g);
        let ursell = h_piston * l_linear * l_linear / (h * h * h);
        let stretch: Vec<(f64, HarmonicFit)> = gauges
            .iter()
            .filter(|w| w.x >= 1.0 - 1e-9 && w.x <= DECAY_TO + 1e-9)
            .filter_map(|w| w.fit.map(|f| (w.x, f)))
            .collect();
        let h_first = stretch.first().map(|(x, f)| (f.height, *x));
        let h_last = stretch.last().map(|(x, f)| (f.height, *x));
        let h_change = match (h_first, h_last) {
            (Some((h0, x0)), Some((h1, x1))) if x1 > x0 => Some((h1 - h0) / h0),
            _ => None,
        };
        let crest_to_trough: Vec<f64> = gauges
            .iter()
            .filter(|w| w.x >= 1.0 - 1e-9 && w.x <= DECAY_TO + 1e-9)
            .filter_map(|w| w.crest_to_trough)
            .collect();
        let crest_to_trough_change = match (crest_to_trough.first(), crest_to_trough.last()) {
            (Some(h0), Some(h1)) if crest_to_trough.len() >= 2 => Some((h1 - h0) / h0),
            _ => None,
        };
        let (decay_per_metre, decay_standard_error) = if stretch.len() >= 2 {
            let (s, e) = line_fit(stretch.iter().map(|(x, f)| (*x, f.height.max(1e-12).ln())));
            (Some(-s), e)
        } else {
            (None, None)
        };
        let h_change_fitted = match (decay_per_metre, h_first, h_last) {
            (Some(d), Some((_, x0)), Some((_, x1))) => Some((-d * (x1 - x0)).exp_m1()),
            _ => None,
        };
        let linear_at = |x: f64| {
            gauges
                .iter()
                .find(|w| (w.x - x).abs() < 1e-9)
                .and_then(|w| w.linear_height)
        };
        let h_change_linear = match (h_first, h_last) {
            (Some((_, x0)), Some((_, x1))) if x1 > x0 => linear_at(x0)
                .zip(linear_at(x1))
                .map(|(h0, h1)| (h1 - h0) / h0),
            _ => None,
        };
        // Unwrap the phase along x: a wave moves it on by k Δx < π between gauges 0.5 m apart
        // for wavelengths above 1 m.
        let mut unwrapped: Vec<(f64, f64)> = Vec::new();
        for (x, f) in &stretch {
            let mut phi = f.phase;
            if let Some(&(_, last)) = unwrapped.last() {
                while phi - last > std::f64::consts::PI {
                    phi -= 2.0 * std::f64::consts::PI;
                }
                while phi - last < -std::f64::consts::PI {
                    phi += 2.0 * std::f64::consts::PI;
                }
            }
            unwrapped.push((*x, phi));
        }
        let celerity = (unwrapped.len() >= 2)
            .then(|| slope(unwrapped.iter().copied()))
            .filter(|&k| k > 0.0)
            .map(|k| 2.0 * std::f64::consts::PI / t / k);
        let h_mean = (!stretch.is_empty())
            .then(|| stretch.iter().map(|(_, f)| f.height).sum::<f64>() / stretch.len() as f64);
        let ursell_measured = h_mean.map(|hm| hm * l_linear * l_linear / (h * h * h));
        let u = ursell_measured.unwrap_or(ursell);
        let theory = if u < 10.0 {
            "linear"
        } else if u < 26.0 {
            "stokes"
        } else {
            "cnoidal"
        };
        let c_cnoidal = h_mean
            .and_then(|hm| wavemaker::cnoidal_wave(hm, h, t, g))
            .map(|w| w.0);
        let c_theory = match (theory, c_cnoidal) {
            ("cnoidal", Some(c)) => c,
            _ => c_linear,
        };
        let counts = sim.particles().counts();
        Ok(WaveReport {
            gauges,
            h_piston_theory: h_piston,
            l_linear,
            c_linear,
            c_group: wavemaker::linear_group_velocity(t, h, g),
            c_solitary: (g * (h + h_piston)).sqrt(),
            ursell,
            h_mean,
            ursell_measured,
            theory: theory.to_string(),
            c_cnoidal,
            c_theory,
            h_first,
            h_last,
            h_change,
            decay_per_metre,
            decay_standard_error,
            h_change_fitted,
            h_change_linear,
            crest_to_trough_change,
            celerity,
            celerity_vs_linear: celerity.map(|c| (c - c_linear) / c_linear),
            celerity_vs_theory: celerity.map(|c| (c - c_theory) / c_theory),
            particles_lost: counts.outside,
            departures: sim.departures().to_vec(),
            stats: sim.stats(),
            wall_seconds: started.elapsed().as_secs_f64(),
        })
    }
}

/// Least-squares slope of y against x.
fn slope(points: impl Iterator<Item = (f64, f64)> + Clone) -> f64 {
    line_fit(points).0
}

/// The least-squares line through `points`: its slope and the slope's standard error from the
/// residuals (`None` with fewer than three points).
fn line_fit(points: impl Iterator<Item = (f64, f64)> + Clone) -> (f64, Option<f64>) {
    let n = points.clone().count() as f64;
    let (sx, sy) = points
        .clone()
        .fold((0.0, 0.0), |(a, b), (x, y)| (a + x, b + y));
    let (mx, my) = (sx / n, sy / n);
    let (sxy, sxx) = points.clone().fold((0.0, 0.0), |(a, b), (x, y)| {
        (a + (x - mx) * (y - my), b + (x - mx) * (x - mx))
    });
    let slope = sxy / sxx;
    let residual: f64 = points
        .map(|(x, y)| (y - my - slope * (x - mx)).powi(2))
        .sum();
    let error = (n > 2.0).then(|| (residual / (n - 2.0) / sxx).sqrt());
    (slope, error)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_lossless_linear_wave_reads_biesel_far_behind_its_front_and_overshoots_close_to_it() {
        let case = WaveCase::default();
        let g = 9.81;
        let biesel = wavemaker::piston_wave_height(case.amplitude, case.period, case.depth, g);
        let xs = case.gauge_positions();
        let at = |heights: &[Option<f64>], x: f64| {
            heights[xs.iter().position(|&p| (p - x).abs() < 1e-9).unwrap()].unwrap()
        };
        // A long window at 1 m (2.4 to 15.7 s): the steady wave, Biesel's height.
        let long = case.linear_heights(g, 30.0);
        assert!(
            (at(&long, 1.0) / biesel - 1.0).abs() < 0.01,
            "{long:?} {biesel}"
        );
        // The default run's windows: the 4.5 m gauge's two periods sit close behind the
        // front, whose dispersive overshoot it reads: +1.3 % over the 1 m gauge (an
        // independent synthesis, 82 s record to 4.5 ω, gives 1.3 % too).
        let end = case.end_time(g);
        let short = case.linear_heights(g, end);
        let change = at(&short, DECAY_TO) / at(&short, 1.0) - 1.0;
        assert!(change > 0.008 && change < 0.02, "{change}");
        assert!((at(&short, 1.0) / biesel - 1.0).abs() < 0.01);
    }

    #[test]
    fn the_line_fit_gives_the_slope_and_its_standard_error() {
        let exact = [(1.0, 3.0), (2.0, 5.0), (4.0, 9.0)];
        let (slope, error) = line_fit(exact.iter().copied());
        assert!((slope - 2.0).abs() < 1e-12 && error.unwrap() < 1e-12);
        // Residuals −1/3, 2/3, −1/3 about a flat line: s² = (2/3) / 1, Σ(x − x̄)² = 2.
        let (slope, error) = line_fit([(0.0, 0.0), (1.0, 1.0), (2.0, 0.0)].into_iter());
        assert!(slope.abs() < 1e-12);
        assert!((error.unwrap() - (1.0f64 / 3.0).sqrt()).abs() < 1e-12);
        assert_eq!(line_fit([(0.0, 0.0), (1.0, 1.0)].into_iter()).1, None);
    }

    /// A wave with a narrow crest and a flat trough (first and second harmonics): the
    /// crest-to-trough height is the surface's whole excursion, which the first harmonic's
    /// height is not.
    #[test]
    fn crest_to_trough_is_the_whole_excursion_of_each_period() {
        let (period, omega) = (2.0, std::f64::consts::PI);
        let times: Vec<f64> = (0..=2000).map(|k| k as f64 * 0.005).collect();
        let eta: Vec<f64> = times
            .iter()
            .map(|&t| 0.03 * (omega * t).cos() + 0.015 * (2.0 * omega * t).cos())
            .collect();
        let height = crest_to_trough(&times, &eta, period, 1.0, 9.0).unwrap();
        // η = 0.03 c + 0.03 c² − 0.015 (c = cos ωt): max 0.045 at c = 1, min −0.0225 at c = −1/2,
        // where the first harmonic alone would give 0.06.
        assert!((height - 0.0675).abs() < 1e-5, "{height}");
        let one = crest_to_trough(&times, &eta, period, 1.0, 3.0).unwrap();
        assert!((one - 0.0675).abs() < 1e-5, "{one}");
        assert!(crest_to_trough(&times, &eta, period, 1.0, 2.9).is_none());
    }
}
