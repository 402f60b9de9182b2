//! The dense misfit profile about the best refinement (4a): its points, the refinement from a
//! lower point, the finer reference's profile minimum, and the position interval it gives
//! (profile likelihood).

use rayon::prelude::*;

use super::fits::{fit_at_position, residual_variance, start_held_fit_from};
use super::report::{ProfilePoint, Refinement};
use super::settings::{LocalizationSettings, ZoomExtent};
use crate::forward::{ContactOperator, Unknown};
use crate::inverse::estimation::Interval;
use crate::inverse::problem::OutputErrorProblem;

/// A dense profile's result kept: its points as the report's, the finer reference's profile
/// minimum, and the refinement from a lower point of it first among the refinements. Whether
/// there was such a refinement.
pub(super) fn keep_dense_profile<P>(
    ((points, lowest), minimum): DenseProfileResult<P>,
    refined: &mut Vec<Refinement<P>>,
    zoom: &mut Vec<ProfilePoint>,
    reference_minimum_m: &mut Option<f64>,
) -> bool {
    *reference_minimum_m = minimum;
    *zoom = points;
    let lower = lowest.is_some();
    if let Some(r) = lowest {
        refined.insert(0, r);
    }
    lower
}

/// The dense profile with its lower refinement, if any, and the finer reference's minimum.
pub(super) type DenseProfileResult<P> = ((Vec<ProfilePoint>, Option<Refinement<P>>), Option<f64>);

/// Whether a refinement that did not converge is the minimum of the dense profile about it:
/// a finite point on each side of its x_c, and no point with a lower ½χ².
pub(super) fn is_dense_profile_minimum<P>(best: &Refinement<P>, zoom: &[ProfilePoint]) -> bool {
    let x = best.fit.estimate[0];
    let finite = |p: &&ProfilePoint| p.fit.cost.is_finite();
    zoom.iter().filter(finite).any(|p| p.position_m < x)
        && zoom.iter().filter(finite).any(|p| p.position_m > x)
        && zoom.iter().all(|p| !(p.fit.cost < best.fit.cost))
}

/// The dense profile about `best` (see `LocalizationSettings::zoom_points`) and, if its lowest
/// converged point lies below `best`, that point as a refinement. With [`ZoomExtent::Window`]
/// every point of the window is fitted; with [`ZoomExtent::Threshold`] the profile walks out
/// from x̂ one spacing per round on both sides (the two fits in parallel), and a side stops at
/// the window's edge or at the first point that is past the χ²₁ threshold above the lowest
/// point so far and not lower than its neighbour towards x̂: there the profile has left the
/// interval and rises, so the rest of the window cannot join it (x̂ itself is `best`).
pub(super) fn dense_profile<O: ContactOperator>(
    base: &OutputErrorProblem<O>,
    contact_op: &O,
    best: &Refinement<O::Parameter>,
    settings: &LocalizationSettings,
    l: f64,
) -> (Vec<ProfilePoint>, Option<Refinement<O::Parameter>>) {
    let x0 = best.fit.estimate[0];
    let (lo, hi) = (best.unknowns[0].lower, best.unknowns[0].upper);
    let spacing = settings.zoom_spacing_m(l);
    let u = best.unknowns_at_estimate();
    let fit_from = |u: &[Unknown<O::Parameter>], x: f64| ProfilePoint {
        position_m: x,
        fit: fit_at_position(base, contact_op, u, x, settings, settings.zoom_iterations),
    };
    let fit_at = |x: f64| fit_from(&u, x);
    let points: Vec<ProfilePoint> = match settings.zoom_extent {
        ZoomExtent::Window => {
            let xs: Vec<f64> = (0..settings.zoom_points)
                .map(|k| x0 - settings.zoom_half_width * l + spacing * k as f64)
                .filter(|x| (lo..=hi).contains(x))
                .collect();
            xs.par_iter().map(|&x| fit_at(x)).collect()
        }
        ZoomExtent::Threshold => {
            let q = settings.profile_threshold();
            let s2 = residual_variance(best.fit.cost, base.data.residual_count() as f64);
            // x̂ itself: the best refinement, as a held fit there would find it
            let mut centre = best.fit.clone();
            centre.final_point = None;
            centre.estimate.remove(0);
            for it in &mut centre.iterations {
                it.parameters.remove(0);
            }
            let mut p_min = best.fit.cost;
            let steps = (settings.zoom_points - 1) / 2;
            // per side (−1, +1): the cost of its last point, or None once it stopped, and the
            // start of its next fit (continuation: its last finite estimate)
            let mut last = [Some(best.fit.cost), Some(best.fit.cost)];
            let mut starts = [u.clone(), u.clone()];
            let mut found = vec![ProfilePoint {
                position_m: x0,
                fit: centre,
            }];
            for k in 1..=steps {
                let xs: Vec<(usize, f64)> = [0usize, 1]
                    .into_iter()
                    .filter(|&side| last[side].is_some())
                    .map(|side| (side, x0 + (2.0 * side as f64 - 1.0) * spacing * k as f64))
                    .filter(|(_, x)| (lo..=hi).contains(x))
                    .collect();
                if xs.is_empty() {
                    break;
                }
                let batch: Vec<(usize, ProfilePoint)> = xs
                    .par_iter()
                    .map(|&(side, x)| (side, fit_from(&starts[side], x)))
                    .collect();
                for (_, p) in &batch {
                    if p.fit.cost.is_finite() && p.fit.status.is_converged() {
                        p_min = p_min.min(p.fit.cost);
                    }
                }
                let mut open = [false, false];
                for (side, p) in batch {
                    let c = p.fit.cost;
                    if c.is_finite() {
                        start_held_fit_from(&mut starts[side], &p.fit.estimate);
                    }
                    let rising = !(c < last[side].unwrap_or(f64::INFINITY));
                    let past = !(2.0 * (c - p_min) / s2 <= q);
                    open[side] = !(past && rising);
                    last[side] = Some(c);
                    found.push(p);
                }
                for side in 0..2 {
                    if !open[side] {
                        last[side] = None;
                    }
                }
            }
            found.sort_by(|a, b| a.position_m.total_cmp(&b.position_m));
            found
        }
    };
    let lowest = points
        .iter()
        .filter(|p| p.position_m != x0 || settings.zoom_extent == ZoomExtent::Window)
        .filter(|p| p.fit.cost.is_finite() && p.fit.status.is_converged())
        .min_by(|a, b| a.fit.cost.total_cmp(&b.fit.cost))
        .filter(|p| p.fit.cost < best.fit.cost)
        .map(|p| {
            let x = p.position_m;
            let mut unknowns = u.clone();
            unknowns[0].initial = x;
            for (k, v) in p.fit.estimate.iter().enumerate() {
                unknowns[k + 1].initial = *v;
            }
            let mut fit = p.fit.clone();
            // (a held fit's residuals and Jacobian: no column for x_c)
            fit.final_point = None;
            fit.estimate.insert(0, x);
            for it in &mut fit.iterations {
                it.parameters.insert(0, x);
            }
            Refinement {
                start_position_m: x,
                start_level_n_m: p.fit.estimate[0],
                unknowns,
                fit,
            }
        });
    (points, lowest)
}

/// The spacing of a dense profile [m].
pub(super) fn zoom_spacing(points: &[ProfilePoint]) -> f64 {
    if points.len() > 1 {
        (points[points.len() - 1].position_m - points[0].position_m) / (points.len() - 1) as f64
    } else {
        0.0
    }
}

/// The model discrepancy of the position where the misfit is rough: where the finer reference
/// puts the minimum, from its held fits at x̂ + k s, k = −1, 0, 1, extended to k = ±2 on the
/// side where the lowest of them is an end (the lowest moved to the vertex of the parabola
/// through it and its neighbours where that is convex), minus x̂.
pub(super) fn reference_profile_shift<O: ContactOperator>(
    base: &OutputErrorProblem<O>,
    reference_without_contact: &O,
    best: &Refinement<O::Parameter>,
    spacing: f64,
    settings: &LocalizationSettings,
) -> f64 {
    let (x, level) = (best.fit.estimate[0], best.fit.estimate[1]);
    let mut reference = reference_without_contact.clone();
    reference.add_contact(x, level);
    let u = best.unknowns_at_estimate();
    let held = |k: f64| {
        fit_at_position(
            base,
            &reference,
            &u,
            x + k * spacing,
            settings,
            settings.zoom_iterations,
        )
        .cost
    };
    let mut offsets = vec![-1.0, 0.0, 1.0];
    let mut c: Vec<f64> = offsets.par_iter().map(|&k| held(k)).collect();
    if !c.iter().all(|v| v.is_finite()) {
        return f64::NAN;
    }
    if c[0] < c[1].min(c[2]) {
        offsets.insert(0, -2.0);
        c.insert(0, held(-2.0));
    } else if c[2] < c[0].min(c[1]) {
        offsets.push(2.0);
        c.push(held(2.0));
    }
    if !c.iter().all(|v| v.is_finite()) {
        return f64::NAN;
    }
    let j = (0..c.len())
        .min_by(|&a, &b| c[a].total_cmp(&c[b]))
        .unwrap_or(0);
    let mut offset = offsets[j] * spacing;
    if j > 0 && j < c.len() - 1 {
        let curvature = c[j - 1] - 2.0 * c[j] + c[j + 1];
        if curvature > 0.0 {
            offset += 0.5 * spacing * (c[j - 1] - c[j + 1]) / curvature;
        }
    }
    offset
}

/// The position interval from the dense profile: the hull of {x : 2(P(x) − P_min)/s² ≤
/// χ²₁(confidence)} (non-converged points are upper bounds of P and count as inside when
/// below the threshold) widened by one spacing, joined with the finer reference's profile
/// minimum ± one spacing where it was computed (else moved out by the first-order discrepancy
/// of the Gauss–Newton interval `local`), its ends moved out by the consider parts.
pub(super) fn profile_interval(
    points: &[ProfilePoint],
    estimate: f64,
    p_min: f64,
    s2: f64,
    local: &Interval,
    reference_shift: Option<f64>,
    settings: &LocalizationSettings,
) -> (Interval, String) {
    let q = settings.profile_threshold();
    let inside: Vec<usize> = (0..points.len())
        .filter(|&k| 2.0 * (points[k].fit.cost - p_min) / s2 <= q)
        .collect();
    let spacing = zoom_spacing(points);
    let (Some(&first), Some(&last)) = (inside.first(), inside.last()) else {
        return (
            local.clone(),
            "; the dense profile has no point within the threshold (its minimum lies between points): the Gauss–Newton interval is kept".into(),
        );
    };
    let open = first == 0 || last == points.len() - 1;
    // the model discrepancy: where the finer reference puts the minimum (the interval also
    // holds it ± one spacing), else the first-order shift; the consider terms on top
    let widen = local
        .parts
        .consider
        .iter()
        .fold(0.0f64, |a, c| a.hypot(c.1))
        .abs();
    let (mut low, mut high) = (
        points[first].position_m - spacing,
        points[last].position_m + spacing,
    );
    match reference_shift {
        Some(d) if d.is_finite() => {
            let x_ref = estimate + d;
            low = low.min(x_ref - spacing);
            high = high.max(x_ref + spacing);
        }
        _ => {
            low -= local.parts.discrepancy.abs();
            high += local.parts.discrepancy.abs();
        }
    }
    low -= widen;
    high += widen;
    let z = crate::inverse::estimation::normal_quantile(settings.confidence_level);
    let words = format!(
        "; position interval from the dense profile ({} points, spacing {spacing:.3} m): the χ²₁ set {:.3}–{:.3} m ± one spacing, joined with the finer reference's profile minimum ({} m from the estimate; first-order discrepancy {:.3} m) ± one spacing, ± {widen:.3} m of consider terms{}",
        points.len(),
        points[first].position_m,
        points[last].position_m,
        reference_shift.map_or("not computed".to_string(), |d| format!("{d:+.3}")),
        local.parts.discrepancy.abs(),
        if open {
            " — the set reaches the window's edge, so the interval may be wider than shown"
        } else {
            ""
        }
    );
    (
        Interval {
            std: (high - low) / (2.0 * z),
            low,
            high,
            parts: local.parts.clone(),
        },
        words,
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::inverse::estimation::IntervalParts;
    use crate::inverse::fit::FitReport;
    use crate::inverse::fit::{FitStatus, StopCause};
    use crate::inverse::problem::SolveCounts;

    /// Profile points at x = 0, 1, …, 20 m with ½χ² = 100 + a (x − 10)².
    fn parabola(a: f64) -> Vec<ProfilePoint> {
        (0..=20)
            .map(|k| {
                let x = k as f64;
                ProfilePoint {
                    position_m: x,
                    fit: FitReport {
                        estimate: vec![1.0],
                        cost: 100.0 + a * (x - 10.0).powi(2),
                        iterations: vec![],
                        status: FitStatus::NoiseFloor {
                            predicted_gain: 0.0,
                            stopped_by: StopCause::IterationLimit,
                        },
                        counts: SolveCounts::default(),
                        final_point: None,
                    },
                }
            })
            .collect()
    }

    fn local(discrepancy: f64) -> Interval {
        Interval {
            std: 0.1,
            low: 9.8,
            high: 10.2,
            parts: IntervalParts {
                discrepancy,
                ..Default::default()
            },
        }
    }

    /// A refinement is the dense profile's minimum only with a finite point on each side and
    /// none lower; a NaN (failed) point neither counts as a side nor as lower.
    #[test]
    fn a_refinement_is_the_dense_profile_minimum_only_with_both_sides_and_none_lower() {
        let points = parabola(0.25);
        let at = |x: f64, cost: f64| Refinement::<usize> {
            start_position_m: x,
            start_level_n_m: 0.0,
            unknowns: vec![],
            fit: FitReport {
                estimate: vec![x, 1.0],
                cost,
                ..points[0].fit.clone()
            },
        };
        // at the parabola's vertex, from its grid points (all ≥ 100)
        assert!(is_dense_profile_minimum(&at(10.0, 100.0), &points));
        // a grid point 0.25 lower
        assert!(!is_dense_profile_minimum(&at(9.0, 100.25), &points));
        // off the vertex where a neighbour is lower
        assert!(!is_dense_profile_minimum(&at(12.0, 101.0), &points));
        // at the window's end: no point beyond it
        assert!(!is_dense_profile_minimum(&at(20.5, 90.0), &points));
        // one side failed (NaN): no side there, and NaN is not lower
        let mut one_sided = points.clone();
        for p in one_sided.iter_mut().filter(|p| p.position_m < 10.0) {
            p.fit.cost = f64::NAN;
        }
        assert!(!is_dense_profile_minimum(&at(10.0, 100.0), &one_sided));
        one_sided[0].fit.cost = 150.0;
        assert!(is_dense_profile_minimum(&at(10.0, 100.0), &one_sided));
        assert!(!is_dense_profile_minimum(&at(10.0, 100.0), &[]));
    }

    /// The χ²₁ set of a parabola: |x − 10| ≤ √(q s²/(2a)) (q = 3.84), as a hull of grid points
    /// ± one spacing; joined with the reference's minimum ± one spacing; without a reference,
    /// moved out by the first-order discrepancy.
    #[test]
    fn dense_profile_interval_is_the_chi2_set_joined_with_the_reference_minimum() {
        let settings = LocalizationSettings::default();
        // a = 0.25: |x − 10| ≤ 2.77 → grid points 8…12, ± 1 → [7, 13]
        let points = parabola(0.25);
        let (i, _) = profile_interval(&points, 10.0, 100.0, 1.0, &local(0.0), None, &settings);
        assert!(
            (i.low - 7.0).abs() < 1e-12 && (i.high - 13.0).abs() < 1e-12,
            "{i:?}"
        );
        // residual variance 4: the set widens by 2 → |x − 10| ≤ 5.54 → [4, 16]
        let (i, _) = profile_interval(&points, 10.0, 100.0, 4.0, &local(0.0), None, &settings);
        assert!(
            (i.low - 4.0).abs() < 1e-12 && (i.high - 16.0).abs() < 1e-12,
            "{i:?}"
        );
        // the reference puts the minimum 6 m right: [7, 17]
        let (i, words) =
            profile_interval(&points, 10.0, 100.0, 1.0, &local(0.5), Some(6.0), &settings);
        assert!(
            (i.low - 7.0).abs() < 1e-12 && (i.high - 17.0).abs() < 1e-12,
            "{i:?}"
        );
        assert!(words.contains("+6.000"), "{words}");
        // no reference: the first-order discrepancy moves both ends
        let (i, _) = profile_interval(&points, 10.0, 100.0, 1.0, &local(0.5), None, &settings);
        assert!(
            (i.low - 6.5).abs() < 1e-12 && (i.high - 13.5).abs() < 1e-12,
            "{i:?}"
        );
        // a set that reaches the window's edge says so
        let (_, words) = profile_interval(
            &parabola(0.001),
            10.0,
            100.0,
            1.0,
            &local(0.0),
            None,
            &settings,
        );
        assert!(words.contains("window's edge"), "{words}");
    }
}
