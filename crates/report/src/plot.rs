//! Line plots written as PNG and SVG side by side (plotters).
//!
//! Fonts are embedded (DejaVu Sans), so plots render the same on a machine
//! with no fonts installed.

use std::path::{Path, PathBuf};
use std::sync::Once;

use anyhow::{Context, Result};
use plotters::coord::Shift;
use plotters::prelude::*;

/// One curve.
#[derive(Debug, Clone)]
pub struct Series {
    /// Legend text.
    pub label: String,
    /// (x, y) points.
    pub points: Vec<(f64, f64)>,
    /// Line colour.
    pub color: RGBColor,
    /// Dashed (targets, limits) or solid (measurements).
    pub dashed: bool,
}

/// A shaded horizontal band, e.g. the 2 % settling band around a target.
#[derive(Debug, Clone)]
pub struct Band {
    /// Lower edge.
    pub lo: f64,
    /// Upper edge.
    pub hi: f64,
    /// Fill colour (drawn translucent).
    pub color: RGBColor,
}

/// A figure with labelled axes.
#[derive(Debug, Clone, Default)]
pub struct Figure {
    /// Caption.
    pub title: String,
    /// x-axis label with unit.
    pub x_label: String,
    /// y-axis label with unit.
    pub y_label: String,
    /// Curves.
    pub series: Vec<Series>,
    /// Shaded bands.
    pub bands: Vec<Band>,
    /// Draw both axes on log scales (percentile plots).
    pub log_axes: bool,
}

/// Colours for joint 1, joint 2, and further series.
pub const PALETTE: [RGBColor; 6] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(255, 127, 14),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
];

/// Registers the embedded fonts once per process.
pub(crate) fn register_fonts() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        // The embedded font is valid; a failure here would only lose text.
        let _ = plotters::style::register_font(
            "sans-serif",
            FontStyle::Normal,
            dejavu::sans::regular(),
        );
        let _ = plotters::style::register_font("sans-serif", FontStyle::Bold, dejavu::sans::bold());
    });
}

impl Figure {
    /// Writes `DIR/STEM.png` and `DIR/STEM.svg`; returns both paths.
    pub fn save(&self, dir: &Path, stem: &str) -> Result<[PathBuf; 2]> {
        register_fonts();
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
        let png = dir.join(format!("{stem}.png"));
        let svg = dir.join(format!("{stem}.svg"));
        crate::png::save_png(&png, (1000, 600), |root| {
            self.draw(&root)?;
            root.present().map_err(|e| anyhow::anyhow!("{e}"))
        })?;
        {
            let root = SVGBackend::new(&svg, (1000, 600)).into_drawing_area();
            self.draw(&root)
                .with_context(|| format!("drawing {}", svg.display()))?;
            root.present()
                .map_err(|e| anyhow::anyhow!("{e}"))
                .with_context(|| format!("writing {}", svg.display()))?;
        }
        Ok([png, svg])
    }

    fn ranges(&self) -> (std::ops::Range<f64>, std::ops::Range<f64>) {
        let finite = |v: f64| v.is_finite() && (!self.log_axes || v > 0.0);
        let xs = self
            .series
            .iter()
            .flat_map(|s| s.points.iter().map(|p| p.0))
            .filter(|v| finite(*v));
        let ys = self
            .series
            .iter()
            .flat_map(|s| s.points.iter().map(|p| p.1))
            .chain(self.bands.iter().flat_map(|b| [b.lo, b.hi]))
            .filter(|v| finite(*v));
        let (x0, x1) = min_max(xs).unwrap_or((1.0, 2.0));
        let (y0, y1) = min_max(ys).unwrap_or((1.0, 2.0));
        let x1 = if x1 > x0 { x1 } else { x0 + 1.0 };
        if self.log_axes {
            return (x0..x1, (y0 * 0.8)..(y1 * 1.25));
        }
        let pad = ((y1 - y0) * 0.05).max(1e-9);
        (x0..x1, (y0 - pad)..(y1 + pad))
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<()>
    where
        DB::ErrorType: 'static,
    {
        let err = |e: DrawingAreaErrorKind<DB::ErrorType>| anyhow::anyhow!("{e:?}");
        root.fill(&WHITE).map_err(err)?;
        let (xr, yr) = self.ranges();
        let mut builder = ChartBuilder::on(root);
        builder
            .caption(&self.title, ("sans-serif", 24))
            .margin(15)
            .x_label_area_size(45)
            .y_label_area_size(70);
        // Linear and log axes are different coordinate types; the mesh is
        // configured the same way for both.
        macro_rules! chart_with_mesh {
            ($x:expr, $y:expr) => {{
                let mut chart = builder.build_cartesian_2d($x, $y).map_err(err)?;
                chart
                    .configure_mesh()
                    .x_desc(&self.x_label)
                    .y_desc(&self.y_label)
                    .label_style(("sans-serif", 15))
                    .draw()
                    .map_err(err)?;
                chart
            }};
        }
        if self.log_axes {
            let mut chart = chart_with_mesh!(xr.log_scale(), yr.log_scale());
            self.draw_series(&mut chart).map_err(err)?;
        } else {
            let mut chart = chart_with_mesh!(xr.clone(), yr.clone());
            for b in &self.bands {
                chart
                    .draw_series(std::iter::once(Rectangle::new(
                        [(xr.start, b.lo), (xr.end, b.hi)],
                        b.color.mix(0.15).filled(),
                    )))
                    .map_err(err)?;
            }
            self.draw_series(&mut chart).map_err(err)?;
        }
        Ok(())
    }

    fn draw_series<'a, DB, X, Y>(
        &self,
        chart: &mut ChartContext<'a, DB, Cartesian2d<X, Y>>,
    ) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>>
    where
        DB: DrawingBackend + 'a,
        X: Ranged<ValueType = f64>,
        Y: Ranged<ValueType = f64>,
    {
        for s in &self.series {
            let style = ShapeStyle::from(&s.color).stroke_width(2);
            let pts = s
                .points
                .iter()
                .copied()
                .filter(|p| p.0.is_finite() && p.1.is_finite());
            let anno = if s.dashed {
                chart.draw_series(DashedLineSeries::new(pts, 8, 5, style))?
            } else {
                chart.draw_series(LineSeries::new(pts, style))?
            };
            let color = s.color;
            if s.label.is_empty() {
                continue;
            }
            // The legend's sample is dashed for a dashed line, so that the
            // reader can tell commanded (dashed) from applied (solid).
            let dashed = s.dashed;
            anno.label(s.label.clone()).legend(move |(x, y)| {
                let style = color.stroke_width(2);
                let dash = |a: i32, b: i32| PathElement::new(vec![(a, 0), (b, 0)], style);
                // One element type for both; a solid sample's extra dashes are empty.
                let [a, b, c] = if dashed {
                    [(0, 6), (9, 15), (18, 24)]
                } else {
                    [(0, 24), (24, 24), (24, 24)]
                };
                EmptyElement::at((x, y)) + dash(a.0, a.1) + dash(b.0, b.1) + dash(c.0, c.1)
            });
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .label_font(("sans-serif", 15))
            .position(SeriesLabelPosition::UpperRight)
            .draw()
    }
}

fn min_max(it: impl Iterator<Item = f64>) -> Option<(f64, f64)> {
    it.fold(None, |acc, v| match acc {
        None => Some((v, v)),
        Some((lo, hi)) => Some((lo.min(v), hi.max(v))),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Horizontal segments of `color` in an SVG: (x0, x1, y).
    fn horizontal_segments(svg: &str, color: &str) -> Vec<(i32, i32, i32)> {
        svg.split("<polyline")
            .skip(1)
            .filter(|p| p.contains(&format!("stroke=\"{color}\"")))
            .filter_map(|p| {
                let pts = p.split("points=\"").nth(1)?.split('"').next()?;
                let xy: Vec<(i32, i32)> = pts
                    .split_whitespace()
                    .filter_map(|q| {
                        let (x, y) = q.split_once(',')?;
                        Some((x.parse().ok()?, y.parse().ok()?))
                    })
                    .collect();
                (xy.len() == 2 && xy[0].1 == xy[1].1 && xy[1].0 > xy[0].0)
                    .then(|| (xy[0].0, xy[1].0, xy[0].1))
            })
            .collect()
    }

    #[test]
    fn the_legend_shows_dashed_lines_dashed_and_solid_lines_solid() {
        // Vertical data lines, so that every horizontal segment is the legend's.
        let vertical = vec![(1.0, 0.0), (1.0, 1.0)];
        let fig = Figure {
            title: "legend".into(),
            x_label: "x".into(),
            y_label: "y".into(),
            series: vec![
                Series {
                    label: "commanded".into(),
                    points: vertical.clone(),
                    color: RGBColor(1, 2, 3),
                    dashed: true,
                },
                Series {
                    label: "applied".into(),
                    points: vec![(2.0, 0.0), (2.0, 1.0)],
                    color: RGBColor(4, 5, 6),
                    dashed: false,
                },
            ],
            ..Figure::default()
        };
        let dir = tempfile::tempdir().unwrap();
        let [_, svg] = fig.save(dir.path(), "legend").unwrap();
        let svg = std::fs::read_to_string(svg).unwrap();
        let dashed = horizontal_segments(&svg, "#010203");
        let solid = horizontal_segments(&svg, "#040506");
        assert_eq!(solid.len(), 1, "{solid:?}");
        assert!(dashed.len() >= 2, "{dashed:?}");
        // On one row, with gaps between the dashes.
        assert!(dashed.iter().all(|d| d.2 == dashed[0].2));
        assert!(dashed.windows(2).all(|w| w[1].0 > w[0].1), "{dashed:?}");
    }
}
