//! The layout a recording opens on (a rerun blueprint), described without rerun types: tabs
//! of named views, documents beside them, the timeline the time panel starts on.

/// A view of the recording's layout (rerun blueprint), one question per view.
#[derive(Debug, Clone, PartialEq)]
pub struct ViewSpec {
    /// Name shown on the view.
    pub name: String,
    /// What draws it.
    pub kind: ViewKind,
    /// Entity path queries (`+ signals/current_a/**`).
    pub contents: Vec<String>,
}

/// The view types the layouts use.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ViewKind {
    /// Scalars against the active timeline.
    TimeSeries,
    /// A bar chart.
    BarChart,
    /// A Markdown document.
    Text,
    /// 2-D geometry (the shaft schematic).
    Spatial2D,
}

/// The layout a recording opens on: tabs of views (a grid each), a document beside them, and
/// the timeline the time panel starts on.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Layout {
    /// (tab name, its views).
    pub tabs: Vec<(String, Vec<ViewSpec>)>,
    /// Views stacked beside the tabs (the summary document).
    pub side: Vec<ViewSpec>,
    /// The timeline the time panel opens on.
    pub timeline: Option<String>,
}
