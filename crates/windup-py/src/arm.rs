//! `SerialArm`: a DH arm of 1 to 8 joints or a URDF chain of any length, its forward kinematics
//! and its Jacobian.

use nalgebra::SVector;
use numpy::{PyArray2, PyArrayMethods, ToPyArray};
use pyo3::prelude::*;
use windup_arm::{DhLink, JointKind};

use crate::convert::{entries, value_error, Matrix, Vector};

/// One arm of each supported joint count (the Rust type is generic over it).
#[derive(Clone)]
enum AnyArm {
    A1(windup_arm::SerialArm<1>),
    A2(windup_arm::SerialArm<2>),
    A3(windup_arm::SerialArm<3>),
    A4(windup_arm::SerialArm<4>),
    A5(windup_arm::SerialArm<5>),
    A6(windup_arm::SerialArm<6>),
    A7(windup_arm::SerialArm<7>),
    A8(windup_arm::SerialArm<8>),
}

/// Run `$body` with `$a` bound to the arm and `N` to its joint count.
macro_rules! with_arm {
    ($arm:expr, $a:ident, $n:ident => $body:expr) => {
        with_arm!(@arms $arm, $a, $n => $body, [A1 1, A2 2, A3 3, A4 4, A5 5, A6 6, A7 7, A8 8])
    };
    (@arms $arm:expr, $a:ident, $n:ident => $body:expr, [$($variant:ident $count:literal),*]) => {
        match $arm {
            $(AnyArm::$variant($a) => {
                #[allow(dead_code)]
                const $n: usize = $count;
                $body
            })*
        }
    };
}

fn joints<const N: usize>(q: &[f64]) -> PyResult<SVector<f64, N>> {
    check_joints("q", q, N)?;
    Ok(SVector::from_column_slice(q))
}

/// A joint vector argument: `n` finite entries.
pub(crate) fn check_joints(name: &str, q: &[f64], n: usize) -> PyResult<()> {
    if q.len() != n {
        return Err(value_error(format!(
            "{name} has {} entries, expected {n} (one per joint)",
            q.len()
        )));
    }
    match q.iter().position(|v| !v.is_finite()) {
        Some(i) => Err(value_error(format!("{name}[{i}] = {} is not finite", q[i]))),
        None => Ok(()),
    }
}

fn build<const N: usize>(
    links: &[DhLink],
    lower: &[f64],
    upper: &[f64],
    rates: &[f64],
) -> PyResult<windup_arm::SerialArm<N>> {
    let table: [DhLink; N] = links
        .try_into()
        .map_err(|_| value_error(format!("the DH table has {} rows, expected {N}", links.len())))?;
    for (name, v) in [("lower", lower), ("upper", upper), ("rates", rates)] {
        if v.len() != N {
            return Err(value_error(format!(
                "{name} has {} entries, expected {N} (one per joint)",
                v.len()
            )));
        }
    }
    windup_arm::SerialArm::new(
        table,
        SVector::from_column_slice(lower),
        SVector::from_column_slice(upper),
        SVector::from_column_slice(rates),
    )
    .map_err(value_error)
}

/// What a Python `SerialArm` holds: a DH arm (sized at compile time) or a URDF chain (any n).
// One per Python object, never in a collection: the size difference costs nothing.
#[allow(clippy::large_enum_variant)]
#[derive(Clone)]
enum Kind {
    Dh(AnyArm),
    Urdf(windup_urdf::UrdfChain),
}

/// A serial arm given by a standard DH table or a URDF chain, with joint limits. Joint
/// variables in radians (revolute) or the arm's length unit (prismatic; metres for URDF).
#[pyclass(module = "windup", frozen)]
pub struct SerialArm {
    arm: Kind,
}

/// Run `$body` with `$a` bound to the DH arm and `N` to its joint count, or `$urdf` with `$c`
/// bound to the URDF chain.
macro_rules! with_kind {
    ($kind:expr, $a:ident, $n:ident => $body:expr, $c:ident => $urdf:expr) => {
        match $kind {
            Kind::Dh(arm) => with_arm!(arm, $a, $n => $body),
            Kind::Urdf($c) => $urdf,
        }
    };
}

/// The pieces a Rust-side loop needs, for any arm kind (sized at run time).
impl SerialArm {
    /// (lower, upper, max_rate), joint units.
    pub(crate) fn limits(&self) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
        with_kind!(&self.arm, a, N => (a.lower().as_slice().to_vec(), a.upper().as_slice().to_vec(), a.max_rate().as_slice().to_vec()),
                   c => (c.lower().as_slice().to_vec(), c.upper().as_slice().to_vec(), c.max_rate().as_slice().to_vec()))
    }

    /// The pose at `q` (length `dof`, checked by the caller) and J written into `j` (6 × dof),
    /// from one pass and without allocating.
    pub(crate) fn pose_and_jacobian(
        &self,
        q: &nalgebra::DVector<f64>,
        j: &mut nalgebra::OMatrix<f64, nalgebra::U6, nalgebra::Dyn>,
    ) -> nalgebra::Matrix4<f64> {
        with_kind!(&self.arm, a, N => {
            let mut js = nalgebra::SMatrix::<f64, 6, N>::zeros();
            let t = a.forward_and_jacobian(&SVector::from_column_slice(q.as_slice()), &mut js);
            j.copy_from(&js);
            t
        }, c => windup_core::ForwardMap::forward_and_effectiveness(c, q, j))
    }

    /// [`windup_core::ForwardMap::output_error`] of the arm.
    pub(crate) fn error(
        &self,
        desired: &nalgebra::Matrix4<f64>,
        actual: &nalgebra::Matrix4<f64>,
    ) -> nalgebra::Vector6<f64> {
        let mut out = nalgebra::Vector6::zeros();
        with_kind!(&self.arm, arm, N => windup_core::ForwardMap::output_error(arm, desired, actual, &mut out),
                   c => windup_core::ForwardMap::output_error(c, desired, actual, &mut out));
        out
    }
}

/// A 4 × 4 pose argument: finite, bottom row (0, 0, 0, 1), a rotation (RᵀR = I and det R = 1
/// to 1e-6) in the top left.
pub(crate) fn pose_arg(name: &str, m: &Matrix<'_>) -> PyResult<nalgebra::Matrix4<f64>> {
    let a = m.as_array();
    if a.shape() != [4, 4] {
        return Err(value_error(format!(
            "{name} has shape {:?}, expected (4, 4)",
            a.shape()
        )));
    }
    let t = nalgebra::Matrix4::from_fn(|i, j| a[(i, j)]);
    if let Some(k) = t.iter().position(|v| !v.is_finite()) {
        return Err(value_error(format!(
            "{name}[{}, {}] = {} is not finite",
            k % 4,
            k / 4,
            t[k]
        )));
    }
    let bottom = [t[(3, 0)], t[(3, 1)], t[(3, 2)], t[(3, 3)]];
    if bottom != [0.0, 0.0, 0.0, 1.0] {
        return Err(value_error(format!(
            "{name} has bottom row {bottom:?}, expected [0, 0, 0, 1] (a homogeneous transform)"
        )));
    }
    let r = t.fixed_view::<3, 3>(0, 0);
    let off = (r.transpose() * r - nalgebra::Matrix3::identity()).abs().max();
    if off > 1e-6 || (r.determinant() - 1.0).abs() > 1e-6 {
        return Err(value_error(format!(
            "{name}'s top-left 3 × 3 block is not a rotation (|RᵀR − I| = {off:.3e}, det R = {:.6}): \
             a pose is [[R, p], [0, 0, 0, 1]] with R orthonormal",
            r.determinant()
        )));
    }
    Ok(t)
}

#[pymethods]
impl SerialArm {
    /// The elbow arm of NASA TM-107330 (inches, radians) with its Table I limits.
    #[staticmethod]
    fn elbow() -> Self {
        Self {
            arm: Kind::Dh(AnyArm::A6(windup_arm::SerialArm::elbow())),
        }
    }

    /// The PUMA 560 (metres, radians); `rates` are the joint rate limits in degrees per second.
    #[staticmethod]
    fn puma560(rates: Vector<'_>) -> PyResult<Self> {
        let r = entries(&rates);
        let r: [f64; 6] = r[..]
            .try_into()
            .map_err(|_| value_error(format!("rates has {} entries, expected 6", r.len())))?;
        Ok(Self {
            arm: Kind::Dh(AnyArm::A6(windup_arm::SerialArm::puma560(r).map_err(value_error)?)),
        })
    }

    /// An arm from its DH table, one row (a, alpha, d, theta) per joint (lengths in the arm's
    /// unit, angles in radians), its joint range [`lower`, `upper`] and rate limits `rates`
    /// (joint units per second). `prismatic[i]` makes joint i slide along z (default: all revolute).
    #[staticmethod]
    #[pyo3(signature = (table, lower, upper, rates, prismatic=None))]
    fn from_dh(
        table: Matrix<'_>,
        lower: Vector<'_>,
        upper: Vector<'_>,
        rates: Vector<'_>,
        prismatic: Option<Vec<bool>>,
    ) -> PyResult<Self> {
        let t = table.as_array();
        if t.ncols() != 4 {
            return Err(value_error(format!(
                "table has {} columns, expected 4: a, alpha, d, theta",
                t.ncols()
            )));
        }
        let n = t.nrows();
        let prismatic = prismatic.unwrap_or_else(|| vec![false; n]);
        if prismatic.len() != n {
            return Err(value_error(format!(
                "prismatic has {} entries, expected {n} (one per joint)",
                prismatic.len()
            )));
        }
        let links: Vec<DhLink> = (0..n)
            .map(|i| DhLink {
                kind: if prismatic[i] {
                    JointKind::Prismatic
                } else {
                    JointKind::Revolute
                },
                a: t[(i, 0)],
                alpha: t[(i, 1)],
                d: t[(i, 2)],
                theta: t[(i, 3)],
            })
            .collect();
        let (lo, hi, r) = (entries(&lower), entries(&upper), entries(&rates));
        let arm = match n {
            1 => AnyArm::A1(build(&links, &lo, &hi, &r)?),
            2 => AnyArm::A2(build(&links, &lo, &hi, &r)?),
            3 => AnyArm::A3(build(&links, &lo, &hi, &r)?),
            4 => AnyArm::A4(build(&links, &lo, &hi, &r)?),
            5 => AnyArm::A5(build(&links, &lo, &hi, &r)?),
            6 => AnyArm::A6(build(&links, &lo, &hi, &r)?),
            7 => AnyArm::A7(build(&links, &lo, &hi, &r)?),
            8 => AnyArm::A8(build(&links, &lo, &hi, &r)?),
            _ => {
                return Err(value_error(format!(
                    "the DH table has {n} rows: 1 to 8 joints are supported"
                )))
            }
        };
        Ok(Self { arm: Kind::Dh(arm) })
    }

    /// The serial chain from `base_link` down to `tip_link` of the URDF file at `path`
    /// (metres, radians). Its joints are the chain's revolute, continuous and prismatic joints
    /// in order from the base (fixed joints are folded in); `lower`, `upper` and `max_rate` come
    /// from the file (continuous joints: ±inf). `forward(q)` is the tip link's pose in the base
    /// link's frame; `jacobian(q)` is the geometric Jacobian **in the base frame** (rows v_x,
    /// v_y, v_z, ω_x, ω_y, ω_z). A joint whose file gives no velocity limit is refused unless
    /// `default_velocity` (rad/s or m/s) is given; one whose file says `velocity="0"` is refused
    /// too, unless `replace_zero_velocity=True` lets the default stand in for such zeros (some
    /// exporters write 0 for "unknown"). Meshes, materials, transmissions and
    /// gazebo tags are ignored; mimic, planar and floating joints on the chain, closed chains,
    /// missing links and malformed files raise `ValueError` naming the element.
    #[staticmethod]
    #[pyo3(signature = (path, base_link, tip_link, default_velocity=None, replace_zero_velocity=false))]
    fn from_urdf(
        path: std::path::PathBuf,
        base_link: &str,
        tip_link: &str,
        default_velocity: Option<f64>,
        replace_zero_velocity: bool,
    ) -> PyResult<Self> {
        let mut options = windup_urdf::ChainOptions::default().with_replace_zero_velocity(replace_zero_velocity);
        if let Some(v) = default_velocity {
            options = options.with_default_velocity(v);
        }
        let chain =
            windup_urdf::UrdfChain::from_file_with(&path, base_link, tip_link, &options).map_err(|e| match e {
                // Name the keyword of this function, not the Rust option.
                windup_urdf::UrdfError::MissingVelocityLimit { joint } => value_error(format!(
                    "joint `{joint}` has no velocity limit in the file: pass default_velocity= (rad/s \
                     or m/s) for such joints"
                )),
                windup_urdf::UrdfError::ZeroVelocityLimit { joint } => value_error(format!(
                    "joint `{joint}` has velocity=\"0\" in the file, so it could never move: fix the \
                     file, or pass default_velocity= (rad/s or m/s) with replace_zero_velocity=True \
                     if the exporter wrote 0 for unknown"
                )),
                windup_urdf::UrdfError::InvalidDefaultVelocity { value } => value_error(format!(
                    "default_velocity = {value} must be > 0 (rad/s or m/s; inf leaves such joints unlimited)"
                )),
                e => value_error(e),
            })?;
        Ok(Self { arm: Kind::Urdf(chain) })
    }

    /// Number of joints.
    #[getter]
    pub(crate) fn dof(&self) -> usize {
        with_kind!(&self.arm, _a, N => N, c => c.dof())
    }

    /// Lower joint limits (joint units).
    #[getter]
    fn lower<'py>(&self, py: Python<'py>) -> Bound<'py, numpy::PyArray1<f64>> {
        with_kind!(&self.arm, a, N => numpy::PyArray1::from_slice(py, a.lower().as_slice()),
                   c => numpy::PyArray1::from_slice(py, c.lower().as_slice()))
    }

    /// Upper joint limits (joint units).
    #[getter]
    fn upper<'py>(&self, py: Python<'py>) -> Bound<'py, numpy::PyArray1<f64>> {
        with_kind!(&self.arm, a, N => numpy::PyArray1::from_slice(py, a.upper().as_slice()),
                   c => numpy::PyArray1::from_slice(py, c.upper().as_slice()))
    }

    /// Joint rate limits (joint units per second).
    #[getter]
    fn max_rate<'py>(&self, py: Python<'py>) -> Bound<'py, numpy::PyArray1<f64>> {
        with_kind!(&self.arm, a, N => numpy::PyArray1::from_slice(py, a.max_rate().as_slice()),
                   c => numpy::PyArray1::from_slice(py, c.max_rate().as_slice()))
    }

    /// The joint names in chain order (URDF arms); `j1` … `jN` for DH arms.
    #[getter]
    fn joint_names(&self) -> Vec<String> {
        with_kind!(&self.arm, _a, N => (1..=N).map(|i| format!("j{i}")).collect(),
                   c => c.joints().iter().map(|j| j.name.clone()).collect())
    }

    /// The frame of `jacobian`'s rows: `"gripper"` for DH arms (the paper's differential form),
    /// `"base"` for URDF arms.
    #[getter]
    fn jacobian_frame(&self) -> &'static str {
        match self.arm {
            Kind::Dh(_) => "gripper",
            Kind::Urdf(_) => "base",
        }
    }

    /// The gripper (DH) or tip link (URDF) pose at joint variables `q`: a 4 × 4 homogeneous
    /// transform in the base frame.
    fn forward<'py>(&self, py: Python<'py>, q: Vector<'_>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let q = entries(&q);
        check_joints("q", &q, self.dof())?;
        let t = with_kind!(&self.arm, a, N => a.forward_kinematics(&joints::<N>(&q)?),
                           c => c.forward_kinematics(&q).map_err(value_error)?);
        t.transpose().as_slice().to_pyarray(py).reshape([4, 4])
    }

    /// The small displacement (6) that takes the pose `actual` to the pose `desired` (4 × 4 each),
    /// in the coordinates of `jacobian`'s rows, so that J·dq ≈ output_error(forward(q + dq),
    /// forward(q)): for DH arms Paul's differential motion in gripper coordinates, for URDF arms
    /// (p_d − p_a, δ) in the base frame with R_d ≈ (I + [δ]×)·R_a. Length units, radians.
    fn output_error<'py>(
        &self,
        py: Python<'py>,
        desired: Matrix<'_>,
        actual: Matrix<'_>,
    ) -> PyResult<Bound<'py, numpy::PyArray1<f64>>> {
        let (d, a) = (pose_arg("desired", &desired)?, pose_arg("actual", &actual)?);
        Ok(numpy::PyArray1::from_slice(py, self.error(&d, &a).as_slice()))
    }

    /// The Jacobian J at `q` (6 × n), position rows in length units and orientation rows in
    /// radians, per joint unit. DH arms: the paper's differential form in gripper coordinates,
    /// rows (dx, dy, dz, δx, δy, δz). URDF arms: the geometric Jacobian in the base frame, rows
    /// (v_x, v_y, v_z, ω_x, ω_y, ω_z). See `jacobian_frame`.
    fn jacobian<'py>(&self, py: Python<'py>, q: Vector<'_>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let q = entries(&q);
        check_joints("q", &q, self.dof())?;
        with_kind!(&self.arm, a, N => {
            let j = a.jacobian(&joints::<N>(&q)?);
            j.transpose().as_slice().to_pyarray(py).reshape([6, N])
        }, c => {
            let j = c.jacobian(&q).map_err(value_error)?;
            let n = c.dof();
            j.transpose().as_slice().to_pyarray(py).reshape([6, n])
        })
    }

    fn __repr__(&self) -> String {
        match &self.arm {
            Kind::Dh(_) => format!("SerialArm(dof={})", self.dof()),
            Kind::Urdf(c) => format!("SerialArm(dof={}, urdf {} -> {})", c.dof(), c.base_link(), c.tip_link()),
        }
    }
}
