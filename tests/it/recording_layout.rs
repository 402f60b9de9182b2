//! The layout a recording opens on (its rerun blueprint), derived from what a study recorded.

use drillprobe::study::layout::{default_layout, view_of, SUMMARY_ENTITY};
use drillprobe::study::output::{RecordItem, ViewKind, XAxis};

fn series(entity: &str, timeline: &str) -> RecordItem {
    RecordItem::SeriesByTime {
        entity: entity.into(),
        timeline: timeline.into(),
        times_s: vec![0.0, 1.0],
        values: vec![1.0, 2.0],
    }
}

#[test]
fn variants_of_one_quantity_share_a_view_and_each_timeline_is_a_tab() {
    assert_eq!(view_of("signals/current_a/measured"), "signals/current_a");
    assert_eq!(view_of("residuals/current_a"), "residuals/current_a");
    assert_eq!(view_of("fit/n03/mode_02/lumped"), "fit/n03/mode_02");
    let items = vec![
        RecordItem::Curve {
            entity: "contact/misfit_profile".into(),
            label: "profile".into(),
            x_axis: XAxis::POSITION_MM,
            xs: vec![0.1, 0.2],
            ys: vec![3.0, 1.0],
        },
        series("signals/current_a/measured", "time"),
        series("signals/current_a/predicted", "time"),
        series("residuals/current_a", "time"),
        RecordItem::SeriesByIndex {
            entity: "fit/cost".into(),
            timeline: "iteration".into(),
            index: vec![0, 1],
            values: vec![2.0, 1.0],
        },
        RecordItem::Markdown {
            entity: "parameters".into(),
            text: "p".into(),
        },
        RecordItem::Markdown {
            entity: SUMMARY_ENTITY.into(),
            text: "s".into(),
        },
    ];
    let layout = default_layout(&items);
    // `time` first and the time panel on it, although a curve was recorded first
    assert_eq!(layout.timeline.as_deref(), Some("time"));
    let names: Vec<&str> = layout.tabs.iter().map(|t| t.0.as_str()).collect();
    assert_eq!(names[0], "time");
    assert!(names[1].starts_with("position_mm") && names[1].contains("select"));
    assert!(names[2].starts_with("iteration"));
    // measured and predicted overlaid in one view, the residuals in another
    let time_views: Vec<&str> = layout.tabs[0].1.iter().map(|v| v.name.as_str()).collect();
    assert_eq!(time_views, ["signals/current_a", "residuals/current_a"]);
    assert!(layout.tabs[0].1[0]
        .contents
        .iter()
        .any(|q| q == "+ /signals/current_a/**"));
    assert!(layout.tabs[0]
        .1
        .iter()
        .all(|v| v.kind == ViewKind::TimeSeries));
    // the documents beside the tabs, the run summary on top
    assert_eq!(layout.side.len(), 2);
    assert_eq!(layout.side[0].name, SUMMARY_ENTITY);
    assert!(layout.side.iter().all(|v| v.kind == ViewKind::Text));
}

#[test]
fn a_curve_is_drawn_on_a_timeline_in_the_unit_of_its_x() {
    assert_eq!(XAxis::POSITION_MM.step(1.7415), 1742);
    assert_eq!(XAxis::FREQUENCY_MHZ.step(4.3822), 4382);
    let layout = default_layout(&[RecordItem::Curve {
        entity: "friction/psi2".into(),
        label: "Psi2".into(),
        x_axis: XAxis::ETA_MILLI,
        xs: vec![-1.0, 1.0],
        ys: vec![-1.0, 1.0],
    }]);
    // without a time series the x timeline is the main one
    assert_eq!(layout.timeline.as_deref(), Some("eta_x1000"));
    assert_eq!(layout.tabs[0].0, "eta_x1000");
}
