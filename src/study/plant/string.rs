//! A field string as a plant: the closed loop (FE chain or modal operator, PI top drive, wall
//! friction, tight spots) under a set-point program, its estimator and finer reference from
//! `[estimator]`, its truth from `[truth]`, and its records (`time_s, setpoint_rad_s,
//! surface_torque_n_m, surface_speed_rad_s`).

use std::time::Instant;

use rand::SeedableRng;
use rand_distr::{Distribution, Normal};

use super::{Estimators, Plant, PlantRecord, PlantWords, Record, Truth, TruthContact};
use crate::drillstring::parameters::StringParameter;
use crate::drillstring::setpoint::SetpointProgram;
use crate::drillstring::{DrillString, TightSpot};
use crate::error::{Error, NumericalError};
use crate::forward::string::{StartState, StringBasis, StringOperator};
use crate::forward::{Channel, ForwardOperator, Unknown};
use crate::measurement::{MeasuredChannel, MeasuredData};
use crate::numerics::ode::{IntegratorSettings, OdeMethod};
use crate::record::{ColumnData, Table};
use crate::study::output::{RecordItem, StudyOutput, XAxis};
use crate::study::spec::sections::{MeasurementSection, NoiseModel};
use crate::study::spec::string_sections::{
    read_string_record, FieldEstimatorSection, FieldProtocolSection, FieldTruthSection,
};
use crate::study::spec::StringSections;
use crate::study::Study;

/// What a string is made to do: the set point, the start, the sample times.
#[derive(Debug, Clone, PartialEq)]
pub struct StringProtocol {
    /// The set point the top drive follows.
    pub program: SetpointProgram,
    /// How the run starts.
    pub start: StartState,
    /// Sample times [s] from the start.
    pub times_s: Vec<f64>,
}

impl From<&FieldProtocolSection> for StringProtocol {
    fn from(p: &FieldProtocolSection) -> Self {
        Self {
            program: p.program(),
            start: p.start,
            times_s: p.times_s(),
        }
    }
}

/// The string of a study.
#[derive(Debug, Clone)]
pub struct StringPlant {
    /// The string as the file gives it.
    pub string: DrillString,
    /// The study's string sections.
    pub sections: StringSections,
}

/// The field runs' integrator: Tsitouras 4(5) at (rtol, atol).
pub fn tsit45(rtol: f64, atol: f64) -> IntegratorSettings {
    IntegratorSettings {
        rtol,
        atol,
        method: OdeMethod::Tsit45,
        ..Default::default()
    }
}

/// The truth's integrator: `[truth]` method at (rtol, 1e-9). Its sensitivities are the
/// information limits' (CRB, design), so they solve the continuous sensitivity equations:
/// riding on the state's steps, Tsit45's grow without bound while a tight spot is stuck (on
/// Well B a Fisher information of condition 1e18, σ_CRB = ∞, where the IMEX method and Tsit45
/// under error control agree to 1e-4). The IMEX method keeps them bounded without it.
fn truth_settings(method: OdeMethod, rtol: f64) -> IntegratorSettings {
    IntegratorSettings {
        method,
        sensitivity_error_control: !matches!(method, OdeMethod::Imex | OdeMethod::ImexWall),
        ..tsit45(rtol, 1e-9)
    }
}

/// The field estimators' integrator: `[estimator]` method at (rtol, atol).
fn estimator_settings(e: &FieldEstimatorSection) -> IntegratorSettings {
    IntegratorSettings {
        method: e.method,
        // BDF integrates the sensitivities in the augmented system with its Newton matrix
        // block-diagonal: only under the error test are they the derivatives of the solution
        sensitivity_error_control: e.method == OdeMethod::Bdf,
        ..tsit45(e.rtol, e.atol)
    }
}

impl StringPlant {
    /// `[truth]` (validated present wherever a truth is asked for).
    fn truth(&self) -> Result<&FieldTruthSection, Error> {
        self.sections
            .truth
            .as_ref()
            .ok_or_else(|| Error::Run("the study has no [truth]".into()))
    }

    /// The string with `[truth]`'s μ_s and ratio over the file's and the contacts of a level
    /// above 0 as tight spots.
    fn truth_string(&self, contacts: &[TruthContact]) -> Result<DrillString, Error> {
        let t = self.truth()?;
        let mut s = t
            .model_form
            .apply(&self.string)
            .map_err(|e| Error::Run(format!("truth.model_form: {e}")))?;
        if let Some(mu) = t.wall_friction_coefficient {
            s.wall_friction.static_coefficient = mu;
        }
        if let Some(r) = t.dynamic_ratio {
            s.wall_friction.dynamic_ratio = r;
        }
        s.tight_spots = contacts
            .iter()
            .filter(|c| c.level_n_m > 0.0)
            .map(|c| TightSpot {
                measured_depth_m: c.coordinate_m,
                level_n_m: c.level_n_m,
            })
            .collect();
        s.validate()?;
        Ok(s)
    }

    /// The true values of the string parameters of `s` and of `contacts`.
    fn truth_values(&self, s: &DrillString, contacts: &[TruthContact]) -> Truth<StringParameter> {
        let mut values = vec![
            (
                StringParameter::WallFrictionCoefficient,
                s.wall_friction.static_coefficient,
            ),
            (StringParameter::DynamicRatio, s.wall_friction.dynamic_ratio),
        ];
        for (k, c) in contacts.iter().enumerate() {
            values.push((StringParameter::TightSpotDepth(k), c.coordinate_m));
            values.push((StringParameter::TightSpotLevel(k), c.level_n_m));
        }
        Truth { values }
    }
}

impl Plant for StringPlant {
    type Sections = StringSections;
    type Operator = StringOperator;
    type Protocol = StringProtocol;

    const MAX_CONTACTS: usize = crate::drillstring::parameters::MAX_TIGHT_SPOTS;
    const WORDS: PlantWords = PlantWords {
        contact: "tight spot",
        coordinate: "depth",
        coordinate_symbol: "d",
        length_column: "measured_depth_m",
        length_symbol: "MD",
        drive: "surface",
        axis: XAxis::DEPTH_M,
        goal_fraction: 0.01,
    };

    fn model_variants(&self) -> Result<Vec<(String, String, Self)>, Error> {
        self.sections
            .model_forms
            .iter()
            .map(|f| {
                let string = f
                    .form()
                    .apply(&self.string)
                    .map_err(|e| Error::Run(format!("model_forms `{}`: {e}", f.name)))?;
                let mut sections = self.sections.clone();
                if let (Some(method), Some(estimator)) = (f.method, sections.estimator.as_mut()) {
                    estimator.method = method;
                }
                Ok((
                    f.name.clone(),
                    crate::drillstring::ModelForm::describe(&string),
                    Self { string, sections },
                ))
            })
            .collect()
    }

    fn new(study: &Study, sections: &StringSections) -> Result<Self, Error> {
        Ok(Self {
            string: study.drill_string()?.clone(),
            sections: sections.clone(),
        })
    }

    fn length_m(&self) -> f64 {
        self.string.measured_depth_m()
    }

    fn protocols(&self) -> Result<Vec<(String, StringProtocol)>, Error> {
        let mut out: Vec<(String, StringProtocol)> = self
            .sections
            .protocol
            .iter()
            .map(|p| ("protocol".to_string(), p.into()))
            .collect();
        out.extend(
            self.sections
                .protocols
                .iter()
                .map(|p| (p.name.clone(), (&p.protocol).into())),
        );
        Ok(out)
    }

    fn truth_contacts(&self) -> Vec<TruthContact> {
        self.sections
            .truth
            .iter()
            .flat_map(|t| t.tight_spot.iter().chain(&t.tight_spots))
            .map(|c| TruthContact {
                coordinate_m: c.coordinate_m(),
                level_n_m: c.level_n_m,
            })
            .collect()
    }

    fn truth_operator(
        &self,
        protocol: &StringProtocol,
        contacts: &[TruthContact],
    ) -> Result<StringOperator, Error> {
        let t = self.truth()?;
        let mut op = StringOperator::new(
            self.truth_string(contacts)?,
            t.elements,
            protocol.program.clone(),
            truth_settings(t.method, t.rtol),
            protocol.times_s.clone(),
        );
        op.start = protocol.start;
        Ok(op)
    }

    fn synthesize(
        &self,
        protocol: &StringProtocol,
        contacts: &[TruthContact],
        noise: &NoiseModel,
        seed: u64,
        label: &str,
        out: &mut StudyOutput,
    ) -> Result<PlantRecord<Self>, Error> {
        let truth = self.truth_operator(protocol, contacts)?;
        let started = Instant::now();
        let channels = Channel::FIELD.to_vec();
        let clean = truth
            .predict(&channels)
            .map_err(|e| Error::Run(format!("truth model ({label}): {e}")))?
            .signals;
        let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
        let mut measured = Vec::new();
        for (c, sig) in channels.iter().zip(&clean) {
            // the sensor's noise is a fraction of the true signal; the misfit weight, as for a
            // record file, a fraction of the record itself (so a synthetic record written out
            // and read back is fitted alike)
            let sensor = noise.sigma(*c, sig).unwrap_or(0.0);
            let normal = Normal::new(0.0, sensor)
                .map_err(|e| NumericalError::new("surface noise", e.to_string()))?;
            let values: Vec<f64> = sig.iter().map(|v| v + normal.sample(&mut rng)).collect();
            measured.push(MeasuredChannel {
                channel: *c,
                sigma: noise.sigma(*c, &values).unwrap_or(0.0),
                values,
            });
        }
        let spots: Vec<String> = truth
            .string
            .tight_spots
            .iter()
            .map(|s| format!("{} N m at {} m", s.level_n_m, s.measured_depth_m))
            .collect();
        out.notes.push(format!(
            "{label}: {}-element truth ({:.2} s), {}; noise seed {seed}, sigma {:.1} N m (torque, {} % of its mean {:.0} N m) and {} rad/s (speed)",
            truth.elements,
            started.elapsed().as_secs_f64(),
            if spots.is_empty() {
                "no tight spot".to_string()
            } else {
                format!("tight spot {}", spots.join(", "))
            },
            measured[0].sigma,
            100.0 * measured[0].sigma / mean_abs(&clean[0]),
            mean_abs(&clean[0]),
            measured[1].sigma,
        ));
        let times = truth.sample_times_s().to_vec();
        let setpoint: Vec<f64> = times.iter().map(|&t| protocol.program.at(t)).collect();
        let table = Table::new("measurement")
            .with("time_s", ColumnData::F64(times.clone()))
            .with("setpoint_rad_s", ColumnData::F64(setpoint.clone()))
            .with(
                "surface_torque_n_m",
                ColumnData::F64(measured[0].values.clone()),
            )
            .with(
                "surface_speed_rad_s",
                ColumnData::F64(measured[1].values.clone()),
            );
        Ok(Record {
            data: MeasuredData {
                file: std::path::PathBuf::from(format!("synthetic ({label}), seed {seed}")),
                voltage_v: setpoint,
                time_s: times,
                channels: measured,
            },
            protocol: protocol.clone(),
            truth: Some(self.truth_values(&truth.string, contacts)),
            noise_free: Some(clean),
            table: Some(table),
        })
    }

    fn read_record(
        &self,
        m: &MeasurementSection,
        noise: &NoiseModel,
    ) -> Result<PlantRecord<Self>, Error> {
        let record = read_string_record(m, noise)
            .map_err(|(k, r)| Error::Run(format!("measurement.{k}: {r}")))?;
        let w = &record.window;
        let mut channels = Vec::new();
        for (c, values) in [
            (Channel::SurfaceTorque, &w.surface_torque_n_m),
            (Channel::SurfaceSpeed, &w.surface_speed_rad_s),
        ] {
            if let (Some(v), Some(sigma)) =
                (values, values.as_ref().and_then(|v| noise.sigma(c, v)))
            {
                channels.push(MeasuredChannel {
                    channel: c,
                    values: v.clone(),
                    sigma,
                });
            }
        }
        let truth = match &m.truth {
            Some(path) => Some(Truth {
                values: super::read_truth_table(path)?
                    .into_iter()
                    .filter_map(|(n, v)| {
                        StringParameter::ALL
                            .into_iter()
                            .find(|p| crate::forward::ModelParameter::name(p) == n)
                            .map(|p| (p, v))
                    })
                    .collect(),
            }),
            None => None,
        };
        Ok(Record {
            data: MeasuredData {
                file: w.file.clone(),
                time_s: w.time_s.clone(),
                voltage_v: w.setpoint_rad_s.clone(),
                channels,
            },
            protocol: StringProtocol {
                program: w.setpoint_program(),
                start: record.start,
                times_s: w.time_s.clone(),
            },
            truth,
            noise_free: None,
            table: None,
        })
    }

    fn estimators(
        &self,
        record: &PlantRecord<Self>,
        unknowns: &[Unknown<StringParameter>],
    ) -> Result<Estimators<StringOperator>, Error> {
        let e = self
            .sections
            .estimator
            .as_ref()
            .ok_or_else(|| Error::Run("the study has no [estimator]".into()))?;
        let mut string = self.string.clone();
        string.tight_spots.clear();
        let mut op = StringOperator::new(
            string,
            e.elements,
            record.protocol.program.clone(),
            estimator_settings(e),
            record.protocol.times_s.clone(),
        );
        op.start = record.protocol.start;
        for u in unknowns {
            op.set_value(u.parameter, u.initial);
        }
        // the finer reference: the chain with twice the elements, or the modal operator with
        // twice the modes on the same quadrature (the truncation, not the quadrature, limits
        // the modal operator)
        let mut reference = op.clone();
        match e.modes {
            Some(modes) => {
                op.basis = StringBasis::Modal { modes };
                reference.basis = StringBasis::Modal { modes: 2 * modes };
            }
            None => reference.elements = 2 * e.elements,
        }
        Ok(Estimators {
            estimator: op,
            reference,
        })
    }

    fn schematic(&self) -> RecordItem {
        string_schematic(&self.string)
    }
}

/// The mean |v|.
fn mean_abs(v: &[f64]) -> f64 {
    v.iter().map(|x| x.abs()).sum::<f64>() / v.len().max(1) as f64
}

/// The string's sections as a 2-D schematic: depth along x [m], one strip per section at a
/// height proportional to its OD, the survey's inclination as a polyline above.
pub fn string_schematic(string: &DrillString) -> RecordItem {
    let b = string.section_boundaries_m();
    let palette = [
        [90, 90, 200],
        [200, 120, 40],
        [60, 160, 60],
        [180, 60, 60],
        [120, 60, 160],
    ];
    let scale = 0.05 * string.measured_depth_m()
        / string
            .sections
            .iter()
            .map(|s| s.outer_diameter_m)
            .fold(0.0, f64::max);
    let md = string.measured_depth_m();
    let mut strips = Vec::new();
    // a section shorter than a tenth of the string (the BHA's) is labelled by a point in a row
    // of its own below the string (rerun's y points down; the strips reach 0.025 MD), so that
    // the labels of neighbouring sections do not overlap
    let mut short_labels = Vec::new();
    for (k, s) in string.sections.iter().enumerate() {
        let h = 0.5 * s.outer_diameter_m * scale;
        let label = format!(
            "{}: {:.1} m, OD {:.1} mm, ID {:.1} mm",
            s.label,
            s.length_m,
            1e3 * s.outer_diameter_m,
            1e3 * s.inner_diameter_m
        );
        let colour = palette[k % palette.len()];
        let long = s.length_m >= 0.1 * md;
        if !long {
            let row = short_labels.len() as f64 + 1.0;
            short_labels.push((
                [0.5 * (b[k] + b[k + 1]), 0.025 * md + 0.03 * md * row],
                label.clone(),
                colour,
                3.0,
            ));
        }
        strips.push((
            vec![
                [b[k], -h],
                [b[k + 1], -h],
                [b[k + 1], h],
                [b[k], h],
                [b[k], -h],
            ],
            if long { label } else { String::new() },
            colour,
        ));
    }
    let survey: Vec<[f64; 2]> = (0..=50)
        .map(|k| {
            let x = md * k as f64 / 50.0;
            [
                x,
                -0.2 * md - 0.1 * md * string.survey.inclination_at(x).to_degrees() / 90.0,
            ]
        })
        .collect();
    strips.push((
        survey,
        "inclination (down = more inclined; 90 deg = 0.1 MD)".into(),
        [120, 120, 120],
    ));
    let points = vec![
        (
            [0.0, 0.0],
            "surface (top drive)".to_string(),
            [0, 0, 0],
            6.0,
        ),
        ([md, 0.0], format!("bit, MD {md:.0} m"), [0, 0, 0], 6.0),
    ];
    let points: Vec<_> = points.into_iter().chain(short_labels).collect();
    RecordItem::Shapes2D {
        entity: "string/schematic".into(),
        strips,
        points,
    }
}
