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

/// A view of one name on two timelines (the lumped fit's `fit/n03`: its cost per iteration,
/// its layout and mode shapes against the position) holds on each tab only that timeline's
/// entities: the viewer shows an entity without data on the view's timeline as an error.
#[test]
fn a_view_holds_only_the_entities_of_its_timeline() {
    let curve = |entity: &str| RecordItem::Curve {
        entity: entity.into(),
        label: entity.into(),
        x_axis: XAxis::RELATIVE_POSITION_MILLI,
        xs: vec![0.1, 0.2],
        ys: vec![3.0, 1.0],
    };
    let items = vec![
        RecordItem::SeriesByIndex {
            entity: "fit/n03/log10_cost".into(),
            timeline: "iteration".into(),
            index: vec![0, 1],
            values: vec![2.0, 1.0],
        },
        curve("fit/n03/layout_log10_gamma"),
        curve("fit/n03/mode_02/lumped"),
        curve("fit/n03/mode_02/continuous"),
    ];
    let layout = default_layout(&items);
    let view = |tab: usize, name: &str| {
        layout.tabs[tab]
            .1
            .iter()
            .find(|v| v.name == name)
            .unwrap_or_else(|| panic!("tab {tab} has a view {name}"))
            .contents
            .clone()
    };
    let on_iteration = view(0, "fit/n03");
    assert!(on_iteration.contains(&"+ /fit/n03/log10_cost".to_string()));
    assert!(
        on_iteration
            .iter()
            .all(|q| !q.contains("layout") && !q.contains("mode")),
        "{on_iteration:?}"
    );
    let on_position = view(1, "fit/n03");
    assert!(on_position.contains(&"+ /fit/n03/layout_log10_gamma".to_string()));
    assert!(on_position
        .iter()
        .all(|q| !q.contains("log10_cost") && !q.contains("mode")));
    // the mode's two variants overlaid in one view
    let mode = view(1, "fit/n03/mode_02");
    assert!(mode.contains(&"+ /fit/n03/mode_02/lumped".to_string()));
    assert!(mode.contains(&"+ /fit/n03/mode_02/continuous".to_string()));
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
    let contents = &layout.tabs[0].1[0].contents;
    assert!(contents
        .iter()
        .any(|q| q == "+ /signals/current_a/measured"));
    assert!(contents
        .iter()
        .any(|q| q == "+ /signals/current_a/predicted"));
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

/// Every time-series view carries a time axis on its whole timeline: without one the viewer
/// opens a record longer than 60 s (or 2000 sequence steps) on ±30 s about the time cursor.
/// Read back with the rerun CLI of the matching version (skipped without it outside CI).
#[test]
fn every_time_series_view_of_the_blueprint_opens_on_its_whole_timeline() {
    use drillprobe::record::layout::{Layout, ViewSpec};
    use drillprobe::record::Recording;
    let out = crate::common::tempdir().unwrap();
    let rrd = out.path().join("recording.rrd");
    let rec = Recording::create(&rrd, "layout_check").unwrap();
    let times: Vec<f64> = (0..=1200).map(|k| 0.1 * k as f64).collect();
    let values: Vec<f64> = times.iter().map(|t| t.sin()).collect();
    rec.series_by_time("signals/speed_rad_s/bit", "time", &times, &values)
        .unwrap();
    let view = |name: &str, kind: ViewKind| ViewSpec {
        name: name.into(),
        kind,
        contents: vec![format!("+ /{name}/**")],
    };
    rec.blueprint(&Layout {
        tabs: vec![
            (
                "time".into(),
                vec![
                    view("signals/speed_rad_s", ViewKind::TimeSeries),
                    view("signals/torque_n_m", ViewKind::TimeSeries),
                    view("string", ViewKind::Spatial2D),
                ],
            ),
            ("bars".into(), vec![view("modes", ViewKind::BarChart)]),
        ],
        side: vec![view("summary", ViewKind::Text)],
        timeline: Some("time".into()),
    })
    .unwrap();
    rec.finish().unwrap();
    let Some(cli) = crate::common::rerun_cli() else {
        if std::env::var_os("CI").is_some() {
            panic!("rerun CLI 0.36.3 not found in CI: .ci/run installs it into .venv");
        }
        eprintln!("SKIPPED blueprint read-back: no rerun 0.36.3 CLI");
        return;
    };
    let text = crate::common::rrd_print(&cli, &rrd);
    let lines = |needle: &str| text.lines().filter(|l| l.contains(needle)).count();
    // 5 views, each with its contents; 2 time-series views, each with a time axis
    assert_eq!(lines("ViewBlueprint:class_identifier"), 5, "{text}");
    assert_eq!(lines("/ViewContents"), 5, "{text}");
    assert_eq!(lines("TimeAxis:view_range"), 2, "{text}");
    // containers: 2 grids, the geometry strip, the tab with it, the tabs, the side, the root
    assert_eq!(lines("ContainerBlueprint:container_kind"), 7, "{text}");
    assert_eq!(lines("/viewport"), 1, "{text}");
    assert_eq!(lines("TimePanelBlueprint:timeline"), 1, "{text}");
}
