//! # windup-plot
//!
//! Figures of windup runs as SVG and PNG, drawn with [plotters]. The crate knows nothing of
//! the solver: it draws [`Figure`]s (grids of 2-D panels) and [`Path3d`]s (3-D paths with their
//! projections on the three back planes) from plain data.
//!
//! Text is rendered with an embedded DejaVu Sans font (see `assets/DejaVuSans-LICENSE.txt`), so
//! figures look the same on any machine, with no system font lookup.

use std::path::Path;
use std::sync::Once;

use plotters::coord::ranged1d::ValueFormatter;
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::{register_font, FontStyle};
use thiserror::Error;

/// An error while drawing or writing a figure.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum PlotError {
    /// The drawing backend failed (file not writable, encoder error, ...).
    #[error("could not draw {file}: {message}")]
    Draw {
        /// The file being written.
        file: String,
        /// The backend's message.
        message: String,
    },
    /// A series has no finite point, so no axis range can be chosen.
    #[error("figure {figure}: panel {panel} has no finite data")]
    NoData {
        /// Figure title.
        figure: String,
        /// Panel title.
        panel: String,
    },
}

/// How a series is drawn.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LineKind {
    /// Solid line.
    Solid,
    /// Dashed line.
    Dashed,
    /// Solid line with a marker at each point.
    Marked,
}

/// One curve of a panel.
#[derive(Debug, Clone, PartialEq)]
pub struct Series {
    /// Legend label.
    pub name: String,
    /// (x, y) points.
    pub points: Vec<(f64, f64)>,
    /// Palette index (see [`color`]).
    pub color: usize,
    /// Line style.
    pub kind: LineKind,
}

/// A limit drawn as a shaded band: the region below `lower` and above `upper` (the values a
/// quantity may not take) in light grey.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Band {
    /// The lowest admissible value, if any.
    pub lower: Option<f64>,
    /// The highest admissible value, if any.
    pub upper: Option<f64>,
}

/// One 2-D plot: axes, labels and curves.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Panel {
    /// Panel caption.
    pub title: String,
    /// X-axis label with units.
    pub x_label: String,
    /// Y-axis label with units.
    pub y_label: String,
    /// The curves.
    pub series: Vec<Series>,
    /// A logarithmic y axis (points with y ≤ 0 are left out): for curves that differ by orders
    /// of magnitude.
    pub log_y: bool,
    /// Limits shaded beyond (see [`Band`]).
    pub bands: Vec<Band>,
}

impl Panel {
    /// Whether the positive curves of the panel span more than `ratio` between their largest
    /// values (a log scale then shows all of them).
    pub fn spans_decades(&self, ratio: f64) -> bool {
        let peaks: Vec<f64> = self
            .series
            .iter()
            .map(|s| {
                s.points
                    .iter()
                    .map(|p| p.1)
                    .filter(|v| v.is_finite())
                    .fold(0.0, f64::max)
            })
            .filter(|&m| m > 0.0)
            .collect();
        let (lo, hi) = peaks
            .iter()
            .fold((f64::INFINITY, 0.0_f64), |(a, b), &m| (a.min(m), b.max(m)));
        peaks.len() > 1 && hi > ratio * lo
    }
}

/// For each series, the name of an earlier one it lies on (every point within 1/500 of the
/// panel's y span: less than a pixel apart), so that the legend can say so and the later line
/// is drawn thinner, on top.
fn coincident(series: &[Series]) -> Vec<Option<String>> {
    let (lo, hi) = series
        .iter()
        .flat_map(|s| s.points.iter().map(|p| p.1))
        .filter(|v| v.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| (a.min(v), b.max(v)));
    let span = (hi - lo).max(f64::MIN_POSITIVE);
    series
        .iter()
        .enumerate()
        .map(|(k, s)| {
            series[..k]
                .iter()
                .find(|e| {
                    e.points.len() == s.points.len()
                        && e.points
                            .iter()
                            .zip(&s.points)
                            .all(|(a, b)| a.0 == b.0 && (a.1 - b.1).abs() <= span / 500.0)
                })
                .map(|e| e.name.clone())
        })
        .collect()
}

/// A figure: a title over a grid of panels.
#[derive(Debug, Clone, PartialEq)]
pub struct Figure {
    /// Figure title.
    pub title: String,
    /// Grid (rows, columns); panels fill it row by row.
    pub grid: (usize, usize),
    /// The panels.
    pub panels: Vec<Panel>,
    /// Pixel size (width, height).
    pub size: (u32, u32),
}

/// A 3-D path figure with projections on the three back planes.
#[derive(Debug, Clone, PartialEq)]
pub struct Path3d {
    /// Figure title.
    pub title: String,
    /// Axis labels (x, y, z) with units.
    pub labels: [String; 3],
    /// (legend label, palette index, points).
    pub series: Vec<(String, usize, Vec<[f64; 3]>)>,
    /// Pixel size (width, height).
    pub size: (u32, u32),
}

/// The palette: 0 black, 1 blue, 2 red, then distinguishable colours.
pub fn color(i: usize) -> RGBColor {
    const P: [RGBColor; 8] = [
        RGBColor(0, 0, 0),
        RGBColor(31, 119, 180),
        RGBColor(214, 39, 40),
        RGBColor(44, 160, 44),
        RGBColor(148, 103, 189),
        RGBColor(255, 127, 14),
        RGBColor(140, 86, 75),
        RGBColor(23, 190, 207),
    ];
    P[i % P.len()]
}

static FONT: Once = Once::new();

fn ensure_font() {
    FONT.call_once(|| {
        let bytes: &'static [u8] = include_bytes!("../assets/DejaVuSans.ttf");
        // The embedded font is known-good; a failure would only leave text unrendered.
        let _ = register_font("sans-serif", FontStyle::Normal, bytes);
    });
}

fn range(values: impl Iterator<Item = f64>) -> Option<(f64, f64)> {
    let (lo, hi) = values
        .filter(|v| v.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| (a.min(v), b.max(v)));
    if lo > hi {
        return None;
    }
    let span = (hi - lo).max(1e-9 * (1.0 + lo.abs().max(hi.abs())));
    let pad = if hi - lo < 1e-12 {
        1.0_f64.max(lo.abs() * 0.05)
    } else {
        0.05 * span
    };
    Some((lo - pad, hi + pad))
}

/// Axis ranges of one panel: ((x_min, x_max), (y_min, y_max)).
type PanelRange = ((f64, f64), (f64, f64));

type DrawResult<DB> = Result<(), DrawingAreaErrorKind<<DB as DrawingBackend>::ErrorType>>;

/// Tick labels with as many decimals as the axis span needs, and no "-0".
fn tick_label(v: f64, span: f64) -> String {
    let decimals = (1.0 - span.abs().max(1e-12).log10().floor()).clamp(0.0, 6.0) as usize;
    let s = format!("{:.*}", decimals, v);
    if s.trim_start_matches('-').chars().all(|c| c == '0' || c == '.') {
        s.trim_start_matches('-').to_string()
    } else {
        s
    }
}

/// The corner whose legend-sized box (a third of the width, a quarter of the height per entry
/// group) holds the fewest data points: keeps the legend off the curves.
fn legend_corner(panel: &Panel, x: (f64, f64), y: (f64, f64)) -> SeriesLabelPosition {
    let rows = panel.series.len() as f64;
    let (w, h) = (0.4 * (x.1 - x.0), (0.07 * rows + 0.05).min(0.6) * (y.1 - y.0));
    let corners = [
        (SeriesLabelPosition::UpperLeft, x.0, y.1 - h),
        (SeriesLabelPosition::UpperRight, x.1 - w, y.1 - h),
        (SeriesLabelPosition::LowerRight, x.1 - w, y.0),
        (SeriesLabelPosition::LowerLeft, x.0, y.0),
    ];
    let count = |x0: f64, y0: f64| {
        panel
            .series
            .iter()
            .flat_map(|s| s.points.windows(2))
            .filter(|seg| {
                // Sample each segment so that lines crossing the box count, not only vertices.
                (0..=4).any(|k| {
                    let t = k as f64 / 4.0;
                    let (px, py) = (
                        seg[0].0 + t * (seg[1].0 - seg[0].0),
                        seg[0].1 + t * (seg[1].1 - seg[0].1),
                    );
                    px >= x0 && px <= x0 + w && py >= y0 && py <= y0 + h
                })
            })
            .count()
    };
    let mut best = (SeriesLabelPosition::UpperLeft, usize::MAX);
    for (pos, x0, y0) in corners {
        let c = count(x0, y0);
        if c < best.1 {
            best = (pos, c);
        }
    }
    best.0
}

fn draw_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    panel: &Panel,
    x: (f64, f64),
    y: (f64, f64),
) -> DrawResult<DB> {
    let builder = |area| {
        let mut b = ChartBuilder::on(area);
        b.caption(&panel.title, ("sans-serif", 18))
            .margin(8)
            .x_label_area_size(40)
            .y_label_area_size(64);
        b
    };
    if panel.log_y {
        let mut chart = builder(area).build_cartesian_2d(x.0..x.1, (y.0..y.1).log_scale())?;
        let xs = x.1 - x.0;
        let x_fmt = move |v: &f64| tick_label(*v, xs);
        let y_fmt = |v: &f64| format!("{v:.0e}");
        draw_mesh(
            &mut chart,
            panel,
            &format!("{} (log scale)", panel.y_label),
            &x_fmt,
            &y_fmt,
        )?;
        draw_curves(&mut chart, panel, x, y, |p| p.1 > 0.0)
    } else {
        let mut chart = builder(area).build_cartesian_2d(x.0..x.1, y.0..y.1)?;
        let (xs, ys) = (x.1 - x.0, y.1 - y.0);
        let x_fmt = move |v: &f64| tick_label(*v, xs);
        let y_fmt = move |v: &f64| tick_label(*v, ys);
        draw_mesh(&mut chart, panel, &panel.y_label, &x_fmt, &y_fmt)?;
        let shade = RGBColor(220, 220, 220).mix(0.6).filled();
        for b in &panel.bands {
            if let Some(lo) = b.lower.filter(|&lo| lo > y.0) {
                chart.draw_series(std::iter::once(Rectangle::new([(x.0, y.0), (x.1, lo)], shade)))?;
            }
            if let Some(hi) = b.upper.filter(|&hi| hi < y.1) {
                chart.draw_series(std::iter::once(Rectangle::new([(x.0, hi), (x.1, y.1)], shade)))?;
            }
        }
        draw_curves(&mut chart, panel, x, y, |_| true)
    }
}

/// The curves and the legend of a panel on `chart`, points failing `keep` left out. A curve that
/// lies on an earlier one is drawn thinner on top of it and its legend says so.
/// The panel's grid and axes: `y_desc` names the y axis, the formatters write the tick labels.
fn draw_mesh<DB: DrawingBackend, X, Y>(
    chart: &mut ChartContext<'_, DB, Cartesian2d<X, Y>>,
    panel: &Panel,
    y_desc: &str,
    x_fmt: &dyn Fn(&f64) -> String,
    y_fmt: &dyn Fn(&f64) -> String,
) -> DrawResult<DB>
where
    X: Ranged<ValueType = f64> + ValueFormatter<f64>,
    Y: Ranged<ValueType = f64> + ValueFormatter<f64>,
{
    chart
        .configure_mesh()
        .x_desc(&panel.x_label)
        .y_desc(y_desc)
        .label_style(("sans-serif", 13))
        .axis_desc_style(("sans-serif", 14))
        .light_line_style(RGBColor(235, 235, 235))
        .x_label_formatter(x_fmt)
        .y_label_formatter(y_fmt)
        .draw()
}

fn draw_curves<'a, DB: DrawingBackend + 'a, X, Y>(
    chart: &mut ChartContext<'a, DB, Cartesian2d<X, Y>>,
    panel: &Panel,
    x: (f64, f64),
    y: (f64, f64),
    keep: impl Fn(&(f64, f64)) -> bool + Copy,
) -> DrawResult<DB>
where
    X: Ranged<ValueType = f64>,
    Y: Ranged<ValueType = f64>,
{
    let on = coincident(&panel.series);
    for (s, on) in panel.series.iter().zip(&on) {
        let c = color(s.color);
        let style = ShapeStyle {
            color: c.to_rgba(),
            filled: false,
            stroke_width: if on.is_some() { 1 } else { 2 },
        };
        let pts = s
            .points
            .iter()
            .copied()
            .filter(|(a, b)| a.is_finite() && b.is_finite())
            .filter(keep);
        let anno = match s.kind {
            LineKind::Solid => chart.draw_series(LineSeries::new(pts, style))?,
            LineKind::Dashed => chart.draw_series(DashedLineSeries::new(pts, 8, 5, style))?,
            LineKind::Marked => {
                chart.draw_series(pts.clone().map(|p| Circle::new(p, 3, c.filled())))?;
                chart.draw_series(LineSeries::new(pts, style))?
            }
        };
        let label = match on {
            Some(earlier) => format!("{} (on {earlier})", s.name),
            None => s.name.clone(),
        };
        anno.label(label)
            .legend(move |(lx, ly)| PathElement::new(vec![(lx, ly), (lx + 20, ly)], style));
    }
    if panel.series.iter().any(|s| !s.name.is_empty()) {
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.85))
            .border_style(RGBColor(180, 180, 180))
            .label_font(("sans-serif", 13))
            .position(legend_corner(panel, x, y))
            .draw()?;
    }
    Ok(())
}

fn draw_figure<DB: DrawingBackend>(
    root: DrawingArea<DB, Shift>,
    fig: &Figure,
    ranges: &[PanelRange],
) -> DrawResult<DB> {
    root.fill(&WHITE)?;
    let root = root.titled(&fig.title, ("sans-serif", 22))?;
    let areas = root.split_evenly(fig.grid);
    for ((panel, area), (x, y)) in fig.panels.iter().zip(areas.iter()).zip(ranges.iter()) {
        draw_panel(area, panel, *x, *y)?;
    }
    root.present()
}

fn draw_path3d<DB: DrawingBackend>(root: DrawingArea<DB, Shift>, fig: &Path3d, r: [(f64, f64); 3]) -> DrawResult<DB> {
    root.fill(&WHITE)?;
    let root = root.titled(&fig.title, ("sans-serif", 22))?;
    let mut chart =
        ChartBuilder::on(&root)
            .margin(20)
            .build_cartesian_3d(r[0].0..r[0].1, r[2].0..r[2].1, r[1].0..r[1].1)?;
    chart.with_projection(|mut p| {
        p.pitch = 0.45;
        p.yaw = 0.75;
        p.scale = 0.85;
        p.into_matrix()
    });
    chart
        .configure_axes()
        .label_style(("sans-serif", 13))
        .light_grid_style(RGBColor(235, 235, 235))
        .max_light_lines(4)
        .draw()?;
    // Plotters' 3-D coordinates are (x, y-up, z-depth): map the gripper's (x, y, z) to (x, z, y).
    let (x0, y1, z0) = (r[0].0, r[1].1, r[2].0);
    // Later series are drawn thinner, on top, so a path that coincides with an earlier one (the
    // uncompensated path stopping dead on the ideal one) still shows.
    let count = fig.series.len() as u32;
    for (k, (name, ci, pts)) in fig.series.iter().enumerate() {
        let c = color(*ci);
        let style = ShapeStyle {
            color: c.to_rgba(),
            filled: false,
            stroke_width: 2 + count - k as u32,
        };
        chart
            .draw_series(LineSeries::new(pts.iter().map(|p| (p[0], p[2], p[1])), style))?
            .label(name)
            .legend(move |(lx, ly)| PathElement::new(vec![(lx, ly), (lx + 20, ly)], style));
        if let Some(last) = pts.last() {
            chart.draw_series(std::iter::once(Circle::new((last[0], last[2], last[1]), 5, c.filled())))?;
        }
        let thin = ShapeStyle {
            color: c.mix(0.45),
            filled: false,
            stroke_width: 1,
        };
        // Projections: on the floor (z = min), the back wall (y = max) and the side wall (x = min).
        chart.draw_series(LineSeries::new(pts.iter().map(|p| (p[0], z0, p[1])), thin))?;
        chart.draw_series(LineSeries::new(pts.iter().map(|p| (p[0], p[2], y1)), thin))?;
        chart.draw_series(LineSeries::new(pts.iter().map(|p| (x0, p[2], p[1])), thin))?;
    }
    // Axis names at the far end of each axis (plotters' 3-D axes carry no description).
    let axis = ("sans-serif", 16).into_font().color(&BLACK);
    let ends = [
        (&fig.labels[0], (r[0].1, r[2].0, r[1].0)),
        (&fig.labels[1], (r[0].0, r[2].0, r[1].1)),
        (&fig.labels[2], (r[0].0, r[2].1, r[1].0)),
    ];
    for (label, at) in ends {
        chart.draw_series(std::iter::once(Text::new(label.clone(), at, axis.clone())))?;
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.85))
        .border_style(RGBColor(180, 180, 180))
        .label_font(("sans-serif", 14))
        .position(SeriesLabelPosition::UpperRight)
        .draw()?;
    // And under the title, with how to read the figure.
    let note = format!(
        "axes: {}, {}, {}; dots mark where each path ends; thin lines are projections on the back planes",
        fig.labels[0], fig.labels[1], fig.labels[2]
    );
    root.draw(&Text::new(note, (20, 8), ("sans-serif", 14)))?;
    root.present()
}

fn to_plot_err<E: std::fmt::Debug>(file: &Path) -> impl FnOnce(E) -> PlotError + '_ {
    move |e| PlotError::Draw {
        file: file.display().to_string(),
        message: format!("{e:?}"),
    }
}

impl Figure {
    fn ranges(&self) -> Result<Vec<PanelRange>, PlotError> {
        self.panels
            .iter()
            .map(|p| {
                let no_data = || PlotError::NoData {
                    figure: self.title.clone(),
                    panel: p.title.clone(),
                };
                let x = range(p.series.iter().flat_map(|s| s.points.iter().map(|q| q.0))).ok_or_else(no_data)?;
                let ys = p.series.iter().flat_map(|s| s.points.iter().map(|q| q.1));
                let y = if p.log_y {
                    // A factor of 2 either way around the positive values.
                    let (lo, hi) = ys
                        .filter(|v| v.is_finite() && *v > 0.0)
                        .fold((f64::INFINITY, 0.0_f64), |(a, b), v| (a.min(v), b.max(v)));
                    if lo > hi {
                        return Err(no_data());
                    }
                    (lo / 2.0, hi * 2.0)
                } else {
                    // The limits stay in view, with a margin to shade.
                    let limits = p.bands.iter().flat_map(|b| [b.lower, b.upper]).flatten();
                    range(ys.chain(limits)).ok_or_else(no_data)?
                };
                Ok((x, y))
            })
            .collect()
    }

    /// Write `dir/stem.svg` and `dir/stem.png`.
    pub fn write(&self, dir: &Path, stem: &str) -> Result<(), PlotError> {
        ensure_font();
        let ranges = self.ranges()?;
        let svg = dir.join(format!("{stem}.svg"));
        draw_figure(SVGBackend::new(&svg, self.size).into_drawing_area(), self, &ranges).map_err(to_plot_err(&svg))?;
        let png = dir.join(format!("{stem}.png"));
        draw_figure(BitMapBackend::new(&png, self.size).into_drawing_area(), self, &ranges)
            .map_err(to_plot_err(&png))?;
        Ok(())
    }
}

impl Path3d {
    fn ranges(&self) -> Result<[(f64, f64); 3], PlotError> {
        let mut out = [(0.0, 0.0); 3];
        for (a, o) in out.iter_mut().enumerate() {
            *o = range(self.series.iter().flat_map(|s| s.2.iter().map(move |p| p[a]))).ok_or_else(|| {
                PlotError::NoData {
                    figure: self.title.clone(),
                    panel: "3-D path".into(),
                }
            })?;
        }
        // Equal spans on the three axes: the view keeps the path's true shape (a 0.1 inch
        // wobble must not look like a 10 inch one).
        let span = out.iter().map(|(lo, hi)| hi - lo).fold(0.0, f64::max);
        for o in out.iter_mut() {
            let mid = 0.5 * (o.0 + o.1);
            *o = (mid - 0.5 * span, mid + 0.5 * span);
        }
        Ok(out)
    }

    /// Write `dir/stem.svg` and `dir/stem.png`.
    pub fn write(&self, dir: &Path, stem: &str) -> Result<(), PlotError> {
        ensure_font();
        let r = self.ranges()?;
        let svg = dir.join(format!("{stem}.svg"));
        draw_path3d(SVGBackend::new(&svg, self.size).into_drawing_area(), self, r).map_err(to_plot_err(&svg))?;
        let png = dir.join(format!("{stem}.png"));
        draw_path3d(BitMapBackend::new(&png, self.size).into_drawing_area(), self, r).map_err(to_plot_err(&png))?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn series(name: &str, ys: &[f64]) -> Series {
        Series {
            name: name.into(),
            points: ys.iter().enumerate().map(|(i, &y)| (i as f64, y)).collect(),
            color: 0,
            kind: LineKind::Solid,
        }
    }

    #[test]
    fn a_line_under_another_is_named_and_a_pixel_apart_is_not() {
        // Span 10: 1/500 of it is 0.02.
        let s = [
            series("a", &[0.0, 5.0, 10.0]),
            series("b", &[0.0, 5.01, 10.0]),
            series("c", &[0.0, 5.05, 10.0]),
        ];
        assert_eq!(coincident(&s), [None, Some("a".to_string()), None]);
    }

    #[test]
    fn decades_are_counted_between_the_curves_peaks() {
        let panel = |ys: [f64; 2]| Panel {
            series: vec![series("big", &[0.0, ys[0]]), series("small", &[0.0, ys[1]])],
            ..Panel::default()
        };
        assert!(panel([94.0, 1.3]).spans_decades(30.0));
        assert!(!panel([94.0, 10.0]).spans_decades(30.0));
        // A curve that is zero throughout has no peak to compare.
        assert!(!panel([94.0, 0.0]).spans_decades(30.0));
    }
}
