//! The test-rig figures: the torque-on-bit against bit-speed cycle, measured and predicted by
//! the selected model, in the fit window and in the first predicted window (`hysteresis`),
//! from the rig study's run (the job skips the study when its record is not present).

use super::common::{f64s, frame, strs};
use super::plot::{plot_figure, Curve, Plot};
use super::Figures;
use crate::error::Error;

/// The rig study of the job.
pub(super) const RIG_STUDY: &str = "rig/ufrj_175";

/// The hysteresis figures, if the rig study ran.
pub(super) fn draw(f: &mut Figures) -> Result<(), Error> {
    let Some(run) = f.run_of.get(RIG_STUDY).cloned() else {
        return Ok(());
    };
    let t = frame(&run, "hysteresis")?;
    let (window, role) = (strs(&t, "window")?, strs(&t, "role")?);
    let (wm, qm) = (
        f64s(&t, "measured_bit_speed_rad_s")?,
        f64s(&t, "measured_bit_torque_n_m")?,
    );
    let (wp, qp) = (
        f64s(&t, "predicted_bit_speed_rad_s")?,
        f64s(&t, "predicted_bit_torque_n_m")?,
    );
    for which in ["fit", "predict"] {
        let idx: Vec<usize> = (0..role.len()).filter(|&i| role[i] == which).collect();
        let Some(&first) = idx.first() else {
            continue;
        };
        let pick = |v: &[f64]| idx.iter().map(|&i| v[i]).collect::<Vec<f64>>();
        let points = [
            Curve {
                label: "measured".into(),
                xs: pick(&wm),
                ys: pick(&qm),
            },
            Curve {
                label: "predicted (selected model)".into(),
                xs: pick(&wp),
                ys: pick(&qp),
            },
        ];
        let title = format!(
            "UFRJ rig record 175, {} window {}: torque on bit vs bit speed",
            if which == "fit" { "fit" } else { "predicted" },
            window[first]
        );
        f.report.figures.extend(plot_figure(
            &f.dir,
            &format!("rig_hysteresis_{which}"),
            &Plot {
                title: &title,
                x_label: "bit speed [rad/s]",
                y_label: "torque on bit [N m]",
                lines: &[],
                points: &points,
                log_y: false,
                vertical: &[],
            },
        )?);
    }
    Ok(())
}
