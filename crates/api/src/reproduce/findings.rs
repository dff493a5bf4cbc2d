//! The six findings of the study, each decided from the runs' intervals (DESIGN §3.3):
//! "holds", "does not hold" or "undecided", and on every replicate set.

use super::study::{Figure, Point};

/// The points of replicate `k` of every figure.
pub(super) fn replicate(data: &[(Figure, Vec<Point>)], k: u32) -> Vec<(Figure, Vec<Point>)> {
    data.iter()
        .map(|(f, points)| {
            let mine = points
                .iter()
                .filter(|p| p.replicate == k)
                .cloned()
                .collect();
            (f.clone(), mine)
        })
        .collect()
}

/// Each finding decided on every replicate set: `holds` when it holds in all, `does not hold`
/// when in none, `undecided` otherwise (with how many), and the first set's evidence.
pub(super) fn decided(data: &[(Figure, Vec<Point>)], replicates: u32) -> Vec<(Finding, String)> {
    let sets: Vec<Vec<Finding>> = (0..replicates.max(1))
        .map(|k| findings(&replicate(data, k)))
        .collect();
    let mut first = sets[0].iter();
    (0..sets[0].len())
        .map(|i| {
            let votes: Vec<Verdict> = sets.iter().map(|s| s[i].verdict).collect();
            let count = |v: Verdict| votes.iter().filter(|&&x| x == v).count();
            let (yes, no, n) = (count(Verdict::Holds), count(Verdict::Fails), votes.len());
            let verdict = match (yes, no) {
                _ if count(Verdict::NotRun) > 0 => "not decided".to_string(),
                (y, _) if y == n => "holds".to_string(),
                (_, f) if f == n => "does not hold".to_string(),
                _ if n == 1 => "undecided (the intervals overlap)".to_string(),
                (y, _) => format!("undecided (holds in {y} of {n} replicate sets)"),
            };
            let f = first.next().expect("as many findings in every set");
            let finding = Finding {
                text: f.text,
                verdict: f.verdict,
                evidence: if votes.len() > 1 {
                    format!("replicate 0: {}", f.evidence)
                } else {
                    f.evidence.clone()
                },
            };
            (finding, verdict)
        })
        .collect()
}

pub(super) struct Finding {
    pub(super) text: &'static str,
    pub(super) verdict: Verdict,
    pub(super) evidence: String,
}

/// A finding's outcome on one set of runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Verdict {
    Holds,
    Fails,
    /// The intervals overlap where the finding needs them apart.
    Undecided,
    /// Its figures were not run.
    NotRun,
}

impl From<bool> for Verdict {
    fn from(holds: bool) -> Self {
        if holds { Self::Holds } else { Self::Fails }
    }
}

impl From<Option<bool>> for Verdict {
    fn from(holds: Option<bool>) -> Self {
        holds.map_or(Self::Undecided, Self::from)
    }
}

pub(super) fn by(data: &[(Figure, Vec<Point>)], id: &str) -> Vec<Point> {
    data.iter()
        .find(|(f, _)| f.id == id)
        .map(|(_, p)| p.clone())
        .unwrap_or_default()
}

pub(super) fn list(points: &[Point], x: impl Fn(&Point) -> String) -> String {
    points
        .iter()
        .map(|p| format!("{} → {:.4}", x(p), p.q_hl))
        .collect::<Vec<_>>()
        .join(", ")
}

/// Finding 1's "around H/L ≈ 0.02".
const STEEPNESS_AROUND_0_02: std::ops::RangeInclusive<f64> = 0.015..=0.03;

/// Finding 5's "up to tanθ ≈ 0.3": the points at or below it rise, those above level off.
const RISES_UP_TO: f64 = 0.32;

/// The points in order of their slope tanθ.
fn by_slope(points: &[Point]) -> Vec<Point> {
    let mut v = points.to_vec();
    v.sort_by(|a, b| a.tan_theta.total_cmp(&b.tan_theta));
    v
}

/// Q/HL of a point with its 95 % interval over the measured waves.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Band {
    pub(super) lo: f64,
    pub(super) mean: f64,
    pub(super) hi: f64,
}

impl Band {
    pub(super) fn of(p: &Point) -> Self {
        let [lo, hi] = p.q_hl_ci.unwrap_or([p.q_hl, p.q_hl]);
        Self {
            lo,
            mean: p.q_hl,
            hi,
        }
    }

    /// The sum of the points' values, or their mean with `mean`, with the half-widths of their
    /// intervals added in quadrature (the runs are independent experiments).
    fn total(points: &[Point], mean: bool) -> Self {
        let n = if mean {
            points.len().max(1) as f64
        } else {
            1.0
        };
        let (sum, squares) = points.iter().map(Self::of).fold((0.0, 0.0), |(s, q), b| {
            let half = 0.5 * (b.hi - b.lo);
            (s + b.mean, q + half * half)
        });
        let (centre, half) = (sum / n, squares.sqrt() / n);
        Self {
            lo: centre - half,
            mean: centre,
            hi: centre + half,
        }
    }

    /// self > other: wholly above it, wholly below, or overlapping (`None`).
    fn above(self, other: Self) -> Option<bool> {
        if self.lo > other.hi {
            Some(true)
        } else if self.hi < other.lo {
            Some(false)
        } else {
            None
        }
    }

    /// self ≥ other: its lower end at or above the other's upper end, or wholly below.
    fn at_least(self, other: Self) -> Option<bool> {
        if self.lo >= other.hi {
            Some(true)
        } else if self.hi < other.lo {
            Some(false)
        } else {
            None
        }
    }

    /// Water overtops: the interval above zero, or every measured wave dry ([0, 0]).
    fn overtops(self) -> Option<bool> {
        if self.lo > 0.0 {
            Some(true)
        } else if self.hi <= 0.0 {
            Some(false)
        } else {
            None
        }
    }

    pub(super) fn show(self) -> String {
        format!("{:.4} [{:.4}, {:.4}]", self.mean, self.lo, self.hi)
    }
}

/// Three-valued "and": false when any is, true when all are, undecided otherwise.
fn all_of(values: impl IntoIterator<Item = Option<bool>>) -> Option<bool> {
    let mut out = Some(true);
    for v in values {
        match v {
            Some(false) => return Some(false),
            None => out = None,
            Some(true) => {}
        }
    }
    out
}

/// Three-valued "or".
fn any_of(values: impl IntoIterator<Item = Option<bool>>) -> Option<bool> {
    all_of(values.into_iter().map(|v| v.map(|b| !b))).map(|b| !b)
}

fn bands(points: &[Point], x: impl Fn(&Point) -> String) -> String {
    points
        .iter()
        .map(|p| format!("{} → {}", x(p), Band::of(p).show()))
        .collect::<Vec<_>>()
        .join(", ")
}

/// The six findings decided from the points' 95 % intervals over their measured waves (figures
/// 3, 5, 7, 9, 10, 12 in that order). The rule: a > b holds when a's interval lies wholly above
/// b's, fails when wholly below, and is undecided when they overlap; a point overtops when its
/// interval's lower end is above zero and does not when every wave stayed dry; a sum or mean of
/// points has their intervals' half-widths added in quadrature (independent runs); a finding
/// holds when all its comparisons hold, fails when one fails, and is undecided otherwise.
fn interval_findings(figures: [&[Point]; 6]) -> Vec<(Verdict, String)> {
    let [f3, f5, f7, f9, f10, f12] = figures;
    let case = |ps: &[Point], c: u8| ps.iter().find(|p| p.case == c).map(Band::of);
    // Rising: no step wholly down, and the last wholly above the first.
    let grows = |ps: &[Point]| match (ps.first(), ps.last()) {
        (Some(first), Some(last)) if ps.len() >= 2 => all_of(
            ps.windows(2)
                .map(|w| Some(Band::of(&w[0]).above(Band::of(&w[1])) != Some(true)))
                .chain([Band::of(last).above(Band::of(first))]),
        ),
        _ => Some(false),
    };
    let band = STEEPNESS_AROUND_0_02;
    let one = all_of([
        all_of(
            f3.iter()
                .filter(|p| !band.contains(&p.steepness))
                .map(|p| Band::of(p).overtops().map(|o| !o)),
        ),
        any_of(
            f3.iter()
                .filter(|p| band.contains(&p.steepness))
                .map(|p| Band::of(p).overtops()),
        ),
    ]);
    let gentlest_overtopping = f3
        .iter()
        .filter(|p| Band::of(p).overtops() == Some(true))
        .map(|p| p.steepness)
        .fold(f64::INFINITY, f64::min);
    let two = all_of([
        any_of(
            f5.iter()
                .filter(|p| p.steepness < gentlest_overtopping)
                .map(|p| Band::of(p).overtops()),
        ),
        match (case(f5, 8), case(f3, 8)) {
            (Some(a), Some(b)) => a.above(b),
            _ => Some(false),
        },
    ]);
    let (s7, s10) = (by_slope(f7), by_slope(f10));
    let three = grows(&s7);
    let (sum7, sum9, sum10, sum12) = (
        Band::total(f7, false),
        Band::total(f9, false),
        Band::total(f10, false),
        Band::total(f12, false),
    );
    let four = all_of([sum7.above(sum9), sum10.above(sum12)]);
    let (up, rest): (Vec<Point>, Vec<Point>) = s10
        .iter()
        .cloned()
        .partition(|p| p.tan_theta <= RISES_UP_TO);
    let five = match up.last() {
        Some(top) if !rest.is_empty() => all_of([
            grows(&up),
            all_of(rest.iter().map(|p| {
                let (b, t) = (Band::of(p), Band::of(top));
                Some(b.above(t).is_none() && t.above(b).is_none())
            })),
        ]),
        _ => Some(false),
    };
    let (m7, m9, m10, m12) = (
        Band::total(f7, true),
        Band::total(f9, true),
        Band::total(f10, true),
        Band::total(f12, true),
    );
    let six = all_of([m7.above(m10), m9.at_least(m12)]);
    vec![
        (
            one.into(),
            format!(
                "l = 0.60 m, Q/HL [95 % interval] by case (H/L): {}",
                f3.iter()
                    .map(|p| format!(
                        "case {} ({:.4}) → {}",
                        p.case,
                        p.steepness,
                        Band::of(p).show()
                    ))
                    .collect::<Vec<_>>()
                    .join(", ")
            ),
        ),
        (
            two.into(),
            format!(
                "l = 0.20 m: {}; l = 0.60 m overtops from H/L {}",
                bands(f5, |p| format!("case {} ({:.4})", p.case, p.steepness)),
                if gentlest_overtopping.is_finite() {
                    format!("{gentlest_overtopping:.4}")
                } else {
                    "— (none)".into()
                }
            ),
        ),
        (
            three.into(),
            format!(
                "fig. 7 (tanθ → Q/HL [95 %]): {}",
                bands(&s7, |p| format!("{:.3}", p.tan_theta))
            ),
        ),
        (
            four.into(),
            format!(
                "Σ Q/HL over h': reflective {} (hc 0.04) vs {} (0.08); transmissive {} vs {}",
                sum7.show(),
                sum9.show(),
                sum10.show(),
                sum12.show()
            ),
        ),
        (
            five.into(),
            format!(
                "fig. 10 (tanθ → Q/HL [95 %]): {} (levelling = the intervals beyond {RISES_UP_TO} overlap the last one below)",
                bands(&s10, |p| format!("{:.3}", p.tan_theta))
            ),
        ),
        (
            six.into(),
            format!(
                "mean Q/HL over h': hc 0.04: reflective {} vs transmissive {}; hc 0.08: {} vs {}",
                m7.show(),
                m10.show(),
                m9.show(),
                m12.show()
            ),
        ),
    ]
}

pub(super) fn findings(data: &[(Figure, Vec<Point>)]) -> Vec<Finding> {
    let (f3, f5, f7, f9, f10, f12) = (
        by(data, "fig3"),
        by(data, "fig5"),
        by(data, "fig7"),
        by(data, "fig9"),
        by(data, "fig10"),
        by(data, "fig12"),
    );
    let over = |ps: &[Point]| {
        ps.iter()
            .filter(|p| p.q_hl > 0.0)
            .cloned()
            .collect::<Vec<_>>()
    };
    let case = |ps: &[Point], c: u8| ps.iter().find(|p| p.case == c).map_or(0.0, |p| p.q_hl);
    let sum = |ps: &[Point]| {
        ps.iter()
            .map(|p| p.q_hl)
            .filter(|v| v.is_finite())
            .fold(0.0, |a, b| a + b)
    };
    let quantum = |ps: &[Point]| {
        ps.iter()
            .map(|p| p.quantum)
            .filter(|q| q.is_finite())
            .fold(0.0, f64::max)
    };
    // 1. Only around H/L ≈ 0.02 with l = 0.6.
    let o3 = over(&f3);
    let f1 = Finding {
        text: "With l = 0.60 m (tanθ = 0.067) overtopping appears only around H/L ≈ 0.02 (case 8).",
        verdict: (!o3.is_empty()
            && o3
                .iter()
                .all(|p| STEEPNESS_AROUND_0_02.contains(&p.steepness)))
        .into(),
        evidence: format!(
            "l = 0.60 m, Q/HL by case (H/L): {}; one particle ≈ {:.4}",
            f3.iter()
                .map(|p| format!("case {} ({:.4}) → {:.4}", p.case, p.steepness, p.q_hl))
                .collect::<Vec<_>>()
                .join(", "),
            quantum(&f3)
        ),
    };
    // 2. l = 0.2: smaller steepness overtops too, and more.
    let o5 = over(&f5);
    let min_s = |ps: &[Point]| ps.iter().map(|p| p.steepness).fold(f64::INFINITY, f64::min);
    let show = |v: f64| {
        if v.is_finite() {
            format!("{v:.4}")
        } else {
            "—".into()
        }
    };
    let f2 = Finding {
        text: "With l = 0.20 m (tanθ = 0.2) waves of smaller steepness overtop too, and Q/HL is larger than with 0.60 m.",
        verdict: (o5.len() > o3.len() && min_s(&o5) < min_s(&o3) && case(&f5, 8) > case(&f3, 8))
            .into(),
        evidence: format!(
            "{} of {} cases overtop with l = 0.20 (smallest H/L {}) against {} of {} with l = 0.60 (smallest {}); case 8: Q/HL {:.4} vs {:.4}",
            o5.len(),
            f5.len(),
            show(min_s(&o5)),
            o3.len(),
            f3.len(),
            show(min_s(&o3)),
            case(&f5, 8),
            case(&f3, 8)
        ),
    };
    // 3. Reflective grows with tanθ up to 0.4.
    let s7 = by_slope(&f7);
    let q7 = quantum(&f7);
    let grows = |ps: &[Point], q: f64| {
        ps.len() >= 2
            && ps.windows(2).all(|w| w[1].q_hl >= w[0].q_hl - q)
            && ps.last().unwrap().q_hl > ps[0].q_hl
    };
    let f3f = Finding {
        text: "For the reflective type Q/HL grows with tanθ up to about 0.4.",
        verdict: grows(&s7, q7).into(),
        evidence: format!(
            "fig. 7 (tanθ → Q/HL): {} (one particle ≈ {q7:.4})",
            list(&s7, |p| format!("{:.3}", p.tan_theta))
        ),
    };
    // 4. Higher crest gives less, both types.
    let f4 = Finding {
        text: "A higher crest (hc = 0.08 m) gives less overtopping than hc = 0.04 m, for both types.",
        verdict: (sum(&f9) < sum(&f7) && sum(&f12) < sum(&f10)).into(),
        evidence: format!(
            "Σ Q/HL over h': reflective {:.4} (hc 0.04) vs {:.4} (0.08); transmissive {:.4} vs {:.4}",
            sum(&f7),
            sum(&f9),
            sum(&f10),
            sum(&f12)
        ),
    };
    // 5. Transmissive grows to 0.3, then levels off.
    let s10 = by_slope(&f10);
    let q10 = quantum(&f10);
    let (up, rest): (Vec<Point>, Vec<Point>) = s10
        .iter()
        .cloned()
        .partition(|p| p.tan_theta <= RISES_UP_TO);
    let level = up.last().is_some_and(|top| {
        rest.iter()
            .all(|p| (p.q_hl - top.q_hl).abs() <= q10.max(0.25 * top.q_hl))
    });
    let f5f = Finding {
        text: "For the transmissive type Q/HL grows up to tanθ ≈ 0.3 and then levels off.",
        verdict: (grows(&up, q10) && !rest.is_empty() && level).into(),
        evidence: format!(
            "fig. 10 (tanθ → Q/HL): {} (levelling = within max(one particle {q10:.4}, 25 %))",
            list(&s10, |p| format!("{:.3}", p.tan_theta))
        ),
    };
    // 6. Reflective > transmissive.
    let mean = |ps: &[Point]| sum(ps) / ps.len().max(1) as f64;
    let f6 = Finding {
        text: "The reflective type overtops more than the transmissive type.",
        verdict: (mean(&f7) > mean(&f10) && mean(&f9) >= mean(&f12)).into(),
        evidence: format!(
            "mean Q/HL over h': hc 0.04: reflective {:.4} vs transmissive {:.4}; hc 0.08: {:.4} vs {:.4}",
            mean(&f7),
            mean(&f10),
            mean(&f9),
            mean(&f12)
        ),
    };
    let mut out = vec![f1, f2, f3f, f4, f5f, f6];
    // Runs that measured waves are decided on their intervals instead.
    let measured = data
        .iter()
        .all(|(_, ps)| ps.iter().all(|p| p.q_hl_ci.is_some()));
    if measured && data.iter().any(|(_, ps)| !ps.is_empty()) {
        let decided = interval_findings([&f3, &f5, &f7, &f9, &f10, &f12]);
        for (f, (verdict, evidence)) in out.iter_mut().zip(decided) {
            f.verdict = verdict;
            f.evidence = evidence;
        }
    }
    let needs: [&[&[Point]]; 6] = [
        &[&f3],
        &[&f3, &f5],
        &[&f7],
        &[&f7, &f9, &f10, &f12],
        &[&f10],
        &[&f7, &f9, &f10, &f12],
    ];
    for (f, need) in out.iter_mut().zip(needs) {
        if need.iter().any(|ps| ps.is_empty()) {
            f.verdict = Verdict::NotRun;
            f.evidence = "not run: its figures were left out (`--figures`)".into();
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn point(case: u8, tan_theta: f64, steepness: f64, q: f64, half: f64) -> Point {
        Point {
            replicate: 0,
            case,
            toe_depth: 0.0,
            state: "succeeded".into(),
            b: 0.0,
            d: 10.0,
            q: 0.0,
            q_hl: q,
            quantum: 0.0005,
            h: 0.1,
            l: 4.5,
            c: 1.5,
            h_measured: true,
            c_measured: true,
            steepness,
            tan_theta,
            wall: 1.0,
            eurotop_q_hl: 0.0,
            first_entry: None,
            end_time: 40.0,
            q_hl_ci: Some([q - half, q + half]),
        }
    }

    #[test]
    fn three_valued_logic() {
        assert_eq!(all_of([Some(true), Some(true)]), Some(true));
        assert_eq!(all_of([Some(true), None]), None);
        assert_eq!(all_of([None, Some(false)]), Some(false));
        assert_eq!(any_of([Some(false), None]), None);
        assert_eq!(any_of([None, Some(true)]), Some(true));
        assert_eq!(any_of([Some(false), Some(false)]), Some(false));
        let band = |lo, hi| Band {
            lo,
            mean: 0.5 * (lo + hi),
            hi,
        };
        assert_eq!(band(0.2, 0.3).above(band(0.0, 0.1)), Some(true));
        assert_eq!(band(0.0, 0.1).above(band(0.2, 0.3)), Some(false));
        assert_eq!(band(0.0, 0.25).above(band(0.2, 0.3)), None);
        assert_eq!(band(0.0, 0.0).at_least(band(0.0, 0.0)), Some(true));
        assert_eq!(band(0.0, 0.0).overtops(), Some(false));
        assert_eq!(band(-0.01, 0.02).overtops(), None);
        assert_eq!(band(0.001, 0.02).overtops(), Some(true));
    }

    #[test]
    fn findings_are_decided_from_the_intervals() {
        let dry = |case, steepness| point(case, 0.067, steepness, 0.0, 0.0);
        let f3 = vec![
            dry(1, 0.08),
            dry(3, 0.05),
            point(8, 0.067, 0.021, 0.01, 0.002),
        ];
        let f5 = vec![
            point(3, 0.2, 0.012, 0.004, 0.001),
            point(8, 0.2, 0.021, 0.03, 0.005),
        ];
        let rising = |qs: &[f64], half: f64| -> Vec<Point> {
            qs.iter()
                .enumerate()
                .map(|(k, &q)| point(8, 0.1 + 0.1 * k as f64, 0.021, q, half))
                .collect()
        };
        let f7 = rising(&[0.01, 0.02, 0.03, 0.04], 0.002);
        let f9 = rising(&[0.0, 0.005, 0.01, 0.015], 0.001);
        let f10 = rising(&[0.004, 0.008, 0.012, 0.012], 0.002);
        let f12 = rising(&[0.0, 0.0, 0.0, 0.0], 0.0);
        let verdicts = |f7: &[Point]| -> Vec<Verdict> {
            interval_findings([&f3, &f5, f7, &f9, &f10, &f12])
                .into_iter()
                .map(|(v, _)| v)
                .collect()
        };
        assert_eq!(verdicts(&f7), [Verdict::Holds; 6]);
        // Figure 7's top point within the noise of the one below: growth is undecided.
        let mut close = f7.clone();
        close[3] = point(8, 0.4, 0.021, 0.031, 0.004);
        close[0] = point(8, 0.1, 0.021, 0.01, 0.025);
        assert_eq!(verdicts(&close)[2], Verdict::Undecided);
        // Wholly falling from one point to the next: it does not hold.
        let mut falling = f7.clone();
        falling[2] = point(8, 0.3, 0.021, 0.001, 0.0005);
        assert_eq!(verdicts(&falling)[2], Verdict::Fails);
    }
}
