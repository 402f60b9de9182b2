//! The default layout of a recording, derived from what a study recorded: one tab per timeline
//! (the main one first), one view per quantity, and the documents beside them.
//!
//! A view holds an entity's siblings when they are variants of one quantity: the entities
//! `signals/current_a/measured` and `signals/current_a/predicted` share the view
//! `signals/current_a` (the parent of a path three or more levels deep); `residuals/current_a`
//! (two levels) is a view of its own. So measured and predicted channels are overlaid, the
//! models of a clamp test are overlaid per signal, each parameter's iterates are a view.

use crate::study::output::{Layout, RecordItem, ViewKind, ViewSpec};

/// The entity a Markdown summary of the run is recorded at.
pub const SUMMARY_ENTITY: &str = "summary";

/// The view (name) an entity belongs to.
pub fn view_of(entity: &str) -> String {
    let parts: Vec<&str> = entity.split('/').filter(|p| !p.is_empty()).collect();
    if parts.len() >= 3 {
        parts[..parts.len() - 1].join("/")
    } else {
        parts.join("/")
    }
}

/// The timeline an item is drawn on, if any.
fn timeline_of(item: &RecordItem) -> Option<&str> {
    match item {
        RecordItem::SeriesByIndex { timeline, .. } | RecordItem::SeriesByTime { timeline, .. } => {
            Some(timeline)
        }
        RecordItem::Curve { x_axis, .. } => Some(x_axis.timeline),
        RecordItem::Bars { .. } | RecordItem::Markdown { .. } | RecordItem::Shapes2D { .. } => None,
    }
}

fn entity_of(item: &RecordItem) -> &str {
    match item {
        RecordItem::SeriesByIndex { entity, .. }
        | RecordItem::SeriesByTime { entity, .. }
        | RecordItem::Curve { entity, .. }
        | RecordItem::Bars { entity, .. }
        | RecordItem::Shapes2D { entity, .. }
        | RecordItem::Markdown { entity, .. } => entity,
    }
}

/// The layout of `items`: the main timeline is `time` if anything is recorded on it, else the
/// first timeline recorded; the other timelines are tabs named with the hint to select them.
pub fn default_layout(items: &[RecordItem]) -> Layout {
    let mut timelines: Vec<String> = Vec::new();
    for t in items.iter().filter_map(timeline_of) {
        if !timelines.iter().any(|x| x == t) {
            timelines.push(t.to_string());
        }
    }
    if let Some(k) = timelines.iter().position(|t| t == "time") {
        let t = timelines.remove(k);
        timelines.insert(0, t);
    }
    let mut tabs: Vec<(String, Vec<ViewSpec>)> = Vec::new();
    for (k, timeline) in timelines.iter().enumerate() {
        let mut views: Vec<ViewSpec> = Vec::new();
        for item in items
            .iter()
            .filter(|i| timeline_of(i) == Some(timeline.as_str()))
        {
            // a view holds the entities of its own timeline only: `fit/n03` on the iteration
            // tab is the cost, on the position tab the layout and the mode shapes (with the
            // view's whole subtree, each view showed the other timeline's entities as errors)
            let entity = entity_of(item);
            let name = view_of(entity);
            let queries = [format!("+ /{entity}"), format!("+ /{entity}/**")];
            match views.iter_mut().find(|v| v.name == name) {
                Some(view) => {
                    for q in queries {
                        if !view.contents.contains(&q) {
                            view.contents.push(q);
                        }
                    }
                }
                None => views.push(ViewSpec {
                    contents: queries.to_vec(),
                    name,
                    kind: ViewKind::TimeSeries,
                }),
            }
        }
        let tab = if k == 0 {
            timeline.clone()
        } else {
            format!("{timeline} (select this timeline)")
        };
        tabs.push((tab, views));
    }
    // geometry (the shaft schematic) on top of the main tab: it needs no timeline
    let shapes: Vec<ViewSpec> = items
        .iter()
        .filter(|i| matches!(i, RecordItem::Shapes2D { .. }))
        .map(|i| ViewSpec {
            name: entity_of(i).to_string(),
            kind: ViewKind::Spatial2D,
            contents: vec![format!("+ /{}/**", entity_of(i))],
        })
        .collect();
    match tabs.first_mut() {
        Some(first) if !shapes.is_empty() => {
            let mut views = shapes;
            views.append(&mut first.1);
            first.1 = views;
        }
        None if !shapes.is_empty() => tabs.push(("geometry".into(), shapes)),
        _ => {}
    }
    let bars: Vec<ViewSpec> = items
        .iter()
        .filter(|i| matches!(i, RecordItem::Bars { .. }))
        .map(|i| ViewSpec {
            name: entity_of(i).to_string(),
            kind: ViewKind::BarChart,
            contents: vec![format!("+ /{}", entity_of(i))],
        })
        .collect();
    if !bars.is_empty() {
        tabs.push(("bar charts".into(), bars));
    }
    let mut side: Vec<ViewSpec> = Vec::new();
    for item in items {
        if let RecordItem::Markdown { entity, .. } = item {
            if !side.iter().any(|v| &v.name == entity) {
                side.push(ViewSpec {
                    name: entity.clone(),
                    kind: ViewKind::Text,
                    contents: vec![format!("+ /{entity}")],
                });
            }
        }
    }
    // the answer first, then the run summary
    side.sort_by_key(|v| match v.name.as_str() {
        "result" => 0,
        SUMMARY_ENTITY => 1,
        _ => 2,
    });
    Layout {
        tabs,
        side,
        timeline: timelines.first().cloned(),
    }
}
