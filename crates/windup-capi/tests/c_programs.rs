//! The C boundary from C: `tests/c/check_windup.c` and the two examples, compiled by gcc/g++
//! against the committed header and the static library, run (the check program under valgrind
//! too), and the check program's answers compared with the Rust crate's on the same ticks.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::Command;

use nalgebra::{DMatrix, DVector, Dyn, SVector};
use proptest::strategy::{Strategy, ValueTree};
use windup_arm::SerialArm;
use windup_core::{
    ActiveSetSettings, ActiveSetWls, Allocate, Allocation, Bounds, Level, Limit, Prioritized, PrioritizedSettings,
    Problem, Side, Weights,
};
use windup_testkit::{case, Draws};

/// The native libraries the static library needs on Linux (glibc 2.34 and later hold the
/// thread and dynamic-loading functions std uses in libc itself).
const NATIVE: [&str; 1] = ["-lm"];
const WRAPPED: &str = "-Wl,--wrap=malloc,--wrap=calloc,--wrap=realloc,--wrap=posix_memalign,--wrap=aligned_alloc";

fn crate_dir() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

/// The static library this test was built with.
fn static_lib() -> PathBuf {
    let exe = std::env::current_exe().unwrap();
    // `cargo test` rebuilds the library with all its crate types in `deps`, but copies them up
    // to the profile directory only on `cargo build`.
    let lib = exe.parent().unwrap().join("libwindup_c.a");
    assert!(lib.exists(), "{} not built", lib.display());
    lib
}

/// A file in this test process's scratch directory (removed by [`clean`]).
fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("windup-capi-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

fn clean(files: &[&Path]) {
    for f in files {
        let _ = std::fs::remove_file(f);
    }
    let _ = std::fs::remove_dir(scratch("").parent().unwrap());
}

fn compile(compiler: &str, std: &str, source: &Path, extra: &[&str], out: &Path) {
    let include = crate_dir().join("include");
    let status = Command::new(compiler)
        .args([std, "-O1", "-g", "-Wall", "-Wextra", "-Werror", "-I"])
        .arg(&include)
        .arg(source)
        .arg(static_lib())
        .args(extra)
        .args(NATIVE)
        .arg("-o")
        .arg(out)
        .status()
        .unwrap_or_else(|e| panic!("{compiler} not found: {e}"));
    assert!(status.success(), "{compiler} failed on {}", source.display());
}

fn run(program: &Path, args: &[&Path]) -> String {
    let out = Command::new(program).args(args).output().unwrap();
    let text = String::from_utf8_lossy(&out.stdout).into_owned();
    assert!(
        out.status.success(),
        "{} failed: {}\n{}",
        program.display(),
        text,
        String::from_utf8_lossy(&out.stderr)
    );
    text
}

/// One tick for both sides: J, Q, R, the box, the trim and the setpoint (v or q).
struct Tick {
    j: DMatrix<f64>,
    q_w: DVector<f64>,
    r_w: DVector<f64>,
    lower: DVector<f64>,
    upper: DVector<f64>,
    trim: DVector<f64>,
    ideal: bool,
    setpoint: DVector<f64>,
    /// Priority levels (none: one criterion).
    levels: Option<Levels>,
}

/// Each output's level and each level's scale flag, as `windup_set_priorities` takes them.
type Levels = (Vec<u32>, Vec<u32>);

/// `count` levels over m outputs (output r in level r mod count), the first scaled if asked.
fn split(m: usize, count: usize, scale_first: bool) -> Levels {
    let owner = (0..m).map(|r| (r % count) as u32).collect();
    let flags = (0..count).map(|k| u32::from(scale_first && k == 0)).collect();
    (owner, flags)
}

/// Seeded ticks: runs of four neighbouring ticks per drawn problem (degenerate draws included:
/// single-point boxes, infinite sides, rank-deficient J), alternately in both forms, a third of
/// the runs with two or three priority levels (some direction-preserving), the largest row count
/// past a power of two with priorities, and the paper's arm along a short move with a tight box.
fn ticks() -> Vec<Tick> {
    let mut runner = proptest::test_runner::TestRunner::deterministic();
    let strategy = case(8, 12, Draws::Degenerate);
    let mut ticks = Vec::new();
    for run in 0..60 {
        let mut c = strategy.new_tree(&mut runner).unwrap().current();
        let m = c.j.nrows();
        let levels = match run % 3 {
            1 if m >= 2 => Some(split(m, 2, run % 2 == 0)),
            2 if m >= 3 => Some(split(m, 3, false)),
            _ => None,
        };
        for t in 0..4 {
            for (i, q) in c.command.iter_mut().enumerate() {
                *q += 0.1 * ((i + 3 * t) as f64).sin();
            }
            let (target, preferred) = c.target_and_preferred();
            let ideal = t % 2 == 0;
            ticks.push(Tick {
                j: c.j.clone(),
                q_w: c.q_w.clone(),
                r_w: c.r_w.clone(),
                lower: c.lower.clone(),
                upper: c.upper.clone(),
                trim: preferred,
                ideal,
                setpoint: if ideal { c.command.clone() } else { target },
                levels: levels.clone(),
            });
        }
    }
    // Eight outputs in two levels, the first direction-preserving: nine kept rows, one past a
    // power of two, where a list grown by pushing takes most beyond what it keeps.
    let (m, n) = (8, 12);
    for t in 0..4 {
        let j = DMatrix::from_fn(m, n, |r, c| {
            ((r * n + c) as f64 * 0.7).sin() + if r == c { 1.5 } else { 0.0 }
        });
        let target = DVector::from_fn(m, |r, _| 2.0 * ((r + t) as f64).cos());
        ticks.push(Tick {
            j,
            q_w: DVector::from_element(m, 1.0),
            r_w: DVector::from_element(n, 1e-3),
            lower: DVector::from_element(n, -0.5),
            upper: DVector::from_element(n, 0.5),
            trim: DVector::zeros(n),
            ideal: false,
            setpoint: target,
            levels: Some(split(m, 2, true)),
        });
    }
    let arm = SerialArm::elbow();
    for k in 0..20 {
        let s = k as f64 * 0.05;
        let q0 = SVector::<f64, 6>::from([0.3 + s, -0.8 + s, 1.2, 0.1 * s, 0.6, -0.2]);
        let j = arm.jacobian(&q0);
        let q = DVector::from_fn(6, |i, _| 0.04 * ((i + k) as f64).cos());
        ticks.push(Tick {
            j: DMatrix::from_column_slice(6, 6, j.as_slice()),
            q_w: DVector::from_vec(vec![100.0, 100.0, 100.0, 1.0, 1.0, 1.0]),
            r_w: DVector::from_element(6, 10.0),
            lower: DVector::from_element(6, -0.02),
            upper: DVector::from_element(6, 0.025),
            trim: DVector::zeros(6),
            ideal: true,
            setpoint: q,
            levels: None,
        });
    }
    ticks
}

fn write_problems(ticks: &[Tick]) -> String {
    let mut s = String::new();
    let nums = |s: &mut String, v: &mut dyn Iterator<Item = f64>| {
        for x in v {
            write!(s, "{x:e} ").unwrap();
        }
        s.push('\n');
    };
    for t in ticks {
        let (m, n) = t.j.shape();
        write!(s, "problem {m} {n} {} ", u8::from(t.ideal)).unwrap();
        match &t.levels {
            None => s.push_str("0\n"),
            Some((owner, flags)) => {
                write!(s, "{}", flags.len()).unwrap();
                for x in owner.iter().chain(flags) {
                    write!(s, " {x}").unwrap();
                }
                s.push('\n');
            }
        }
        nums(
            &mut s,
            &mut (0..m).flat_map(|r| (0..n).map(move |c| (r, c))).map(|rc| t.j[rc]),
        );
        for v in [&t.q_w, &t.r_w, &t.lower, &t.upper, &t.trim, &t.setpoint] {
            nums(&mut s, &mut v.iter().copied());
        }
    }
    s
}

#[test]
fn c_program_agrees_with_the_rust_crate_and_allocates_nothing_per_tick() {
    let source = crate_dir().join("tests/c/check_windup.c");
    let program = scratch("check_windup");
    compile("gcc", "-std=c11", &source, &[WRAPPED], &program);
    let ticks = ticks();
    let problems = scratch("problems.txt");
    std::fs::write(&problems, write_problems(&ticks)).unwrap();
    let answers = scratch("answers.txt");
    let stdout = run(&program, &[&problems, &answers]);
    println!("{stdout}");
    assert!(stdout.contains(" 0 heap allocations in them, 0 failures"), "{stdout}");
    assert!(!stdout.contains("(0 prioritised)"), "{stdout}");

    // The Rust crate on the same ticks, one warm-started solver per run of one size.
    let text = std::fs::read_to_string(&answers).unwrap();
    let mut lines = text.lines();
    // One warm-started solver per run of one size and one set of levels, as the C side does.
    let mut solver: Option<ActiveSetWls<Dyn, Dyn>> = None;
    let mut prioritized: Option<Prioritized<Dyn, Dyn>> = None;
    let mut key: Option<(usize, usize, Option<Levels>)> = None;
    let mut out = Allocation::new(Dyn(1));
    let (mut saturated, mut limited) = (0, 0);
    for (k, t) in ticks.iter().enumerate() {
        let (m, n) = t.j.shape();
        let this = Some((m, n, t.levels.clone()));
        if key != this {
            key = this;
            let w = Weights::new(t.q_w.clone(), t.r_w.clone()).unwrap();
            (solver, prioritized) = match &t.levels {
                None => (Some(ActiveSetWls::new(w, ActiveSetSettings::default())), None),
                Some((owner, flags)) => {
                    let levels: Vec<Level> = (0..flags.len())
                        .map(|l| {
                            let rows: Vec<usize> = (0..m).filter(|&r| owner[r] as usize == l).collect();
                            Level::new(rows).with_scale(flags[l] == 1)
                        })
                        .collect();
                    let p = Prioritized::new(w, &levels, PrioritizedSettings::default()).unwrap();
                    (None, Some(p))
                }
            };
            out = Allocation::new(Dyn(n));
        }
        let b = Bounds::from_bounds(t.lower.clone(), t.upper.clone(), Limit::Position).unwrap();
        let p = if t.ideal {
            Problem::ideal(&t.j, &t.setpoint, &b)
        } else {
            Problem::target(&t.j, &t.setpoint, &t.trim, &b)
        };
        match (&mut solver, &mut prioritized) {
            (Some(s), _) => s.allocate(&p, &mut out),
            (_, Some(s)) => s.allocate(&p, &mut out),
            _ => unreachable!("one of the two is built"),
        }
        .unwrap();
        let head: Vec<usize> = lines
            .next()
            .unwrap()
            .split_whitespace()
            .skip(1)
            .map(|x| x.parse().unwrap())
            .collect();
        assert_eq!(head[0], k);
        assert_eq!(head[2], out.info.iterations, "tick {k}: iterations");
        assert_eq!(head[3], out.info.saturations.len(), "tick {k}: held count");
        let parse = |l: &str| -> Vec<f64> { l.split_whitespace().map(|x| x.parse().unwrap()).collect() };
        let u = parse(lines.next().unwrap());
        let unmet = parse(lines.next().unwrap());
        // The same code on the same numbers: equal to the last bit.
        assert_eq!(u.as_slice(), out.command.as_slice(), "tick {k}: the command");
        assert_eq!(unmet.as_slice(), &out.info.unmet[..m], "tick {k}: the unmet demand");
        for sat in &out.info.saturations {
            let held = parse(lines.next().unwrap());
            assert_eq!(held[0] as usize, sat.actuator, "tick {k}: held actuator");
            assert_eq!(held[1] as u8, u8::from(sat.side == Side::Upper), "tick {k}: side");
            assert_eq!(held[2], sat.multiplier.unwrap(), "tick {k}: multiplier");
        }
        if let Some(p) = &prioritized {
            for (l, r) in p.reports().iter().enumerate() {
                let got = parse(lines.next().unwrap());
                assert_eq!(got[0] as usize, l, "tick {k}: level index");
                assert_eq!(got[1], r.residual, "tick {k}: level {l} residual");
                assert_eq!(got[2], r.alpha.unwrap_or(1.0), "tick {k}: level {l} alpha");
                assert_eq!(got[3] == 1.0, r.limited, "tick {k}: level {l} limited");
                assert_eq!(got[4] as usize, r.iterations, "tick {k}: level {l} iterations");
            }
            let first: Vec<&str> = lines.next().unwrap().split_whitespace().collect();
            assert_eq!(first[0], "first_limited");
            let expected = p.first_limited().map_or(-1, |l| l as i64);
            assert_eq!(
                first[1].parse::<i64>().unwrap(),
                expected,
                "tick {k}: first limited level"
            );
            limited += usize::from(expected >= 0);
        }
        saturated += usize::from(!out.info.saturations.is_empty());
    }
    assert!(
        saturated > ticks.len() / 3,
        "only {saturated} of {} ticks saturated",
        ticks.len()
    );
    // The prioritised ticks must exercise the levels: some leave a level unmet.
    assert!(limited > 10, "only {limited} prioritised ticks limited a level");

    // valgrind: no leak, no invalid access, in all of it.
    let valgrind = Command::new("valgrind")
        .args([
            "--leak-check=full",
            "--errors-for-leak-kinds=all",
            "--error-exitcode=9",
            "-q",
        ])
        .arg(&program)
        .args([&problems, &scratch("answers-valgrind.txt")])
        .output()
        .expect("valgrind is on every machine of this project (see the README)");
    assert!(
        valgrind.status.success(),
        "valgrind: {}",
        String::from_utf8_lossy(&valgrind.stderr)
    );
    clean(&[&program, &problems, &answers, &scratch("answers-valgrind.txt")]);
}

#[test]
fn c_and_cpp_examples_build_and_run() {
    let quad = scratch("quad_motor_loss");
    compile(
        "gcc",
        "-std=c11",
        &crate_dir().join("examples/quad_motor_loss.c"),
        &[],
        &quad,
    );
    let text = run(&quad, &[]);
    // The unmet roll and yaw torque of each run's last tick, long after the loss.
    let unmet = |line: &str, axis: &str| -> f64 {
        let at = line.find(axis).unwrap() + axis.len();
        line[at..].split_whitespace().next().unwrap().parse().unwrap()
    };
    let last: Vec<&str> = text.lines().filter(|l| l.starts_with("tick 11")).collect();
    assert_eq!(last.len(), 2, "{text}");
    // One criterion keeps roll (Q = 100) far better than yaw (Q = 1), but not exactly; the
    // priorities keep it to round-off and give up yaw, the level they report limited.
    let (single, prioritized) = (last[0], last[1]);
    assert!(single.contains("u = [ 0.00"), "{text}");
    assert!(unmet(single, "roll ").abs() > 1e-6, "{text}");
    assert!(
        unmet(single, "yaw ").abs() > 100.0 * unmet(single, "roll ").abs(),
        "{text}"
    );
    assert!(
        unmet(prioritized, "roll ").abs() <= 1e-9 && unmet(prioritized, "pitch ").abs() <= 1e-9,
        "{text}"
    );
    assert!(unmet(prioritized, "yaw ").abs() > 0.1, "{text}");
    assert!(text.contains("first level the box limited: 2"), "{text}");
    let px4 = scratch("px4_style");
    compile(
        "g++",
        "-std=c++17",
        &crate_dir().join("examples/px4_style.cpp"),
        &[],
        &px4,
    );
    let text = run(&px4, &[]);
    assert!(text.contains("unallocated roll"), "{text}");
    // With roll and pitch first, the hard roll demand is met and thrust gives way.
    let ordered = text
        .lines()
        .skip_while(|l| !l.starts_with("with priorities"))
        .nth(1)
        .unwrap();
    let roll: f64 = ordered.split_whitespace().nth(2).unwrap().parse().unwrap();
    let thrust: f64 = ordered.split_whitespace().nth(8).unwrap().parse().unwrap();
    assert!(roll.abs() < 1e-3 && thrust > 1.0, "{text}");
    clean(&[&quad, &px4]);
}
