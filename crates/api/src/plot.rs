//! Minimal scatter/line plots as SVG (axes, ticks, labels, legend, a shaded band): enough for the
//! reproduction's figures without a plotting dependency.

use std::fmt::Write as _;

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
        let ys = self
            .series
            .iter()
            .flat_map(|s| s.points.iter().map(|p| p.1));
        let x_max = nice_max(xs.fold(0.0, f64::max) * 1.1);
        let y_max = nice_max(ys.fold(self.band.as_ref().map_or(0.0, |b| b.0), f64::max) * 1.1);
        (x_max, y_max)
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
            "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{w}\" height=\"{h}\" font-family=\"sans-serif\" font-size=\"12\">"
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
                w - right - 190.0,
                ly - 4.0,
                series.colour,
                w - right - 172.0,
                ly,
                escape(&series.label)
            );
        }
        s.push_str("</svg>\n");
        s
    }

    /// A raster of the same figure (markers, lines, band, axes and ticks; the labels are in the
    /// SVG): (width, height, RGB).
    pub fn raster(&self) -> (usize, usize, Vec<u8>) {
        let (w, h, left, right, top, bottom) = (640usize, 420usize, 80.0, 20.0, 40.0, 60.0);
        let (x_max, y_max) = self.ranges();
        let px = |x: f64| left + x / x_max * (w as f64 - left - right);
        let py = |y: f64| h as f64 - bottom - y / y_max * (h as f64 - top - bottom);
        let mut img = vec![255u8; w * h * 3];
        let put = |x: f64, y: f64, c: [u8; 3], img: &mut Vec<u8>| {
            let (x, y) = (x.round() as i64, y.round() as i64);
            if x >= 0 && y >= 0 && (x as usize) < w && (y as usize) < h {
                let o = (y as usize * w + x as usize) * 3;
                img[o..o + 3].copy_from_slice(&c);
            }
        };
        if let Some((band, _)) = &self.band {
            for yy in py(*band) as usize..py(0.0) as usize {
                for xx in left as usize..(w as f64 - right) as usize {
                    put(xx as f64, yy as f64, [225, 225, 225], &mut img);
                }
            }
        }
        let line = |x0: f64, y0: f64, x1: f64, y1: f64, c: [u8; 3], img: &mut Vec<u8>| {
            let n = ((x1 - x0).abs().max((y1 - y0).abs()) as usize).max(1);
            for k in 0..=n {
                let t = k as f64 / n as f64;
                put(x0 + t * (x1 - x0), y0 + t * (y1 - y0), c, img);
            }
        };
        line(
            left,
            py(0.0),
            w as f64 - right,
            py(0.0),
            [0, 0, 0],
            &mut img,
        );
        line(left, py(0.0), left, top, [0, 0, 0], &mut img);
        for k in 0..=5 {
            let (xv, yv) = (px(x_max * k as f64 / 5.0), py(y_max * k as f64 / 5.0));
            line(xv, py(0.0), xv, py(0.0) + 5.0, [0, 0, 0], &mut img);
            line(left - 5.0, yv, left, yv, [0, 0, 0], &mut img);
        }
        for series in &self.series {
            let c = rgb(series.colour);
            let mut pts = series.points.clone();
            pts.sort_by(|a, b| a.0.total_cmp(&b.0));
            if series.line {
                for p in pts.windows(2) {
                    line(
                        px(p[0].0),
                        py(p[0].1.min(y_max)),
                        px(p[1].0),
                        py(p[1].1.min(y_max)),
                        c,
                        &mut img,
                    );
                }
            } else {
                for (x, y) in pts {
                    for dy in -4i64..=4 {
                        for dx in -4i64..=4 {
                            if dx * dx + dy * dy <= 16 {
                                put(px(x) + dx as f64, py(y) + dy as f64, c, &mut img);
                            }
                        }
                    }
                }
            }
        }
        (w, h, img)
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
