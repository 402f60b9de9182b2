//! The experiment-design figures: σ_CRB of the contact's coordinate over the design prior
//! under the default and the best protocol, per level, from each design study's run
//! (`prior_sigma`).

use super::common::{distinct, f64s, frame, run_stamp, sorted_curve, strs};
use super::plot::{plot_figure, Curve, Plot};
use super::Figures;
use crate::error::Error;

/// Each design study of the job: (study name, figure stem, title, coordinate column, its label,
/// σ's unit and its factor from metres).
const DESIGNS: &[(&str, &str, &str, &str, &str, &str, f64)] = &[
    (
        "design/bench_first_segment",
        "design_bench_first_segment",
        "Bench design, contacts in the first 0.3 m: default vs best protocol",
        "position_m",
        "contact position x_c [m]",
        "sigma_CRB [mm]",
        1e3,
    ),
    (
        "design/well_b_start_up",
        "design_well_b_start_up",
        "Well B design, 2 kN m tight spot: default vs best program",
        "depth_m",
        "tight-spot depth [m]",
        "sigma_CRB [m]",
        1.0,
    ),
];

/// Every design figure whose study ran.
pub(super) fn draw(f: &mut Figures) -> Result<(), Error> {
    for (name, stem, title, coordinate, x_label, y_label, scale) in DESIGNS {
        let Some(run) = f.run_of.get(*name).cloned() else {
            continue;
        };
        let t = frame(&run, "prior_sigma")?;
        let (which, level, x, sigma) = (
            strs(&t, "protocol")?,
            f64s(&t, "level_n_m")?,
            f64s(&t, coordinate)?,
            f64s(&t, &format!("sigma_{coordinate}"))?,
        );
        let lines: Vec<Curve> = distinct(which.iter().cloned().zip(level.iter().copied()))
            .into_iter()
            .map(|(w, lv)| {
                sorted_curve(format!("{w} protocol, {lv} N m"), &x, &sigma, *scale, |i| {
                    which[i] == w && level[i] == lv
                })
            })
            .collect();
        let folder = run_stamp(&run);
        // a run of this job's quick variant is marked as such, an earlier full run named
        let title = if f.quick.contains(*name) {
            f.title(name, title)
        } else {
            format!("{title} (run {folder})")
        };
        f.report.figures.extend(plot_figure(
            &f.dir,
            stem,
            &Plot {
                title: &title,
                x_label,
                y_label,
                lines: &lines,
                points: &[],
                log_y: true,
                vertical: &[],
            },
        )?);
    }
    Ok(())
}
