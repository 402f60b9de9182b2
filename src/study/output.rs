//! What a study kind hands to the sinks: tables, recording items, counters, findings.

use std::collections::BTreeMap;

use crate::record::Table;

/// Something to put into the rerun recording (the physics result, not the file).
#[derive(Debug, Clone, PartialEq)]
pub enum RecordItem {
    /// Markdown text.
    Markdown {
        /// Entity path.
        entity: String,
        /// The document.
        text: String,
    },
    /// A labelled curve y(x).
    Curve {
        /// Entity path.
        entity: String,
        /// Label.
        label: String,
        /// x values.
        xs: Vec<f64>,
        /// y values.
        ys: Vec<f64>,
    },
    /// A bar chart.
    Bars {
        /// Entity path.
        entity: String,
        /// Bar heights.
        values: Vec<f64>,
    },
    /// A scalar series against an integer timeline.
    SeriesByIndex {
        /// Entity path.
        entity: String,
        /// Timeline name.
        timeline: String,
        /// Index values.
        index: Vec<i64>,
        /// Values.
        values: Vec<f64>,
    },
    /// A scalar series against time [s].
    SeriesByTime {
        /// Entity path.
        entity: String,
        /// Timeline name.
        timeline: String,
        /// Times [s].
        times_s: Vec<f64>,
        /// Values.
        values: Vec<f64>,
    },
}

/// What a study computed.
#[derive(Debug, Clone, Default)]
pub struct StudyOutput {
    /// Tables to write.
    pub tables: Vec<Table>,
    /// Items to record.
    pub record: Vec<RecordItem>,
    /// Work counters.
    pub counters: BTreeMap<String, u64>,
    /// Warnings (a numerical status short of failure).
    pub warnings: Vec<String>,
    /// Numerical failures (an optimizer that did not converge, a singular Fisher information,
    /// an integration that stopped): the results so far are written, the run is `failed` with
    /// these reasons and exits with code 1.
    pub failures: Vec<String>,
    /// Findings that are not problems.
    pub notes: Vec<String>,
}
