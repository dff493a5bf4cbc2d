//! What a reproduction writes: the figures' CSV files and plots, the snapshots, and
//! `REPORT.md`.

use std::fmt::Write as _;

use anyhow::Result;
use serde_json::json;

use crate::plot::{Plot, Series};

use super::findings::{Band, decided};
use super::study::{Figure, Point, base_spec, x_of};
use super::{ReproduceOptions, regenerate_command};

pub(super) fn write_outputs(o: &ReproduceOptions, data: &[(Figure, Vec<Point>)]) -> Result<()> {
    for (f, points) in data {
        let replicated = o.replicates > 1;
        let mut csv = String::from(if replicated { "replicate," } else { "" });
        csv.push_str(
            "case,toe_depth_m,tan_theta,H_over_L,H_m,L_m,C_m_s,B,d,Q_m2_per_wave,Q_over_HL,quantum_Q_over_HL,EurOtop_Q_over_HL,wall_seconds,state",
        );
        csv.push_str(if o.waves > 0 {
            ",Q_over_HL_ci95_low,Q_over_HL_ci95_high\n"
        } else {
            "\n"
        });
        for p in points {
            if replicated {
                let _ = write!(csv, "{},", p.replicate);
            }
            let _ = write!(
                csv,
                "{},{},{:.4},{:.5},{:.5},{:.4},{:.4},{},{},{:.6e},{:.6e},{:.6e},{:.6e},{:.2},{}",
                p.case,
                p.toe_depth,
                p.tan_theta,
                p.steepness,
                p.h,
                p.l,
                p.c,
                p.b,
                p.d,
                p.q,
                p.q_hl,
                p.quantum,
                p.eurotop_q_hl,
                p.wall,
                p.state
            );
            match (o.waves > 0, p.q_hl_ci) {
                (true, Some([lo, hi])) => {
                    let _ = writeln!(csv, ",{lo:.6e},{hi:.6e}");
                }
                (true, None) => csv.push_str(",,\n"),
                _ => csv.push('\n'),
            }
        }
        std::fs::write(o.out.join(format!("{}.csv", f.id)), csv)?;
        let quantum = points
            .iter()
            .map(|p| p.quantum)
            .filter(|q| q.is_finite())
            .fold(0.0, f64::max);
        let pts: Vec<(f64, f64)> = points
            .iter()
            .filter(|p| p.q_hl.is_finite())
            .map(|p| (x_of(f, p), p.q_hl))
            .collect();
        let bars: Vec<(f64, [f64; 2])> = points
            .iter()
            .filter(|p| p.q_hl.is_finite())
            .filter_map(|p| p.q_hl_ci.map(|ci| (x_of(f, p), ci)))
            .collect();
        let eu: Vec<(f64, f64)> = points
            .iter()
            .filter(|p| p.eurotop_q_hl.is_finite())
            .map(|p| (x_of(f, p), p.eurotop_q_hl))
            .collect();
        let plot = Plot {
            title: format!("{} (l0 = {} m, {})", f.title, o.spacing, o.window()),
            x_label: if f.by_steepness {
                "wave steepness H/L (-)".into()
            } else {
                "front slope tanθ (-)".into()
            },
            y_label: "Q/(H·L) (-)".into(),
            series: vec![
                Series {
                    label: if bars.is_empty() {
                        "MPS (overtop)".into()
                    } else {
                        "MPS (overtop), 95 % interval over the waves".into()
                    },
                    points: pts,
                    colour: "#1f5fbf",
                    line: false,
                    bars,
                },
                Series {
                    label: "EurOtop 2018, smooth slope".into(),
                    points: eu,
                    colour: "#d04020",
                    line: true,
                    bars: Vec::new(),
                },
            ],
            band: Some((quantum, format!("one particle: l0²/(HL) ≤ {quantum:.2e}"))),
        };
        std::fs::write(o.out.join(format!("{}.svg", f.id)), plot.svg())?;
        let (w, h, rgb) = plot.raster();
        std::fs::write(
            o.out.join(format!("{}.png", f.id)),
            overtop_runner::artifacts::png(w, h, &rgb),
        )?;
    }
    Ok(())
}

/// Reruns, locally, the point with the largest B of figures 7 and 10 with a snapshot just after
/// water first entered the reservoir.
pub(super) async fn snapshots(o: &ReproduceOptions, data: &[(Figure, Vec<Point>)]) -> Result<()> {
    let dir = o.out.join("snapshots");
    std::fs::create_dir_all(&dir)?;
    for id in ["fig7", "fig10"] {
        let Some((f, points)) = data.iter().find(|(f, _)| f.id == id) else {
            continue;
        };
        let Some(p) = points
            .iter()
            .filter(|p| p.b > 0.0)
            .max_by(|a, b| a.b.total_cmp(&b.b))
        else {
            continue;
        };
        let end = if o.waves > 0 { p.end_time } else { o.end_time };
        let t = (p.first_entry.unwrap_or(end) + 0.15).min(end);
        let mut spec = base_spec(f, o);
        spec["breakwater"]["toe_depth"] = json!(p.toe_depth);
        spec["outputs"] = json!({"snapshot_times": [t]});
        if o.waves > 0 {
            // The same run up to the snapshot: the measurement does not change the flow, so a
            // run that ends at the snapshot (absorbing like the measured one) is its first part.
            let map = spec.as_object_mut().expect("an object");
            map.remove("measurement");
            spec["wave"]["absorption"] = json!(true);
            spec["solver"]["end_time"] = json!(t);
        }
        let spec = overtop_runner::CheckedSpec::from_value(spec)?;
        let scratch =
            std::env::temp_dir().join(format!("overtop-reproduce-{}-{id}", std::process::id()));
        let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
        let outcome = tokio::task::spawn_blocking(move || {
            overtop_runner::execute(&spec, threads, Some(&scratch), &mut |_| true)
                .map(|o| (o, scratch))
        })
        .await??;
        let (outcome, scratch) = outcome;
        for file in outcome.files.iter().filter(|f| f.starts_with("snapshots")) {
            let name = format!(
                "{}_{}_{}",
                f.kind,
                id,
                file.file_name().unwrap_or_default().to_string_lossy()
            );
            std::fs::copy(scratch.join(file), dir.join(name))?;
        }
        let _ = std::fs::remove_dir_all(&scratch);
    }
    Ok(())
}

pub(super) fn report(
    o: &ReproduceOptions,
    data: &[(Figure, Vec<Point>)],
    wall: f64,
    hits: u64,
    total: u64,
    url: &str,
) -> String {
    let mut s = String::new();
    let compute: f64 = data
        .iter()
        .flat_map(|(_, p)| p.iter().map(|p| p.wall))
        .filter(|w| w.is_finite())
        .sum();
    let _ = writeln!(
        s,
        "# Reproduction of the reference study{}\n",
        if o.quick { " (quick set)" } else { "" }
    );
    let _ = writeln!(
        s,
        "{} runs at l0 = {} m, {} each; solver `{}`.",
        total,
        o.spacing,
        if o.waves > 0 {
            format!(
                "{} wave periods measured one by one (after one skipped, the paddle absorbing)",
                o.waves
            )
        } else {
            format!("{} s simulated", o.end_time)
        },
        overtop_mps::SOLVER_VERSION
    );
    if o.spec.as_object().is_some_and(|m| !m.is_empty()) {
        let _ = writeln!(s, "Every run's spec has `{}` merged into it.", o.spec);
    }
    let _ = writeln!(
        s,
        "Wall time {:.0} s ({} runs from the cache); solver compute {:.0} s in all; through {}.\n",
        wall,
        hits,
        compute,
        if o.server.is_some() {
            url.to_string()
        } else {
            "an embedded server with local workers".into()
        }
    );
    if o.replicates > 1 {
        let _ = writeln!(
            s,
            "Every point ran {} times (`solver.replicate` 0 … {}: the fluid's initial positions moved by at most 10⁻⁶ l0, what round-off does). Each finding is decided on every replicate set alone; it **holds** or **does not hold** only when all sets agree, and is **undecided** otherwise.\n",
            o.replicates,
            o.replicates - 1
        );
    }
    if o.waves > 0 {
        let _ = writeln!(
            s,
            "Every run measured {} wave periods one by one after one skipped, the paddle absorbing what comes back (`measurement`, `wave.absorption`); each Q/HL is the mean over those waves with its 95 % interval (Student's t over the waves, which treats them as independent). The findings are decided from the intervals: a > b **holds** when a's interval lies wholly above b's, **does not hold** when wholly below, and is **undecided** when they overlap; a point overtops when its interval's lower end is above zero and does not when every measured wave stayed dry; a sum or mean of points (independent runs) has their intervals' half-widths added in quadrature; a finding holds when all its comparisons hold, does not when one fails, and is undecided otherwise.\n",
            o.waves
        );
    }
    let _ = writeln!(
        s,
        "## The six findings\n\n| # | finding | verdict | numbers |\n|---|---|---|---|"
    );
    for (k, (f, verdict)) in decided(data, o.replicates).iter().enumerate() {
        let _ = writeln!(
            s,
            "| {} | {} | **{}** | {} |",
            k + 1,
            f.text,
            verdict,
            f.evidence
        );
    }
    let _ = writeln!(s, "\n## Figures\n");
    for (f, points) in data {
        let _ = writeln!(
            s,
            "### {}\n\n![{}]({}.svg) — data: `{}.csv`\n",
            f.title, f.id, f.id, f.id
        );
        let replicated = o.replicates > 1;
        let _ = writeln!(
            s,
            "|{} case | h' (m) | tanθ | H/L | H (m) | L (m) | B | d | Q/HL{} | one particle | EurOtop Q/HL |\n|{}---|---|---|---|---|---|---|---|---|---|---|",
            if replicated { " replicate |" } else { "" },
            if o.waves > 0 { " [95 %]" } else { "" },
            if replicated { "---|" } else { "" }
        );
        for p in points {
            let _ = writeln!(
                s,
                "|{} {} | {} | {:.3} | {:.4} | {:.4}{} | {:.3}{} | {} | {} | {} | {:.4} | {:.4} |",
                if replicated {
                    format!(" {} |", p.replicate)
                } else {
                    String::new()
                },
                p.case,
                p.toe_depth,
                p.tan_theta,
                p.steepness,
                p.h,
                if p.h_measured { "" } else { " (theory)" },
                p.l,
                if p.c_measured { "" } else { " (theory)" },
                p.b,
                p.d,
                match p.q_hl_ci {
                    Some(_) => Band::of(p).show(),
                    None => format!("{:.4}", p.q_hl),
                },
                p.quantum,
                p.eurotop_q_hl
            );
        }
        let _ = writeln!(s);
    }
    let _ = writeln!(s, "## How to read this\n");
    if o.waves > 0 {
        let _ = writeln!(
            s,
            "* Q = (B/d)(V/n_w) with d = {} measured wave periods and B the particles that entered the reservoir in them: the mean volume per wave; each wave's own B and volume are in the run's `overtopping.per_wave`, and the study's single window (B over the whole run, d the crests at the toe gauge) beside it in `overtopping.single_window`.",
            o.waves
        );
    } else {
        let _ = writeln!(
            s,
            "* Q = (B/d)(V/n_w) per wave; d counts the crests at the toe gauge (x_t − 0.1 m) over the whole run, so in {} s a T = 3 s wave gives d = 1–2: each point rests on one or two waves. Values within one particle (the grey band, l0²/(HL)) of each other are not distinguishable. `--waves 10` measures ten wave periods per point with a 95 % interval each and decides the findings from the intervals (about 35 minutes on two cores at l0 = 0.02 m).",
            o.end_time
        );
    }
    let _ = writeln!(
        s,
        "* H and L come from gauges at 1 m and 2 m, in the window before the structure's reflection returns (see `overtop_mps::flume`); with a one-period ramp and T = 3 s the measured wave is the first full crest after the ramp. \"(theory)\" marks a value the gauges could not measure (no full wave in the windows for H; for L, no crest that travelled from one gauge to the other at a plausible speed), replaced by the piston or linear theory's."
    );
    let _ = writeln!(
        s,
        "* EurOtop 2018 (eqs. 5.10/5.11, smooth slope, all γ = 1) is converted with Q = q T. It is a formula for irregular waves on plane slopes, outside its range for tanθ < 1/8 and for the composite (vertical toe + slope) fronts with h' > 0; it is drawn as orientation, not as a target."
    );
    let _ = writeln!(
        s,
        "* Snapshots of an overtopping moment for each type are in `snapshots/` (fluid coloured by pressure). Each snapshot carries its time, a length scale and the pressure colour bar; the PNG and SVG copies of each plot carry the same title, axes, tick labels, legend and one-particle band."
    );
    let _ = writeln!(s, "\nRegenerate: `{}`.", regenerate_command(o));
    s
}
