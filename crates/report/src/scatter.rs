//! The scatter of a paired comparison: one point per task, NPD's figure
//! against PD's, with the diagonal of equal figures (`npd campaign`).

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use plotters::prelude::*;

/// `DIR/STEM.png` and `DIR/STEM.svg`: a scatter of (NPD, PD) `pairs`,
/// drawn as (x = PD, y = NPD) with the diagonal, the first `train` pairs
/// marked apart (the campaign's task 0, the config's own step).
pub fn paired_scatter(
    dir: &Path,
    stem: &str,
    title: &str,
    x_label: &str,
    y_label: &str,
    pairs: &[(f64, f64)],
    train: usize,
) -> Result<[PathBuf; 2]> {
    crate::plot::register_fonts();
    let hi = pairs
        .iter()
        .flat_map(|(n, p)| [*n, *p])
        .filter(|v| v.is_finite())
        .fold(0.0, f64::max)
        * 1.05;
    let hi = if hi > 0.0 { hi } else { 1.0 };
    let png = dir.join(format!("{stem}.png"));
    let svg = dir.join(format!("{stem}.svg"));
    crate::png::save_png(&png, (800, 760), |root| {
        draw(root, title, x_label, y_label, pairs, train, hi)
    })?;
    draw(
        SVGBackend::new(&svg, (800, 760)).into_drawing_area(),
        title,
        x_label,
        y_label,
        pairs,
        train,
        hi,
    )
    .with_context(|| format!("drawing {}", svg.display()))?;
    Ok([png, svg])
}

/// Draws the scatter on `root`, both axes 0..`hi`.
fn draw<DB: DrawingBackend>(
    root: DrawingArea<DB, plotters::coord::Shift>,
    title: &str,
    x_label: &str,
    y_label: &str,
    pairs: &[(f64, f64)],
    train: usize,
    hi: f64,
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    let err = |e: DrawingAreaErrorKind<DB::ErrorType>| anyhow::anyhow!("{e:?}");
    root.fill(&WHITE).map_err(err)?;
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 22))
        .margin(15)
        .x_label_area_size(45)
        .y_label_area_size(60)
        .build_cartesian_2d(0.0..hi, 0.0..hi)
        .map_err(err)?;
    chart
        .configure_mesh()
        .x_desc(x_label)
        .y_desc(y_label)
        .label_style(("sans-serif", 15))
        .draw()
        .map_err(err)?;
    chart
        .draw_series(DashedLineSeries::new(
            [(0.0, 0.0), (hi, hi)],
            8,
            5,
            BLACK.stroke_width(1),
        ))
        .map_err(err)?
        .label("equal")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLACK));
    let blue = RGBColor(31, 119, 180);
    let red = RGBColor(214, 39, 40);
    chart
        .draw_series(
            pairs
                .iter()
                .skip(train)
                .map(|&(n, p)| Circle::new((p, n), 4, blue.filled())),
        )
        .map_err(err)?
        .label("task")
        .legend(move |(x, y)| Circle::new((x + 10, y), 4, blue.filled()));
    chart
        .draw_series(
            pairs
                .iter()
                .take(train)
                .map(|&(n, p)| TriangleMarker::new((p, n), 6, red.filled())),
        )
        .map_err(err)?
        .label("task 0: the config's own step")
        .legend(move |(x, y)| TriangleMarker::new((x + 10, y), 6, red.filled()));
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font(("sans-serif", 15))
        .position(SeriesLabelPosition::UpperLeft)
        .draw()
        .map_err(err)?;
    root.present().map_err(err)?;
    Ok(())
}
