use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{Context, anyhow};
use drom_core::DEFAULT_HORIZON;
use drom_dataset::drom_home;
use drom_dmp::{AugmentOptions, augment_skill};
use plotters::prelude::*;
use plotters::style::FontStyle;

use crate::Cli;
use crate::load::load;

#[derive(clap::Args)]
pub struct Args {
    /// The skill to plot.
    #[arg(long)]
    skill: String,
    /// Output PNG (default: `$DROM_HOME/plots/<skill>.png`).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Augmented trajectories to draw.
    #[arg(long, default_value_t = 30)]
    n: usize,
    /// Augmentation seed (the same as `drom augment` uses gives the cached data).
    #[arg(long, default_value_t = drom_session::DATA_SEED)]
    seed: u64,
}

/// One curve: time in [0, 1] and the waypoint values; `demo` curves are drawn black, on top.
pub(crate) struct Curve {
    pub t: Vec<f64>,
    pub values: Vec<[f64; 8]>,
    pub color: RGBColor,
    pub demo: bool,
}

pub(crate) const PALETTE: [RGBColor; 4] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
];

pub fn run(cli: &Cli, args: &Args) -> anyhow::Result<ExitCode> {
    let loaded = load(cli)?;
    let skill = loaded.skills.get(&args.skill).ok_or_else(|| {
        let problem = loaded
            .skills
            .errors
            .iter()
            .find(|e| e.folder.ends_with(&args.skill))
            .map(|e| format!(": {}", e.error))
            .unwrap_or_default();
        anyhow!(
            "no valid skill `{}` in {}{problem}",
            args.skill,
            cli.skills.display()
        )
    })?;
    let robot = loaded
        .robots
        .get(&skill.spec.robot)
        .ok_or_else(|| anyhow!("robot `{}` is not loaded", skill.spec.robot))?;
    let samples = augment_skill(
        skill,
        &robot.workspace,
        &AugmentOptions {
            seed: args.seed,
            horizon: DEFAULT_HORIZON,
        },
    )
    .with_context(|| format!("augmenting `{}`", args.skill))?;

    let mut curves = Vec::new();
    let n = samples.trajectories.len();
    let step = (n / args.n.max(1)).max(1);
    for idx in (0..n).step_by(step).take(args.n) {
        let trajectory = &samples.trajectories[idx];
        let h = trajectory.len().max(2) - 1;
        curves.push(Curve {
            t: (0..trajectory.len()).map(|j| j as f64 / h as f64).collect(),
            values: trajectory.waypoints().iter().map(|w| w.0).collect(),
            color: PALETTE[samples.demo_index[idx] % PALETTE.len()],
            demo: false,
        });
    }
    for demo in &skill.demos {
        let duration = demo.samples.last().map(|s| s.t_s).unwrap_or(1.0).max(1e-9);
        curves.push(Curve {
            t: demo.samples.iter().map(|s| s.t_s / duration).collect(),
            values: demo
                .samples
                .iter()
                .map(|s| drom_core::Waypoint::from_pose(&s.pose, s.gripper).0)
                .collect(),
            color: BLACK,
            demo: true,
        });
    }
    let objects: Vec<(f64, f64)> = samples
        .contexts
        .iter()
        .step_by(step)
        .take(args.n)
        .filter_map(|c| c.first())
        .map(|o| (o.position[0], o.position[1]))
        .collect();

    let out = args.out.clone().unwrap_or_else(|| {
        drom_home()
            .join("plots")
            .join(format!("{}.png", args.skill))
    });
    if let Some(dir) = out.parent() {
        std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    }
    let title = format!(
        "{} ({}): {} demos (black), {} of {} augmented (coloured by demo)",
        skill.spec.id,
        skill.spec.robot,
        skill.demos.len(),
        curves.len() - skill.demos.len(),
        n
    );
    draw(&out, &title, &curves, &objects)
        .map_err(|e| anyhow!("cannot draw {}: {e}", out.display()))?;
    if cli.json {
        println!("{}", serde_json::json!({"skill": args.skill, "png": out}));
    } else {
        println!("wrote {}", out.display());
    }
    Ok(ExitCode::SUCCESS)
}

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

pub(crate) fn draw(
    path: &std::path::Path,
    title: &str,
    curves: &[Curve],
    objects: &[(f64, f64)],
) -> Result<(), Box<dyn std::error::Error>> {
    // Registering twice is harmless; ignore the "already registered" case.
    let _ =
        plotters::style::register_font("sans-serif", FontStyle::Normal, dejavu::sans::regular());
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
