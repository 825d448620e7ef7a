//! Paul's Jacobian against central finite differences of the forward kinematics.

use nalgebra::{Matrix4, SVector};
use proptest::prelude::*;
use windup_arm::{deg_to_rad, rigid_inverse, SerialArm};

/// Differential motion of T(q ± h e_i) in gripper coordinates: T⁻¹ dT/dq_i.
fn finite_difference_column(arm: &SerialArm<6>, q: &SVector<f64, 6>, i: usize, h: f64) -> [f64; 6] {
    let mut qp = *q;
    let mut qm = *q;
    qp[i] += h;
    qm[i] -= h;
    let dt: Matrix4<f64> = (arm.forward_kinematics(&qp) - arm.forward_kinematics(&qm)) / (2.0 * h);
    let d = rigid_inverse(&arm.forward_kinematics(q)) * dt;
    [d[(0, 3)], d[(1, 3)], d[(2, 3)], d[(2, 1)], d[(0, 2)], d[(1, 0)]]
}

fn check(q: SVector<f64, 6>) {
    let arm = SerialArm::elbow();
    let j = arm.jacobian(&q);
    for i in 0..6 {
        let fd = finite_difference_column(&arm, &q, i, 1e-6);
        for r in 0..6 {
            let scale = 1.0 + j[(r, i)].abs();
            assert!(
                (j[(r, i)] - fd[r]).abs() < 1e-6 * scale * 30.0,
                "J[{r},{i}] = {} vs fd {}",
                j[(r, i)],
                fd[r]
            );
        }
    }
}

#[test]
fn jacobian_matches_finite_differences_at_the_paper_poses() {
    for d in [
        [0.0, 40.0, 70.0, 30.0, 90.0, 0.0],
        [0.0, 45.0, -75.0, 0.0, 45.0, 0.0],
        [0.0, 0.0, 0.0, 0.0, 90.0, 0.0],
    ] {
        check(SVector::<f64, 6>::from(d).map(deg_to_rad));
    }
}

#[test]
fn straight_arm_jacobian_is_rank_deficient() {
    // θ3 = θ4 = 0, θ5 = 90°: the wrist lines up with the forearm (a singularity Appendix B covers).
    let j = SerialArm::elbow().jacobian(&SVector::<f64, 6>::from([0.0, 0.0, 0.0, 0.0, 90.0, 0.0]).map(deg_to_rad));
    let sv = j.singular_values();
    assert!(sv.min() < 1e-9, "singular values {sv}");
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]
    #[test]
    fn jacobian_matches_finite_differences(q in proptest::array::uniform6(-3.0f64..3.0)) {
        check(SVector::<f64, 6>::from(q));
    }
}
