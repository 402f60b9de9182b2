//! The experiment-design figures: σ_CRB of the contact's coordinate over the design prior
//! under the default and the best protocol, per level, from each design study's run
//! (`prior_sigma`).

use super::common::{f64s, frame, strs};
use super::plot::{plot_figure, Curve, Plot};
use super::Figures;
use crate::error::Error;

/// Each design study of the job: (study name, figure stem, title, coordinate column, its label).
const DESIGNS: &[(&str, &str, &str, &str, &str)] = &[
    (
        "design/bench_first_segment",
        "design_bench_first_segment",
        "Bench design: sigma_CRB of a contact in the first 0.3 m, today's clamp test and the best protocol",
        "position_m",
        "contact position x_c [m]",
    ),
    (
        "design/well_b_start_up",
        "design_well_b_start_up",
        "Well B design: sigma_CRB of a 2 kN m tight spot's depth, today's start-up and the best program",
        "depth_m",
        "tight-spot depth [m]",
    ),
];

/// Every design figure whose study ran.
pub(super) fn draw(f: &mut Figures) -> Result<(), Error> {
    for (name, stem, title, coordinate, x_label) in DESIGNS {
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
        let mut keys: Vec<(String, f64)> = Vec::new();
        for i in 0..which.len() {
            if !keys.iter().any(|k| k.0 == which[i] && k.1 == level[i]) {
                keys.push((which[i].clone(), level[i]));
            }
        }
        let lines: Vec<Curve> = keys
            .iter()
            .map(|(w, lv)| {
                let mut idx: Vec<usize> = (0..x.len())
                    .filter(|&i| &which[i] == w && level[i] == *lv)
                    .collect();
                idx.sort_by(|&a, &b| x[a].total_cmp(&x[b]));
                Curve {
                    label: format!("{w} protocol, {lv} N m"),
                    xs: idx.iter().map(|&i| x[i]).collect(),
                    ys: idx.iter().map(|&i| 1e3 * sigma[i]).collect(),
                }
            })
            .collect();
        let folder = run
            .file_name()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default();
        let title = format!("{title} (run {folder})");
        f.report.figures.extend(plot_figure(
            &f.dir,
            stem,
            &Plot {
                title: &title,
                x_label,
                y_label: "sigma_CRB [mm]",
                lines: &lines,
                points: &[],
                log_y: true,
                vertical: &[],
            },
        )?);
    }
    Ok(())
}
