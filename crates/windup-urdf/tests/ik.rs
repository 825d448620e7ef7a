//! The global IK solve on the shipped arms: random reachable poses, TRAC-IK's protocol (seeded
//! at the middle of the limits, tolerance 1e-5), every answer inside its limits and checked by
//! forward kinematics independently of the solver's own error.

mod common;

use nalgebra::{DVector, Matrix4};
use rand::{rngs::StdRng, Rng, SeedableRng};
use windup_arm::{solve_ik, IkSettings};
use windup_core::ForwardMap;
use windup_urdf::UrdfChain;

fn draw_inside(chain: &UrdfChain, rng: &mut StdRng) -> DVector<f64> {
    let (lo, hi) = (chain.lower(), chain.upper());
    DVector::from_iterator(
        lo.len(),
        lo.iter()
            .zip(hi.iter())
            .map(|(&l, &h)| rng.random_range(l.max(-std::f64::consts::PI)..=h.min(std::f64::consts::PI))),
    )
}

/// Position (m) and angle (rad) between two poses, from the rotation R_aᵀR_b's trace.
fn distance(a: &Matrix4<f64>, b: &Matrix4<f64>) -> (f64, f64) {
    let p = (a.fixed_view::<3, 1>(0, 3) - b.fixed_view::<3, 1>(0, 3)).norm();
    let r = a.fixed_view::<3, 3>(0, 0).transpose() * b.fixed_view::<3, 3>(0, 0);
    let c = ((r.trace() - 1.0) / 2.0).clamp(-1.0, 1.0);
    (p, c.acos())
}

fn protocol(xml: &str, base: &str, tip: &str, poses: usize, min_rate: f64) {
    let chain = UrdfChain::from_urdf_str(xml, base, tip).unwrap();
    let (lo, hi) = (chain.lower(), chain.upper());
    let mid = DVector::from_iterator(lo.len(), lo.iter().zip(hi.iter()).map(|(&l, &h)| 0.5 * (l + h)));
    // A generous time budget so that the test is about convergence, not this machine's load;
    // the iteration cap keeps it bounded.
    let settings = IkSettings::default()
        .with_timeout(1.0)
        .unwrap()
        .with_max_iterations(3000)
        .unwrap();
    let mut rng = StdRng::seed_from_u64(7);
    let mut solved = 0;
    for k in 0..poses {
        let target = chain.forward(&draw_inside(&chain, &mut rng));
        let s = solve_ik(&chain, &target, &lo, &hi, &mid, &settings.clone().with_seed(k as u64)).unwrap();
        for i in 0..s.q.len() {
            assert!(
                s.q[i] >= lo[i] && s.q[i] <= hi[i],
                "pose {k}: q[{i}] = {} outside [{}, {}]",
                s.q[i],
                lo[i],
                hi[i]
            );
        }
        let (p, o) = distance(&chain.forward(&s.q), &target);
        if s.success {
            solved += 1;
            // The solver's error is the base-frame one; the distance here is measured apart.
            assert!(
                p <= 1e-5 && o <= 1.5e-5,
                "pose {k}: reported success at {p:e} m, {o:e} rad"
            );
        }
    }
    let rate = solved as f64 / poses as f64;
    assert!(rate >= min_rate, "{tip}: solved {solved} of {poses}");
}

#[test]
fn the_panda_reaches_random_poses_inside_its_limits() {
    protocol(common::PANDA, "panda_link0", "panda_hand_tcp", 300, 0.99);
}

#[test]
fn the_ur5e_reaches_random_poses_inside_its_limits() {
    protocol(common::UR5E, "base_link", "tool0", 300, 0.99);
}

#[test]
fn position_only_ignores_the_orientation_and_settings_refuse_nonsense() {
    let chain = UrdfChain::from_urdf_str(common::PANDA, "panda_link0", "panda_hand_tcp").unwrap();
    let (lo, hi) = (chain.lower(), chain.upper());
    let mid = DVector::from_iterator(lo.len(), lo.iter().zip(hi.iter()).map(|(&l, &h)| 0.5 * (l + h)));
    let mut target = chain.forward(&mid);
    // A position the arm reaches with an orientation it does not: rotate the target about x.
    target[(0, 3)] += 0.05;
    let rot = nalgebra::Rotation3::from_axis_angle(&nalgebra::Vector3::x_axis(), 2.5);
    let r = rot.matrix() * target.fixed_view::<3, 3>(0, 0);
    target.fixed_view_mut::<3, 3>(0, 0).copy_from(&r);
    let settings = IkSettings::default()
        .with_timeout(0.5)
        .unwrap()
        .with_position_only(true);
    let s = solve_ik(&chain, &target, &lo, &hi, &mid, &settings).unwrap();
    assert!(s.success && s.position_error <= 1e-5, "{s:?}");
    assert!(IkSettings::default().with_tolerance(0.0).is_err());
    assert!(IkSettings::default().with_timeout(f64::NAN).is_err());
    let bad = DVector::from_element(3, 0.0);
    assert!(solve_ik(&chain, &target, &lo, &hi, &bad, &settings).is_err());
}
