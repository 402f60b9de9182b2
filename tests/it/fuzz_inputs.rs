//! Property test: random and mutated study files and measurement files never make the parser
//! or the validators panic — they load or give an error (bounded number of cases).

use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::PathBuf;

use drillprobe::measurement::Measurement;
use drillprobe::study::Study;
use proptest::prelude::*;
use rand::{Rng, SeedableRng};

use crate::common::repo;

const TOKENS: &[&str] = &[
    "nan",
    "-nan",
    "inf",
    "-inf",
    "0",
    "-1",
    "0.0",
    "-0.0",
    "1e308",
    "1e-308",
    "\"x\"",
    "[]",
    "{}",
    "true",
    "99999999999999999999",
    "[1, 2]",
    "{ a = 1 }",
    "\"\"",
    "=",
    "[",
    "]]",
    "#",
    "\n[study]\n",
    "\n[[truth_contact]]\n",
    ",",
    "abc",
];

fn mutate(text: &str, seed: u64, rounds: usize) -> String {
    let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
    let mut s: Vec<char> = text.chars().collect();
    for _ in 0..rounds {
        if s.is_empty() {
            break;
        }
        let at = rng.random_range(0..s.len());
        match rng.random_range(0..6) {
            // replace the token (run of non-space characters) at `at`
            0 => {
                let (mut a, mut b) = (at, at);
                while a > 0 && !s[a - 1].is_whitespace() {
                    a -= 1;
                }
                while b < s.len() && !s[b].is_whitespace() {
                    b += 1;
                }
                let t = TOKENS[rng.random_range(0..TOKENS.len())];
                s.splice(a..b, t.chars());
            }
            // delete a line
            1 => {
                let (mut a, mut b) = (at, at);
                while a > 0 && s[a - 1] != '\n' {
                    a -= 1;
                }
                while b < s.len() && s[b] != '\n' {
                    b += 1;
                }
                s.drain(a..b);
            }
            // duplicate a line
            2 => {
                let (mut a, mut b) = (at, at);
                while a > 0 && s[a - 1] != '\n' {
                    a -= 1;
                }
                while b < s.len() && s[b] != '\n' {
                    b += 1;
                }
                let line: Vec<char> = s[a..b].to_vec();
                s.splice(b..b, std::iter::once('\n').chain(line));
            }
            // truncate
            3 => s.truncate(at),
            // a random character
            4 => s[at] = char::from(rng.random_range(32u8..127)),
            // insert a token
            _ => {
                let t = TOKENS[rng.random_range(0..TOKENS.len())];
                s.splice(at..at, t.chars());
            }
        }
    }
    s.into_iter().collect()
}

fn shipped_studies() -> Vec<(PathBuf, String)> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(repo().join("studies"))
        .unwrap()
        .flatten()
        .map(|e| e.path())
        .filter(|p| {
            p.extension().is_some_and(|x| x == "toml")
                && !p.file_name().unwrap().to_string_lossy().starts_with('.')
        })
        .collect();
    v.sort();
    v.into_iter()
        .map(|p| {
            let t = std::fs::read_to_string(&p).unwrap();
            (p, t)
        })
        .collect()
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 96, failure_persistence: None, ..ProptestConfig::default() })]

    #[test]
    fn mutated_study_files_never_panic(which in 0usize..64, seed in any::<u64>(), rounds in 1usize..6) {
        let studies = shipped_studies();
        let (path, text) = &studies[which % studies.len()];
        let mutated = mutate(text, seed, rounds);
        let r = catch_unwind(AssertUnwindSafe(|| Study::load_text(path, mutated.clone()).map(|_| ())));
        prop_assert!(r.is_ok(), "panic on a mutation of {}:\n{}", path.display(), mutated);
    }

    #[test]
    fn random_text_as_a_study_never_panics(bytes in proptest::collection::vec(any::<u8>(), 0..400)) {
        let text = String::from_utf8_lossy(&bytes).into_owned();
        let path = repo().join("studies/random.toml");
        let r = catch_unwind(AssertUnwindSafe(|| Study::load_text(&path, text.clone()).map(|_| ())));
        prop_assert!(r.is_ok(), "panic on {text:?}");
    }

    #[test]
    fn mutated_measurement_files_never_panic(seed in any::<u64>(), rounds in 1usize..8, parquet in any::<bool>()) {
        let good = std::fs::read_to_string(repo().join("data/measurements/clamp_4v_n40_seed1.csv")).unwrap();
        let head: String = good.lines().take(40).collect::<Vec<_>>().join("\n");
        let mutated = mutate(&head, seed, rounds);
        let dir = crate::common::tempdir().unwrap();
        let path = dir.path().join(if parquet { "m.parquet" } else { "m.csv" });
        std::fs::write(&path, &mutated).unwrap();
        let r = catch_unwind(AssertUnwindSafe(|| Measurement::read(&path).map(|_| ())));
        prop_assert!(r.is_ok(), "panic on:\n{mutated}");
    }
}
