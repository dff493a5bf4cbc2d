//! `overtop reproduce`: the reference study through the service, and its report.

use super::*;

#[derive(Debug, Args)]
pub(super) struct ReproduceArgs {
    /// A running server to submit to; default: an embedded server with local workers.
    #[arg(long)]
    server: Option<String>,
    /// Bearer token with the submit role (or OVERTOP_TOKEN).
    #[arg(long, env = "OVERTOP_TOKEN")]
    token: Option<String>,
    /// Output folder.
    #[arg(long, short, default_value = "reproduction")]
    out: std::path::PathBuf,
    /// SQLite file of the embedded server (default: <out>/reproduce.db, so a rerun resumes).
    #[arg(long)]
    database: Option<std::path::PathBuf>,
    /// Particle spacing l0 in m (the study's 0.02; the quick set uses 0.04). A list
    /// (`0.02,0.01,0.005`) runs every level and writes the convergence table over them (observed
    /// order and Richardson extrapolation from three levels); the report's figures are the finest.
    #[arg(
        long,
        default_value = "0.02",
        value_delimiter = ',',
        allow_negative_numbers = true
    )]
    spacing: Vec<f64>,
    /// Simulated time per run in s.
    #[arg(long, default_value_t = 8.0, allow_negative_numbers = true)]
    end_time: f64,
    /// The reduced set for CI: 13 runs at l0 = 0.04 m.
    #[arg(long)]
    quick: bool,
    /// Local worker slots of the embedded server (default: one per core).
    #[arg(long)]
    slots: Option<usize>,
    /// Measure N wave periods one by one at every point (measurement.waves; the paddle absorbs
    /// and the end time follows), with each Q/HL's 95 % interval over its waves; 0: the study's
    /// single window of --end-time.
    #[arg(long, default_value_t = 0)]
    waves: u32,
    /// Runs of every point (solver.replicate = 0 … N − 1, the fluid moved by ≤ 10⁻⁶ l0): each
    /// finding is decided on every replicate set, and "undecided" where they disagree.
    #[arg(long, default_value_t = 1)]
    replicates: u32,
    /// Only these figures, comma separated (fig3, fig5, fig7, fig9, fig10, fig12).
    #[arg(long, value_delimiter = ',')]
    figures: Vec<String>,
    /// A RunSpec fragment merged into every run's spec, to reproduce the study with another
    /// scheme: e.g. '{"flume": {"paddle_foot": false}}'.
    #[arg(long)]
    spec_json: Option<String>,
}

pub(super) fn reproduce(args: ReproduceArgs) -> Result<()> {
    if std::env::var_os("OVERTOP_LOG").is_some() {
        init_tracing();
    }
    // The report's runs are the finest level; the others are its convergence ladder.
    let finest = args.spacing.iter().copied().fold(f64::INFINITY, f64::min);
    let options = overtop_api::reproduce::ReproduceOptions {
        server: args.server,
        token: args.token,
        out: args.out.clone(),
        database: args.database,
        spacing: finest,
        ladder: args
            .spacing
            .iter()
            .copied()
            .filter(|&s| s != finest)
            .collect(),
        end_time: args.end_time,
        waves: args.waves,
        quick: args.quick,
        slots: args.slots,
        replicates: args.replicates,
        only: args.figures,
        progress: true,
        spec: match &args.spec_json {
            None => serde_json::json!({}),
            Some(text) => {
                let v: serde_json::Value =
                    serde_json::from_str(text).context("--spec-json is not valid JSON")?;
                anyhow::ensure!(
                    v.is_object(),
                    "--spec-json must be a JSON object (a RunSpec fragment)"
                );
                v
            }
        },
    };
    let report = runtime()?.block_on(overtop_api::reproduce::run(options))?;
    let table: Vec<&str> = report
        .lines()
        .filter(|l| l.starts_with("| ") && l.contains("**"))
        .collect();
    println!("{}", table.join("\n"));
    println!("wrote {}", args.out.join("REPORT.md").display());
    if args.waves == 0 && !args.quick {
        println!(
            "each point rests on one or two waves: for error bars run \
             `overtop reproduce --waves 10` (ten measured waves per point with 95 % intervals, \
             the findings decided from them; about 20 minutes on two cores), or add \
             `--replicates N`"
        );
    }
    Ok(())
}
