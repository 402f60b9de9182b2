//! The answer of a localization in the recording: the plant drawn to scale with the screening
//! candidates coloured by their linearized misfit, the estimate with its 95 % interval, any
//! second minimum and the truth on it; and a result document.

use crate::forward::ModelParameter;
use crate::inverse::localization::LocalizationReport;
use crate::study::output::{RecordItem, StudyOutput};
use crate::study::plant::{Plant, Truth};

use super::CrbAtTruth;

/// The schematic with the answer, and the result document.
pub fn record_answer<P: Plant>(
    plant: &P,
    report: &LocalizationReport<<P::Sections as crate::study::spec::PlantSections>::Parameter>,
    truth: Option<&Truth<<P::Sections as crate::study::spec::PlantSections>::Parameter>>,
    crb: Option<CrbAtTruth>,
    out: &mut StudyOutput,
) {
    let mut item = plant.schematic();
    // the marks' offsets across the plant scale with its length (a tenth of a unit on the
    // 2.43 m bench)
    let u = plant.length_m() / 24.3;
    if let RecordItem::Shapes2D { strips, points, .. } = &mut item {
        let grey = [120, 120, 120];
        if let Some(sc) = &report.screening {
            let (lo, hi) = sc
                .linear_profile
                .iter()
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
                    (a.min(*v), b.max(*v))
                });
            for (x, m) in sc.positions_m.iter().zip(&sc.linear_profile) {
                // green (low misfit) to red (high), on a log scale
                let t = if hi > lo {
                    ((m / lo).ln() / (hi / lo).ln()).clamp(0.0, 1.0)
                } else {
                    0.0
                };
                let c = [(255.0 * t) as u8, (180.0 * (1.0 - t)) as u8, 60];
                points.push(([*x, -0.8 * u], String::new(), c, 0.15 * u));
            }
            strips.push((
                vec![[-0.2 * u, -0.8 * u], [-0.2 * u, -0.8 * u]],
                "candidates (green: low misfit)".into(),
                grey,
            ));
        }
        // a joint answer of several contacts (sequential detection) shares one misfit; a
        // single contact's alternatives have their own
        let joint = report.contacts.len() > 1
            && report
                .contacts
                .iter()
                .all(|c| c.misfit == report.contacts[0].misfit);
        for e in &report.contacts {
            let colour = if e.rank == 1 {
                [31, 119, 180]
            } else {
                [148, 103, 189]
            };
            let y = u * e.rank as f64;
            strips.push((
                vec![[e.position.low, y], [e.position.high, y]],
                format!(
                    "{} {:.4} m [{:.4}, {:.4}]",
                    if joint {
                        format!("contact {}", e.rank)
                    } else if e.rank == 1 {
                        "estimate".to_string()
                    } else {
                        "2nd minimum".to_string()
                    },
                    e.position_m,
                    e.position.low,
                    e.position.high
                ),
                colour,
            ));
            points.push(([e.position_m, y], String::new(), colour, 0.15 * u));
        }
        for k in 0..4 {
            if let Some((xt, _)) = truth.and_then(|t| t.contact(k)) {
                points.push((
                    [xt, -1.6 * u],
                    format!("truth {xt:.4} m"),
                    [214, 39, 40],
                    0.2 * u,
                ));
            }
        }
    }
    out.record.push(item);
    out.record.push(RecordItem::Markdown {
        entity: "result".into(),
        text: result_document(plant, report, truth, crb),
    });
}

/// The result as a Markdown document: the detection, the estimates with intervals, the truth,
/// the information limit, the issues.
fn result_document<P: Plant>(
    _plant: &P,
    report: &LocalizationReport<<P::Sections as crate::study::spec::PlantSections>::Parameter>,
    truth: Option<&Truth<<P::Sections as crate::study::spec::PlantSections>::Parameter>>,
    crb: Option<CrbAtTruth>,
) -> String {
    let words = P::WORDS;
    let (sym, contact) = (words.coordinate_symbol, words.contact);
    let mut t = String::from("# Result\n\n");
    match &report.detection {
        Some(d) => t.push_str(&format!(
            "Detection: likelihood-ratio statistic {:.1} against the threshold {:.2}: **{}**\n\n",
            d.statistic,
            d.threshold,
            if d.detected {
                format!("{contact} detected")
            } else {
                format!("no {contact}")
            }
        )),
        None => t.push_str(&format!(
            "Detection: no refinement gained over the {contact}-free fit: **no {contact}**\n\n"
        )),
    }
    if !report.contacts.is_empty() {
        t.push_str(&format!(
            "| rank | {sym} [m] | 95 % interval [m] | level [N m] | 95 % interval [N m] | misfit |\n|---|---|---|---|---|---|\n"
        ));
        for e in &report.contacts {
            t.push_str(&format!(
                "| {} | {:.4} | [{:.4}, {:.4}] | {:.5} | [{:.5}, {:.5}] | {:.1} |\n",
                e.rank,
                e.position_m,
                e.position.low,
                e.position.high,
                e.level_n_m,
                e.level.low,
                e.level.high,
                e.misfit
            ));
        }
        t.push('\n');
    }
    if let Some(tr) = truth {
        let (x, level) = tr.contact(0).unwrap_or((f64::NAN, f64::NAN));
        t.push_str(&format!(
            "Truth: {sym} = {x:.4} m, level = {level:.5} N m\n\n"
        ));
        for k in 1..4 {
            if let Some((x, level)) = tr.contact(k) {
                t.push_str(&format!(
                    "Truth, contact {}: {sym} = {x:.4} m, level = {level:.5} N m\n\n",
                    k + 1
                ));
            }
        }
        for (p, v) in tr.values.iter().filter(|(p, _)| p.contact().is_none()) {
            if report.nuisance.iter().any(|u| u.parameter == *p) {
                t.push_str(&format!("Truth: {} = {v}\n\n", p.name()));
            }
        }
    }
    if let Some((sx, st)) = crb {
        t.push_str(&format!(
            "Information limit (truth model): sigma_CRB({sym}) = {:.2} mm, sigma_CRB(level) = {:.2} %\n\n",
            1e3 * sx,
            100.0 * st
        ));
    }
    for issue in &report.issues {
        t.push_str(&format!("- {}\n", words.say(&issue.message())));
    }
    t
}
