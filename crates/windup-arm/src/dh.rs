use nalgebra::{Matrix4, SMatrix, SVector, Vector3};
use windup_core::error::SetupError;

/// Degrees to radians.
pub fn deg_to_rad(x: f64) -> f64 {
    x.to_radians()
}

/// Radians to degrees.
pub fn rad_to_deg(x: f64) -> f64 {
    x.to_degrees()
}

/// Revolute (rotates about z) or prismatic (slides along z).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum JointKind {
    /// Joint variable is θ (radians).
    Revolute,
    /// Joint variable is d (inches).
    Prismatic,
}

/// One row of a standard Denavit–Hartenberg table:
/// A = Rot(z, θ)·Trans(z, d)·Trans(x, a)·Rot(x, α).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DhLink {
    /// Revolute or prismatic.
    pub kind: JointKind,
    /// Link length a (inches).
    pub a: f64,
    /// Link twist α (radians).
    pub alpha: f64,
    /// Link offset d (inches); for a prismatic joint, added to the joint variable.
    pub d: f64,
    /// Joint angle θ offset (radians); for a revolute joint, added to the joint variable.
    pub theta: f64,
}

impl DhLink {
    /// A revolute link with a (in), α (rad), d (in) and no angle offset.
    pub fn revolute(a: f64, alpha: f64, d: f64) -> Self {
        Self {
            kind: JointKind::Revolute,
            a,
            alpha,
            d,
            theta: 0.0,
        }
    }

    /// The link transform ʲ⁻¹A_j at joint variable `q` (radians or inches).
    pub fn transform(&self, q: f64) -> Matrix4<f64> {
        self.transform_with_twist(q, self.alpha.sin_cos())
    }

    /// [`DhLink::transform`] with (sin α, cos α) given: a constant of the link, so an arm
    /// computes it once instead of every tick.
    fn transform_with_twist(&self, q: f64, (sa, ca): (f64, f64)) -> Matrix4<f64> {
        let (theta, d) = match self.kind {
            JointKind::Revolute => (self.theta + q, self.d),
            JointKind::Prismatic => (self.theta, self.d + q),
        };
        let (st, ct) = theta.sin_cos();
        Matrix4::new(
            ct,
            -st * ca,
            st * sa,
            self.a * ct,
            st,
            ct * ca,
            -ct * sa,
            self.a * st,
            0.0,
            sa,
            ca,
            d,
            0.0,
            0.0,
            0.0,
            1.0,
        )
    }
}

/// a·b for two homogeneous rigid transforms (last row 0 0 0 1): the 3 × 4 top of the product
/// only, summed in the order of a full 4 × 4 product, so the result is the same to the bit at
/// about half the multiplications.
#[inline(always)]
fn rigid_mul(a: &Matrix4<f64>, b: &Matrix4<f64>) -> Matrix4<f64> {
    let mut c = Matrix4::identity();
    for j in 0..4 {
        for i in 0..3 {
            let mut acc = a[(i, 0)] * b[(0, j)];
            acc += a[(i, 1)] * b[(1, j)];
            acc += a[(i, 2)] * b[(2, j)];
            if j == 3 {
                acc += a[(i, 3)];
            }
            c[(i, j)] = acc;
        }
    }
    c
}

/// A serial arm of `N` joints given by a DH table, with joint limits.
///
/// Joint variables are radians (revolute) or inches (prismatic); limits are in the same units
/// (rates per second).
#[derive(Debug, Clone, PartialEq)]
pub struct SerialArm<const N: usize> {
    links: [DhLink; N],
    /// (sin α, cos α) of each link.
    twist: [(f64, f64); N],
    lower: SVector<f64, N>,
    upper: SVector<f64, N>,
    max_rate: SVector<f64, N>,
}

impl<const N: usize> SerialArm<N> {
    /// An arm from its DH table and limits (joint units; rates per second).
    pub fn new(
        links: [DhLink; N],
        lower: SVector<f64, N>,
        upper: SVector<f64, N>,
        max_rate: SVector<f64, N>,
    ) -> Result<Self, SetupError> {
        for (i, l) in links.iter().enumerate() {
            if ![l.a, l.alpha, l.d, l.theta].iter().all(|v| v.is_finite()) {
                return Err(SetupError::InvalidLimit {
                    actuator: i,
                    reason: "DH parameters must be finite".into(),
                });
            }
            let (lo, hi, r) = (lower[i], upper[i], max_rate[i]);
            if lo.is_nan() || hi.is_nan() || lo > hi {
                return Err(SetupError::InvalidLimit {
                    actuator: i,
                    reason: format!("range [{lo}, {hi}] is empty"),
                });
            }
            if r.is_nan() || r < 0.0 {
                return Err(SetupError::InvalidLimit {
                    actuator: i,
                    reason: format!("rate {r} must be >= 0"),
                });
            }
        }
        Ok(Self {
            twist: links.map(|l| l.alpha.sin_cos()),
            links,
            lower,
            upper,
            max_rate,
        })
    }

    /// The DH table.
    pub fn links(&self) -> &[DhLink; N] {
        &self.links
    }

    // Twin of windup-urdf/src/arm.rs's limit getters (`UrdfArm::lower`, `upper`, `max_rate`):
    // kept apart because each documents its own units; the trait impls they share are
    // `serial_arm_plant!`.
    /// Lower joint limits (radians or inches).
    pub fn lower(&self) -> &SVector<f64, N> {
        &self.lower
    }

    /// Upper joint limits (radians or inches).
    pub fn upper(&self) -> &SVector<f64, N> {
        &self.upper
    }

    /// Rate limits (radians or inches per second).
    pub fn max_rate(&self) -> &SVector<f64, N> {
        &self.max_rate
    }

    /// ⁰T_N, the gripper pose in base coordinates, at joint variables `q`.
    pub fn forward_kinematics(&self, q: &SVector<f64, N>) -> Matrix4<f64> {
        let mut t = Matrix4::identity();
        for ((link, &twist), &qi) in self.links.iter().zip(&self.twist).zip(q.iter()) {
            t = rigid_mul(&t, &link.transform_with_twist(qi, twist));
        }
        t
    }

    /// The Jacobian of the paper (Paul's differential formulation in gripper coordinates):
    /// column i from ⁱ⁻¹T_N, rows (d_x, d_y, d_z, δ_x, δ_y, δ_z). Position rows in inches per
    /// joint unit, orientation rows in radians per joint unit.
    pub fn jacobian_into(&self, q: &SVector<f64, N>, j: &mut SMatrix<f64, 6, N>) {
        self.jacobian_walk(q, j);
    }

    fn jacobian_walk(&self, q: &SVector<f64, N>, j: &mut SMatrix<f64, 6, N>) -> Matrix4<f64> {
        // Walk back from the gripper: u = ⁱ⁻¹T_N = A_i · ⁱT_N.
        let mut u = Matrix4::identity();
        for i in (0..N).rev() {
            u = rigid_mul(&self.links[i].transform_with_twist(q[i], self.twist[i]), &u);
            let n = Vector3::new(u[(0, 0)], u[(1, 0)], u[(2, 0)]);
            let o = Vector3::new(u[(0, 1)], u[(1, 1)], u[(2, 1)]);
            let a = Vector3::new(u[(0, 2)], u[(1, 2)], u[(2, 2)]);
            let p = Vector3::new(u[(0, 3)], u[(1, 3)], u[(2, 3)]);
            let (d, delta) = match self.links[i].kind {
                // Paul: d = 0, δ = (0,0,1) for a rotation; d = (0,0,1), δ = 0 for a slide.
                JointKind::Revolute => (Vector3::zeros(), Vector3::z()),
                JointKind::Prismatic => (Vector3::z(), Vector3::zeros()),
            };
            let dd = delta.cross(&p) + d;
            let col = [
                n.dot(&dd),
                o.dot(&dd),
                a.dot(&dd),
                n.dot(&delta),
                o.dot(&delta),
                a.dot(&delta),
            ];
            for (r, v) in col.into_iter().enumerate() {
                j[(r, i)] = v;
            }
        }
        u
    }

    /// ⁰T_N and the Jacobian in one backward pass (the last product of that pass is ⁰T_N), so
    /// the control loop pays for the link transforms once.
    pub fn forward_and_jacobian(&self, q: &SVector<f64, N>, j: &mut SMatrix<f64, 6, N>) -> Matrix4<f64> {
        self.jacobian_walk(q, j)
    }

    /// The Jacobian as a new matrix; see [`SerialArm::jacobian_into`].
    pub fn jacobian(&self, q: &SVector<f64, N>) -> SMatrix<f64, 6, N> {
        let mut j = SMatrix::<f64, 6, N>::zeros();
        self.jacobian_into(q, &mut j);
        j
    }
}

/// Gripper position p of a pose (inches).
pub fn position(t: &Matrix4<f64>) -> Vector3<f64> {
    Vector3::new(t[(0, 3)], t[(1, 3)], t[(2, 3)])
}

/// Approach vector a of a pose (unit vector, the direction the gripper points).
pub fn approach(t: &Matrix4<f64>) -> Vector3<f64> {
    Vector3::new(t[(0, 2)], t[(1, 2)], t[(2, 2)])
}

impl SerialArm<6> {
    /// The elbow arm of NASA TM-107330 with its Table I limits (see the crate docs for the
    /// recovered DH table).
    pub fn elbow() -> Self {
        use core::f64::consts::FRAC_PI_2 as HALF_PI;
        let links = [
            DhLink::revolute(0.0, HALF_PI, 6.0),
            DhLink::revolute(10.0, 0.0, 0.0),
            DhLink::revolute(10.0, 0.0, 0.0),
            DhLink::revolute(10.0, -HALF_PI, 0.0),
            DhLink::revolute(0.0, HALF_PI, 0.0),
            DhLink::revolute(0.0, 0.0, 6.0),
        ];
        let lower = SVector::<f64, 6>::from([-90.0, 0.0, -90.0, -90.0, 0.0, -90.0]).map(deg_to_rad);
        let upper = SVector::<f64, 6>::from([90.0, 180.0, 90.0, 90.0, 180.0, 90.0]).map(deg_to_rad);
        let rate = SVector::<f64, 6>::from_element(deg_to_rad(90.0));
        Self::new(links, lower, upper, rate).expect("the paper's table is valid")
    }
}

impl SerialArm<6> {
    /// The Unimation PUMA 560 with the standard-DH parameters and joint ranges most used in the
    /// literature (P. Corke's Robotics Toolbox `mdl_puma560`, after Corke & Armstrong-Hélouvry
    /// 1994 and Wang & Chen 1991). **Lengths in metres**, angles in radians.
    ///
    /// | joint | d (m) | a (m) | α | range (deg) |
    /// |---|---|---|---|---|
    /// | 1 | 0 | 0 | +90° | −160 … 160 |
    /// | 2 | 0 | 0.4318 | 0 | −45 … 225 |
    /// | 3 | 0.15005 | 0.0203 | −90° | −225 … 45 |
    /// | 4 | 0.4318 | 0 | +90° | −110 … 170 |
    /// | 5 | 0 | 0 | −90° | −100 … 100 |
    /// | 6 | 0 | 0 | 0 | −266 … 266 |
    ///
    /// That model carries no rate limits; `max_rate_deg_s` sets them (degrees per second).
    pub fn puma560(max_rate_deg_s: [f64; 6]) -> Result<Self, SetupError> {
        use core::f64::consts::FRAC_PI_2 as HALF_PI;
        let links = [
            DhLink::revolute(0.0, HALF_PI, 0.0),
            DhLink::revolute(0.4318, 0.0, 0.0),
            DhLink::revolute(0.0203, -HALF_PI, 0.15005),
            DhLink::revolute(0.0, HALF_PI, 0.4318),
            DhLink::revolute(0.0, -HALF_PI, 0.0),
            DhLink::revolute(0.0, 0.0, 0.0),
        ];
        let lower = SVector::<f64, 6>::from([-160.0, -45.0, -225.0, -110.0, -100.0, -266.0]).map(deg_to_rad);
        let upper = SVector::<f64, 6>::from([160.0, 225.0, 45.0, 170.0, 100.0, 266.0]).map(deg_to_rad);
        Self::new(
            links,
            lower,
            upper,
            SVector::<f64, 6>::from(max_rate_deg_s).map(deg_to_rad),
        )
    }
}

impl<const N: usize> SerialArm<N> {
    /// Position of the origin of frame `k` (0 = base, N = gripper) in base coordinates (length
    /// unit of the table).
    pub fn frame_position(&self, q: &SVector<f64, N>, k: usize) -> Vector3<f64> {
        let mut t = Matrix4::identity();
        for ((link, &twist), &qi) in self.links.iter().zip(&self.twist).zip(q.iter()).take(k.min(N)) {
            t *= link.transform_with_twist(qi, twist);
        }
        position(&t)
    }

    /// Position of frame `k`'s origin and its 3×N positional Jacobian in base coordinates:
    /// column j is z_{j−1} × (p_k − p_{j−1}) for a revolute joint j ≤ k, z_{j−1} for a prismatic
    /// one, and 0 for joints beyond k (length unit per joint unit).
    pub fn point_jacobian(&self, q: &SVector<f64, N>, k: usize, jp: &mut SMatrix<f64, 3, N>) -> Vector3<f64> {
        let k = k.min(N);
        let mut origins = [Vector3::zeros(); N];
        let mut axes = [Vector3::z(); N];
        let mut t = Matrix4::identity();
        for j in 0..k {
            origins[j] = position(&t);
            axes[j] = Vector3::new(t[(0, 2)], t[(1, 2)], t[(2, 2)]);
            t *= self.links[j].transform_with_twist(q[j], self.twist[j]);
        }
        let pk = position(&t);
        jp.fill(0.0);
        for j in 0..k {
            let col = match self.links[j].kind {
                JointKind::Revolute => axes[j].cross(&(pk - origins[j])),
                JointKind::Prismatic => axes[j],
            };
            jp.set_column(j, &col);
        }
        pk
    }
}

/// A workspace keep-out for a point of the arm (the origin of frame `frame`: 6 is the gripper,
/// 4 or 5 the wrist): it must stay on the side `normal·p ≥ offset + margin` of a plane (base
/// coordinates, the table's length unit).
///
/// Each tick the plane is linearised through the point's Jacobian at the previous command and the
/// remaining slack s = normal·p − offset − margin is shared among the joints that move the point
/// toward the plane: joint j may use s/k of it (k such joints), a box on each joint. The boxes
/// together keep the linearised point outside; `margin` absorbs the linearisation error of one
/// tick. When the point is already at the margin the joints that would push it in are stopped
/// on that side.
#[derive(Debug, Clone)]
pub struct WorkspaceKeepOut<const N: usize> {
    arm: SerialArm<N>,
    frame: usize,
    normal: Vector3<f64>,
    offset: f64,
    margin: f64,
}

impl<const N: usize> WorkspaceKeepOut<N> {
    /// Keep frame `frame`'s origin on the side `normal·p ≥ offset + margin` (normal need not be
    /// unit; it is normalised).
    pub fn new(
        arm: SerialArm<N>,
        frame: usize,
        normal: Vector3<f64>,
        offset: f64,
        margin: f64,
    ) -> Result<Self, SetupError> {
        let norm = normal.norm();
        if !(norm.is_finite() && norm > 0.0 && offset.is_finite() && margin.is_finite() && margin >= 0.0) {
            return Err(SetupError::InvalidSetting {
                name: "half-space",
                value: norm,
                reason: "normal must be finite and non-zero, offset finite, margin >= 0",
            });
        }
        if frame == 0 || frame > N {
            return Err(SetupError::InvalidSetting {
                name: "frame",
                value: frame as f64,
                reason: "must be 1..=number of joints",
            });
        }
        Ok(Self {
            arm,
            frame,
            normal: normal / norm,
            offset: offset / norm,
            margin,
        })
    }

    /// Signed clearance normal·p − offset of the point at `q` (length unit; ≥ 0 is outside).
    pub fn clearance(&self, q: &SVector<f64, N>) -> f64 {
        self.normal.dot(&self.arm.frame_position(q, self.frame)) - self.offset
    }
}

impl<const N: usize> windup_core::Limiter<nalgebra::Const<N>> for WorkspaceKeepOut<N> {
    fn tighten(
        &mut self,
        ctx: &windup_core::TickContext<'_, nalgebra::Const<N>>,
        bounds: &mut windup_core::Bounds<nalgebra::Const<N>>,
    ) {
        let mut jp = SMatrix::<f64, 3, N>::zeros();
        let p = self.arm.point_jacobian(ctx.previous, self.frame, &mut jp);
        let slack = (self.normal.dot(&p) - self.offset - self.margin).max(0.0);
        let g: SVector<f64, N> = (self.normal.transpose() * jp).transpose();
        let scale = g.amax();
        let movers = g.iter().filter(|v| v.abs() > 1e-9 * scale.max(1e-300)).count().max(1) as f64;
        for j in 0..N {
            let gj = g[j];
            if gj.abs() <= 1e-9 * scale.max(1e-300) {
                continue;
            }
            // g_j·Δu_j ≥ −slack/k keeps Σ g_j Δu_j ≥ −slack.
            let step = slack / movers / gj.abs();
            if gj > 0.0 {
                bounds.tighten_lower(j, ctx.previous[j] - step, windup_core::Limit::Obstacle);
            } else {
                bounds.tighten_upper(j, ctx.previous[j] + step, windup_core::Limit::Obstacle);
            }
        }
    }
}

crate::serial_arm_plant!(SerialArm, paul_error);

/// Paul's differential motion from `actual` to `desired` in gripper coordinates:
/// actual⁻¹·desired ≈ I + Δ, read as (d_x, d_y, d_z, δ_x, δ_y, δ_z).
fn paul_error<const N: usize>(
    _: &SerialArm<N>,
    desired: &Matrix4<f64>,
    actual: &Matrix4<f64>,
    out: &mut SVector<f64, 6>,
) {
    // Δ = actual⁻¹·desired without forming it: Δ_ij = (column i of R_a)·(column j of R_d)
    // for the rotation part, Δ_p = R_aᵀ(p_d − p_a); only the entries read below.
    let col = |t: &Matrix4<f64>, c: usize| Vector3::new(t[(0, c)], t[(1, c)], t[(2, c)]);
    let (ra, rd) = ([0, 1, 2].map(|c| col(actual, c)), [0, 1, 2].map(|c| col(desired, c)));
    let dp = col(desired, 3) - col(actual, 3);
    let d = |i: usize, j: usize| ra[i].dot(&rd[j]);
    out[0] = ra[0].dot(&dp);
    out[1] = ra[1].dot(&dp);
    out[2] = ra[2].dot(&dp);
    out[3] = 0.5 * (d(2, 1) - d(1, 2));
    out[4] = 0.5 * (d(0, 2) - d(2, 0));
    out[5] = 0.5 * (d(1, 0) - d(0, 1));
}

/// Inverse of a homogeneous rigid transform (Rᵀ, −Rᵀp).
pub fn rigid_inverse(t: &Matrix4<f64>) -> Matrix4<f64> {
    let r = t.fixed_view::<3, 3>(0, 0).transpose();
    let p = position(t);
    let rp = -(r * p);
    let mut inv = Matrix4::identity();
    inv.fixed_view_mut::<3, 3>(0, 0).copy_from(&r);
    inv.fixed_view_mut::<3, 1>(0, 3).copy_from(&rp);
    inv
}
