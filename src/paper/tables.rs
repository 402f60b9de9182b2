//! The paper's tables as Markdown, ours beside the printed values: Table 3 (natural
//! frequencies), Table 4 (the lumped frequency fit), Table 5 (the dampers).

use std::path::PathBuf;

use polars::prelude::*;

use super::common::{f64s, fmt, frame, strs};
use super::Figures;
use crate::error::Error;

/// Writes table3.md, table4.md and table5.md into `dir`; their paths.
pub(super) fn write(f: &Figures, dir: &std::path::Path) -> Result<Vec<PathBuf>, Error> {
    let mut written = Vec::new();
    for (name, text) in [
        ("table3.md", table3(f)?),
        ("table4.md", table4(f)?),
        ("table5.md", table5(f)?),
    ] {
        let p = dir.join(name);
        std::fs::write(&p, text).map_err(|e| Error::Run(format!("{}: {e}", p.display())))?;
        written.push(p);
    }
    Ok(written)
}

/// Table 3: our λ and f beside the printed ones.
fn table3(f: &Figures) -> Result<String, Error> {
    let nf = frame(&f.run("table3_natural_frequencies")?, "natural_frequencies")?;
    let mut t3 = String::from("# Table 3: natural frequencies of the continuous model\n\nl1 = 1.7415 m variant (ERRATA 2).\n\n| mode | λ (ours) | λ (paper) | f [Hz] (ours) | f [Hz] (paper) | rel. diff |\n|---|---|---|---|---|---|\n");
    let (m3, l3, pl3, f3, pf3, rd3) = (
        f64s(&nf, "mode")?,
        f64s(&nf, "lambda")?,
        f64s(&nf, "paper_lambda")?,
        f64s(&nf, "freq_hz")?,
        f64s(&nf, "paper_freq_hz")?,
        f64s(&nf, "rel_diff")?,
    );
    for i in 0..m3.len() {
        t3.push_str(&format!(
            "| {} | {} | {} | {} | {} | {} |\n",
            m3[i],
            fmt(l3[i]),
            fmt(pl3[i]),
            fmt(f3[i]),
            fmt(pf3[i]),
            fmt(rd3[i])
        ));
    }
    Ok(t3)
}

/// Table 4: the objective per N beside the printed one.
fn table4(f: &Figures) -> Result<String, Error> {
    let lfit = frame(&f.run("table4_lumped_frequency_fit")?, "lumped_fit")?;
    let mut t4 = String::from("# Table 4: lumped chains fitted to the continuous frequencies\n\n| N | Ψ_obj (ours) | Ψ_obj (paper) | max rel. freq. error | iterations |\n|---|---|---|---|---|\n");
    let (n4, p4, pp4, e4, it4) = (
        f64s(&lfit, "n_dof")?,
        f64s(&lfit, "psi_obj")?,
        f64s(&lfit, "paper_psi_obj")?,
        f64s(&lfit, "max_rel_freq_err")?,
        f64s(&lfit, "iterations")?,
    );
    for i in 0..n4.len() {
        t4.push_str(&format!(
            "| {} | {:.3e} | {} | {:.2e} | {} |\n",
            n4[i],
            p4[i],
            if pp4[i].is_finite() {
                format!("{:.3e}", pp4[i])
            } else {
                "—".into()
            },
            e4[i],
            it4[i]
        ));
    }
    Ok(t4)
}

/// Table 5: the fitted dampers, with their definiteness and the stability of the bench.
fn table5(f: &Figures) -> Result<String, Error> {
    let df5 = frame(&f.run("table5_damping_fit")?, "damping_fit")?;
    let mut t5 = String::from("# Table 5: lumped dampers\n\nThe printed values (`paper_table5`) give an indefinite damping matrix and an unstable coupled bench (ERRATA 12).\n\n| N | method | index | c [N m s/rad] | Φ_obj [rad] | PSD | stable |\n|---|---|---|---|---|---|---|\n");
    let (n5, meth, idx, c5, phi5) = (
        f64s(&df5, "n_dof")?,
        strs(&df5, "method")?,
        f64s(&df5, "c_index")?,
        f64s(&df5, "c_value")?,
        f64s(&df5, "phi_obj")?,
    );
    let psd = df5.column("psd").ok().and_then(|c| c.bool().ok().cloned());
    let stable = df5
        .column("stable")
        .ok()
        .and_then(|c| c.bool().ok().cloned());
    for i in 0..n5.len() {
        let b = |c: &Option<BooleanChunked>| {
            c.as_ref()
                .and_then(|c| c.get(i))
                .map_or("—".to_string(), |v| v.to_string())
        };
        t5.push_str(&format!(
            "| {} | {} | {} | {:.5} | {:.4e} | {} | {} |\n",
            n5[i],
            meth[i],
            idx[i],
            c5[i],
            phi5[i],
            b(&psd),
            b(&stable)
        ));
    }
    Ok(t5)
}
