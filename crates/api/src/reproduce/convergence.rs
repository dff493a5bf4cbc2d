//! The resolution ladder: each point's Q/HL at every spacing, its observed order, the
//! Richardson-extrapolated value and whether the finest run is converged within 20 %.

use std::fmt::Write as _;

use anyhow::{Result, bail};

use super::ReproduceOptions;
use super::study::{Figure, Point};

/// The coarser spacings of the convergence table, coarsest first: the `ladder` given (each
/// coarser than `spacing`), or l0 = 0.02 m when `spacing` is another and none is given.
pub(super) fn ladder(o: &ReproduceOptions) -> Result<Vec<f64>> {
    if o.quick {
        return Ok(Vec::new());
    }
    if o.ladder.is_empty() {
        return Ok(if (o.spacing - 0.02).abs() > 1e-12 {
            vec![0.02]
        } else {
            Vec::new()
        });
    }
    let mut levels = o.ladder.clone();
    levels.sort_by(|a, b| b.total_cmp(a));
    levels.dedup();
    let coarser = |l: f64| l.is_finite() && l > o.spacing * (1.0 + 1e-9);
    if let Some(bad) = levels.iter().find(|&&l| !coarser(l)) {
        bail!(
            "--spacing: every level must be coarser than the finest ({} m), got {bad}",
            o.spacing
        );
    }
    Ok(levels)
}

/// Observed order and Richardson extrapolation from three levels of a ladder with constant ratio
/// `ratio` = h₁/h₂ = h₂/h₃ (coarse to fine values `q`): p = ln((q₁ − q₂)/(q₂ − q₃)) / ln r and
/// q∞ = q₃ + (q₃ − q₂)/(r^p − 1). `None` when the differences change sign or vanish (no
/// monotone convergence to extrapolate).
pub fn richardson(q: [f64; 3], ratio: f64) -> Option<(f64, f64)> {
    let (d1, d2) = (q[0] - q[1], q[1] - q[2]);
    if d1 == 0.0 || d2 == 0.0 || d1.signum() != d2.signum() || ratio <= 1.0 {
        return None;
    }
    let order = (d1 / d2).ln() / ratio.ln();
    if !order.is_finite() || order <= 0.0 {
        return None;
    }
    Some((order, q[2] + (q[2] - q[1]) / (ratio.powf(order) - 1.0)))
}

/// The convergence table over the levels `spacings` (coarse to fine, the report's runs last) of
/// `sets`, and its CSV: Q/HL at every level, the last step's change, and with three levels or
/// more the observed order of the finest three, the Richardson-extrapolated value and whether
/// the finest run is within 20 % of it (with two levels, or where nothing can be extrapolated:
/// a last step above 20 % is not converged, one below it converged with two levels and
/// undecided with three).
pub(super) fn convergence(
    o: &ReproduceOptions,
    spacings: &[f64],
    sets: &[&[(Figure, Vec<Point>)]],
) -> Result<String> {
    let names: Vec<String> = spacings.iter().map(|s| format!("{s}")).collect();
    let three = spacings.len() >= 3;
    let mut md = format!(
        "\n## Convergence over l0 = {} m\n\n| figure | case | h' (m) | tanθ |{} last change |{} converged within 20 % |\n|---|---|---|---|{}---|{}---|\n",
        names.join(", "),
        names
            .iter()
            .map(|n| format!(" Q/HL ({n}) |"))
            .collect::<String>(),
        if three {
            " order p | Q/HL extrapolated |"
        } else {
            ""
        },
        "---|".repeat(spacings.len()),
        if three { "---|---|" } else { "" },
    );
    let mut csv = String::from("figure,case,toe_depth_m,tan_theta");
    for n in &names {
        let _ = write!(csv, ",Q_over_HL_{n},B_{n}");
    }
    csv.push_str(",last_change,order,Q_over_HL_extrapolated,converged_20\n");
    let finest = sets[sets.len() - 1];
    for (k, (f, fp)) in finest.iter().enumerate() {
        for p in fp {
            let at: Vec<Option<&Point>> = sets
                .iter()
                .map(|set| {
                    set.get(k).and_then(|(_, ps)| {
                        ps.iter()
                            .find(|c| c.case == p.case && (c.toe_depth - p.toe_depth).abs() < 1e-12)
                    })
                })
                .collect();
            let Some(values) = at
                .iter()
                .map(|c| c.map(|c| c.q_hl))
                .collect::<Option<Vec<f64>>>()
            else {
                continue;
            };
            let n = values.len();
            let (prev, last) = (values[n - 2], values[n - 1]);
            let change = (prev > 0.0).then(|| last / prev - 1.0);
            let extrapolated = three
                .then(|| {
                    let r = spacings[n - 2] / spacings[n - 1];
                    richardson([values[n - 3], prev, last], r)
                })
                .flatten();
            // Without an extrapolation, a last step above 20 % is not converged either way.
            let converged = match (three, extrapolated, change) {
                (true, Some((_, q)), _) => Some(q != 0.0 && ((last - q) / q).abs() <= 0.2),
                (_, _, Some(c)) if c.abs() > 0.2 => Some(false),
                (false, _, c) => c.map(|c| c.abs() <= 0.2),
                (true, None, _) => None,
            };
            let (d1, d2) = if three {
                (values[n - 3] - prev, prev - last)
            } else {
                (0.0, 0.0)
            };
            let why = if d1 * d2 <= 0.0 {
                "not monotone"
            } else {
                "the steps grow"
            };
            let _ = writeln!(
                md,
                "| {} | {} | {} | {:.3} |{} {} |{} {} |",
                f.id,
                p.case,
                p.toe_depth,
                p.tan_theta,
                values
                    .iter()
                    .map(|v| format!(" {v:.4} |"))
                    .collect::<String>(),
                change.map_or("—".into(), |c| format!("{:+.0} %", 100.0 * c)),
                if three {
                    match extrapolated {
                        Some((order, q)) => format!(" {order:.2} | {q:.4} |"),
                        None => format!(" — | — ({why}) |"),
                    }
                } else {
                    String::new()
                },
                match converged {
                    Some(true) => "yes",
                    Some(false) => "no",
                    None => "undecided",
                }
            );
            let _ = write!(
                csv,
                "{},{},{},{:.4}",
                f.id, p.case, p.toe_depth, p.tan_theta
            );
            for c in at.iter().flatten() {
                let _ = write!(csv, ",{:.6e},{}", c.q_hl, c.b);
            }
            let _ = writeln!(
                csv,
                ",{},{},{},{}",
                change.map_or(String::new(), |c| format!("{c:.4}")),
                extrapolated.map_or(String::new(), |(p, _)| format!("{p:.4}")),
                extrapolated.map_or(String::new(), |(_, q)| format!("{q:.6e}")),
                converged.map_or(String::new(), |c| c.to_string())
            );
        }
    }
    std::fs::write(o.out.join("convergence.csv"), csv)?;
    Ok(md)
}

#[cfg(test)]
mod tests {
    use super::richardson;

    #[test]
    fn richardson_recovers_the_order_and_the_limit() {
        // q(h) = 0.03 − 20 h² at h = 0.02, 0.01, 0.005: order 2, limit 0.03.
        let q = |h: f64| 0.03 - 20.0 * h * h;
        let (order, limit) = richardson([q(0.02), q(0.01), q(0.005)], 2.0).unwrap();
        assert!(
            (order - 2.0).abs() < 1e-9 && (limit - 0.03).abs() < 1e-12,
            "{order} {limit}"
        );
        // First order from above.
        let q = |h: f64| 0.01 + 0.5 * h;
        let (order, limit) = richardson([q(0.04), q(0.02), q(0.01)], 2.0).unwrap();
        assert!((order - 1.0).abs() < 1e-9 && (limit - 0.01).abs() < 1e-12);
        // Oscillating or stalled sequences have no order.
        assert_eq!(richardson([0.01, 0.02, 0.015], 2.0), None);
        assert_eq!(richardson([0.01, 0.01, 0.02], 2.0), None);
        // Diverging (growing steps): a negative order is refused too.
        assert_eq!(richardson([0.01, 0.011, 0.015], 2.0), None);
    }
}
