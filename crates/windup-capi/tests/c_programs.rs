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
    ActiveSetSettings, ActiveSetWls, Allocation, Bounds, ControlAllocator, Limit, Problem, Side, Weights,
};
use windup_testkit::{case, Draws};

/// The native libraries a Rust static library needs on Linux.
const NATIVE: [&str; 3] = ["-lpthread", "-ldl", "-lm"];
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
}

/// Seeded ticks: runs of four neighbouring ticks per drawn problem (degenerate draws included:
/// single-point boxes, infinite sides, rank-deficient J), alternately in both forms, and the
/// paper's arm along a short move with a tight box.
fn ticks() -> Vec<Tick> {
    let mut runner = proptest::test_runner::TestRunner::deterministic();
    let strategy = case(8, 12, Draws::Degenerate);
    let mut ticks = Vec::new();
    for _ in 0..60 {
        let mut c = strategy.new_tree(&mut runner).unwrap().current();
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
            });
        }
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
        writeln!(s, "problem {m} {n} {}", u8::from(t.ideal)).unwrap();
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
    assert!(stdout.contains(" 0 heap allocations in them, 0 failures"), "{stdout}");

    // The Rust crate on the same ticks, one warm-started solver per run of one size.
    let text = std::fs::read_to_string(&answers).unwrap();
    let mut lines = text.lines();
    let mut solver: Option<ActiveSetWls<Dyn, Dyn>> = None;
    let mut out = Allocation::new(Dyn(1));
    let mut saturated = 0;
    for (k, t) in ticks.iter().enumerate() {
        let (m, n) = t.j.shape();
        if solver
            .as_ref()
            .is_none_or(|s| (s.weights().outputs(), s.weights().actuators()) != (m, n))
        {
            let w = Weights::new(t.q_w.clone(), t.r_w.clone()).unwrap();
            solver = Some(ActiveSetWls::new(w, ActiveSetSettings::default()));
            out = Allocation::new(Dyn(n));
        }
        let s = solver.as_mut().unwrap();
        let b = Bounds::from_bounds(t.lower.clone(), t.upper.clone(), Limit::Position).unwrap();
        let p = if t.ideal {
            Problem::ideal(&t.j, &t.setpoint, &b)
        } else {
            Problem::target(&t.j, &t.setpoint, &t.trim, &b)
        };
        s.allocate(&p, &mut out).unwrap();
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
        saturated += usize::from(!out.info.saturations.is_empty());
    }
    assert!(
        saturated > ticks.len() / 3,
        "only {saturated} of {} ticks saturated",
        ticks.len()
    );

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
    // After the loss the three motors keep roll and pitch (Q = 100) far better than yaw (Q = 1).
    let last = text.lines().last().unwrap();
    assert!(last.starts_with("tick 11") && last.contains("u = [ 0.00"), "{text}");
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
    clean(&[&quad, &px4]);
}
