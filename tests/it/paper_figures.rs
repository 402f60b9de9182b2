//! `drillprobe paper --quick` into a scratch folder: every figure is a valid, non-trivial PNG and
//! SVG, every table has its rows, and a second run gives the same tables.

use drillprobe::paper::{regenerate, PaperOptions};

use crate::common::repo;

#[test]
fn paper_quick_mode_writes_every_figure_and_table_deterministically() {
    let dir = crate::common::tempdir().unwrap();
    let opts = PaperOptions {
        repo_root: repo(),
        out_dir: dir.path().join("paper"),
        runs_dir: dir.path().join("runs"),
        quick: true,
    };
    let report = regenerate(&opts).unwrap();
    let stems = [
        "fig2_psi2",
        "fig3a_drive_speed",
        "fig3b_rotor1_speed",
        "fig4a_drive_spectrum",
        "fig4b_rotor1_spectrum",
        "mode_shapes",
        "table4_frequency_error_vs_n",
        "impulse_responses_n3",
    ];
    for stem in stems {
        let png = opts.out_dir.join(format!("figures/{stem}.png"));
        let bytes = std::fs::read(&png).unwrap();
        assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n", "{stem}.png is not a PNG");
        assert!(
            bytes.len() > 10_000,
            "{stem}.png is only {} bytes",
            bytes.len()
        );
        let svg =
            std::fs::read_to_string(opts.out_dir.join(format!("figures/{stem}.svg"))).unwrap();
        assert!(
            svg.contains("<svg") && svg.contains("<text") && svg.len() > 5_000,
            "{stem}.svg"
        );
    }
    assert_eq!(report.figures.len(), 2 * stems.len());
    let rows = |name: &str| {
        std::fs::read_to_string(opts.out_dir.join("tables").join(name))
            .unwrap()
            .lines()
            .filter(|l| {
                l.starts_with("| ") && !l.starts_with("| mode |") && !l.starts_with("| N |")
            })
            .count()
    };
    assert_eq!(rows("table3.md"), 10, "Table 3: ten modes");
    assert_eq!(rows("table4.md"), 7, "Table 4: N = 3..9");
    assert!(rows("table5.md") >= 10, "Table 5: every method's dampers");
    let first: Vec<String> = ["table3.md", "table4.md", "table5.md"]
        .iter()
        .map(|t| std::fs::read_to_string(opts.out_dir.join("tables").join(t)).unwrap())
        .collect();
    regenerate(&opts).unwrap();
    for (k, t) in ["table3.md", "table4.md", "table5.md"].iter().enumerate() {
        let again = std::fs::read_to_string(opts.out_dir.join("tables").join(t)).unwrap();
        assert_eq!(first[k], again, "{t} changed between two runs");
    }
}
