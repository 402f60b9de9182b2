//! The experiment-design figures: σ_CRB of the contact's coordinate over the design prior
//! under the default and the best protocol, per level, from each design study's run
//! (`prior_sigma`).

use super::common::{f64s, frame, strs};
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
        "Well B design, a 2 kN m tight spot: default vs best program",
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
                    ys: idx.iter().map(|&i| scale * sigma[i]).collect(),
                }
            })
            .collect();
        // the run's time stamp (its folder name without the hash)
        let folder = run
            .file_name()
            .map(|s| {
                s.to_string_lossy()
                    .split('-')
                    .next()
                    .unwrap_or("")
                    .to_string()
            })
            .unwrap_or_default();
        let title = format!("{title} (run {folder})");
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
