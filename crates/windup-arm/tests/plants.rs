//! The PUMA 560 preset, the point Jacobian and the workspace keep-out.

use nalgebra::{SMatrix, SVector, Vector3};
use proptest::prelude::*;
use windup_arm::{deg_to_rad, SerialArm, WorkspaceKeepOut};
use windup_core::{Bounds, Limit, Limiter, TickContext};

#[test]
fn puma560_zero_pose_matches_the_published_model() {
    // Corke's toolbox: p560.fkine(qz) has translation (0.4521, -0.1500, 0.4318) m.
    let p = SerialArm::puma560([90.0; 6]).unwrap();
    let t = p.forward_kinematics(&SVector::<f64, 6>::zeros());
    assert!(
        (t[(0, 3)] - 0.4521).abs() < 1e-4 && (t[(1, 3)] + 0.15005).abs() < 1e-4 && (t[(2, 3)] - 0.4318).abs() < 1e-4,
        "{t}"
    );
    assert!((p.upper()[1] - deg_to_rad(225.0)).abs() < 1e-12);
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]
    #[test]
    fn point_jacobian_matches_finite_differences(q in proptest::array::uniform6(-2.0f64..2.0), frame in 1usize..=6) {
        let arm = SerialArm::elbow();
        let q = SVector::<f64, 6>::from(q);
        let mut jp = SMatrix::<f64, 3, 6>::zeros();
        let p = arm.point_jacobian(&q, frame, &mut jp);
        prop_assert!((p - arm.frame_position(&q, frame)).norm() < 1e-12);
        for j in 0..6 {
            let h = 1e-6;
            let (mut a, mut b) = (q, q);
            a[j] += h;
            b[j] -= h;
            let fd = (arm.frame_position(&a, frame) - arm.frame_position(&b, frame)) / (2.0 * h);
            prop_assert!((fd - jp.column(j)).norm() < 1e-5, "column {} of frame {}", j, frame);
        }
    }
}

#[test]
fn keep_out_bounds_keep_the_linearised_point_outside() {
    let arm = SerialArm::elbow();
    let q = SVector::<f64, 6>::from([0.0, 20.0, 40.0, 45.0, 90.0, 0.0]).map(deg_to_rad);
    let mut k = WorkspaceKeepOut::new(arm.clone(), 6, Vector3::z(), 20.0, 0.1).unwrap();
    let clearance = k.clearance(&q);
    assert!(clearance > 0.1);
    let vel = SVector::<f64, 6>::zeros();
    let mut b = Bounds::unbounded(nalgebra::Const::<6>);
    k.tighten(
        &TickContext {
            previous: &q,
            previous_velocity: &vel,
            time: 0.0,
            dt: 0.02,
        },
        &mut b,
    );
    // Every corner of the box keeps the linearised clearance above the margin.
    let mut jp = SMatrix::<f64, 3, 6>::zeros();
    arm.point_jacobian(&q, 6, &mut jp);
    let g = jp.row(2);
    let scale = g.amax();
    // Joints that do not move the point (|g_j| negligible) are left unbounded by the keep-out.
    let worst: f64 = (0..6)
        .filter(|&j| g[j].abs() > 1e-9 * scale)
        .map(|j| {
            let lo = g[j] * (b.lower[j] - q[j]);
            let hi = g[j] * (b.upper[j] - q[j]);
            lo.min(hi).min(0.0)
        })
        .sum();
    assert!(
        clearance + worst >= 0.1 - 1e-9,
        "linearised clearance {}",
        clearance + worst
    );
    assert!((0..6).any(|j| b.lower_limit[j] == Limit::Obstacle || b.upper_limit[j] == Limit::Obstacle));
    assert!(WorkspaceKeepOut::new(arm, 7, Vector3::z(), 0.0, 0.0).is_err());
}
