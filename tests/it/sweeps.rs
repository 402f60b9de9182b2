//! Sweeps: case expansion, sharding, collection into one table per kind, and `merge` giving the
//! tables of a single run.

use std::path::{Path, PathBuf};

use drillprobe::record::table::read_parquet;
use drillprobe::study::sweep::{case_document, parse_shard, shard_cases, SweepSection};
use drillprobe::study::sweep_merge::merge_shards;
use drillprobe::study::sweep_run::{run_sweep, SweepOptions};
use drillprobe::study::Study;

use crate::common::{repo, rerun_cli, rrd_print};

fn section(text: &str) -> SweepSection {
    toml::from_str(text).unwrap()
}

#[test]
fn grid_times_draws_expands_in_order_and_draws_depend_only_on_seed_and_index() {
    let s = section(
        r#"
        grid = { "a.x" = [1, 2, 3], "b.y" = ["p", "q"] }
        random = { "c.z" = { uniform = [0.5, 0.7] }, "c.n" = { integers = [5, 9] } }
        draws = 2
        seed = 11
        "#,
    );
    s.validate().unwrap();
    assert_eq!(s.n_cases(), 12);
    let cases = s.cases();
    // last grid key fastest, draws innermost
    let grid: Vec<(i64, String)> = cases
        .iter()
        .map(|c| {
            (
                c.values[0].1.as_integer().unwrap(),
                c.values[1].1.as_str().unwrap().to_string(),
            )
        })
        .collect();
    assert_eq!(grid[0], (1, "p".into()));
    assert_eq!(grid[1], (1, "p".into()));
    assert_eq!(grid[2], (1, "q".into()));
    assert_eq!(grid[11], (3, "q".into()));
    for c in &cases {
        let n = c.values[2].1.as_integer().unwrap();
        let z = c.values[3].1.as_float().unwrap();
        assert!((5..=9).contains(&n) && (0.5..=0.7).contains(&z));
        // the same case drawn again (as another shard would) gives the same values
        assert_eq!(s.case(c.index), *c);
    }
    assert_ne!(
        cases[0].values[3], cases[1].values[3],
        "draws differ between cases"
    );
    let other = section(&format!(
        "{}seed = 12\n",
        r#"
        grid = { "a.x" = [1, 2, 3], "b.y" = ["p", "q"] }
        random = { "c.z" = { uniform = [0.5, 0.7] }, "c.n" = { integers = [5, 9] } }
        draws = 2
        "#
    ));
    assert_ne!(
        other.case(0).values[3],
        cases[0].values[3],
        "the seed matters"
    );
}

#[test]
fn shards_partition_the_cases() {
    for n in 1..6 {
        let mut all: Vec<usize> = (1..=n)
            .flat_map(|k| shard_cases(17, Some((k, n))))
            .collect();
        all.sort();
        assert_eq!(all, (0..17).collect::<Vec<_>>());
    }
    assert_eq!(parse_shard("2/8"), Ok((2, 8)));
    for bad in ["0/3", "4/3", "3", "a/b", "1/0"] {
        assert!(parse_shard(bad).is_err(), "{bad}");
    }
}

#[test]
fn case_documents_set_keys_in_tables_and_arrays_of_tables() {
    let text = "[study]\nkind = \"x\"\n[noise]\nseed = 1\n[[truth_contact]]\nposition_m = 1.0\n[sweep]\ndraws = 1\n";
    let s = section(
        r#"grid = { "truth_contact.0.position_m" = [0.4], "noise.seed" = [7], "noise.extra" = [2.5] }"#,
    );
    let doc: toml::Table = case_document(text, &s.case(0)).unwrap().parse().unwrap();
    assert!(doc.get("sweep").is_none());
    assert_eq!(doc["noise"]["seed"].as_integer(), Some(7));
    assert_eq!(doc["noise"]["extra"].as_float(), Some(2.5));
    assert_eq!(doc["truth_contact"][0]["position_m"].as_float(), Some(0.4));
    for (key, needle) in [
        ("nosuch.x", "no `nosuch`"),
        ("truth_contact.3.position_m", "index 3"),
        ("noise.seed.deeper", "is a value"),
    ] {
        let s = section(&format!("grid = {{ \"{key}\" = [1] }}"));
        let (k, reason) = case_document(text, &s.case(0)).unwrap_err();
        assert!(k.contains(key) && reason.contains(needle), "{k}: {reason}");
    }
}

#[test]
fn invalid_sweeps_are_rejected_with_file_key_and_reason() {
    let base = std::fs::read_to_string(repo().join("studies/fig2_friction_law.toml")).unwrap();
    for (sweep, needle) in [
        ("[sweep]\ndraws = 2\n", "name at least one key"),
        (
            "[sweep]\ngrid = { \"friction_curve.points\" = [] }\n",
            "at least one value",
        ),
        (
            "[sweep]\nrandom = { \"friction_curve.eta_max\" = { uniform = [2.0, 1.0] } }\n",
            "low < high",
        ),
        (
            "[sweep]\ngrid = { \"friction_curv.points\" = [3] }\n",
            "no `friction_curv`",
        ),
        (
            "[sweep]\ngrid = { \"friction_curve.points\" = [3] }\ndraws = 0\n",
            "at least 1",
        ),
        (
            "[sweep]\ngrid = { \"friction_curve.points\" = [3] }\nbogus = 1\n",
            "bogus",
        ),
    ] {
        let path = repo().join("studies/.test_bad_sweep.toml");
        std::fs::write(&path, format!("{base}\n{sweep}")).unwrap();
        let err = Study::load(&path);
        std::fs::remove_file(&path).unwrap();
        let msg = err.expect_err(sweep).to_string();
        assert!(msg.contains(".test_bad_sweep.toml"), "{msg}");
        assert!(msg.contains(needle), "{sweep}: {msg}");
    }
}

fn tables_of(folder: &Path) -> Vec<(String, polars::prelude::DataFrame)> {
    let mut names: Vec<PathBuf> = std::fs::read_dir(folder.join("tables"))
        .unwrap()
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|x| x == "parquet"))
        .collect();
    names.sort();
    names
        .into_iter()
        .map(|p| {
            (
                p.file_stem().unwrap().to_string_lossy().into_owned(),
                read_parquet(&p).unwrap(),
            )
        })
        .collect()
}

#[test]
fn a_sharded_sweep_merges_into_the_tables_of_a_single_run() {
    // a quick study kind: the friction law on a grid of ranges and random point counts
    let base = std::fs::read_to_string(repo().join("studies/fig2_friction_law.toml")).unwrap();
    let text = format!(
        "{base}\n[sweep]\ngrid = {{ \"friction_curve.eta_max\" = [2.0, 4.0, 6.0] }}\nrandom = {{ \"friction_curve.points\" = {{ integers = [11, 41] }} }}\ndraws = 2\nseed = 5\n"
    );
    let path = repo().join("studies/.test_sweep_merge.toml");
    std::fs::write(&path, &text).unwrap();
    let study = Study::load(&path);
    std::fs::remove_file(&path).unwrap();
    let study = study.unwrap();
    let out = crate::common::tempdir().unwrap();
    let single = run_sweep(&study, out.path(), SweepOptions::default()).unwrap();
    assert_eq!(single.exit_code, 0, "{:?}", single.error);
    let shards: Vec<PathBuf> = (1..=3)
        .map(|k| {
            let o = run_sweep(
                &study,
                out.path(),
                SweepOptions {
                    shard: Some((k, 3)),
                    quick: false,
                },
            )
            .unwrap();
            assert_eq!(o.exit_code, 0);
            o.folder
        })
        .collect();
    // one shard alone is not the whole sweep
    assert!(merge_shards(&shards[..2], out.path()).is_err());
    assert!(merge_shards(&[shards[0].clone(), shards[0].clone()], out.path()).is_err());
    // a set without shard 2 is refused naming it
    let err = merge_shards(&[shards[0].clone(), shards[2].clone()], out.path()).unwrap_err();
    assert!(err.to_string().contains("2/3 missing"), "{err}");
    // a killed task's folder (its manifest still `running`) is refused alone, and left out
    // beside its finished rerun
    let killed = out.path().join("killed_shard_1");
    std::fs::create_dir_all(killed.join("tables")).unwrap();
    let manifest = std::fs::read_to_string(shards[0].join("manifest.toml"))
        .unwrap()
        .replacen("status = \"succeeded\"", "status = \"running\"", 1);
    assert!(manifest.contains("status = \"running\""));
    std::fs::write(killed.join("manifest.toml"), manifest).unwrap();
    let err = merge_shards(
        &[killed.clone(), shards[1].clone(), shards[2].clone()],
        out.path(),
    )
    .unwrap_err();
    assert!(
        err.to_string().contains("1/3 missing") && err.to_string().contains("did not finish"),
        "{err}"
    );
    let with_rerun = merge_shards(
        &[
            killed.clone(),
            shards[0].clone(),
            shards[1].clone(),
            shards[2].clone(),
        ],
        out.path(),
    )
    .unwrap();
    let note = std::fs::read_to_string(with_rerun.join("manifest.toml")).unwrap();
    assert!(
        note.contains("left out") && note.contains("killed_shard_1"),
        "{note}"
    );
    let merged = merge_shards(&shards, out.path()).unwrap();
    let (a, b) = (tables_of(&single.folder), tables_of(&merged));
    assert_eq!(
        a.iter().map(|t| &t.0).collect::<Vec<_>>(),
        b.iter().map(|t| &t.0).collect::<Vec<_>>()
    );
    for ((name, x), (_, y)) in a.iter().zip(&b) {
        assert!(x.equals_missing(y), "table {name} differs after the merge");
    }
    // the collected friction curve has every case's rows, with the case columns in front
    let curve = a.iter().find(|t| t.0 != "cases").unwrap();
    assert_eq!(curve.1.get_column_names()[0].as_str(), "case");
    assert!(curve
        .1
        .get_column_names()
        .iter()
        .any(|c| c.as_str() == "friction_curve_eta_max"));
    let cases = &a.iter().find(|t| t.0 == "cases").unwrap().1;
    assert_eq!(cases.height(), 6);
}

#[test]
fn the_localization_monte_carlo_runs_in_quick_mode_and_summarizes_the_errors() {
    // its quick variant, as the paper job runs it: the first explicit cases (4 and 5 cm from
    // the drive)
    let study = Study::load(&repo().join("studies/localization_monte_carlo.toml"))
        .unwrap()
        .quick_variant()
        .unwrap()
        .expect("the study has [quick]");
    let out = crate::common::tempdir().unwrap();
    let o = run_sweep(
        &study,
        out.path(),
        SweepOptions {
            shard: None,
            quick: true,
        },
    )
    .unwrap();
    // a case whose refinement did not converge is `failed` in the cases table (with the
    // numbers) and makes the sweep exit 1, but its results stay in the collected tables
    let cases = read_parquet(&o.folder.join("tables/cases.parquet")).unwrap();
    let status = cases.column("status").unwrap().str().unwrap().clone();
    let failed = (0..status.len())
        .filter(|&i| status.get(i) != Some("succeeded"))
        .count();
    assert_eq!(
        o.exit_code,
        if failed == 0 { 0 } else { 1 },
        "{:?}",
        o.error
    );
    let summary =
        read_parquet(&o.folder.join("tables/localization_error_summary.parquet")).unwrap();
    let names = summary.column("statistic").unwrap().str().unwrap().clone();
    let values = summary.column("value").unwrap().f64().unwrap().clone();
    let stat = |name: &str| -> f64 {
        let i = (0..names.len())
            .find(|&i| names.get(i) == Some(name))
            .unwrap_or_else(|| panic!("no statistic {name}"));
        values.get(i).unwrap()
    };
    eprintln!(
        "quick Monte Carlo: {} cases, {} located, position error median {} % of l, p95 {} % of l",
        stat("cases"),
        stat("located"),
        stat("position_error_median_pct_l"),
        stat("position_error_p95_pct_l"),
    );
    assert_eq!(stat("cases"), 2.0);
    assert_eq!(stat("failed_cases"), failed as f64);
    assert_eq!(
        stat("negative_controls"),
        0.0,
        "the quick cases are the first explicit ones, both with a contact"
    );
    assert_eq!(stat("positive_cases"), 2.0);
    // the summary is the statistics of the collected one-row-per-case result table
    let res = read_parquet(&o.folder.join("tables/localization_result.parquet")).unwrap();
    assert_eq!(res.height(), 2 - failed);
    let f = |n: &str| {
        let c = res.column(n).unwrap().f64().unwrap().clone();
        (0..c.len())
            .map(|i| c.get(i).unwrap())
            .collect::<Vec<f64>>()
    };
    let (x, xt, l) = (f("position_m"), f("truth_position_m"), f("shaft_length_m"));
    let mut dx: Vec<f64> = (0..x.len())
        .map(|i| 100.0 * (x[i] - xt[i]).abs() / l[i])
        .collect();
    dx.sort_by(f64::total_cmp);
    if dx.len() == 2 {
        assert!(
            (stat("position_error_median_pct_l") - 0.5 * (dx[0] + dx[1])).abs() < 1e-12,
            "median of two"
        );
        assert!(
            (stat("position_error_p95_pct_l") - (dx[0] + 0.95 * (dx[1] - dx[0]))).abs() < 1e-12,
            "p95 of two"
        );
    }
    assert_eq!(
        stat("located") as usize,
        dx.len(),
        "every quick case is located"
    );
    // the goal of issue 14 on these draws: within max(0.5 % of l, 3 sigma_CRB), and the
    // interval covers the truth, except (a known gap, README) for the first draw: 1.2 cm left
    // of J2, where the contact is shared between J2 and an auxiliary node, the 80-node truth
    // and the 12-node estimator differ by 2 mm (with a 160-node truth the estimate was 0.2 mm
    // off) and the model-discrepancy term of the interval (a 20-node reference) does not see it
    assert_eq!(stat("within_goal_fraction"), dx.len() as f64 / 2.0);
    assert!(
        stat("position_interval_covers_fraction") >= 0.5,
        "coverage {}",
        stat("position_interval_covers_fraction")
    );
    assert_eq!(
        stat("level_interval_covers_fraction"),
        dx.len() as f64 / 2.0
    );
    // the Cramer-Rao bound of the truth model is there and positive
    assert!(f("crb_position_std_m").iter().all(|s| *s > 0.0));
    assert!(f("localization_s").iter().all(|s| *s > 0.0));
    // the sweep's own recording: every case a point against the true position (the timeline
    // `truth_position_mm`, which it opens on), status also by case index, with its blueprint
    let rrd = o.folder.join("recording.rrd");
    assert!(std::fs::metadata(&rrd).unwrap().len() > 1000);
    if let Some(cli) = rerun_cli() {
        let text = rrd_print(&cli, &rrd);
        for entity in [
            "/cases/not_succeeded",
            "/position/truth_m",
            "/position/estimate_m",
            "/error/position_pct_l",
            "/error/goal_pct_l",
            "/coverage/interval_covers",
            "/coverage/not_succeeded",
            "/position/estimate_m - data columns: [SeriesPoints",
            "/error/position_pct_l - data columns: [SeriesPoints",
            "/summary",
            "/viewport",
            "TimePanelBlueprint:timeline",
        ] {
            assert!(
                text.contains(entity),
                "{entity} not in the sweep recording:\n{text}"
            );
        }
    } else if std::env::var_os("CI").is_some() {
        panic!("rerun CLI 0.36.3 not found in CI");
    }
}
