//! A skill's trajectories: demos in black on top, candidates or augmented ones coloured.

use plotters::prelude::*;

/// One curve: time in [0, 1] and the waypoint values; `demo` curves are drawn black, on top.
pub struct Curve {
    /// Normalised time of each point.
    pub t: Vec<f64>,
    /// Each point's waypoint: x, y, z, quaternion (x, y, z, w), gripper.
    pub values: Vec<[f64; 8]>,
    /// Its colour.
    pub color: RGBColor,
    /// A demonstration: drawn bold, on top.
    pub demo: bool,
}

impl Curve {
    /// A curve of `values` evenly spaced in normalised time.
    pub fn evenly(values: Vec<[f64; 8]>, color: RGBColor, demo: bool) -> Curve {
        let last = values.len().max(2) - 1;
        Curve {
            t: (0..values.len()).map(|j| j as f64 / last as f64).collect(),
            values,
            color,
            demo,
        }
    }
}

/// Grey: rejected candidates.
pub const GREY: RGBColor = RGBColor(190, 190, 190);

/// The colours of curves that are not demos, in turn.
pub const PALETTE: [RGBColor; 4] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
];

fn rotation_deg(first: &[f64; 8], w: &[f64; 8]) -> f64 {
    let dot = (first[3] * w[3] + first[4] * w[4] + first[5] * w[5] + first[6] * w[6])
        .abs()
        .min(1.0);
    2.0 * dot.acos().to_degrees()
}

fn bounds(values: impl Iterator<Item = f64>) -> (f64, f64) {
    let (lo, hi) = values.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
        (lo.min(v), hi.max(v))
    });
    let pad = ((hi - lo) * 0.05).max(0.02);
    (lo - pad, hi + pad)
}

/// How a panel reads a value off a waypoint, given the trajectory's first waypoint.
type Value = fn(&[f64; 8], &[f64; 8]) -> f64;

type Panel<'a> = DrawingArea<BitMapBackend<'a>, plotters::coord::Shift>;

/// Six panels of `curves` in one PNG at `path`: x, y, z, rotation from the start and the
/// gripper over normalised time, and a top view with the `objects` marked.
pub fn trajectories(
    path: &std::path::Path,
    title: &str,
    curves: &[Curve],
    objects: &[(f64, f64)],
) -> Result<(), Box<dyn std::error::Error>> {
    crate::register_font();
    let root = BitMapBackend::new(path, (1500, 960)).into_drawing_area();
    root.fill(&WHITE)?;
    let (header, body) = root.split_vertically(40);
    header.titled(title, ("sans-serif", 22))?;
    let panels = body.split_evenly((2, 3));
    let over_time: [(&str, Value); 5] = [
        ("x (m)", |_, w| w[0]),
        ("y (m)", |_, w| w[1]),
        ("z (m)", |_, w| w[2]),
        ("rotation from start (deg)", rotation_deg),
        ("gripper (-1 open, +1 closed)", |_, w| w[7]),
    ];
    for (panel, (label, value)) in [&panels[0], &panels[1], &panels[2], &panels[4], &panels[5]]
        .into_iter()
        .zip(over_time.iter())
    {
        time_panel(panel, label, curves, *value)?;
    }
    plane_panel(&panels[3], curves, objects)?;
    root.present()?;
    Ok(())
}

fn time_panel(
    area: &Panel<'_>,
    label: &str,
    curves: &[Curve],
    value: Value,
) -> Result<(), Box<dyn std::error::Error>> {
    let (lo, hi) = bounds(
        curves
            .iter()
            .flat_map(|c| c.values.iter().map(|w| value(&c.values[0], w))),
    );
    let mut chart = ChartBuilder::on(area)
        .margin(10)
        .caption(label, ("sans-serif", 18))
        .x_label_area_size(30)
        .y_label_area_size(55)
        .build_cartesian_2d(0.0..1.0, lo..hi)?;
    chart
        .configure_mesh()
        .x_desc("normalised time")
        .label_style(("sans-serif", 13))
        .draw()?;
    for (curve, style) in demos_on_top(curves) {
        let points = curve
            .t
            .iter()
            .zip(&curve.values)
            .map(|(&t, w)| (t, value(&curve.values[0], w)));
        chart.draw_series(LineSeries::new(points, style))?;
    }
    Ok(())
}

/// Augmented curves first and thin, demos last and bold, so the demos stay visible.
fn demos_on_top(curves: &[Curve]) -> impl Iterator<Item = (&Curve, ShapeStyle)> {
    let augmented = curves
        .iter()
        .filter(|c| !c.demo)
        .map(|c| (c, c.color.mix(0.45).stroke_width(1)));
    augmented.chain(
        curves
            .iter()
            .filter(|c| c.demo)
            .map(|c| (c, c.color.stroke_width(3))),
    )
}

fn plane_panel(
    area: &Panel<'_>,
    curves: &[Curve],
    objects: &[(f64, f64)],
) -> Result<(), Box<dyn std::error::Error>> {
    let (x_lo, x_hi) = bounds(
        curves
            .iter()
            .flat_map(|c| c.values.iter().map(|w| w[0]))
            .chain(objects.iter().map(|o| o.0)),
    );
    let (y_lo, y_hi) = bounds(
        curves
            .iter()
            .flat_map(|c| c.values.iter().map(|w| w[1]))
            .chain(objects.iter().map(|o| o.1)),
    );
    let mut chart = ChartBuilder::on(area)
        .margin(10)
        .caption("top view (base frame); x = object", ("sans-serif", 18))
        .x_label_area_size(30)
        .y_label_area_size(55)
        .build_cartesian_2d(x_lo..x_hi, y_lo..y_hi)?;
    chart
        .configure_mesh()
        .x_desc("x (m)")
        .y_desc("y (m)")
        .label_style(("sans-serif", 13))
        .draw()?;
    for (curve, style) in demos_on_top(curves) {
        chart.draw_series(LineSeries::new(
            curve.values.iter().map(|w| (w[0], w[1])),
            style,
        ))?;
    }
    chart.draw_series(
        objects
            .iter()
            .map(|&(x, y)| Cross::new((x, y), 5, RED.stroke_width(2))),
    )?;
    Ok(())
}
