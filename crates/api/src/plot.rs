//! Minimal scatter/line plots as SVG (axes, ticks, labels, legend, a shaded band): enough for the
//! reproduction's figures without a plotting dependency.

use std::fmt::Write as _;

use overtop_runner::raster::{Anchor, Canvas};

/// One series of points.
#[derive(Debug, Clone)]
pub struct Series {
    /// Legend label.
    pub label: String,
    /// (x, y) points.
    pub points: Vec<(f64, f64)>,
    /// Colour (CSS).
    pub colour: &'static str,
    /// Draw as a line (true) or markers (false).
    pub line: bool,
    /// Error bars: (x, [low, high]) drawn as vertical lines with caps.
    pub bars: Vec<(f64, [f64; 2])>,
}

/// A figure.
#[derive(Debug, Clone)]
pub struct Plot {
    /// Title.
    pub title: String,
    /// x-axis label with unit.
    pub x_label: String,
    /// y-axis label with unit.
    pub y_label: String,
    /// Series.
    pub series: Vec<Series>,
    /// A horizontal band [0, y] drawn shaded (the one-particle quantum), with its label.
    pub band: Option<(f64, String)>,
}

fn nice_max(v: f64) -> f64 {
    if v <= 0.0 || !v.is_finite() {
        return 1.0;
    }
    let p = 10f64.powf(v.log10().floor());
    for m in [1.0, 2.0, 2.5, 5.0, 10.0] {
        if m * p >= v {
            return m * p;
        }
    }
    10.0 * p
}

fn escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}

impl Plot {
    /// Axis ranges from 0 to a round number above the data.
    fn ranges(&self) -> (f64, f64) {
        let xs = self
            .series
            .iter()
            .flat_map(|s| s.points.iter().map(|p| p.0));
        let ys = self.series.iter().flat_map(|s| {
            s.points
                .iter()
                .map(|p| p.1)
                .chain(s.bars.iter().map(|b| b.1[1]))
        });
        let x_max = nice_max(xs.fold(0.0, f64::max) * 1.1);
        let y_max = nice_max(ys.fold(self.band.as_ref().map_or(0.0, |b| b.0), f64::max) * 1.1);
        (x_max, y_max)
    }

    /// The widest legend label at 12 px (the same font the SVG names first).
    fn legend_width(&self) -> f64 {
        self.series
            .iter()
            .map(|s| Canvas::text_width(&s.label, 12.0))
            .fold(0.0, f64::max)
    }

    /// The SVG document (640 × 420 px).
    pub fn svg(&self) -> String {
        let (w, h, left, right, top, bottom) = (640.0, 420.0, 80.0, 20.0, 40.0, 60.0);
        let (x_max, y_max) = self.ranges();
        let px = |x: f64| left + x / x_max * (w - left - right);
        let py = |y: f64| h - bottom - y / y_max * (h - top - bottom);
        let mut s = String::new();
        let _ = writeln!(
            s,
            "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{w}\" height=\"{h}\" font-family=\"DejaVu Sans, sans-serif\" font-size=\"12\">"
        );
        let _ = writeln!(s, "<rect width=\"100%\" height=\"100%\" fill=\"white\"/>");
        let _ = writeln!(
            s,
            "<text x=\"{}\" y=\"22\" text-anchor=\"middle\" font-size=\"14\">{}</text>",
            w / 2.0,
            escape(&self.title)
        );
        if let Some((band, label)) = &self.band {
            let _ = writeln!(
                s,
                "<rect x=\"{left}\" y=\"{}\" width=\"{}\" height=\"{}\" fill=\"#ccc\" opacity=\"0.5\"/><text x=\"{}\" y=\"{}\" font-size=\"10\" fill=\"#555\">{}</text>",
                py(*band),
                w - left - right,
                py(0.0) - py(*band),
                left + 4.0,
                py(*band) - 3.0,
                escape(label)
            );
        }
        let _ = writeln!(
            s,
            "<line x1=\"{left}\" y1=\"{}\" x2=\"{}\" y2=\"{}\" stroke=\"black\"/>",
            py(0.0),
            w - right,
            py(0.0)
        );
        let _ = writeln!(
            s,
            "<line x1=\"{left}\" y1=\"{}\" x2=\"{left}\" y2=\"{top}\" stroke=\"black\"/>",
            py(0.0)
        );
        for k in 0..=5 {
            let (xv, yv) = (x_max * k as f64 / 5.0, y_max * k as f64 / 5.0);
            let _ = writeln!(
                s,
                "<line x1=\"{0}\" y1=\"{1}\" x2=\"{0}\" y2=\"{2}\" stroke=\"black\"/><text x=\"{0}\" y=\"{3}\" text-anchor=\"middle\">{4}</text>",
                px(xv),
                py(0.0),
                py(0.0) + 5.0,
                py(0.0) + 18.0,
                fmt(xv)
            );
            let _ = writeln!(
                s,
                "<line x1=\"{0}\" y1=\"{1}\" x2=\"{2}\" y2=\"{1}\" stroke=\"black\"/><text x=\"{3}\" y=\"{4}\" text-anchor=\"end\">{5}</text>",
                left - 5.0,
                py(yv),
                left,
                left - 8.0,
                py(yv) + 4.0,
                fmt(yv)
            );
        }
        let _ = writeln!(
            s,
            "<text x=\"{}\" y=\"{}\" text-anchor=\"middle\">{}</text>",
            (left + w - right) / 2.0,
            h - 20.0,
            escape(&self.x_label)
        );
        let _ = writeln!(
            s,
            "<text x=\"18\" y=\"{}\" text-anchor=\"middle\" transform=\"rotate(-90 18 {})\">{}</text>",
            (top + h - bottom) / 2.0,
            (top + h - bottom) / 2.0,
            escape(&self.y_label)
        );
        let legend_x = w - right - 22.0 - self.legend_width();
        for (k, series) in self.series.iter().enumerate() {
            let mut pts = series.points.clone();
            pts.sort_by(|a, b| a.0.total_cmp(&b.0));
            if series.line {
                let path: Vec<String> = pts
                    .iter()
                    .map(|(x, y)| format!("{:.1},{:.1}", px(*x), py(y.min(y_max))))
                    .collect();
                let _ = writeln!(
                    s,
                    "<polyline points=\"{}\" fill=\"none\" stroke=\"{}\" stroke-width=\"1.5\" stroke-dasharray=\"5,3\"/>",
                    path.join(" "),
                    series.colour
                );
            } else {
                for (x, [lo, hi]) in &series.bars {
                    let (x, lo, hi) = (px(*x), py(lo.max(0.0)), py(hi.min(y_max)));
                    let _ = writeln!(
                        s,
                        "<path d=\"M{:.1},{lo:.1}V{hi:.1}M{:.1},{lo:.1}h8M{:.1},{hi:.1}h8\" stroke=\"{}\" fill=\"none\"/>",
                        x,
                        x - 4.0,
                        x - 4.0,
                        series.colour
                    );
                }
                for (x, y) in &pts {
                    let _ = writeln!(
                        s,
                        "<circle cx=\"{:.1}\" cy=\"{:.1}\" r=\"4\" fill=\"{}\"/>",
                        px(*x),
                        py(*y),
                        series.colour
                    );
                }
            }
            let ly = top + 14.0 + 16.0 * k as f64;
            let _ = writeln!(
                s,
                "<rect x=\"{}\" y=\"{}\" width=\"12\" height=\"4\" fill=\"{}\"/><text x=\"{}\" y=\"{}\">{}</text>",
                legend_x,
                ly - 4.0,
                series.colour,
                legend_x + 18.0,
                ly,
                escape(&series.label)
            );
        }
        s.push_str("</svg>\n");
        s
    }

    /// A raster of the same figure, with its title, axis titles, tick labels, legend and the
    /// band's label set in the embedded font ([`overtop_runner::raster`]): (width, height, RGB).
    pub fn raster(&self) -> (usize, usize, Vec<u8>) {
        let (w, h, left, right, top, bottom) = (640usize, 420usize, 80.0, 20.0, 40.0, 60.0);
        let (wf, hf) = (w as f64, h as f64);
        let (x_max, y_max) = self.ranges();
        let px = |x: f64| left + x / x_max * (wf - left - right);
        let py = |y: f64| hf - bottom - y / y_max * (hf - top - bottom);
        let (black, grey) = ([0, 0, 0], [85, 85, 85]);
        let mut c = Canvas::new(w, h);
        c.text(wf / 2.0, 22.0, &self.title, 14.0, black, Anchor::Middle);
        if let Some((band, label)) = &self.band {
            c.fill_rect(left, py(*band), wf - right, py(0.0), [225, 225, 225]);
            c.text(
                left + 4.0,
                py(*band) - 3.0,
                label,
                10.0,
                grey,
                Anchor::Start,
            );
        }
        c.line(left, py(0.0), wf - right, py(0.0), black);
        c.line(left, py(0.0), left, top, black);
        for k in 0..=5 {
            let (xv, yv) = (x_max * k as f64 / 5.0, y_max * k as f64 / 5.0);
            c.line(px(xv), py(0.0), px(xv), py(0.0) + 5.0, black);
            c.text(
                px(xv),
                py(0.0) + 18.0,
                &fmt(xv),
                12.0,
                black,
                Anchor::Middle,
            );
            c.line(left - 5.0, py(yv), left, py(yv), black);
            c.text(left - 8.0, py(yv) + 4.0, &fmt(yv), 12.0, black, Anchor::End);
        }
        c.text(
            (left + wf - right) / 2.0,
            hf - 20.0,
            &self.x_label,
            12.0,
            black,
            Anchor::Middle,
        );
        c.text_up(
            22.0,
            (top + hf - bottom) / 2.0,
            &self.y_label,
            12.0,
            black,
            Anchor::Middle,
        );
        let legend_x = wf - right - 22.0 - self.legend_width();
        for (k, series) in self.series.iter().enumerate() {
            let colour = rgb(series.colour);
            let mut pts = series.points.clone();
            pts.sort_by(|a, b| a.0.total_cmp(&b.0));
            if series.line {
                for p in pts.windows(2) {
                    let (x0, y0) = (px(p[0].0), py(p[0].1.min(y_max)));
                    let (x1, y1) = (px(p[1].0), py(p[1].1.min(y_max)));
                    c.line(x0, y0, x1, y1, colour);
                    c.line(x0, y0 + 1.0, x1, y1 + 1.0, colour);
                }
            } else {
                for &(x, [lo, hi]) in &series.bars {
                    let (x, lo, hi) = (px(x), py(lo.max(0.0)), py(hi.min(y_max)));
                    c.line(x, lo, x, hi, colour);
                    c.line(x - 4.0, lo, x + 4.0, lo, colour);
                    c.line(x - 4.0, hi, x + 4.0, hi, colour);
                }
                for &(x, y) in &pts {
                    c.disc(px(x), py(y), 4.0, colour);
                }
            }
            let ly = top + 14.0 + 16.0 * k as f64;
            c.fill_rect(legend_x, ly - 4.0, legend_x + 12.0, ly, colour);
            c.text(
                legend_x + 18.0,
                ly,
                &series.label,
                12.0,
                black,
                Anchor::Start,
            );
        }
        (w, h, c.rgb)
    }
}

fn rgb(css: &str) -> [u8; 3] {
    let hex = css.trim_start_matches('#');
    let v = u32::from_str_radix(hex, 16).unwrap_or(0);
    [(v >> 16) as u8, (v >> 8) as u8, v as u8]
}

fn fmt(v: f64) -> String {
    if v == 0.0 {
        "0".into()
    } else if v.abs() >= 0.01 {
        format!("{}", (v * 1000.0).round() / 1000.0)
    } else {
        format!("{v:.1e}")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The PNG carries its text: ink where the title, the axis titles and the tick labels go,
    /// none there without them.
    #[test]
    fn the_raster_has_its_labels() {
        let plot = |title: &str, x: &str, y: &str, legend: &str, band: &str| Plot {
            title: title.into(),
            x_label: x.into(),
            y_label: y.into(),
            series: vec![Series {
                label: legend.into(),
                points: vec![(0.01, 1e-3), (0.02, 2e-3)],
                colour: "#1f5fbf",
                line: false,
                bars: vec![(0.01, [5e-4, 1.5e-3])],
            }],
            band: Some((5e-4, band.into())),
        };
        let ink =
            |(w, _, rgb): &(usize, usize, Vec<u8>), x0: usize, x1: usize, y0: usize, y1: usize| {
                (y0..y1)
                    .flat_map(|y| (x0..x1).map(move |x| (x, y)))
                    .filter(|&(x, y)| rgb[(y * w + x) * 3] < 200)
                    .count()
            };
        let labelled = plot(
            "Figure 7",
            "wave steepness H/L (-)",
            "Q/(H·L) (-)",
            "MPS (overtop)",
            "one particle",
        )
        .raster();
        let bare = plot("", "", "", "", "").raster();
        // y runs to 2.5e-3 over 320 px, so the band's top (5e-4) is at 296 px and its label
        // just above it, at the left; the legend's text right of its swatch at the top right.
        for (what, x0, x1, y0, y1) in [
            ("title", 250, 390, 8, 28),
            ("x-axis title", 250, 450, 385, 405),
            ("y-axis title", 8, 26, 150, 320),
            ("legend", 536, 596, 44, 60),
            ("band label", 84, 160, 283, 296),
        ] {
            assert!(ink(&labelled, x0, x1, y0, y1) > 30, "{what}");
            assert_eq!(ink(&bare, x0, x1, y0, y1), 0, "{what} without text");
        }
        assert!(ink(&bare, 20, 75, 40, 370) > 30, "the y tick labels");
        assert!(ink(&bare, 80, 630, 366, 380) > 30, "the x tick labels");
    }
}
