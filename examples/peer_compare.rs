//! Time the exact allocator on the benchmark families exactly as a peer solver's harness does,
//! and write those problems for the peer, so that both can be compared in one run.
//!
//! ```sh
//! cargo run --release -p windup --example peer_compare -- export problems.txt   # the families as text
//! cargo run --release -p windup --example peer_compare -- time ours.csv         # our per-problem medians
//! cargo run --release -p windup --example peer_compare -- table ours.csv peer.csv [peer-warm.csv]
//! ```
//!
//! `table` also takes comma-separated lists of runs (`ours1.csv,ours2.csv`): per problem it
//! keeps each solver's fastest run, so that alternating runs of ours and the peer's compare them
//! at the same machine speed.
//!
//! Each problem is timed as the median over 11 batches of K back-to-back solves (K chosen so a
//! batch lasts at least 20 µs) of batch time / K; every solve forms H and b from J, Q, R and q.
//! "cold" starts each solve from the violators of the ideal command (no memory of the previous
//! solve); "warm" starts from the previous solve's working set (the same problem again: the best
//! case, as for a peer's warm start).
//!
//! The text format (whitespace-separated, J row-major), per problem: `problem NAME m n`, then
//! `J`, `Q`, `R`, `v`, `p`, `lower`, `upper`, each followed by its numbers, in the
//! control-allocation form v = J·q, p = clamp(q).

#[path = "../benches/common/families.rs"]
mod families;
#[path = "common/timer.rs"]
mod timer;

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::fs;
use std::hint::black_box;

use families::{Case, Family};
use nalgebra::{DVector, DefaultAllocator, Dim, Dyn, OMatrix, OVector, U6};
use timer::{median, time};
use windup::core::{
    ActiveSetSettings, ActiveSetWls, Allocate, Allocates, Allocation, Bounds, ControlAllocator, Problem, WarmStart,
    Weights, WindupFeedback, WindupSettings,
};

fn export(path: &str, fams: &[Family]) {
    let mut s = String::from("windup-problems 1\n");
    let count: usize = fams.iter().map(|f| f.cases.len()).sum();
    writeln!(s, "{count}").unwrap();
    let line = |s: &mut String, key: &str, v: &mut dyn Iterator<Item = f64>| {
        s.push_str(key);
        for x in v {
            write!(s, " {x:e}").unwrap();
        }
        s.push('\n');
    };
    for fam in fams {
        for c in &fam.cases {
            let (m, n) = c.j.shape();
            writeln!(s, "problem {} {m} {n}", fam.name).unwrap();
            line(
                &mut s,
                "J",
                &mut (0..m)
                    .flat_map(|r| (0..n).map(move |k| (r, k)))
                    .map(|(r, k)| c.j[(r, k)]),
            );
            line(&mut s, "Q", &mut c.q_w.iter().copied());
            line(&mut s, "R", &mut c.r_w.iter().copied());
            let v = &c.j * &c.command;
            line(&mut s, "v", &mut v.iter().copied());
            let mut p = DVector::zeros(n);
            c.bounds().clamp_into(&c.command, &mut p);
            line(&mut s, "p", &mut p.iter().copied());
            line(&mut s, "lower", &mut c.lower.iter().copied());
            line(&mut s, "upper", &mut c.upper.iter().copied());
        }
    }
    fs::write(path, s).unwrap();
    eprintln!("wrote {count} problems to {path}");
}

/// (cold ns, warm ns, windup ns, iterations cold, held, command) for one case.
fn time_case(c: &Case) -> (f64, f64, f64, usize, usize, Vec<f64>) {
    let cold = ActiveSetSettings::default().with_warm_start(WarmStart::Violators);
    if c.j.shape() == (6, 6) {
        // The fixed-size (stack, Const) path, as a 6-DOF arm user runs it.
        let (j, w, q, b) = c.fixed();
        let p = Problem::ideal(&j, &q, &b);
        let mut out = Allocation::new(U6);
        let mut s_cold = ActiveSetWls::new(w.clone(), cold);
        let t_cold = time(|| {
            s_cold.allocate(black_box(&p), &mut out).unwrap();
        });
        let iters = out.info.iterations;
        let mut s_warm = ActiveSetWls::new(w.clone(), ActiveSetSettings::default());
        let t_warm = time(|| {
            s_warm.allocate(black_box(&p), &mut out).unwrap();
        });
        let mut wf = WindupFeedback::new(w, WindupSettings::default());
        let t_wf = time(|| {
            wf.allocate(black_box(&p), &mut out).unwrap();
        });
        s_cold.allocate(&p, &mut out).unwrap();
        let u = out.command.iter().copied().collect();
        return (t_cold, t_warm, t_wf, iters, out.info.saturations.len(), u);
    }
    let b = c.bounds();
    let p = Problem::ideal(&c.j, &c.command, &b);
    let n = c.command.len();
    let mut out = Allocation::new(Dyn(n));
    let mut s_cold = ActiveSetWls::new(c.weights(), cold);
    let t_cold = time(|| {
        s_cold.allocate(black_box(&p), &mut out).unwrap();
    });
    let iters = out.info.iterations;
    let mut s_warm = ActiveSetWls::new(c.weights(), ActiveSetSettings::default());
    let t_warm = time(|| {
        s_warm.allocate(black_box(&p), &mut out).unwrap();
    });
    let mut wf = WindupFeedback::new(c.weights(), WindupSettings::default());
    let t_wf = time(|| {
        wf.allocate(black_box(&p), &mut out).unwrap();
    });
    s_cold.allocate(&p, &mut out).unwrap();
    let u = out.command.iter().copied().collect();
    (t_cold, t_warm, t_wf, iters, out.info.saturations.len(), u)
}

fn time_all(path: &str) {
    let first = &families::all()[0].cases[0];
    timer::warm_up(|| {
        black_box(time_case(first));
    });
    let mut s = String::from("family,index,m,n,held,iterations,cold_ns,warm_ns,windup_ns,u\n");
    let mut index = 0;
    for fam in families::all() {
        for c in &fam.cases {
            let (tc, tw, twf, it, held, u) = time_case(c);
            let (m, n) = c.j.shape();
            let u: Vec<String> = u.iter().map(|x| format!("{x:e}")).collect();
            writeln!(
                s,
                "{},{index},{m},{n},{held},{it},{tc:.1},{tw:.1},{twf:.1},{}",
                fam.name,
                u.join(" ")
            )
            .unwrap();
            index += 1;
        }
    }
    fs::write(path, s).unwrap();
    eprintln!("wrote {path}");
}

/// `family,index,...` rows of a CSV with a header, as maps from column name to text.
fn read_csv(path: &str) -> Vec<BTreeMap<String, String>> {
    let text = fs::read_to_string(path).unwrap_or_else(|e| panic!("{path}: {e}"));
    let mut lines = text.lines();
    let header: Vec<String> = lines.next().unwrap().split(',').map(str::to_string).collect();
    lines
        .map(|l| {
            let cells: Vec<&str> = l.split(',').collect();
            let mut row: BTreeMap<String, String> = header
                .iter()
                .zip(&cells)
                .map(|(h, c)| (h.clone(), c.to_string()))
                .collect();
            // A peer's solution u0, u1, ... as one space-separated column.
            let u: Vec<&str> = header
                .iter()
                .zip(&cells)
                .filter(|(h, _)| h.starts_with('u') && h[1..].parse::<usize>().is_ok())
                .map(|(_, c)| *c)
                .collect();
            if !u.is_empty() {
                row.insert("u".into(), u.join(" "));
            }
            row
        })
        .collect()
}

fn num(row: &BTreeMap<String, String>, key: &str) -> f64 {
    row.get(key).and_then(|v| v.parse().ok()).unwrap_or(f64::NAN)
}

/// Several runs of the same harness (comma-separated paths), taking per problem the fastest of
/// each timing column: on a machine whose speed drifts between runs, alternating runs of the two
/// solvers and keeping each one's best compares them at the same machine speed.
fn read_runs(paths: &str) -> Vec<BTreeMap<String, String>> {
    let mut runs = paths.split(',').map(read_csv);
    let mut best = runs.next().unwrap_or_default();
    for run in runs {
        for (b, r) in best.iter_mut().zip(run) {
            for key in ["median_ns", "warm_median_ns", "cold_ns", "warm_ns", "windup_ns"] {
                if let (Some(x), Some(y)) = (b.get(key), r.get(key)) {
                    let (x, y) = (
                        x.parse::<f64>().unwrap_or(f64::NAN),
                        y.parse::<f64>().unwrap_or(f64::NAN),
                    );
                    b.insert(key.to_string(), format!("{}", x.min(y)));
                }
            }
        }
    }
    best
}

fn table(ours: &str, peer: &str, peer_warm: Option<&str>) {
    let ours = read_runs(ours);
    let peer = read_runs(peer);
    let warm = peer_warm.map(read_runs);
    let by_index = |rows: &[BTreeMap<String, String>]| -> BTreeMap<usize, BTreeMap<String, String>> {
        rows.iter().map(|r| (r["index"].parse().unwrap(), r.clone())).collect()
    };
    let (peer, warm) = (by_index(&peer), warm.as_deref().map(by_index));
    let mut fams: Vec<String> = Vec::new();
    for r in &ours {
        if !fams.contains(&r["family"]) {
            fams.push(r["family"].clone());
        }
    }
    println!(
        "| family | problems | held (median) | iterations cold (mean) | exact, cold | peer, cold | peer / exact | exact, warm | peer, warm | peer / exact | windup (sequential) | max abs diff of u |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|---|---|");
    for f in &fams {
        let rows: Vec<&BTreeMap<String, String>> = ours.iter().filter(|r| &r["family"] == f).collect();
        let idx: Vec<usize> = rows.iter().map(|r| r["index"].parse().unwrap()).collect();
        let med = |v: Vec<f64>| median(v);
        let ours_cold = med(rows.iter().map(|r| num(r, "cold_ns")).collect());
        let ours_warm = med(rows.iter().map(|r| num(r, "warm_ns")).collect());
        let wf = med(rows.iter().map(|r| num(r, "windup_ns")).collect());
        let held = med(rows.iter().map(|r| num(r, "held")).collect());
        let iters = rows.iter().map(|r| num(r, "iterations")).sum::<f64>() / rows.len() as f64;
        let peer_cold = med(idx.iter().map(|i| num(&peer[i], "median_ns")).collect());
        let peer_warm = warm
            .as_ref()
            .map(|w| {
                let key = if w[&idx[0]].contains_key("median_ns") {
                    "median_ns"
                } else {
                    "warm_median_ns"
                };
                med(idx.iter().map(|i| num(&w[i], key)).collect())
            })
            .unwrap_or(f64::NAN);
        let mut diff = 0.0_f64;
        for (r, i) in rows.iter().zip(&idx) {
            let a: Vec<f64> = r["u"].split(' ').map(|x| x.parse().unwrap()).collect();
            let b: Vec<f64> = peer[i]["u"].split(' ').map(|x| x.parse().unwrap()).collect();
            for (x, y) in a.iter().zip(&b) {
                diff = diff.max((x - y).abs());
            }
        }
        println!(
            "| {f} | {} | {held} | {iters:.2} | {ours_cold:.0} ns | {peer_cold:.0} ns | {:.2}× | {ours_warm:.0} ns | {peer_warm:.0} ns | {:.2}× | {wf:.0} ns | {diff:.1e} |",
            rows.len(),
            peer_cold / ours_cold,
            peer_warm / ours_warm,
        );
    }
}

// Issue 19: both solvers in three modes on the issue's families, instructions (callgrind) and
// median times, run alternately with the peer's harness.

/// How each of our solves starts.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Mode {
    /// Nothing remembered (`reset` before every solve); the violators of the ideal command seed
    /// the working set.
    Cold,
    /// Nothing remembered and nothing held at the start (`WarmStart::Empty`).
    ColdEmpty,
    /// The family's problems in order, each started from the previous one's working set.
    Hot,
    /// The same problem again, started from its own working set.
    Again,
}

impl Mode {
    const ALL: [Mode; 4] = [Mode::Cold, Mode::ColdEmpty, Mode::Hot, Mode::Again];

    fn name(self) -> &'static str {
        match self {
            Mode::Cold => "cold",
            Mode::ColdEmpty => "cold-empty",
            Mode::Hot => "hot",
            Mode::Again => "again",
        }
    }

    fn parse(s: &str) -> Option<Mode> {
        Mode::ALL.into_iter().find(|m| m.name() == s)
    }

    fn settings(self) -> ActiveSetSettings {
        let start = match self {
            Mode::Cold => WarmStart::Violators,
            Mode::ColdEmpty => WarmStart::Empty,
            Mode::Hot | Mode::Again => WarmStart::PreviousTick,
        };
        ActiveSetSettings::default().with_warm_start(start)
    }

    /// The peer's mode this one is compared with (the peer has one cold start).
    fn peer(self) -> &'static str {
        match self {
            Mode::Cold | Mode::ColdEmpty => "cold",
            Mode::Hot => "hot",
            Mode::Again => "again",
        }
    }
}

/// One family in the storage a user of that size would choose (stack `U6` for 6 × 6); the
/// family shares its weights, so one allocator solves all of it.
struct Set<M: Dim, N: Dim>
where
    DefaultAllocator: Allocates<M, N>,
{
    weights: Weights<M, N>,
    n: N,
    j: Vec<OMatrix<f64, M, N>>,
    q: Vec<OVector<f64, N>>,
    b: Vec<Bounds<N>>,
}

/// What the issue-19 commands need of a [`Set`] of any size.
trait Runner {
    /// CSV rows `family,mode,index,iterations,ns,u` of one mode (global problem indices from
    /// `first`).
    fn time_mode(&self, family: &str, first: usize, mode: Mode, csv: &mut String);
    /// `reps` passes in `mode` (for `again`: each problem once, then `reps` times again);
    /// returns the mean iterations per counted solve.
    fn count(&self, mode: Mode, reps: usize) -> f64;
}

impl<M: Dim, N: Dim> Set<M, N>
where
    DefaultAllocator: Allocates<M, N>,
{
    fn solve(&self, s: &mut ActiveSetWls<M, N>, out: &mut Allocation<N>, i: usize, mode: Mode) -> usize {
        if matches!(mode, Mode::Cold | Mode::ColdEmpty) {
            s.reset();
        }
        let p = Problem::ideal(&self.j[i], &self.q[i], &self.b[i]);
        s.allocate(black_box(&p), out).unwrap();
        out.info.iterations
    }
}

impl<M: Dim, N: Dim> Runner for Set<M, N>
where
    DefaultAllocator: Allocates<M, N>,
{
    fn time_mode(&self, family: &str, first: usize, mode: Mode, csv: &mut String) {
        let mut s = ActiveSetWls::new(self.weights.clone(), mode.settings());
        let mut out = Allocation::new(self.n);
        let len = self.j.len();
        let row = |csv: &mut String, i: usize, iterations: usize, ns: f64, out: &Allocation<N>| {
            let u: Vec<String> = out.command.iter().map(|x| format!("{x:.17e}")).collect();
            writeln!(
                csv,
                "{family},{},{},{iterations},{ns:.1},{}",
                mode.name(),
                first + i,
                u.join(" ")
            )
            .unwrap();
        };
        if mode == Mode::Hot {
            // A pass per call (the trajectory is a cycle: the first problem starts from the
            // last one's working set); then the answers of a pass in that steady state.
            let t = time(|| {
                for i in 0..len {
                    self.solve(&mut s, &mut out, i, mode);
                }
            }) / len as f64;
            for i in 0..len {
                self.solve(&mut s, &mut out, i, mode);
            }
            for i in 0..len {
                let it = self.solve(&mut s, &mut out, i, mode);
                row(csv, i, it, t, &out);
            }
        } else {
            for i in 0..len {
                let t = time(|| {
                    self.solve(&mut s, &mut out, i, mode);
                });
                let it = self.solve(&mut s, &mut out, i, mode);
                row(csv, i, it, t, &out);
            }
        }
    }

    fn count(&self, mode: Mode, reps: usize) -> f64 {
        let mut s = ActiveSetWls::new(self.weights.clone(), mode.settings());
        let mut out = Allocation::new(self.n);
        let len = self.j.len();
        let mut iterations = 0;
        if mode == Mode::Again {
            for i in 0..len {
                // The working set the repeats start from; the run with REPS = 0 counts it too.
                self.solve(&mut s, &mut out, i, mode);
                for _ in 0..reps {
                    iterations += self.solve(&mut s, &mut out, i, mode);
                }
            }
        } else {
            for _ in 0..reps {
                for i in 0..len {
                    iterations += self.solve(&mut s, &mut out, i, mode);
                }
            }
        }
        iterations as f64 / (reps * len).max(1) as f64
    }
}

/// The family as a [`Set`]: fixed 6 × 6 storage for 6 × 6 problems, dynamic otherwise.
fn runner(fam: &Family) -> Box<dyn Runner> {
    let first = &fam.cases[0];
    assert!(
        fam.cases.iter().all(|c| c.q_w == first.q_w && c.r_w == first.r_w),
        "{}: one allocator per family needs one Q and R",
        fam.name
    );
    if first.j.shape() == (6, 6) {
        let fixed: Vec<_> = fam.cases.iter().map(Case::fixed).collect();
        Box::new(Set {
            weights: fixed[0].1.clone(),
            n: U6,
            j: fixed.iter().map(|f| f.0).collect(),
            q: fixed.iter().map(|f| f.2).collect(),
            b: fixed.iter().map(|f| f.3.clone()).collect(),
        })
    } else {
        Box::new(Set {
            weights: first.weights(),
            n: Dyn(first.command.len()),
            j: fam.cases.iter().map(|c| c.j.clone()).collect(),
            q: fam.cases.iter().map(|c| c.command.clone()).collect(),
            b: fam.cases.iter().map(Case::bounds).collect(),
        })
    }
}

fn issue_time(path: &str) {
    let families = families::issue19();
    let warm = runner(&families[0]);
    timer::warm_up(|| {
        warm.time_mode(&families[0].name, 0, Mode::Again, &mut String::new());
    });
    let mut csv = String::from("family,mode,index,iterations,ns,u\n");
    let mut first = 0;
    for fam in families::issue19() {
        let set = runner(&fam);
        for mode in Mode::ALL {
            set.time_mode(&fam.name, first, mode, &mut csv);
        }
        first += fam.cases.len();
    }
    fs::write(path, csv).unwrap();
    eprintln!("wrote {path}");
}

fn issue_count(family: &str, mode: &str, reps: &str) {
    let (Some(mode), Ok(reps)) = (Mode::parse(mode), reps.parse::<usize>()) else {
        eprintln!("issue-count FAMILY cold|cold-empty|hot|again REPS");
        std::process::exit(2);
    };
    let Some(fam) = families::issue19().into_iter().find(|f| f.name == family) else {
        eprintln!("no family {family}");
        std::process::exit(2);
    };
    let iterations = runner(&fam).count(mode, reps);
    println!(
        "{family} {}: {} problems, {reps} reps, {iterations:.3} iterations per solve",
        mode.name(),
        fam.cases.len()
    );
}

/// One per-problem row of an issue-19 timing file.
struct Row {
    family: String,
    mode: String,
    index: usize,
    iterations: f64,
    ns: f64,
    u: Vec<f64>,
}

/// The rows of comma-separated runs of one harness, each problem's time the fastest of the runs
/// (alternating runs of both solvers then compare them at the same machine speed).
fn read_issue_runs(paths: &str) -> Vec<Row> {
    let mut best: Vec<Row> = Vec::new();
    for (r, path) in paths.split(',').enumerate() {
        let text = fs::read_to_string(path).unwrap_or_else(|e| panic!("{path}: {e}"));
        let rows: Vec<Row> = text
            .lines()
            .skip(1)
            .map(|l| {
                let c: Vec<&str> = l.split(',').collect();
                Row {
                    family: c[0].to_string(),
                    mode: c[1].to_string(),
                    index: c[2].parse().unwrap(),
                    iterations: c[3].parse().unwrap(),
                    ns: c[4].parse().unwrap(),
                    u: c[5].split(' ').map(|x| x.parse().unwrap()).collect(),
                }
            })
            .collect();
        if r == 0 {
            best = rows;
        } else {
            assert_eq!(rows.len(), best.len(), "{path}: another problem set");
            for (b, row) in best.iter_mut().zip(rows) {
                b.ns = b.ns.min(row.ns);
            }
        }
    }
    best
}

/// `side,family,mode,instructions_per_solve` rows (side `ours` or `peer`).
fn read_counts(path: &str) -> BTreeMap<(String, String, String), f64> {
    let text = fs::read_to_string(path).unwrap_or_else(|e| panic!("{path}: {e}"));
    text.lines()
        .skip(1)
        .map(|l| {
            let c: Vec<&str> = l.split(',').collect();
            (
                (c[0].into(), c[1].into(), c[2].into()),
                c[3].parse().unwrap_or(f64::NAN),
            )
        })
        .collect()
}

fn issue_table(ours: &str, peer: &str, counts: &str) {
    let (ours, peer, counts) = (read_issue_runs(ours), read_issue_runs(peer), read_counts(counts));
    let peer_by: BTreeMap<(&str, usize), &Row> = peer.iter().map(|r| ((r.mode.as_str(), r.index), r)).collect();
    let mut fams: Vec<&str> = Vec::new();
    for r in &ours {
        if !fams.contains(&r.family.as_str()) {
            fams.push(&r.family);
        }
    }
    println!(
        "| family | problems | mode | our iterations | DAQP iterations | our instructions/solve | DAQP instructions/solve | ratio | our median | DAQP median | ratio | max abs(u_ours − u_daqp) |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|---|---|");
    let mut worst = 0.0_f64;
    for f in fams {
        for mode in Mode::ALL {
            let rows: Vec<&Row> = ours.iter().filter(|r| r.family == f && r.mode == mode.name()).collect();
            let theirs: Vec<&Row> = rows
                .iter()
                .map(|r| {
                    *peer_by
                        .get(&(mode.peer(), r.index))
                        .unwrap_or_else(|| panic!("peer has no {} row for problem {}", mode.peer(), r.index))
                })
                .collect();
            let mean = |v: &[&Row]| v.iter().map(|r| r.iterations).sum::<f64>() / v.len() as f64;
            let med = |v: &[&Row]| median(v.iter().map(|r| r.ns).collect());
            let mut diff = 0.0_f64;
            for (a, b) in rows.iter().zip(&theirs) {
                assert_eq!(a.family, b.family, "problem {}: another problem set", a.index);
                for (x, y) in a.u.iter().zip(&b.u) {
                    diff = diff.max((x - y).abs());
                }
            }
            worst = worst.max(diff);
            let count = |side: &str, m: &str| {
                counts
                    .get(&(side.to_string(), f.to_string(), m.to_string()))
                    .copied()
                    .unwrap_or(f64::NAN)
            };
            let (ic, pc) = (count("ours", mode.name()), count("peer", mode.peer()));
            let (it, pt) = (med(&rows), med(&theirs));
            println!(
                "| {f} | {} | {} | {:.2} | {:.2} | {:.2} k | {:.2} k | {:.2} | {it:.0} ns | {pt:.0} ns | {:.2} | {diff:.1e} |",
                rows.len(),
                mode.name(),
                mean(&rows),
                mean(&theirs),
                ic / 1e3,
                pc / 1e3,
                ic / pc,
                it / pt,
            );
        }
    }
    println!();
    println!("Ratios are ours / DAQP. Largest difference of the answers: {worst:.1e}.");
    if worst > 1e-9 {
        eprintln!("the answers differ by {worst:.1e} > 1e-9");
        std::process::exit(1);
    }
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    match args.iter().map(String::as_str).collect::<Vec<_>>().as_slice() {
        ["export", path] => export(path, &families::all()),
        ["issue-export", path] => export(path, &families::issue19()),
        ["issue-time", path] => issue_time(path),
        ["issue-count", family, mode, reps] => issue_count(family, mode, reps),
        ["issue-table", ours, peer, counts] => issue_table(ours, peer, counts),
        ["time", path] => time_all(path),
        ["table", ours, peer] => table(ours, peer, None),
        ["table", ours, peer, warm] => table(ours, peer, Some(warm)),
        _ => {
            eprintln!(
                "usage: peer_compare export FILE | time FILE | table OURS.csv PEER.csv [PEER-WARM.csv]\n\
                 \x20      | issue-export FILE | issue-time FILE | issue-count FAMILY MODE REPS\n\
                 \x20      | issue-table OURS.csv[,..] PEER.csv[,..] COUNTS.csv"
            );
            std::process::exit(2);
        }
    }
}
