//! Files a run writes: `result.json`, `series.csv`, ParaView frames (`frames/*.vtu` + `frames.pvd`)
//! and PNG snapshots coloured by pressure.

use std::fmt::Write as _;
use std::fs;
use std::io;
use std::path::Path;

use overtop_mps::flume::audit::Hole;
use overtop_mps::flume::{FlumeCase, FlumeResult, FlumeRun};
use overtop_mps::{ParticleKind, Particles};

use crate::raster::{Anchor, Canvas};

/// `series.csv`: time, paddle position, the (hat) strip, top-particle and box-strip elevation of
/// every gauge, B(t); when the run measures waves one by one, also the measured wave a sample
/// falls in (`wave`, from 0; empty outside them) and that wave's overtopped volume
/// (`wave_volume_m2`).
pub fn series_csv(run: &FlumeRun, result: &FlumeResult) -> String {
    let s = run.series();
    let gauges = run.gauges();
    let mut out = String::from("time_s,paddle_m");
    for g in gauges {
        let _ = write!(out, ",eta_{}_strip_m", g.name);
    }
    for g in gauges {
        let _ = write!(out, ",eta_{}_top_m", g.name);
    }
    for g in gauges {
        let _ = write!(out, ",eta_{}_box_m", g.name);
    }
    let per_wave = result.overtopping.per_wave.as_ref();
    out.push_str(if per_wave.is_some() {
        ",B,wave,wave_volume_m2\n"
    } else {
        ",B\n"
    });
    let b = run.b_series();
    for (k, (t, paddle)) in s.time.iter().zip(&s.paddle).enumerate() {
        let _ = write!(out, "{t:.4},{paddle:.6}");
        for g in 0..gauges.len() {
            let _ = write!(out, ",{:.6}", s.strip[g][k]);
        }
        for g in 0..gauges.len() {
            let _ = write!(out, ",{:.6}", s.top[g][k]);
        }
        for g in 0..gauges.len() {
            let _ = write!(out, ",{:.6}", s.boxed[g][k]);
        }
        let _ = write!(out, ",{}", b[k]);
        if let Some(w) = per_wave {
            let wave = ((t - w.first_window_start) / w.period).floor();
            match w.volumes.get(wave as usize) {
                Some(volume) if wave >= 0.0 => {
                    let _ = write!(out, ",{wave},{volume:.6e}");
                }
                _ => out.push_str(",,"),
            }
        }
        out.push('\n');
    }
    out
}

/// Writes `result.json` and `series.csv` into `dir`.
pub fn write_result(dir: &Path, run: &FlumeRun, result: &FlumeResult) -> io::Result<()> {
    fs::create_dir_all(dir)?;
    fs::write(
        dir.join("result.json"),
        serde_json::to_string_pretty(result).map_err(io::Error::other)?,
    )?;
    fs::write(dir.join("series.csv"), series_csv(run, result))
}

/// One ParaView frame (VTK XML unstructured grid, ASCII) of the particles still in the domain:
/// vertices with pressure, velocity, number density, kind (0 fluid, 1 wall, 2 dummy) and id.
pub fn vtu(p: &Particles) -> String {
    let keep: Vec<usize> = (0..p.len())
        .filter(|&i| p.kind[i] != ParticleKind::Outside)
        .collect();
    let n = keep.len();
    let mut s = String::with_capacity(n * 120);
    let _ = writeln!(
        s,
        "<?xml version=\"1.0\"?>\n<VTKFile type=\"UnstructuredGrid\" version=\"0.1\" byte_order=\"LittleEndian\">\n\
         <UnstructuredGrid><Piece NumberOfPoints=\"{n}\" NumberOfCells=\"{n}\">\n<Points><DataArray type=\"Float64\" NumberOfComponents=\"3\" format=\"ascii\">"
    );
    for &i in &keep {
        let _ = writeln!(s, "{} {} 0", p.x[i], p.y[i]);
    }
    s.push_str("</DataArray></Points>\n<Cells><DataArray type=\"Int64\" Name=\"connectivity\" format=\"ascii\">\n");
    for k in 0..n {
        let _ = write!(s, "{k} ");
    }
    s.push_str("\n</DataArray><DataArray type=\"Int64\" Name=\"offsets\" format=\"ascii\">\n");
    for k in 1..=n {
        let _ = write!(s, "{k} ");
    }
    s.push_str("\n</DataArray><DataArray type=\"UInt8\" Name=\"types\" format=\"ascii\">\n");
    s.push_str(&"1 ".repeat(n));
    s.push_str("\n</DataArray></Cells>\n<PointData Scalars=\"pressure\">\n");
    s.push_str("<DataArray type=\"Float64\" Name=\"pressure\" format=\"ascii\">\n");
    for &i in &keep {
        let _ = write!(s, "{} ", p.pressure[i]);
    }
    s.push_str("\n</DataArray><DataArray type=\"Float64\" Name=\"velocity\" NumberOfComponents=\"3\" format=\"ascii\">\n");
    for &i in &keep {
        let _ = write!(s, "{} {} 0 ", p.vx[i], p.vy[i]);
    }
    s.push_str(
        "\n</DataArray><DataArray type=\"Float64\" Name=\"number_density\" format=\"ascii\">\n",
    );
    for &i in &keep {
        let _ = write!(s, "{} ", p.number_density[i]);
    }
    s.push_str("\n</DataArray><DataArray type=\"UInt8\" Name=\"kind\" format=\"ascii\">\n");
    for &i in &keep {
        let _ = write!(s, "{} ", p.kind[i] as u8);
    }
    // The storage order is not the particles' identity (particles outside are left out, and
    // `solver.reorder_steps` sorts the storage): a particle is followed from frame to frame by id.
    s.push_str("\n</DataArray><DataArray type=\"UInt32\" Name=\"id\" format=\"ascii\">\n");
    for &i in &keep {
        let _ = write!(s, "{} ", p.id[i]);
    }
    s.push_str("\n</DataArray></PointData>\n</Piece></UnstructuredGrid>\n</VTKFile>\n");
    s
}

/// The `.pvd` index of frames `(time, file name relative to the index)`.
pub fn pvd(frames: &[(f64, String)]) -> String {
    let mut s = String::from(
        "<?xml version=\"1.0\"?>\n<VTKFile type=\"Collection\" version=\"0.1\">\n<Collection>\n",
    );
    for (t, file) in frames {
        let _ = writeln!(s, "<DataSet timestep=\"{t}\" file=\"{file}\"/>");
    }
    s.push_str("</Collection>\n</VTKFile>\n");
    s
}

/// A view of the flume for a snapshot: the rectangle [x0, x1] × [y0, y1] (m) at `scale` px/m.
#[derive(Debug, Clone, Copy)]
pub struct View {
    /// Left (m).
    pub x0: f64,
    /// Right (m).
    pub x1: f64,
    /// Bottom (m).
    pub y0: f64,
    /// Top (m).
    pub y1: f64,
    /// Pixels per metre.
    pub scale: f64,
}

/// Blue (0) → cyan → yellow → red (1).
fn colour(v: f64) -> [u8; 3] {
    let v = v.clamp(0.0, 1.0);
    let stops = [
        [30.0, 60.0, 200.0],
        [40.0, 200.0, 230.0],
        [250.0, 220.0, 40.0],
        [210.0, 30.0, 30.0],
    ];
    let x = v * 3.0;
    let k = (x.floor() as usize).min(2);
    let f = x - k as f64;
    let mut c = [0u8; 3];
    for (ch, out) in c.iter_mut().enumerate() {
        *out = (stops[k][ch] * (1.0 - f) + stops[k + 1][ch] * f) as u8;
    }
    c
}

/// Renders the particles in `view` as an RGB image: fluid coloured by pressure from 0 to
/// `p_max` (Pa), walls grey, dummies dark grey, on white. Returns (width, height, pixels).
pub fn render(p: &Particles, view: View, l0: f64, p_max: f64) -> (usize, usize, Vec<u8>) {
    let w = ((view.x1 - view.x0) * view.scale).ceil().max(1.0) as usize;
    let h = ((view.y1 - view.y0) * view.scale).ceil().max(1.0) as usize;
    let mut img = vec![255u8; w * h * 3];
    let radius = (0.5 * l0 * view.scale).max(1.0);
    let r = radius.ceil() as i64;
    for i in 0..p.len() {
        let c = match p.kind[i] {
            ParticleKind::Fluid => colour(p.pressure[i] / p_max),
            ParticleKind::Wall => [140, 140, 140],
            ParticleKind::Dummy => [90, 90, 90],
            ParticleKind::Outside => continue,
        };
        let px = (p.x[i] - view.x0) * view.scale;
        let py = (view.y1 - p.y[i]) * view.scale;
        for dy in -r..=r {
            for dx in -r..=r {
                if ((dx * dx + dy * dy) as f64) > radius * radius {
                    continue;
                }
                let (x, y) = (px as i64 + dx, py as i64 + dy);
                if x >= 0 && y >= 0 && (x as usize) < w && (y as usize) < h {
                    let o = (y as usize * w + x as usize) * 3;
                    img[o..o + 3].copy_from_slice(&c);
                }
            }
        }
    }
    (w, h, img)
}

/// A snapshot: [`render`]'s image of `view` with a strip beneath it that gives the time `t`
/// (s), a length scale and the pressure colour bar from 0 to `p_max` (Pa). `.png()` encodes it.
pub fn snapshot(p: &Particles, view: View, l0: f64, p_max: f64, t: f64) -> Canvas {
    const STRIP: usize = 44;
    let (w, h, rgb) = render(p, view, l0, p_max);
    let mut c = Canvas::new(w, h + STRIP);
    c.rgb[..rgb.len()].copy_from_slice(&rgb);
    let (black, base) = ([0, 0, 0], (h + 30) as f64);
    let size = 13.0;
    c.text(
        8.0,
        base,
        &format!("t = {t:.3} s"),
        size,
        black,
        Anchor::Start,
    );
    // The scale bar: the longest round length within a sixth of the view.
    let metres = [0.01, 0.02, 0.05, 0.1, 0.2, 0.5, 1.0, 2.0]
        .into_iter()
        .rev()
        .find(|&m| m * view.scale <= w as f64 / 6.0)
        .unwrap_or(0.01);
    let (x0, x1) = (110.0, 110.0 + metres * view.scale);
    let bar_y = base - 5.0;
    c.fill_rect(x0, bar_y - 1.0, x1, bar_y + 1.0, black);
    c.line(x0, bar_y - 5.0, x0, bar_y + 5.0, black);
    c.line(x1, bar_y - 5.0, x1, bar_y + 5.0, black);
    let label = if metres < 1.0 {
        format!("{} cm", (metres * 100.0).round())
    } else {
        format!("{metres} m")
    };
    c.text(x1 + 6.0, base, &label, size, black, Anchor::Start);
    // The colour bar, right-aligned.
    let bar_w = (w as f64 / 4.0).clamp(60.0, 240.0);
    let title = "pressure (Pa)";
    let (b1, b0) = (
        w as f64 - 8.0 - Canvas::text_width(&format!("{p_max:.0}"), 11.0) / 2.0,
        0.0,
    );
    let b0 = (b1 - bar_w).max(b0);
    let (top, bottom) = ((h + 8) as f64, (h + 20) as f64);
    for x in b0.round() as i64..b1.round() as i64 {
        let v = (x as f64 - b0) / (b1 - b0);
        c.fill_rect(x as f64, top, x as f64 + 1.0, bottom, colour(v));
    }
    for (v, text) in [
        (0.0, "0".to_string()),
        (0.5, format!("{:.0}", p_max / 2.0)),
        (1.0, format!("{p_max:.0}")),
    ] {
        let x = b0 + v * (b1 - b0);
        c.line(x, bottom, x, bottom + 3.0, black);
        c.text(x, bottom + 14.0, &text, 11.0, black, Anchor::Middle);
    }
    c.text(b0 - 8.0, bottom, title, size, black, Anchor::End);
    c
}

/// The two views of a run's snapshots: the whole flume (200 px/m) and the structure close up
/// (600 px/m, 1 m either side of the slope).
pub fn flume_views(case: &FlumeCase) -> [View; 2] {
    let crest_x = case.flume.breakwater_x + case.breakwater.slope_length;
    let full = View {
        x0: -0.3,
        x1: case.flume.length + 0.1,
        y0: -0.1,
        y1: case.flume.wall_height.min(case.flume.depth * 2.5) + 0.05,
        scale: 200.0,
    };
    let close = View {
        x0: (case.flume.breakwater_x - 1.0).max(-0.3),
        x1: (crest_x + 1.0).min(case.flume.length + 0.1),
        y0: -0.05,
        y1: case.flume.depth + case.breakwater.crest_height + 0.2,
        scale: 600.0,
    };
    [full, close]
}

/// `overtop geometry --png`: the views stacked top to bottom, particles by kind (fluid blue, wall
/// grey, dummy dark grey) and every audit hole ringed in red, as one PNG.
pub fn geometry_png(p: &Particles, holes: &[Hole], views: &[View], l0: f64) -> Vec<u8> {
    let gap = 10;
    let images: Vec<(usize, usize, Vec<u8>)> = views
        .iter()
        .map(|&view| {
            // Pressure 0 everywhere at rest: every fluid particle gets the scale's first colour.
            let (w, h, mut rgb) = render(p, view, l0, 1.0);
            for hole in holes {
                ring(&mut rgb, w, h, view, [hole.x, hole.y], 1.5 * l0);
            }
            (w, h, rgb)
        })
        .collect();
    let width = images.iter().map(|i| i.0).max().unwrap_or(1);
    let height = images.iter().map(|i| i.1 + gap).sum::<usize>().max(1);
    let mut out = vec![255u8; width * height * 3];
    let mut top = 0;
    for (w, h, rgb) in &images {
        for row in 0..*h {
            let o = ((top + row) * width) * 3;
            out[o..o + w * 3].copy_from_slice(&rgb[row * w * 3..(row + 1) * w * 3]);
        }
        top += h + gap;
    }
    png(width, height, &out)
}

/// A red ring of `radius` (m) around `centre` (m), two pixels wide, at least 4 px across.
fn ring(rgb: &mut [u8], w: usize, h: usize, view: View, centre: [f64; 2], radius: f64) {
    let (cx, cy) = (
        (centre[0] - view.x0) * view.scale,
        (view.y1 - centre[1]) * view.scale,
    );
    let r = (radius * view.scale).max(4.0);
    let n = (r + 2.0).ceil() as i64;
    for dy in -n..=n {
        for dx in -n..=n {
            let d = ((dx * dx + dy * dy) as f64).sqrt();
            let (x, y) = (cx as i64 + dx, cy as i64 + dy);
            if (d - r).abs() <= 1.0 && x >= 0 && y >= 0 && (x as usize) < w && (y as usize) < h {
                let o = (y as usize * w + x as usize) * 3;
                rgb[o..o + 3].copy_from_slice(&[230, 20, 20]);
            }
        }
    }
}

/// Encodes an RGB image as PNG, compressed with [`deflate`] (no dependency).
pub fn png(width: usize, height: usize, rgb: &[u8]) -> Vec<u8> {
    let mut raw = Vec::with_capacity((width * 3 + 1) * height);
    for row in rgb.chunks(width * 3) {
        raw.push(0);
        raw.extend_from_slice(row);
    }
    let mut zlib = vec![0x78, 0x01];
    zlib.extend_from_slice(&deflate(&raw));
    zlib.extend_from_slice(&adler32(&raw).to_be_bytes());
    let mut out = vec![0x89, b'P', b'N', b'G', 0x0d, 0x0a, 0x1a, 0x0a];
    let mut header = Vec::with_capacity(13);
    header.extend_from_slice(&(width as u32).to_be_bytes());
    header.extend_from_slice(&(height as u32).to_be_bytes());
    header.extend_from_slice(&[8, 2, 0, 0, 0]);
    chunk(&mut out, b"IHDR", &header);
    chunk(&mut out, b"IDAT", &zlib);
    chunk(&mut out, b"IEND", &[]);
    out
}

/// Bits written least-significant first, as deflate wants.
struct BitWriter {
    out: Vec<u8>,
    acc: u64,
    n: u32,
}

impl BitWriter {
    fn put(&mut self, value: u32, bits: u32) {
        self.acc |= (value as u64) << self.n;
        self.n += bits;
        while self.n >= 8 {
            self.out.push(self.acc as u8);
            self.acc >>= 8;
            self.n -= 8;
        }
    }

    /// A Huffman code (given most-significant bit first).
    fn code(&mut self, code: u32, len: u32) {
        let reversed = code.reverse_bits() >> (32 - len);
        self.put(reversed, len);
    }

    fn finish(mut self) -> Vec<u8> {
        if self.n > 0 {
            self.out.push(self.acc as u8);
        }
        self.out
    }
}

/// The fixed-Huffman code of a literal/length symbol (RFC 1951 §3.2.6).
fn fixed_code(symbol: u32) -> (u32, u32) {
    match symbol {
        0..=143 => (0x30 + symbol, 8),
        144..=255 => (0x190 + symbol - 144, 9),
        256..=279 => (symbol - 256, 7),
        _ => (0xc0 + symbol - 280, 8),
    }
}

const LENGTH_BASE: [u32; 29] = [
    3, 4, 5, 6, 7, 8, 9, 10, 11, 13, 15, 17, 19, 23, 27, 31, 35, 43, 51, 59, 67, 83, 99, 115, 131,
    163, 195, 227, 258,
];
const LENGTH_EXTRA: [u32; 29] = [
    0, 0, 0, 0, 0, 0, 0, 0, 1, 1, 1, 1, 2, 2, 2, 2, 3, 3, 3, 3, 4, 4, 4, 4, 5, 5, 5, 5, 0,
];
const DIST_BASE: [u32; 30] = [
    1, 2, 3, 4, 5, 7, 9, 13, 17, 25, 33, 49, 65, 97, 129, 193, 257, 385, 513, 769, 1025, 1537,
    2049, 3073, 4097, 6145, 8193, 12289, 16385, 24577,
];
const DIST_EXTRA: [u32; 30] = [
    0, 0, 0, 0, 1, 1, 2, 2, 3, 3, 4, 4, 5, 5, 6, 6, 7, 7, 8, 8, 9, 9, 10, 10, 11, 11, 12, 12, 13,
    13,
];

/// Deflate (RFC 1951) in one fixed-Huffman block with greedy LZ77 matching over a 32 KiB window
/// (a hash of 3-byte prefixes, the latest position per hash): plain, fast, and plenty for
/// images that are mostly background.
pub fn deflate(data: &[u8]) -> Vec<u8> {
    const WINDOW: usize = 32 * 1024;
    const HASH: usize = 1 << 15;
    let mut w = BitWriter {
        out: Vec::with_capacity(data.len() / 8 + 16),
        acc: 0,
        n: 0,
    };
    w.put(1, 1); // final block
    w.put(1, 2); // fixed Huffman
    let mut head = vec![usize::MAX; HASH];
    let hash = |i: usize| {
        ((data[i] as usize) << 10 ^ (data[i + 1] as usize) << 5 ^ data[i + 2] as usize) & (HASH - 1)
    };
    let mut i = 0;
    while i < data.len() {
        let mut best = (0usize, 0usize);
        if i + 3 <= data.len() {
            let h = hash(i);
            let candidate = head[h];
            head[h] = i;
            if candidate != usize::MAX && i - candidate <= WINDOW {
                let max = (data.len() - i).min(258);
                let len = (0..max)
                    .take_while(|&k| data[candidate + k] == data[i + k])
                    .count();
                if len >= 3 {
                    best = (len, i - candidate);
                }
            }
        }
        if best.0 >= 3 {
            let (len, dist) = best;
            let li = LENGTH_BASE
                .iter()
                .rposition(|&b| b as usize <= len)
                .unwrap_or(0);
            let (code, bits) = fixed_code(257 + li as u32);
            w.code(code, bits);
            w.put(len as u32 - LENGTH_BASE[li], LENGTH_EXTRA[li]);
            let di = DIST_BASE
                .iter()
                .rposition(|&b| b as usize <= dist)
                .unwrap_or(0);
            w.code(di as u32, 5);
            w.put(dist as u32 - DIST_BASE[di], DIST_EXTRA[di]);
            for k in i + 1..(i + len).min(data.len().saturating_sub(2)) {
                head[hash(k)] = k;
            }
            i += len;
        } else {
            let (code, bits) = fixed_code(data[i] as u32);
            w.code(code, bits);
            i += 1;
        }
    }
    let (code, bits) = fixed_code(256);
    w.code(code, bits);
    w.finish()
}

fn chunk(out: &mut Vec<u8>, kind: &[u8; 4], data: &[u8]) {
    out.extend_from_slice(&(data.len() as u32).to_be_bytes());
    let start = out.len();
    out.extend_from_slice(kind);
    out.extend_from_slice(data);
    let crc = crc32(&out[start..]);
    out.extend_from_slice(&crc.to_be_bytes());
}

fn crc32(data: &[u8]) -> u32 {
    let mut crc = 0xffff_ffffu32;
    for &b in data {
        crc ^= b as u32;
        for _ in 0..8 {
            crc = if crc & 1 != 0 {
                0xedb8_8320 ^ (crc >> 1)
            } else {
                crc >> 1
            };
        }
    }
    !crc
}

fn adler32(data: &[u8]) -> u32 {
    let (mut a, mut b) = (1u32, 0u32);
    for chunk in data.chunks(5552) {
        for &x in chunk {
            a += x as u32;
            b += a;
        }
        a %= 65_521;
        b %= 65_521;
    }
    (b << 16) | a
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn checksums_match_known_values() {
        assert_eq!(crc32(b"123456789"), 0xcbf4_3926);
        assert_eq!(adler32(b"Wikipedia"), 0x11e6_0398);
    }

    #[test]
    fn deflate_output_decodes_to_the_input() {
        // A tiny inflater for fixed-Huffman blocks, enough to check the encoder.
        fn inflate(data: &[u8]) -> Vec<u8> {
            let mut pos = 0usize;
            let mut bit = |n: u32| -> u32 {
                let mut v = 0;
                for k in 0..n {
                    let b = (data[pos / 8] >> (pos % 8)) & 1;
                    v |= (b as u32) << k;
                    pos += 1;
                }
                v
            };
            assert_eq!(bit(1), 1);
            assert_eq!(bit(2), 1);
            let mut out: Vec<u8> = Vec::new();
            loop {
                // Read a fixed-Huffman symbol, most-significant bit first.
                let mut code = 0u32;
                let mut len = 0;
                let symbol = loop {
                    code = code << 1 | bit(1);
                    len += 1;
                    match len {
                        7 if code <= 0x17 => break code + 256,
                        8 if (0x30..=0xbf).contains(&code) => break code - 0x30,
                        8 if (0xc0..=0xc7).contains(&code) => break code - 0xc0 + 280,
                        9 if code >= 0x190 => break code - 0x190 + 144,
                        _ => {}
                    }
                };
                match symbol {
                    0..=255 => out.push(symbol as u8),
                    256 => return out,
                    _ => {
                        let li = (symbol - 257) as usize;
                        let length = LENGTH_BASE[li] + bit(LENGTH_EXTRA[li]);
                        let mut d = 0;
                        for _ in 0..5 {
                            d = d << 1 | bit(1);
                        }
                        let dist = DIST_BASE[d as usize] + bit(DIST_EXTRA[d as usize]);
                        for _ in 0..length {
                            out.push(out[out.len() - dist as usize]);
                        }
                    }
                }
            }
        }
        let mut data: Vec<u8> = (0..20_000u32).map(|k| ((k * 7919) % 251) as u8).collect();
        data.extend(std::iter::repeat_n(255u8, 50_000));
        data.extend(b"abcabcabcabcabcabd".iter().cycle().take(5_000));
        let packed = deflate(&data);
        assert!(packed.len() < data.len() / 2, "{} bytes", packed.len());
        assert_eq!(inflate(&packed), data);
        assert_eq!(inflate(&deflate(b"")), b"");
        assert_eq!(inflate(&deflate(b"ab")), b"ab");
    }

    #[test]
    fn a_snapshot_carries_its_time_scale_and_colour_bar_beneath_the_flume() {
        let mut p = Particles::default();
        for k in 0..50 {
            p.push(0.1 + 0.02 * f64::from(k), 0.05, ParticleKind::Fluid, 0);
        }
        let view = View {
            x0: 0.0,
            x1: 2.0,
            y0: 0.0,
            y1: 0.2,
            scale: 200.0,
        };
        let (w, h, rgb) = render(&p, view, 0.02, 3000.0);
        let c = snapshot(&p, view, 0.02, 3000.0, 1.25);
        assert_eq!((c.width, c.height), (w, h + 44));
        assert_eq!(&c.rgb[..rgb.len()], &rgb[..], "the flume as rendered");
        let inked = |x0: usize, x1: usize| {
            (h..h + 44)
                .flat_map(|y| (x0..x1).map(move |x| (x, y)))
                .filter(|&(x, y)| c.rgb[(y * w + x) * 3] < 200)
                .count()
        };
        assert!(inked(0, 100) > 50, "the time");
        assert!(inked(110, 180) > 50, "the scale bar");
        assert!(inked(w - 130, w) > 500, "the colour bar");
    }

    #[test]
    fn png_has_the_right_structure() {
        let img = png(3, 2, &[255; 18]);
        assert_eq!(&img[..8], &[0x89, b'P', b'N', b'G', 0x0d, 0x0a, 0x1a, 0x0a]);
        assert_eq!(&img[12..16], b"IHDR");
        assert_eq!(u32::from_be_bytes(img[16..20].try_into().unwrap()), 3);
        assert_eq!(u32::from_be_bytes(img[20..24].try_into().unwrap()), 2);
        assert_eq!(&img[img.len() - 8..img.len() - 4], b"IEND");
    }

    #[test]
    fn vtu_lists_every_particle_in_the_domain() {
        let mut p = Particles::new();
        p.push(0.1, 0.2, ParticleKind::Fluid, 0);
        p.push(0.3, 0.0, ParticleKind::Wall, 0);
        p.push(9.0, 9.0, ParticleKind::Outside, 0);
        let s = vtu(&p);
        assert!(s.contains("NumberOfPoints=\"2\""));
        assert!(s.contains("0.1 0.2 0"));
        assert!(!s.contains("9 9 0"));
        assert!(s.contains("Name=\"id\" format=\"ascii\">\n0 1 \n"), "{s}");
        let index = pvd(&[(0.5, "frames/f0000.vtu".into())]);
        assert!(index.contains("timestep=\"0.5\" file=\"frames/f0000.vtu\""));
    }
}
