//! What a study kind hands to the sinks: tables, recording items, counters, findings.

use std::collections::BTreeMap;

pub use crate::record::layout::{Layout, ViewKind, ViewSpec};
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
    /// A labelled curve y(x): a scalar series on a sequence timeline of x in the axis's unit,
    /// so that the viewer draws it as a plot with axes.
    Curve {
        /// Entity path.
        entity: String,
        /// Label.
        label: String,
        /// What x is (the timeline it is drawn on).
        x_axis: XAxis,
        /// x values.
        xs: Vec<f64>,
        /// y values.
        ys: Vec<f64>,
    },
    /// 2-D geometry (a schematic): labelled line strips and points in metres.
    Shapes2D {
        /// Entity path.
        entity: String,
        /// Line strips: (points [x, y], label, RGB).
        strips: Vec<(Vec<[f64; 2]>, String, [u8; 3])>,
        /// Points: ([x, y], label, RGB, radius).
        points: Vec<([f64; 2], String, [u8; 3], f64)>,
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

/// The x axis of a curve in the recording: a sequence timeline whose integer steps are x in a
/// stated unit (a viewer timeline is an integer sequence or a time).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct XAxis {
    /// Timeline name, with the unit of one step (`position_mm`).
    pub timeline: &'static str,
    /// Steps per SI unit of x (1000 for mm per m).
    pub steps_per_unit: f64,
}

impl XAxis {
    /// Position along the shaft, 1 step = 1 mm.
    pub const POSITION_MM: XAxis = XAxis {
        timeline: "position_mm",
        steps_per_unit: 1e3,
    };
    /// Relative position x* = x/l, 1 step = 0.001.
    pub const RELATIVE_POSITION_MILLI: XAxis = XAxis {
        timeline: "relative_position_x1000",
        steps_per_unit: 1e3,
    };
    /// Frequency, 1 step = 1 mHz.
    pub const FREQUENCY_MHZ: XAxis = XAxis {
        timeline: "frequency_mhz",
        steps_per_unit: 1e3,
    };
    /// Relative slip speed η = ω/ω0, 1 step = 0.001.
    /// Measured depth along a field string, one step per metre.
    pub const DEPTH_M: XAxis = XAxis {
        timeline: "depth_m",
        steps_per_unit: 1.0,
    };
    pub const ETA_MILLI: XAxis = XAxis {
        timeline: "eta_x1000",
        steps_per_unit: 1e3,
    };

    /// The integer step of x.
    pub fn step(&self, x: f64) -> i64 {
        (x * self.steps_per_unit).round() as i64
    }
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
    /// The model does not explain the data (a fit's χ²/n above its threshold): the run is
    /// `model_inadequate` with these reasons (exit code 3), its intervals widened.
    pub inadequacies: Vec<String>,
    /// Findings that are not problems.
    pub notes: Vec<String>,
    /// Text files written into the run folder beside the tables: (file name, contents) (a
    /// designed protocol's ready-to-run study file).
    pub files: Vec<(String, String)>,
    /// The layout the recording opens on; `None`: [`crate::study::layout::default_layout`]
    /// of the recorded items.
    pub layout: Option<Layout>,
}
