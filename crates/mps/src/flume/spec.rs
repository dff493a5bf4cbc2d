//! What one flume experiment is: the wave, the breakwater, the flume and the solver settings
//! (DESIGN §3.1, §4). Every field has an SI unit and a default; unknown fields are rejected.

use serde::{Deserialize, Serialize};

use crate::error::{MpsError, Result};
use crate::params::{SolverParams, check_range};

/// One row of Table 1 of the reference study (still-water depth 0.20 m).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct PaperWaveCase {
    /// Case number 1–8.
    pub case: u8,
    /// Paddle amplitude A (m).
    pub amplitude: f64,
    /// Period T (s).
    pub period: f64,
    /// Wavelength L the study measured (m).
    pub wavelength: f64,
    /// Celerity C the study measured (m/s).
    pub celerity: f64,
    /// Wave height H the study measured (m).
    pub wave_height: f64,
}

/// The eight wave cases of the study, read from the shipped copy of `paper_wave_cases.csv`.
pub fn paper_wave_cases() -> Vec<PaperWaveCase> {
    include_str!("../../data/paper_wave_cases.csv")
        .lines()
        .filter(|l| !l.starts_with('#') && !l.starts_with("case"))
        .filter_map(|line| {
            let f: Vec<f64> = line
                .split(',')
                .map(|v| v.trim().parse::<f64>())
                .collect::<std::result::Result<_, _>>()
                .ok()?;
            Some(PaperWaveCase {
                case: f[0] as u8,
                amplitude: f[1],
                period: f[2],
                wavelength: f[3],
                celerity: f[4],
                wave_height: f[5],
            })
        })
        .collect()
}

/// The wave: a study case number, or a paddle amplitude and period.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct WaveSpec {
    /// Case 1–8 of the study (sets amplitude and period). Default none.
    #[schemars(range(min = 1, max = 8))]
    pub case: Option<u8>,
    /// Paddle amplitude A (m), half the stroke, in (0, 1]. Required unless `case` is given.
    pub amplitude: Option<f64>,
    /// Period T (s), in [0.3, 20]. Required unless `case` is given.
    #[schemars(range(min = 0.3, max = 20.0))]
    pub period: Option<f64>,
    /// Length of the start-up ramp in periods, in [0, 10]. Default 1.
    #[schemars(range(min = 0.0, max = 10.0))]
    pub ramp_periods: f64,
    /// A finite wave train: the paddle moves for this many periods in all, ramping down over
    /// the last `ramp_periods` of them, and then rests (absorbing, with `absorption`), in
    /// [2 ramp_periods, 10000]. Default none: it runs until the end (and then left out of the
    /// spec).
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schemars(range(min = 0.0, max = 10000.0))]
    pub periods: Option<f64>,
    /// Active absorption at the paddle ([`crate::flume::absorption`]): the paddle also takes in
    /// the waves that come back from the flume. Default off (and then left out of the spec).
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    pub absorption: bool,
    /// With `absorption`: the room for the paddle's correction, in paddle amplitudes A, in
    /// [0.5, 4]; the flume's floor reaches (1 + this) A behind the paddle's rest face. Default
    /// [`super::absorption::STROKE_RESERVE`] (2, from `numerics.9`; left out of the spec then);
    /// 1 is `numerics.8`'s.
    #[serde(skip_serializing_if = "is_default_reserve")]
    #[schemars(range(min = 0.5, max = 4.0))]
    pub stroke_reserve: f64,
}

fn is_default_reserve(reserve: &f64) -> bool {
    *reserve == super::absorption::STROKE_RESERVE
}

impl Default for WaveSpec {
    fn default() -> Self {
        Self {
            case: None,
            amplitude: None,
            period: None,
            ramp_periods: 1.0,
            periods: None,
            absorption: false,
            stroke_reserve: super::absorption::STROKE_RESERVE,
        }
    }
}

impl WaveSpec {
    /// Amplitude (m) and period (s) in effect, after the checks of [`WaveSpec::validate`].
    pub fn amplitude_period(&self) -> Result<(f64, f64)> {
        match (self.case, self.amplitude, self.period) {
            (Some(case), None, None) => paper_wave_cases()
                .into_iter()
                .find(|c| c.case == case)
                .map(|c| (c.amplitude, c.period))
                .ok_or_else(|| {
                    MpsError::parameter("wave.case", format!("must be in [1, 8], got {case}"))
                }),
            (Some(_), _, _) => Err(MpsError::parameter(
                "wave.case",
                "give either a case number or amplitude and period, not both",
            )),
            (None, Some(a), Some(t)) => Ok((a, t)),
            (None, None, _) => Err(MpsError::parameter(
                "wave.amplitude",
                "is required when no wave.case is given",
            )),
            (None, _, None) => Err(MpsError::parameter(
                "wave.period",
                "is required when no wave.case is given",
            )),
        }
    }

    /// How far (m) the paddle's face may retreat behind its rest position: A, and with
    /// absorption the correction's reserve besides.
    pub fn retreat(&self) -> Result<f64> {
        let (a, _) = self.amplitude_period()?;
        let reserve = if self.absorption {
            self.stroke_reserve
        } else {
            0.0
        };
        Ok(a * (1.0 + reserve))
    }

    /// Checks the wave on its own.
    pub fn validate(&self) -> Result<()> {
        let (a, t) = self.amplitude_period()?;
        check_range("wave.amplitude", a, 0.0, 1.0, true)?;
        check_range("wave.period", t, 0.3, 20.0, false)?;
        check_range("wave.ramp_periods", self.ramp_periods, 0.0, 10.0, false)?;
        check_range("wave.stroke_reserve", self.stroke_reserve, 0.5, 4.0, false)?;
        match self.periods {
            Some(n) if n.is_finite() && n < 2.0 * self.ramp_periods => Err(MpsError::parameter(
                "wave.periods",
                format!(
                    "must be at least twice wave.ramp_periods ({}), for the ramps up and down, \
                     got {n}",
                    2.0 * self.ramp_periods
                ),
            )),
            Some(n) => check_range("wave.periods", n, 0.0, MAX_PERIODS, false),
            None => Ok(()),
        }
    }
}

/// The longest finite wave train, in periods ([`WaveSpec::periods`]).
pub const MAX_PERIODS: f64 = 10_000.0;

/// Which breakwater stands in the flume.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, schemars::JsonSchema,
)]
#[serde(rename_all = "snake_case")]
pub enum BreakwaterKind {
    /// None: an empty flume with a vertical end wall.
    None,
    /// A solid body: vertical front to depth h', slope to the crest, reservoir behind it.
    #[default]
    Reflective,
    /// A fixed floating structure: a sloped plate and a reservoir box; water flows under it.
    Transmissive,
}

impl BreakwaterKind {
    /// The name used in specs and results.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::None => "none",
            Self::Reflective => "reflective",
            Self::Transmissive => "transmissive",
        }
    }
}

/// The breakwater (DESIGN §3.1). Lengths in m.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct BreakwaterSpec {
    /// Kind. Default `reflective`.
    pub kind: BreakwaterKind,
    /// Horizontal length l of the front slope (m), in (0, 3]. Default 0.6.
    pub slope_length: f64,
    /// Toe depth h' below still water (m), in [0, depth]. Default 0.
    pub toe_depth: f64,
    /// Crest height hc above still water (m), in (0, wall_height − depth). Default 0.04.
    pub crest_height: f64,
    /// Length of the reservoir box behind the crest of the transmissive type (m), in (0, 2]. Default 0.5.
    pub reservoir_length: f64,
    /// Vertical thickness of the transmissive plate and box walls (m), at least 2 l0. Default 0.04.
    pub plate_thickness: f64,
}

impl Default for BreakwaterSpec {
    fn default() -> Self {
        Self {
            kind: BreakwaterKind::Reflective,
            slope_length: 0.6,
            toe_depth: 0.0,
            crest_height: 0.04,
            reservoir_length: 0.5,
            plate_thickness: 0.04,
        }
    }
}

impl BreakwaterSpec {
    /// Front slope tanθ = (hc + h') / l.
    pub fn tan_theta(&self) -> f64 {
        (self.crest_height + self.toe_depth) / self.slope_length
    }
}

/// The flume (DESIGN §3.1). Lengths in m.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct FlumeSpec {
    /// Length from the paddle's rest position to the end wall (m), in [1, 50]. Default 8.
    pub length: f64,
    /// Still-water depth h (m), in (0, 2]. Default 0.2.
    pub depth: f64,
    /// x of the breakwater's seaward toe (m). Default 5.
    pub breakwater_x: f64,
    /// Height of the side walls above the bottom (m), at least 2 h. Default 0.6.
    pub wall_height: f64,
    /// A foot under the paddle's face that keeps water from slipping under it at fine
    /// resolutions ([`super::geometry::PADDLE_FOOT`], with what it was measured to do). Default
    /// true from `numerics.8`; `false` gives the paddle of `numerics.7` and before (bit for bit
    /// with the rest of `numerics.7`'s scheme). Left out of the serialised spec while it has its
    /// default.
    #[serde(skip_serializing_if = "is_true")]
    pub paddle_foot: bool,
}

fn is_true(b: &bool) -> bool {
    *b
}

impl Default for FlumeSpec {
    fn default() -> Self {
        Self {
            length: 8.0,
            depth: 0.2,
            breakwater_x: 5.0,
            wall_height: 0.6,
            paddle_foot: true,
        }
    }
}

/// The solver section: the simulated time plus every [`SolverParams`] field (unknown ones rejected).
#[derive(Debug, Clone, PartialEq, Serialize, schemars::JsonSchema)]
pub struct SolverSpec {
    /// Simulated time (s), in (0, 120]. Default 8, the study's.
    pub end_time: f64,
    /// The solver's own settings (particle spacing, radii, source term, …), flattened into this section.
    #[serde(flatten)]
    pub params: SolverParams,
}

impl<'de> Deserialize<'de> for SolverSpec {
    fn deserialize<D: serde::Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        use serde::de::Error;
        // serde's `flatten` cannot reject unknown fields, so split the section by hand: `end_time`
        // here, everything else to `SolverParams` (which rejects what it does not know).
        let mut map = serde_json::Map::<String, serde_json::Value>::deserialize(deserializer)?;
        let end_time = match map.remove("end_time") {
            Some(v) => f64::deserialize(v).map_err(D::Error::custom)?,
            None => Self::default().end_time,
        };
        let params =
            SolverParams::deserialize(serde_json::Value::Object(map)).map_err(D::Error::custom)?;
        Ok(Self { end_time, params })
    }
}

impl Default for SolverSpec {
    fn default() -> Self {
        Self {
            end_time: 8.0,
            params: SolverParams::default(),
        }
    }
}

/// Overtopping measured over many waves (issue 16): the run is cut into wave periods at the
/// structure, the first `skip_waves` are left out as the transient, and the next `waves` are
/// measured one by one (see [`crate::flume::result::PerWave`]). Off (`waves` = 0) by default: then
/// B counts the whole run and d the crests at the toe gauge, the study's single window.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct MeasurementSpec {
    /// Wave periods to measure, in [0, 200]; 0 for the single window. Default 0.
    pub waves: u32,
    /// Wave periods before them left out as the transient, in [0, 50]. Default 1 (the first
    /// wave meets a dry reservoir and still water on the slope).
    pub skip_waves: u32,
}

impl Default for MeasurementSpec {
    fn default() -> Self {
        Self {
            waves: 0,
            skip_waves: 1,
        }
    }
}

/// Most wave periods one run may measure.
pub const MAX_MEASURED_WAVES: u32 = 200;

/// Most wave periods one run may skip before it measures.
pub const MAX_SKIPPED_WAVES: u32 = 50;

impl MeasurementSpec {
    /// True for the default (the single window), which specs leave out.
    pub fn is_default(&self) -> bool {
        *self == Self::default()
    }

    /// True when waves are measured one by one.
    pub fn is_on(&self) -> bool {
        self.waves > 0
    }
}

/// A whole flume experiment.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct FlumeCase {
    /// The wave: `{"case": 1–8}` or `{"amplitude": m, "period": s}`, plus `ramp_periods`.
    pub wave: WaveSpec,
    /// The breakwater: kind, slope_length, toe_depth, crest_height (m), …
    pub breakwater: BreakwaterSpec,
    /// The flume: length, depth, breakwater_x, wall_height (m), paddle_foot.
    pub flume: FlumeSpec,
    /// end_time (s) and the solver settings (particle_spacing, …).
    pub solver: SolverSpec,
    /// Waves measured one by one: `waves`, `skip_waves`. Off by default (and then left out of the
    /// canonical JSON, so older specs keep their hash); when on and `solver.end_time` is not
    /// given, the end time follows from them ([`FlumeCase::measurement_end_time`]).
    #[serde(skip_serializing_if = "MeasurementSpec::is_default")]
    pub measurement: MeasurementSpec,
}

/// Longest simulated time a spec may ask for (s).
pub const MAX_END_TIME: f64 = 120.0;

/// An error of the solver's settings as a flume spec names it: `particle_spacing` becomes
/// `solver.particle_spacing`, the RunSpec's dotted path.
pub(crate) fn in_solver_section(e: MpsError) -> MpsError {
    match e {
        MpsError::InvalidParameter { name, message } => MpsError::InvalidParameter {
            name: format!("solver.{name}"),
            message,
        },
        other => other,
    }
}

/// A [`FlumeCase`] that passed [`FlumeCase::validate`] (issue 19, item 1): made only by
/// [`FlumeCase::check`], and what [`super::FlumeRun::new`] takes, so that nothing below the edge
/// that parsed the case checks it again.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(transparent)]
pub struct CheckedCase(FlumeCase);

impl CheckedCase {
    /// The case, to change it (and check it again).
    pub fn into_case(self) -> FlumeCase {
        self.0
    }

    /// The solver settings, checked with the case.
    pub fn params(&self) -> crate::params::CheckedParams {
        crate::params::CheckedParams::trusted(self.0.solver.params.clone())
    }
}

impl std::ops::Deref for CheckedCase {
    type Target = FlumeCase;

    fn deref(&self) -> &FlumeCase {
        &self.0
    }
}

impl FlumeCase {
    /// This case, checked ([`FlumeCase::validate`]).
    pub fn check(self) -> Result<CheckedCase> {
        self.validate()?;
        Ok(CheckedCase(self))
    }

    /// Checks every field and their combinations; the error names the field (dotted path) and the
    /// bound. Does not allocate particles: the particle cap is checked on an estimate of the
    /// count ([`crate::params::check_particle_count`]).
    pub fn validate(&self) -> Result<()> {
        self.wave.validate()?;
        self.solver.params.validate().map_err(in_solver_section)?;
        // Before the end time, which may have followed from an impossible measurement.
        self.validate_measurement()?;
        check_range(
            "solver.end_time",
            self.solver.end_time,
            0.0,
            MAX_END_TIME,
            true,
        )?;
        let f = &self.flume;
        let l0 = self.solver.params.particle_spacing;
        check_range("flume.length", f.length, 1.0, 50.0, false)?;
        check_range("flume.depth", f.depth, 0.0, 2.0, true)?;
        if f.depth < 3.0 * l0 {
            return Err(MpsError::parameter(
                "solver.particle_spacing",
                format!(
                    "must be at most a third of flume.depth ({} m) so the water has three layers, got {l0}",
                    f.depth
                ),
            ));
        }
        check_range(
            "flume.wall_height",
            f.wall_height,
            2.0 * f.depth,
            10.0,
            false,
        )?;
        crate::params::check_particle_count(self.estimated_particles().round(), l0)
            .map_err(in_solver_section)?;
        let (amplitude, _) = self.wave.amplitude_period()?;
        if amplitude > 0.25 * f.breakwater_x {
            return Err(MpsError::parameter(
                "wave.amplitude",
                format!(
                    "must be at most a quarter of flume.breakwater_x ({} m), got {amplitude}",
                    f.breakwater_x
                ),
            ));
        }
        let b = &self.breakwater;
        if b.kind == BreakwaterKind::None {
            return check_range("flume.breakwater_x", f.breakwater_x, 1.0, f.length, false);
        }
        check_range("breakwater.slope_length", b.slope_length, 0.0, 3.0, true)?;
        check_range("breakwater.toe_depth", b.toe_depth, 0.0, f.depth, false)?;
        let freeboard = f.wall_height - f.depth;
        check_range(
            "breakwater.crest_height",
            b.crest_height,
            0.0,
            0.8 * freeboard,
            true,
        )?;
        let behind = match b.kind {
            BreakwaterKind::Transmissive => {
                check_range(
                    "breakwater.reservoir_length",
                    b.reservoir_length,
                    0.0,
                    2.0,
                    true,
                )?;
                check_range(
                    "breakwater.plate_thickness",
                    b.plate_thickness,
                    2.0 * l0,
                    0.5 * f.depth.max(4.0 * l0),
                    false,
                )?;
                b.reservoir_length + 2.0 * self.solver.params.re_max()
            }
            _ => 4.0 * l0,
        };
        let room = f.length - b.slope_length - behind;
        check_range("flume.breakwater_x", f.breakwater_x, 1.0, room, false)
    }

    fn validate_measurement(&self) -> Result<()> {
        let m = &self.measurement;
        let count = |name: &str, v: u32, max: u32| {
            check_range(name, f64::from(v), 0.0, f64::from(max), false)
        };
        count("measurement.waves", m.waves, MAX_MEASURED_WAVES)?;
        count("measurement.skip_waves", m.skip_waves, MAX_SKIPPED_WAVES)?;
        if !m.is_on() {
            return Ok(());
        }
        if let Some(n) = self.wave.periods
            && f64::from(m.skip_waves + m.waves) > n
        {
            return Err(MpsError::parameter(
                "measurement.waves",
                format!(
                    "{} waves after {} skipped need at least {} made, but wave.periods is {n}",
                    m.waves,
                    m.skip_waves,
                    m.skip_waves + m.waves
                ),
            ));
        }
        let (_, period) = self.amplitude_period()?;
        let need = self.measurement_end_time()?;
        if need > MAX_END_TIME {
            let fit = ((MAX_END_TIME - self.first_crest_estimate()?) / period - 0.5).floor()
                - f64::from(m.skip_waves);
            return Err(MpsError::parameter(
                "measurement.waves",
                format!(
                    "{} waves after {} skipped need about {need:.1} s of simulated time, more than \
                     the {MAX_END_TIME} s a run may last; at most {} fit at T = {period} s",
                    m.waves,
                    m.skip_waves,
                    fit.max(0.0)
                ),
            ));
        }
        if self.solver.end_time < need - 1e-9 {
            return Err(MpsError::parameter(
                "solver.end_time",
                format!(
                    "must be at least {need:.3} s for the {} measured waves after {} skipped \
                     (leave it out and it follows from them), got {}",
                    m.waves, m.skip_waves, self.solver.end_time
                ),
            ));
        }
        Ok(())
    }

    /// Particles the flume will need, estimated from its areas before anything is sampled: the water
    /// plus the wall and dummy layers along the bottom, the end walls and the paddle.
    pub fn estimated_particles(&self) -> f64 {
        let l0 = self.solver.params.particle_spacing;
        let layers = (self.solver.params.re_max() / l0).ceil();
        let f = &self.flume;
        let amplitude = self.wave.retreat().unwrap_or(0.0);
        let water = f.length * f.depth / (l0 * l0);
        let walls = layers * (f.length + amplitude + 2.0 * f.wall_height) / l0;
        water + walls
    }

    /// Amplitude (m) and period (s) of the wave.
    pub fn amplitude_period(&self) -> Result<(f64, f64)> {
        self.wave.amplitude_period()
    }

    /// When the first full wave's crest reaches the toe gauge by linear theory (s): the paddle's
    /// speed, which the crest follows, peaks at the end of the ramp, and the crest travels at the
    /// linear celerity. The study's steep waves run faster (cnoidal, +10 % in case 8) and the
    /// toe gauge counts a ramp crest before it (case 8, l0 = 0.02 m: 5.70 s against 6.55 s), so
    /// this is a late estimate.
    pub fn first_crest_estimate(&self) -> Result<f64> {
        let (_, period) = self.amplitude_period()?;
        let (h, g) = (self.flume.depth, self.solver.params.gravity);
        let celerity = super::wavemaker::linear_wavelength(period, h, g) / period;
        let toe = self.flume.breakwater_x - super::TOE_GAUGE_SETBACK;
        Ok(self.wave.ramp_periods * period + toe / celerity)
    }

    /// The simulated time (s) the measured waves need: their windows from
    /// [`FlumeCase::first_crest_estimate`], a quarter period before it, through `skip_waves +
    /// waves` periods, plus the half period they may move to centre the overtopping and a
    /// quarter to spare. The spec's `solver.end_time` when there are none to measure.
    pub fn measurement_end_time(&self) -> Result<f64> {
        let m = &self.measurement;
        if !m.is_on() {
            return Ok(self.solver.end_time);
        }
        let (_, period) = self.amplitude_period()?;
        let periods = f64::from(m.skip_waves + m.waves);
        Ok(self.first_crest_estimate()? + (periods + 0.5) * period)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn case8() -> FlumeCase {
        serde_json::from_str(
            r#"{"wave": {"case": 8},
                "breakwater": {"kind": "reflective", "slope_length": 0.6, "toe_depth": 0.05, "crest_height": 0.04},
                "solver": {"particle_spacing": 0.02, "end_time": 8.0}}"#,
        )
        .unwrap()
    }

    #[test]
    fn paper_table_is_complete() {
        let cases = paper_wave_cases();
        assert_eq!(cases.len(), 8);
        assert_eq!((cases[7].amplitude, cases[7].period), (0.2, 3.0));
        assert_eq!(cases[0].case, 1);
    }

    #[test]
    fn the_minimal_spec_of_the_design_parses_and_validates() {
        let c = case8();
        c.validate().unwrap();
        assert_eq!(c.amplitude_period().unwrap(), (0.2, 3.0));
        assert!((c.breakwater.tan_theta() - 0.15).abs() < 1e-12);
        assert_eq!(c.flume.length, 8.0);
        assert_eq!(c.solver.params.radius_gradient, 2.1);
    }

    #[test]
    fn unknown_fields_are_rejected_in_every_section() {
        for spec in [
            r#"{"wave": {"case": 8}, "colour": 1}"#,
            r#"{"wave": {"case": 8, "heigth": 1}}"#,
            r#"{"wave": {"case": 8}, "breakwater": {"slope": 1}}"#,
            r#"{"wave": {"case": 8}, "flume": {"width": 1}}"#,
            r#"{"wave": {"case": 8}, "solver": {"spacing": 0.01}}"#,
        ] {
            let err = serde_json::from_str::<FlumeCase>(spec)
                .unwrap_err()
                .to_string();
            assert!(err.contains("unknown field"), "{spec}: {err}");
        }
    }

    fn field_of(c: &FlumeCase) -> String {
        match c.validate().unwrap_err() {
            MpsError::InvalidParameter { name, .. } => name,
            other => panic!("{other}"),
        }
    }

    #[test]
    fn bad_values_name_their_field() {
        let mut c = case8();
        c.wave = WaveSpec {
            case: None,
            amplitude: Some(-0.1),
            period: Some(2.0),
            ..Default::default()
        };
        assert_eq!(field_of(&c), "wave.amplitude");
        c.wave.amplitude = Some(0.1);
        c.wave.period = Some(0.0);
        assert_eq!(field_of(&c), "wave.period");
        c.wave.period = Some(f64::NAN);
        assert_eq!(field_of(&c), "wave.period");
        let mut c = case8();
        c.wave.case = Some(9);
        assert_eq!(field_of(&c), "wave.case");
        let mut c = case8();
        c.wave.stroke_reserve = 0.2;
        let err = c.validate().unwrap_err().to_string();
        assert!(
            err.contains("wave.stroke_reserve") && err.contains("[0.5, 4]"),
            "{err}"
        );
        let mut c = case8();
        c.breakwater.toe_depth = 0.25;
        assert_eq!(field_of(&c), "breakwater.toe_depth");
        let mut c = case8();
        c.breakwater.crest_height = -0.01;
        assert_eq!(field_of(&c), "breakwater.crest_height");
        let mut c = case8();
        c.breakwater.slope_length = 0.0;
        assert_eq!(field_of(&c), "breakwater.slope_length");
        let mut c = case8();
        c.solver.params.particle_spacing = -0.02;
        assert_eq!(field_of(&c), "solver.particle_spacing");
        let mut c = case8();
        c.solver.end_time = 1e6;
        let err = c.validate().unwrap_err().to_string();
        assert!(
            err.contains("solver.end_time") && err.contains("120"),
            "{err}"
        );
        let mut c = case8();
        c.breakwater.kind = BreakwaterKind::Transmissive;
        c.breakwater.plate_thickness = 0.01;
        assert_eq!(field_of(&c), "breakwater.plate_thickness");
        // A spacing that would exceed the particle cap is refused before anything is allocated.
        let mut c = case8();
        c.solver.params.particle_spacing = 0.0002;
        let err = c.validate().unwrap_err().to_string();
        assert!(
            err.contains("solver.particle_spacing") && err.contains("cap"),
            "{err}"
        );
    }

    #[test]
    fn a_finite_train_holds_its_ramps_and_the_measured_waves() {
        let mut c = case8();
        c.wave.periods = Some(12.0);
        c.validate().unwrap();
        // The spec without a train serialises as before (its hash is unchanged), with one it
        // says so.
        assert!(
            !serde_json::to_string(&case8())
                .unwrap()
                .contains(r#""periods""#)
        );
        assert!(
            serde_json::to_string(&c.wave)
                .unwrap()
                .contains(r#""periods":12.0"#)
        );
        // Both ramps must fit in it.
        c.wave.periods = Some(1.5);
        let err = c.validate().unwrap_err().to_string();
        assert!(
            err.contains("wave.periods") && err.contains("twice wave.ramp_periods (2)"),
            "{err}"
        );
        c.wave.periods = Some(1e5);
        let err = c.validate().unwrap_err().to_string();
        assert!(
            err.contains("wave.periods") && err.contains("10000"),
            "{err}"
        );
        c.wave.ramp_periods = 0.0;
        c.wave.periods = Some(0.5);
        c.validate().unwrap();
        // Measured waves must be made.
        let mut c = case8();
        c.wave.periods = Some(5.0);
        c.measurement = MeasurementSpec {
            waves: 5,
            skip_waves: 1,
        };
        c.solver.end_time = c.measurement_end_time().unwrap();
        let err = c.validate().unwrap_err().to_string();
        assert!(
            err.contains("measurement.waves") && err.contains("wave.periods is 5"),
            "{err}"
        );
        c.wave.periods = Some(6.0);
        c.validate().unwrap();
    }
}
