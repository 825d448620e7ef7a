//! Print the benchmark table of `docs/benchmarks.md` from criterion's results.
//!
//! ```sh
//! cargo bench -p windup --bench ticks
//! cargo run --release -p windup --example bench_report
//! ```

use std::collections::BTreeMap;
use std::fs;
use std::path::Path;

/// Median time (ns) of every benchmark under `dir`, by criterion's full id.
fn collect(dir: &Path, out: &mut BTreeMap<String, f64>) {
    let Ok(entries) = fs::read_dir(dir) else { return };
    for e in entries.flatten() {
        let p = e.path();
        if p.is_dir() {
            if p.file_name().is_some_and(|n| n == "new") {
                let read = |f: &str| {
                    fs::read_to_string(p.join(f))
                        .ok()
                        .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok())
                };
                if let (Some(b), Some(est)) = (read("benchmark.json"), read("estimates.json")) {
                    if let (Some(id), Some(median)) = (b["full_id"].as_str(), est["median"]["point_estimate"].as_f64())
                    {
                        out.insert(id.to_string(), median);
                    }
                }
            } else {
                collect(&p, out);
            }
        }
    }
}

fn fmt(ns: f64) -> String {
    if ns >= 1e6 {
        format!("{:.2} ms", ns / 1e6)
    } else if ns >= 1e3 {
        format!("{:.2} µs", ns / 1e3)
    } else {
        format!("{ns:.0} ns")
    }
}

fn main() {
    let mut m = BTreeMap::new();
    collect(Path::new("target/criterion"), &mut m);
    if m.is_empty() {
        eprintln!("no criterion results under target/criterion: run `cargo bench -p windup --bench ticks` first");
        std::process::exit(1);
    }
    println!("| benchmark | median |\n|---|---|");
    for (id, t) in &m {
        println!("| `{id}` | {} |", fmt(*t));
    }
    let get = |id: &str| m.get(id).copied();
    if let (Some(w), Some(b), Some(a)) = (
        get("paper_tick/6x6/saturated_2"),
        get("clarabel/box_qp/6x6/saturated_2"),
        get("clarabel/active_qp/6x6/saturated_2"),
    ) {
        println!("\nWindup Feedback, 6x6 with 2 saturated: {} — {:.0}x faster than Clarabel's box QP, {:.1}x faster than its active-set QP.", fmt(w), b / w, a / w);
    }
    let faer: Vec<(f64, f64)> = [8usize, 16, 32, 64, 128, 256, 512]
        .iter()
        .filter_map(|&n| get(&format!("dynamic/faer/n{n}_m{}_sat{}", n / 2, n / 4)).map(|t| (n as f64, t)))
        .collect();
    let big: Vec<(f64, f64)> = faer.iter().copied().filter(|(n, _)| *n >= 64.0).collect();
    if big.len() >= 2 {
        let k = big.len() as f64;
        let (sx, sy) = big.iter().fold((0.0, 0.0), |(a, b), (n, t)| (a + n.ln(), b + t.ln()));
        let (sxx, sxy) = big
            .iter()
            .fold((0.0, 0.0), |(a, b), (n, t)| (a + n.ln() * n.ln(), b + n.ln() * t.ln()));
        let slope = (k * sxy - sx * sy) / (k * sxx - sx * sx);
        println!("Growth of the faer path, n = 64..512 (m = n/2, n/4 saturated): time ∝ n^{slope:.2}.");
    }
    if let (Some(one), Some(many)) = (
        get("dynamic/faer_saturations/n256_m128_sat1"),
        get("dynamic/faer_saturations/n256_m128_sat64"),
    ) {
        let per = (many - one) / 63.0;
        println!(
            "n = 256: 1 saturated {}, 64 saturated {}: {} per extra saturation ({:.2} ns per n², i.e. O(n²)).",
            fmt(one),
            fmt(many),
            fmt(per),
            per / (256.0 * 256.0)
        );
    }
}
