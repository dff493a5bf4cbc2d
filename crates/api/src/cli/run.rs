//! `overtop run`: one flume experiment from a spec file and/or flags, with a progress bar.

use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use clap::Args;
use serde_json::{Value, json};

use overtop_runner::spec::set_path;
use overtop_runner::{CheckedSpec, execute};

/// The spec of one experiment: a RunSpec file and/or flags for its common fields (shared by
/// `overtop run` and `overtop geometry`). Flags override the fields of the file.
#[derive(Debug, Args)]
pub struct SpecArgs {
    /// RunSpec JSON file (DESIGN §4); flags below override its fields.
    spec: Option<PathBuf>,
    /// Wave case 1–8 of the study (wave.case).
    #[arg(long)]
    case: Option<u8>,
    /// Paddle amplitude A in m (wave.amplitude), with --period instead of --case.
    #[arg(long, allow_negative_numbers = true)]
    amplitude: Option<f64>,
    /// Wave period T in s (wave.period).
    #[arg(long, allow_negative_numbers = true)]
    period: Option<f64>,
    /// Breakwater kind: reflective, transmissive or none (breakwater.kind).
    #[arg(long)]
    breakwater: Option<String>,
    /// Slope length l in m (breakwater.slope_length).
    #[arg(long, allow_negative_numbers = true)]
    slope_length: Option<f64>,
    /// Toe depth h' below still water in m (breakwater.toe_depth).
    #[arg(long, allow_negative_numbers = true)]
    toe_depth: Option<f64>,
    /// Crest height hc above still water in m (breakwater.crest_height).
    #[arg(long, allow_negative_numbers = true)]
    crest_height: Option<f64>,
    /// Particle spacing l0 in m (solver.particle_spacing).
    #[arg(long, allow_negative_numbers = true)]
    spacing: Option<f64>,
    /// Simulated time in s (solver.end_time); with --waves it follows from them unless given.
    #[arg(long, allow_negative_numbers = true)]
    end_time: Option<f64>,
    /// Measure the overtopping of this many wave periods one by one (measurement.waves).
    #[arg(long, allow_negative_numbers = true)]
    waves: Option<i64>,
    /// Wave periods left out before the measured ones (measurement.skip_waves; default 1).
    #[arg(long, allow_negative_numbers = true)]
    skip_waves: Option<i64>,
    /// Leave out the paddle's foot, the wall particle that keeps water from slipping under the
    /// paddle at fine resolutions (flume.paddle_foot = false: the paddle of numerics.7).
    #[arg(long)]
    no_paddle_foot: bool,
}

impl SpecArgs {
    /// The spec as JSON: the file (or `{}`), then every flag set on top.
    fn value(&self) -> Result<Value> {
        let mut value: Value = match &self.spec {
            Some(path) => {
                let text = std::fs::read_to_string(path)
                    .with_context(|| format!("reading {}", path.display()))?;
                serde_json::from_str(&text)
                    .with_context(|| format!("{} is not valid JSON", path.display()))?
            }
            None => json!({}),
        };
        if !value.is_object() {
            bail!("the spec must be a JSON object");
        }
        // JSON has no NaN or infinity (serde_json writes null, which would read as "not given"):
        // such a flag is refused here, naming it.
        let number = |flag: &str, path: &str, v: Option<f64>| -> Result<Option<Value>> {
            match v {
                Some(v) if !v.is_finite() => {
                    bail!("--{flag} (`{path}`) must be a finite number, got {v}")
                }
                v => Ok(v.map(|v| json!(v))),
            }
        };
        let flags: [(&str, Option<Value>); 12] = [
            ("wave.case", self.case.map(|v| json!(v))),
            (
                "wave.amplitude",
                number("amplitude", "wave.amplitude", self.amplitude)?,
            ),
            ("wave.period", number("period", "wave.period", self.period)?),
            (
                "breakwater.kind",
                self.breakwater.clone().map(Value::String),
            ),
            (
                "breakwater.slope_length",
                number("slope-length", "breakwater.slope_length", self.slope_length)?,
            ),
            (
                "breakwater.toe_depth",
                number("toe-depth", "breakwater.toe_depth", self.toe_depth)?,
            ),
            (
                "breakwater.crest_height",
                number("crest-height", "breakwater.crest_height", self.crest_height)?,
            ),
            (
                "solver.particle_spacing",
                number("spacing", "solver.particle_spacing", self.spacing)?,
            ),
            (
                "solver.end_time",
                number("end-time", "solver.end_time", self.end_time)?,
            ),
            ("measurement.waves", self.waves.map(|v| json!(v))),
            ("measurement.skip_waves", self.skip_waves.map(|v| json!(v))),
            (
                "flume.paddle_foot",
                self.no_paddle_foot.then_some(json!(false)),
            ),
        ];
        for (path, v) in flags {
            if let Some(v) = v {
                set_path(&mut value, path, v)?;
            }
        }
        Ok(value)
    }

    /// The checked spec (file and flags, nothing else).
    pub fn spec(&self) -> Result<CheckedSpec> {
        finish(self.value()?)
    }
}

/// The CLI's edge: parses and checks a spec's JSON; a spec without a wave is refused with what
/// to pass.
fn finish(value: Value) -> Result<CheckedSpec> {
    if value.pointer("/wave").is_none() {
        bail!("no wave given: pass a spec file, --case N, or --amplitude A --period T");
    }
    Ok(CheckedSpec::from_value(value)?)
}

/// Arguments of `overtop run`. Flags override the fields of the spec file.
#[derive(Debug, Args)]
pub struct RunArgs {
    #[command(flatten)]
    spec: SpecArgs,
    /// Interval of ParaView frames in s (outputs.frame_interval); 0 for none.
    #[arg(long, allow_negative_numbers = true)]
    frame_interval: Option<f64>,
    /// Simulated time of a PNG snapshot in s (outputs.snapshot_times); repeatable.
    #[arg(long = "snapshot", allow_negative_numbers = true)]
    snapshots: Vec<f64>,
    /// Output folder. Default: runs/<first 12 characters of the spec hash>.
    #[arg(long, short)]
    out: Option<PathBuf>,
    /// Solver threads (default: all cores).
    #[arg(long)]
    threads: Option<usize>,
    /// Print the result JSON on stdout (and nothing else).
    #[arg(long)]
    json: bool,
}

impl RunArgs {
    /// The spec: the file (or `{}`), then every flag set on top.
    pub fn spec(&self) -> Result<CheckedSpec> {
        let mut value = self.spec.value()?;
        if let Some(v) = self.frame_interval {
            set_path(&mut value, "outputs.frame_interval", json!(v))?;
        }
        if !self.snapshots.is_empty() {
            set_path(&mut value, "outputs.snapshot_times", json!(self.snapshots))?;
        }
        finish(value)
    }
}

/// Runs the experiment and writes its folder.
pub fn run(args: RunArgs) -> Result<()> {
    anyhow::ensure!(args.threads != Some(0), "--threads must be at least 1");
    let spec = args.spec()?;
    let out = args
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from("runs").join(&spec.hash()[..12]));
    let threads = args.threads.unwrap_or_else(|| {
        std::thread::available_parallelism()
            .map(|n| n.get())
            .unwrap_or(1)
    });
    let mut bar = super::Progress::new(spec.case().solver.end_time, args.json);
    let outcome = execute(&spec, threads, Some(&out), &mut |p| {
        bar.update(p.time);
        true
    })?;
    bar.finish();
    std::fs::write(out.join("spec.json"), serde_json::to_string_pretty(&spec)?)?;
    let r = &outcome.result;
    if args.json {
        println!("{}", serde_json::to_string_pretty(r)?);
        return Ok(());
    }
    let o = &r.overtopping;
    let w = &r.waves;
    println!(
        "{} breakwater, l = {} m, h' = {} m, hc = {} m (tanθ = {:.3}); wave A = {} m, T = {} s; l0 = {} m, {} s",
        r.structure.kind,
        r.structure.slope_length,
        r.structure.toe_depth,
        r.structure.crest_height,
        r.structure.tan_theta,
        w.amplitude,
        w.t,
        spec.case().solver.params.particle_spacing,
        spec.case().solver.end_time
    );
    println!(
        "  particles: {} fluid, {} wall, {} dummy ({} in all), {} left the domain",
        r.particles.fluid,
        r.particles.wall,
        r.particles.dummy,
        r.particles.total,
        r.particles.left_domain
    );
    println!(
        "  waves: H = {:.4} m{} (piston theory {:.4}), L = {:.3} m{} (linear {:.3}), C = {:.3} m/s, H/L = {:.4}",
        w.h,
        if w.h_measured {
            ""
        } else {
            " [theory: not measurable]"
        },
        w.h_piston_theory,
        w.l,
        if w.c_measured {
            ""
        } else {
            " [theory: not measurable]"
        },
        w.l_linear,
        w.c,
        w.steepness
    );
    match (w.h_harmonic, w.harmonic_residual_rms) {
        (Some(h), Some(noise)) => println!(
            "  harmonic fit at the wave gauges: H = {h:.4} m, residual (gauge noise) {noise:.4} m rms"
        ),
        _ => println!("  harmonic fit at the wave gauges: no window of a whole post-ramp period"),
    }
    for d in &r.particles.departures {
        println!(
            "  particle {} left the domain at t = {:.3} s at ({:.3}, {:.3}) m, moving ({:.2}, {:.2}) m/s",
            d.id, d.time, d.x, d.y, d.vx, d.vy
        );
    }
    let early: usize = w.gauges.iter().map(|g| g.early_crests.len()).sum();
    if early > 0 {
        println!(
            "  {early} crest(s) arrived faster than any wave of the paddle can travel: left out as start-up disturbances"
        );
    }
    println!(
        "  overtopping: B = {}, d = {}, Q = {:.6} m²/wave, Q/HL = {:.5} (one particle = {:.5}){}",
        o.b,
        o.d,
        o.q,
        o.q_over_hl,
        o.quantum_q_over_hl,
        match (o.overtopped, o.waves_hit) {
            (_, false) => "  [no wave reached the toe gauge: Q reported as 0]",
            (false, true) => "  [no overtopping]",
            _ => "",
        }
    );
    println!(
        "  run: {} steps{}, Δt {:.2e}–{:.2e} s (largest Courant number {:.2}), wall {:.2} s, \
         {:.0} particle-steps/s on {} thread(s)",
        r.run.steps,
        if r.run.redone_steps > 0 {
            format!(" ({} taken again with half the Δt)", r.run.redone_steps)
        } else {
            String::new()
        },
        r.run.dt_min,
        r.run.dt_max,
        r.run.max_courant,
        r.run.wall_seconds,
        r.run.particle_steps_per_second,
        r.run.threads
    );
    println!(
        "  wrote {} ({} files)",
        out.display(),
        outcome.files.len() + 1
    );
    Ok(())
}
