//! Plots (plotters, PNG and SVG) and the markdown helpers of an experiment report.
//!
//! Every figure is drawn once, generic over the plotters backend, and rendered
//! twice: a PNG through [`BitMapBackend`] and an SVG through [`SVGBackend`].
//! Text uses the DejaVu Sans font embedded in the binary (`assets/DejaVuSans.ttf`),
//! registered with plotters' `ab_glyph` font table on first use, so no system
//! fonts are needed.
//!
//! All plot functions tolerate degenerate input: empty series, NaN or infinite
//! values (skipped), constant series (the axis range is padded) and parametric
//! bias vectors of any dimension.

mod figures;
pub mod trials;

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use plotters::coord::Shift;
use plotters::prelude::*;
use serde::{Deserialize, Serialize};

/// The embedded font used for all text in the figures.
static FONT_BYTES: &[u8] = include_bytes!("../../assets/DejaVuSans.ttf");

/// Font family name under which [`FONT_BYTES`] is registered.
const FONT_FAMILY: &str = "sans-serif";

/// Pixel size of every figure (PNG) and viewport size of every SVG.
const FIGURE_SIZE: (u32, u32) = (1000, 700);

/// A learnt parametric-bias vector `p_k` of one training sequence.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PbPoint {
    /// Label drawn next to the dot, e.g. `"r=0.04 f=100"`.
    pub label: String,
    /// The PB vector (only the first two dimensions are plotted).
    pub p: Vec<f64>,
    /// Colour key, e.g. `"f_style=100"`; points of one group share a colour.
    pub group: String,
}

/// A PB vector obtained by updating `p` during motion generation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct UpdatedPb {
    /// The experimental condition, e.g. `"A"` or `"B-min"`.
    pub condition: String,
    /// The final PB vector.
    pub p: Vec<f64>,
    /// The PB vector after each update iteration (may be empty).
    pub trail: Vec<Vec<f64>>,
}

/// One motion: joint angle and force magnitude per control tick.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Curve {
    /// Legend label of the motion.
    pub label: String,
    /// Joint angle per tick \[deg\].
    pub theta_deg: Vec<f64>,
    /// Force magnitude `||f_t||_2` per tick \[N\].
    pub force_n: Vec<f64>,
}

/// One line of a [`SeriesPanel`].
#[derive(Debug, Clone, PartialEq)]
pub struct SeriesLine {
    /// Legend text of its kind (lines of one `group` and weight share it).
    pub legend: String,
    /// One value per sample.
    pub values: Vec<f64>,
    /// Colour group (a palette index).
    pub group: usize,
    /// Drawn bold (an average) rather than thin (a trial).
    pub bold: bool,
}

/// One titled panel of [`plot_panels`].
#[derive(Debug, Clone, PartialEq)]
pub struct SeriesPanel {
    /// Caption above the panel.
    pub title: String,
    /// Its lines.
    pub lines: Vec<SeriesLine>,
}

/// Everything [`write_all_plots`] draws for one experiment.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct PlotSet {
    /// Training loss per epoch.
    pub loss_history: Vec<f64>,
    /// Learnt PB vectors of the training sequences.
    pub pb_points: Vec<PbPoint>,
    /// Updated PB vectors of the generation conditions.
    pub updated: Vec<UpdatedPb>,
    /// Demonstrated (training) motions.
    pub demos: Vec<Curve>,
    /// Generated motions.
    pub runs: Vec<Curve>,
    /// Task angle \[deg\], drawn as a dashed horizontal line.
    pub theta_task_deg: f64,
}

/// Errors while writing plots.
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    /// The embedded font could not be parsed by plotters.
    #[error("could not register the embedded font assets/DejaVuSans.ttf with plotters")]
    Font,
    /// Plotters failed while drawing or writing a figure.
    #[error("drawing {}: {message}", path.display())]
    Draw {
        /// The output file being written.
        path: PathBuf,
        /// Plotters' error message.
        message: String,
    },
    /// An output directory could not be created.
    #[error("creating directory {}: {source}", path.display())]
    Io {
        /// The directory.
        path: PathBuf,
        /// The underlying I/O error.
        #[source]
        source: std::io::Error,
    },
}

/// Registers the embedded font once; later calls return the first outcome.
fn ensure_font() -> Result<(), ReportError> {
    static REGISTERED: OnceLock<bool> = OnceLock::new();
    let ok = *REGISTERED.get_or_init(|| {
        plotters::style::register_font(FONT_FAMILY, FontStyle::Normal, FONT_BYTES).is_ok()
    });
    if ok {
        Ok(())
    } else {
        Err(ReportError::Font)
    }
}

/// A figure that can be drawn onto any plotters backend.
trait Figure {
    /// Draws the whole figure onto `root` (already filled white).
    fn draw<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, Shift>,
    ) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>>;
}

/// `stem` with `.ext` appended (keeps any dots already in the file name).
fn with_suffix(stem: &Path, ext: &str) -> PathBuf {
    let mut s = stem.as_os_str().to_owned();
    s.push(".");
    s.push(ext);
    PathBuf::from(s)
}

/// Draws `fig` onto a fresh backend area and presents it.
fn draw_on<DB: DrawingBackend>(
    root: DrawingArea<DB, Shift>,
    fig: &impl Figure,
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    root.fill(&WHITE)?;
    fig.draw(&root)?;
    root.present()
}

/// Renders `fig` to `stem.png` and `stem.svg`; returns both paths.
fn render(stem: &Path, fig: &impl Figure) -> Result<Vec<PathBuf>, ReportError> {
    ensure_font()?;
    let png = with_suffix(stem, "png");
    draw_on(
        BitMapBackend::new(&png, FIGURE_SIZE).into_drawing_area(),
        fig,
    )
    .map_err(|e| ReportError::Draw {
        path: png.clone(),
        message: e.to_string(),
    })?;
    let svg = with_suffix(stem, "svg");
    draw_on(SVGBackend::new(&svg, FIGURE_SIZE).into_drawing_area(), fig).map_err(|e| {
        ReportError::Draw {
            path: svg.clone(),
            message: e.to_string(),
        }
    })?;
    Ok(vec![png, svg])
}

/// Plots the training loss per epoch on a log-scale y axis.
///
/// Writes `stem.png` and `stem.svg` and returns their paths. Non-finite and
/// non-positive values cannot be shown on a log axis and are skipped.
pub fn plot_loss(stem: &Path, loss: &[f64]) -> Result<Vec<PathBuf>, ReportError> {
    render(stem, &figures::LossFigure { loss })
}

/// Plots the parametric-bias space: the first two dimensions of every `p`.
///
/// Each learnt `p_k` is a dot coloured by its group with its label beside it;
/// each updated `p` is a distinct marker (cross, triangle, ...) with its
/// condition name, and its trail of iterations a thin line. A legend sits in a
/// panel to the right of the plot. One-dimensional vectors are plotted at
/// `p2 = 0`; for more than two dimensions the title says only the first two
/// are shown. Writes `stem.png` and `stem.svg` and returns their paths.
pub fn plot_pb_space(
    stem: &Path,
    points: &[PbPoint],
    updated: &[UpdatedPb],
) -> Result<Vec<PathBuf>, ReportError> {
    render(stem, &figures::PbFigure { points, updated })
}

/// Plots angle and force magnitude of demonstrations and generated runs.
///
/// Two stacked panels share the tick axis: angle \[deg\] on top, `||f||` \[N\]
/// below. Demonstrations are thin light lines, runs strong distinct colours,
/// and the task angle a dashed horizontal line; the legend is a side panel.
/// Writes `stem.png` and `stem.svg` and returns their paths.
pub fn plot_curves(
    stem: &Path,
    demos: &[Curve],
    runs: &[Curve],
    theta_task_deg: f64,
) -> Result<Vec<PathBuf>, ReportError> {
    render(
        stem,
        &figures::CurvesFigure {
            demos,
            runs,
            theta_task_deg,
        },
    )
}

/// Plots `panels` in a grid of `columns` columns with one legend, every
/// line sampled every `dt_s` seconds from 0 (the paper's
/// `||theta_t - theta_init||_2` figure: trials and their averages per
/// condition). Writes `stem.png` and `stem.svg` and returns their paths.
pub fn plot_panels(
    stem: &Path,
    title: &str,
    panels: &[SeriesPanel],
    columns: usize,
    dt_s: f64,
    y_desc: &str,
) -> Result<Vec<PathBuf>, ReportError> {
    render(
        stem,
        &figures::PanelsFigure {
            y_desc,
            ..figures::PanelsFigure::new(title, panels, columns, dt_s)
        },
    )
}

/// Plots one episode's signals, a panel each with its own y range (the
/// panel's title names the signal and its unit), sampled every `dt_s`
/// seconds. Writes `stem.png` and `stem.svg` and returns their paths.
pub fn plot_signals(
    stem: &Path,
    title: &str,
    panels: &[SeriesPanel],
    columns: usize,
    dt_s: f64,
) -> Result<Vec<PathBuf>, ReportError> {
    render(
        stem,
        &figures::PanelsFigure {
            y_desc: "",
            per_panel_y: true,
            ..figures::PanelsFigure::new(title, panels, columns, dt_s)
        },
    )
}

/// Writes `loss`, `pb_space` and `curves` (PNG and SVG each) into `dir`.
///
/// Creates `dir` if needed and returns the paths of all files written.
pub fn write_all_plots(dir: &Path, set: &PlotSet) -> Result<Vec<PathBuf>, ReportError> {
    std::fs::create_dir_all(dir).map_err(|source| ReportError::Io {
        path: dir.to_path_buf(),
        source,
    })?;
    let mut out = plot_loss(&dir.join("loss"), &set.loss_history)?;
    out.extend(plot_pb_space(
        &dir.join("pb_space"),
        &set.pb_points,
        &set.updated,
    )?);
    out.extend(plot_curves(
        &dir.join("curves"),
        &set.demos,
        &set.runs,
        set.theta_task_deg,
    )?);
    Ok(out)
}

/// Escapes a markdown table cell: pipes are escaped, newlines become spaces.
fn md_cell(s: &str) -> String {
    s.replace('|', "\\|").replace(['\n', '\r'], " ")
}

/// Renders a GitHub-flavoured markdown table.
///
/// The column count is the longest of the header and the rows; short rows
/// are padded with empty cells. Pipes inside cells are escaped. The result has
/// one line per row plus the header and separator lines, each ending in `\n`.
pub fn markdown_table(header: &[&str], rows: &[Vec<String>]) -> String {
    let cols = rows
        .iter()
        .map(Vec::len)
        .chain(std::iter::once(header.len()))
        .max()
        .unwrap_or(0)
        .max(1);
    let line = |cells: Vec<String>| {
        let mut s = String::from("|");
        for c in cells {
            s.push(' ');
            s.push_str(&c);
            s.push_str(" |");
        }
        s.push('\n');
        s
    };
    let pad = |cells: &mut Vec<String>| cells.resize(cols, String::new());
    let mut head: Vec<String> = header.iter().map(|h| md_cell(h)).collect();
    pad(&mut head);
    let mut out = line(head);
    out.push_str(&line(vec!["---".to_string(); cols]));
    for row in rows {
        let mut cells: Vec<String> = row.iter().map(|c| md_cell(c)).collect();
        pad(&mut cells);
        out.push_str(&line(cells));
    }
    out
}

/// Formats an optional number with `digits` decimals; `None` becomes `"—"`.
pub fn fmt_opt(v: Option<f64>, digits: usize) -> String {
    match v {
        Some(x) => format!("{x:.digits$}"),
        None => "—".to_string(),
    }
}

#[cfg(test)]
mod tests;

/// Write `metrics.json`, `report.md` and every plot of an experiment into `dir`.
pub fn write_experiment(
    dir: &Path,
    outcome: &super::ExperimentOutcome,
) -> Result<Vec<PathBuf>, super::ExperimentError> {
    experiment_md::write(dir, outcome, outcome.theta_task_deg)
}

mod experiment_md;
