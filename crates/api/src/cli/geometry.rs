//! `overtop geometry`: the flume a spec would build, drawn and audited, before anything is queued.

use std::path::PathBuf;

use anyhow::{Result, bail};
use clap::Args;
use serde_json::json;

use overtop_mps::flume::geometry;
use overtop_runner::artifacts;

/// Arguments of `overtop geometry`.
#[derive(Debug, Args)]
pub struct GeometryArgs {
    #[command(flatten)]
    spec: super::run::SpecArgs,
    /// Draw the particles by kind (fluid blue, wall grey, dummy dark grey, audit holes red) into
    /// this PNG file: the whole flume above, the structure below.
    #[arg(long)]
    png: Option<PathBuf>,
    /// Print the counts and the audit as JSON on stdout (and nothing else).
    #[arg(long)]
    json: bool,
}

/// Samples the spec's flume, prints its particle counts and audit, and draws it on request.
/// Fails (after printing and drawing) when the audit finds a hole.
pub fn geometry(args: GeometryArgs) -> Result<()> {
    let spec = args.spec.spec()?;
    let case = spec.case();
    let g = geometry::sample(case)?;
    let counts = g.particles.counts();
    let l0 = g.spacing;
    if let Some(path) = &args.png {
        let views = artifacts::flume_views(case);
        let png = artifacts::geometry_png(&g.particles, &g.audit.holes, &views, l0);
        std::fs::write(path, png)?;
    }
    if args.json {
        let summary = json!({
            "spacing": l0,
            "particles": {
                "fluid": counts.fluid,
                "wall": counts.wall,
                "dummy": counts.dummy,
                "total": counts.total(),
            },
            "water_area": g.water_area,
            "area_per_particle": g.area_per_particle(),
            "domain": g.domain,
            "reservoir": g.reservoir,
            "audit": g.audit,
        });
        println!("{}", serde_json::to_string_pretty(&summary)?);
    } else {
        let b = &case.breakwater;
        println!(
            "{} breakwater, l = {} m, h' = {} m, hc = {} m (tanθ = {:.3}); l0 = {l0} m",
            b.kind.as_str(),
            b.slope_length,
            b.toe_depth,
            b.crest_height,
            b.tan_theta(),
        );
        println!(
            "  particles: {} fluid, {} wall, {} dummy ({} in all); V/n_w = {:.4} l0²",
            counts.fluid,
            counts.wall,
            counts.dummy,
            counts.total(),
            g.area_per_particle() / (l0 * l0)
        );
        println!("  {}", g.audit.summary());
        if let Some(path) = &args.png {
            println!("  wrote {}", path.display());
        }
    }
    if !g.audit.passed() {
        bail!("{}", g.audit.summary());
    }
    Ok(())
}
