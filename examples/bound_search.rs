//! An adversarial search for the allocators' iteration counts over every size the C ABI accepts
//! (m ≤ 32 outputs, n ≤ 64 actuators): how many subproblem solves a tick takes at worst, against
//! the stated caps (single level: `ActiveSetSettings::iteration_bound(n)` = 3n + 8; prioritised:
//! `Prioritized::iteration_bound`). The draws are described in `windup_testkit::bound_search`.
//!
//! ```sh
//! cargo run --release -p windup --example bound_search -- [PROBLEMS_PER_SIZE] [SEED]
//! ```
//!
//! Prints one row per size, family and allocator: the worst and median iteration count, the cap,
//! and how many ticks reached it (those return their best admissible command with
//! `iteration-limit`).

use windup_testkit::bound_search::{rng, search, Tally, FAMILIES};

fn row(what: &str, m: usize, n: usize, family: &str, t: &Tally) {
    println!(
        "| {what} | {m} × {n} | {family} | {} | {} | {} | {:.2} | {} |",
        t.worst(),
        t.median(),
        t.cap,
        t.worst() as f64 / t.cap as f64,
        t.at_cap
    );
}

fn main() {
    let args: Vec<usize> = std::env::args().skip(1).filter_map(|a| a.parse().ok()).collect();
    let problems = args.first().copied().unwrap_or(200);
    let mut rng = rng(args.get(1).copied().unwrap_or(1) as u64);
    println!("| allocator | m × n | draws | worst iterations | median | cap | worst / cap | ticks at the cap |");
    println!("|---|---|---|---|---|---|---|---|");
    for m in [1, 2, 3, 4, 6, 8, 12, 16, 24, 32] {
        for n in [1, 2, 4, 6, 8, 12, 16, 24, 32, 48, 64] {
            for family in FAMILIES {
                let r = search(m, n, family, problems, &mut rng);
                row("single level", m, n, family, &r.single);
                row("single level, from the violators", m, n, family, &r.violators);
                row("prioritised", m, n, family, &r.prioritized);
            }
        }
    }
}
