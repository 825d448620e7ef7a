//! Running: a scenario in its cases into a report value, or through a user's allocator.

use super::*;

/// A scenario run through a user's allocator ([`Scenario::run_linear_with`],
/// [`Scenario::run_arm_with`]): every tick's record and the tracking error.
#[derive(Debug, Clone)]
pub struct CustomRun<N: nalgebra::Dim>
where
    nalgebra::DefaultAllocator: nalgebra::allocator::Allocator<N>,
{
    /// Every tick: ideal command, box, command, saturations, status.
    pub records: Vec<windup_sim::TickRecord<N>>,
    /// The tracking error of every tick (see the run method for its unit).
    pub errors: Vec<f64>,
    /// The largest of `errors`.
    pub max_error: f64,
    /// The last of `errors`.
    pub final_error: f64,
    /// Whether every command kept the scenario's stated limits (audited from the commands,
    /// not from the boxes they were clamped into).
    pub admissible: bool,
}

impl<N: nalgebra::Dim> CustomRun<N>
where
    nalgebra::DefaultAllocator: nalgebra::allocator::Allocator<N>,
{
    pub(super) fn new(records: Vec<windup_sim::TickRecord<N>>, errors: Vec<f64>, admissible: bool) -> Self {
        Self {
            max_error: errors.iter().copied().fold(0.0, f64::max),
            final_error: errors.last().copied().unwrap_or(0.0),
            admissible,
            records,
            errors,
        }
    }
}

impl Scenario {
    /// The ideal joint commands of an arm scenario (radians): radians first, then interpolated,
    /// the same arithmetic as `reproduce`.
    pub(super) fn arm_path(&self) -> Vec<Joints> {
        let to_rad = |p: &[f64]| Joints::from_iterator(p.iter().map(|d| deg_to_rad(*d)));
        match &self.waypoints {
            Some((pts, ticks, profile)) => along(pts, *ticks, *profile, to_rad),
            None => self.path.iter().map(|p| to_rad(p)).collect(),
        }
    }

    /// The ideal commands of a linear scenario (actuator units).
    pub(super) fn linear_path(&self) -> Vec<DVector<f64>> {
        self.path.iter().map(|p| DVector::from_vec(p.clone())).collect()
    }

    pub(super) fn sim_settings(&self) -> windup_sim::SimSettings {
        windup_sim::SimSettings {
            dt: self.dt,
            linearization: self.linearization,
        }
    }

    /// Run a linear scenario (`linear`, `hexacopter`, `multirotor`) through `allocator`, any
    /// [`windup_core::ControlAllocator`], with the scenario's trajectory, limits and faults.
    /// The errors are weighted by √Q, like the summary's.
    pub fn run_linear_with<A: windup_core::ControlAllocator<Dyn, Dyn>>(
        &self,
        allocator: &mut A,
    ) -> Result<CustomRun<Dyn>, RunError> {
        use windup_core::ForwardMap;
        let Built::Linear {
            plant,
            weights,
            limiters,
            ..
        } = &self.plant
        else {
            return Err(self.wrong_plant("an arm", "run_arm_with"));
        };
        let records = self.simulate(plant, limiters, allocator, &self.linear_path())?;
        let mut scratch = DVector::zeros(plant.matrix().nrows());
        let errors = records
            .iter()
            .map(|r| {
                windup_sim::metrics::weighted_output_error(
                    plant,
                    weights.sqrt_q(),
                    &plant.forward(&r.ideal),
                    &plant.forward(&r.command),
                    &mut scratch,
                )
            })
            .collect();
        let admissible = self.audit(&records);
        Ok(CustomRun::new(records, errors, admissible))
    }

    /// `path` through fresh copies of `limiters` and `allocator`, starting at rest at its first
    /// command.
    fn simulate<P, A>(
        &self,
        plant: &P,
        limiters: &[Box<dyn Prototype<P::Actuators>>],
        allocator: &mut A,
        path: &[nalgebra::OVector<f64, P::Actuators>],
    ) -> Result<Vec<windup_sim::TickRecord<P::Actuators>>, RunError>
    where
        P: windup_core::Plant,
        A: windup_core::ControlAllocator<P::Outputs, P::Actuators>,
        nalgebra::DefaultAllocator: windup_core::Allocates<P::Outputs, P::Actuators>,
    {
        windup_sim::simulate(
            plant,
            &mut fresh(limiters),
            allocator,
            &path[0],
            path,
            self.sim_settings(),
        )
        .map_err(|e| self.tick_error(e))
    }

    /// Run an arm scenario through `allocator` (joint commands in radians); the errors are the
    /// gripper's position errors (the arm's length unit).
    pub fn run_arm_with<A: windup_core::ControlAllocator<U6, U6>>(
        &self,
        allocator: &mut A,
    ) -> Result<CustomRun<U6>, RunError> {
        let Built::Arm { arm, limiters, .. } = &self.plant else {
            return Err(self.wrong_plant("a linear", "run_linear_with"));
        };
        let records = self.simulate(&**arm, limiters, allocator, &self.arm_path())?;
        let errors = records
            .iter()
            .map(|r| {
                windup_sim::paper::position_error(
                    &arm.forward_kinematics(&r.ideal),
                    &arm.forward_kinematics(&r.command),
                )
            })
            .collect();
        let admissible = self.audit(&records);
        Ok(CustomRun::new(records, errors, admissible))
    }

    /// The receding-horizon allocator ([`windup_horizon::HorizonAllocator`]) through the
    /// scenario's trajectory, limiters and faults, planning `horizon` ticks against the stated
    /// position range and rate (and acceleration) limits: an arm scenario's run, errors as
    /// [`Scenario::run_arm_with`]'s.
    pub fn run_arm_horizon(&self, horizon: HorizonLength) -> Result<CustomRun<U6>, RunError> {
        let Built::Arm { arm, weights, .. } = &self.plant else {
            return Err(self.wrong_plant("a linear", "run_linear_horizon"));
        };
        let path = self.arm_path();
        let inner = windup_horizon::HorizonAllocator::new(
            (**arm).clone(),
            weights.clone(),
            self.plan_limits(U6)?,
            self.horizon_settings(horizon, path.len())?,
        )
        .map_err(|e| self.setup_error(e))?;
        self.run_arm_with(&mut windup_horizon::Previewed::new(inner, &path, &path[0]))
    }

    /// The same for a linear scenario (`linear`, `hexacopter`, `multirotor`), errors as
    /// [`Scenario::run_linear_with`]'s.
    pub fn run_linear_horizon(&self, horizon: HorizonLength) -> Result<CustomRun<Dyn>, RunError> {
        let Built::Linear { plant, weights, .. } = &self.plant else {
            return Err(self.wrong_plant("an arm", "run_arm_horizon"));
        };
        let path = self.linear_path();
        let n = plant.matrix().ncols();
        let inner = windup_horizon::HorizonAllocator::new(
            plant.clone(),
            weights.clone(),
            self.plan_limits(Dyn(n))?,
            self.horizon_settings(horizon, path.len())?,
        )
        .map_err(|e| self.setup_error(e))?;
        self.run_linear_with(&mut windup_horizon::Previewed::new(inner, &path, &path[0]))
    }

    /// The plan's limits: the stated position range, rate and acceleration (plant units).
    fn plan_limits<N: nalgebra::Dim>(&self, n: N) -> Result<windup_horizon::PlanLimits<N>, RunError>
    where
        nalgebra::DefaultAllocator: nalgebra::allocator::Allocator<N>,
    {
        let stated = self.stated_in(n);
        let (lower, upper) = match stated.position {
            Some(p) => p,
            None => (
                nalgebra::OVector::<f64, N>::from_element_generic(n, nalgebra::U1, f64::NEG_INFINITY),
                nalgebra::OVector::<f64, N>::from_element_generic(n, nalgebra::U1, f64::INFINITY),
            ),
        };
        let mut limits = windup_horizon::PlanLimits::new(self.dt, lower, upper).map_err(|e| self.setup_error(e))?;
        if let Some(rate) = stated.rate {
            limits = limits.with_rate(rate).map_err(|e| self.setup_error(e))?;
        }
        if let Some(acc) = stated.acceleration {
            limits = limits.with_acceleration(acc).map_err(|e| self.setup_error(e))?;
        }
        Ok(limits)
    }

    fn horizon_settings(
        &self,
        horizon: HorizonLength,
        ticks: usize,
    ) -> Result<windup_horizon::HorizonSettings, RunError> {
        windup_horizon::HorizonSettings::default()
            .with_horizon(horizon.ticks(ticks))
            .map_err(|e| self.setup_error(e))
    }

    fn setup_error(&self, e: windup_core::SetupError) -> RunError {
        RunError::Scenario(ScenarioError {
            file: self.name.clone(),
            line: None,
            key: Some("solver.horizon".into()),
            message: e.to_string(),
        })
    }

    /// The horizon case's summary of a run.
    pub(super) fn horizon_summary<N: nalgebra::Dim>(&self, horizon: HorizonLength, run: &CustomRun<N>) -> HorizonSummary
    where
        nalgebra::DefaultAllocator: nalgebra::allocator::Allocator<N>,
    {
        HorizonSummary {
            horizon: horizon.ticks(run.records.len()),
            whole_move: horizon == HorizonLength::All,
            max_error: run.max_error,
            final_error: run.final_error,
            admissible: run.admissible,
            max_qp_iterations: run.records.iter().map(|r| r.iterations).max().unwrap_or(0),
        }
    }

    /// The horizon case's line of the text summary; `what` names its error.
    fn horizon_line(&self, text: &mut String, what: &str, s: &HorizonSummary) {
        let horizon = if s.whole_move {
            "all".to_string()
        } else {
            s.horizon.to_string()
        };
        let _ = writeln!(
            text,
            "{}: horizon {horizon}: max {what} error {:.4}, final {:.4}, admissible: {}",
            self.name, s.max_error, s.final_error, s.admissible
        );
    }

    /// Whether every command of `records` keeps the stated limits (the audit; round-off 1e-9 in
    /// the plant's units). The run starts at rest at the first ideal command.
    pub(super) fn audit<N: nalgebra::Dim>(&self, records: &[windup_sim::TickRecord<N>]) -> bool
    where
        nalgebra::DefaultAllocator: nalgebra::allocator::Allocator<N>,
    {
        let Some(first) = records.first() else { return true };
        let (n, _) = first.ideal.shape_generic();
        windup_sim::audit::records_keep(records, self.dt, &self.stated_in(n), 1e-9)
    }

    /// The stated limits with vectors of dimension `n` (`U6` for the arm runner).
    pub(super) fn stated_in<N: nalgebra::Dim>(&self, n: N) -> StatedLimits<N>
    where
        nalgebra::DefaultAllocator: nalgebra::allocator::Allocator<N>,
    {
        let to_n =
            |v: &DVector<f64>| nalgebra::OVector::<f64, N>::from_iterator_generic(n, nalgebra::U1, v.iter().copied());
        StatedLimits {
            position: self.stated.position.as_ref().map(|(lo, hi)| (to_n(lo), to_n(hi))),
            rate: self.stated.rate.as_ref().map(to_n),
            acceleration: self.stated.acceleration.as_ref().map(to_n),
            frozen: self.stated.frozen.clone(),
            keep_out: self.stated.keep_out.clone(),
        }
    }

    pub(super) fn wrong_plant(&self, found: &'static str, use_instead: &'static str) -> RunError {
        RunError::WrongPlant {
            scenario: self.name.clone(),
            found,
            use_instead,
        }
    }

    pub(super) fn tick_error(&self, source: windup_core::TickError) -> RunError {
        RunError::Tick {
            scenario: self.name.clone(),
            source,
        }
    }

    /// The scenario's name (`name`, or the file stem).
    pub fn name(&self) -> &str {
        &self.name
    }

    /// The plant kind (`elbow`, `puma560`, `dh`, `linear`, `hexacopter`, `multirotor`).
    pub fn plant_kind(&self) -> &str {
        match &self.plant {
            Built::Arm { kind, .. } | Built::Linear { kind, .. } => kind.name(),
            Built::Urdf(_) => "urdf",
        }
    }

    /// Run the scenario in its cases and return the report; nothing is written
    /// ([`ScenarioReport::write`] writes it).
    pub fn execute(&self) -> Result<ScenarioReport, RunError> {
        let compensation = if let Some(levels) = self.levels {
            Compensation::Prioritized(windup_core::PrioritizedSettings::default(), levels)
        } else if self.exact {
            Compensation::ActiveSet(ActiveSetSettings::default())
        } else {
            Compensation::Windup(WindupSettings::default().with_order(self.order))
        };
        let mut text = String::new();
        match &self.plant {
            Built::Urdf(u) => self.execute_urdf(u, compensation, text),
            Built::Arm {
                arm,
                kind,
                weights,
                limiters,
                keep_outs,
            } => {
                let path = self.arm_path();
                let run = ArmRun {
                    name: self.name.clone(),
                    example: self.paper_figures,
                    dt: self.dt,
                    linearization: self.linearization,
                    weights: weights.clone(),
                    stated: self.stated_in(U6),
                    compensation,
                    refine: self.refine.map(|n| {
                        (
                            Compensation::ActiveSet(ActiveSetSettings::default()),
                            RefineSettings::default().with_max_refinements(n),
                        )
                    }),
                };
                let rep: Reproduction = run
                    .run(arm, &path, || fresh(limiters))
                    .map_err(|e| self.tick_error(e))?;
                let rows = rep.rows();
                let mut summary = rep.summary();
                let (conflict_ticks, conflict_joints) = windup_sim::metrics::conflicts(&rep.compensated);
                let horizon_run = match self.horizon {
                    Some(h) => Some((h, self.run_arm_horizon(h)?)),
                    None => None,
                };
                #[cfg(feature = "figures")]
                let figures = {
                    let labels = crate::figures::Labels::new(&compensation, kind.length_unit());
                    let extras: Vec<crate::figures::ExtraCase> = horizon_run
                        .iter()
                        .map(|(h, r)| horizon_case(arm, *h, &r.records))
                        .collect();
                    figures(&rep, &rows, &labels, &extras)
                };
                let keep_outs: Vec<KeepOutReport> = keep_outs
                    .iter()
                    .map(|(frame, k)| {
                        let min = |r: &[windup_sim::TickRecord<U6>]| {
                            r.iter().map(|t| k.clearance(&t.command)).fold(f64::INFINITY, f64::min)
                        };
                        let c = min(&rep.compensated);
                        KeepOutReport {
                            point: if *frame == 6 { "gripper" } else { "wrist" },
                            min_clearance_ideal: min(&rep.ideal),
                            min_clearance_compensated: c,
                            min_clearance_uncompensated: min(&rep.uncompensated),
                            entered_compensated: c < 0.0,
                            min_clearance_refined: (!rep.refined.is_empty()).then(|| min(&rep.refined)),
                            min_clearance_horizon: horizon_run.as_ref().map(|(_, r)| min(&r.records)),
                        }
                    })
                    .collect();
                // Admissible: audited against the stated limits, and no half-space entered.
                summary.admissible &= keep_outs.iter().all(|k| !k.entered_compensated);
                if let Some(r) = summary.refined.as_mut() {
                    r.admissible &= keep_outs
                        .iter()
                        .all(|k| k.min_clearance_refined.is_none_or(|c| c >= 0.0));
                }
                let _ = writeln!(
                    text,
                    "{}: max position error {:.4} compensated vs {:.4} uncompensated, admissible: {}",
                    self.name,
                    summary.max_position_error.compensated,
                    summary.max_position_error.uncompensated,
                    summary.admissible
                );
                if let Some(r) = &summary.refined {
                    let _ = writeln!(
                        text,
                        "{}: refined: max position error {:.4}, final {:.4}, max approach {:.2} deg, admissible: {}",
                        self.name, r.max_position_error, r.final_position_error, r.max_approach_error_deg, r.admissible
                    );
                }
                for k in &keep_outs {
                    let _ = writeln!(
                        text,
                        "{}: {} keep-out min clearance {:.4} (compensated), entered: {}",
                        self.name, k.point, k.min_clearance_compensated, k.entered_compensated
                    );
                    if let Some(c) = k.min_clearance_refined {
                        let _ = writeln!(
                            text,
                            "{}: {} keep-out min clearance {c:.4} (refined)",
                            self.name, k.point
                        );
                    }
                }
                let mut table = windup_sim::paper::table(&rows);
                let horizon = horizon_run.map(|(h, run)| {
                    let mut s = self.horizon_summary(h, &run);
                    // Admissible: the audit, and no half-space entered.
                    s.admissible &= keep_outs
                        .iter()
                        .all(|k| k.min_clearance_horizon.is_none_or(|c| c >= 0.0));
                    self.horizon_line(&mut text, "position", &s);
                    horizon_columns(&mut table, &run, ("horizon_q", 6), "horizon_position_error", |v| {
                        windup_arm::rad_to_deg(v)
                    });
                    s
                });
                Ok(ScenarioReport {
                    table,
                    summary: Summary::Arm(ArmSummary {
                        scenario: self.name.clone(),
                        plant: kind.name().to_string(),
                        examples: vec![summary],
                        conflict_ticks,
                        conflict_joints,
                        keep_outs,
                        horizon,
                    }),
                    text,
                    #[cfg(feature = "figures")]
                    figures,
                })
            }
            Built::Linear {
                plant,
                kind,
                weights,
                limiters,
            } => {
                let path = self.linear_path();
                let run = run_linear(
                    &self.name,
                    plant,
                    weights.clone(),
                    compensation,
                    self.dt,
                    &path,
                    || fresh(limiters),
                    self.stated.clone(),
                )
                .map_err(|e| self.tick_error(e))?;
                #[cfg(feature = "figures")]
                let mut figures = linear_figures(
                    &run,
                    kind.name(),
                    &crate::figures::Labels::new(&compensation, kind.length_unit()),
                );
                let summary = run.summary();
                // A multirotor's table below leads instead: per axis, every allocator.
                if !kind.is_multirotor() {
                    let _ = writeln!(
                        text,
                        "{}: max weighted output error {:.4} compensated vs {:.4} uncompensated, admissible: {}",
                        self.name,
                        summary.max_output_error.compensated,
                        summary.max_output_error.uncompensated,
                        summary.admissible
                    );
                }
                let (allocators, outputs) = if kind.is_multirotor() {
                    self.compare_allocators(plant, *kind, weights, limiters, &path, &run)
                        .map_err(|e| self.tick_error(e))?
                } else {
                    (Vec::new(), Vec::new())
                };
                if !allocators.is_empty() {
                    let _ = writeln!(
                        text,
                        "{}: unmet demand per axis, largest over the run / at the end:",
                        self.name
                    );
                    let head: Vec<String> = allocators[0]
                        .unmet
                        .iter()
                        .map(|u| format!("{:<21}", format!("{} ({})", u.axis, u.unit)))
                        .collect();
                    let _ = writeln!(
                        text,
                        "  {:<17} {} weighted (max / end)  admissible",
                        "allocator",
                        head.join(" ")
                    );
                    for a in &allocators {
                        let axes: Vec<String> = a
                            .unmet
                            .iter()
                            .map(|u| format!("{:<21}", format!("{} / {}", short(u.max), short(u.last))))
                            .collect();
                        let _ = writeln!(
                            text,
                            "  {:<17} {} {:<22} {}",
                            a.allocator,
                            axes.join(" "),
                            format!("{:.4} / {:.4}", a.max_output_error, a.final_output_error),
                            a.admissible
                        );
                    }
                }
                #[cfg(not(feature = "figures"))]
                let _ = &outputs;
                #[cfg(feature = "figures")]
                if !outputs.is_empty() {
                    let rows: Vec<usize> = (0..plant.matrix().nrows())
                        .filter(|&r| plant.matrix().row(r).amax() > 0.0)
                        .collect();
                    let fig = crate::figures::allocator_figure(
                        format!("{}: wrench by allocator", self.name),
                        kind.name(),
                        &rows,
                        self.dt,
                        &run.outputs[0],
                        &outputs,
                    );
                    figures.push(("allocators".into(), fig));
                }
                let px4_style = if *kind == PlantKind::Hexacopter {
                    allocators.iter().find(|a| a.allocator == "px4-desaturation").cloned()
                } else {
                    None
                };
                let mut table = run.table();
                let horizon = match self.horizon {
                    Some(h) => {
                        let hr = self.run_linear_horizon(h)?;
                        let s = self.horizon_summary(h, &hr);
                        self.horizon_line(&mut text, "weighted output", &s);
                        let n = plant.matrix().ncols();
                        horizon_columns(&mut table, &hr, ("horizon_u", n), "horizon_output_error", |v| v);
                        Some(s)
                    }
                    None => None,
                };
                Ok(ScenarioReport {
                    table,
                    summary: Summary::Linear(LinearSummaryFile {
                        scenario: self.name.clone(),
                        plant: kind.name().to_string(),
                        summary,
                        px4_style,
                        allocators,
                        horizon,
                    }),
                    text,
                    #[cfg(feature = "figures")]
                    figures,
                })
            }
        }
    }

    /// The cases of a URDF scenario: the ideal joint path along the tool line, then clipping,
    /// the compensating allocator and (with `solver.refine`) the refined exact allocator.
    pub(super) fn execute_urdf(
        &self,
        u: &UrdfBuilt,
        compensation: Compensation,
        mut text: String,
    ) -> Result<ScenarioReport, RunError> {
        let task = windup_sim::pose::PoseTask {
            name: &self.name,
            start: &u.start,
            poses: &u.poses,
            posture: &u.posture,
            weights: u.weights.clone(),
            compensation,
            refine: self.refine,
            settings: self.sim_settings(),
        };
        let joints = u.chain.joints();
        let run = windup_sim::pose::run_pose(
            &u.chain,
            task,
            || fresh(&u.limiters),
            joints.iter().map(|j| j.name.clone()).collect(),
            joints
                .iter()
                .map(|j| j.kind == windup_urdf::JointKind::Prismatic)
                .collect(),
        )
        .map_err(|e| self.tick_error(e))?;
        let summary = run.summary(&self.stated);
        let (c, un) = (summary.compensated, summary.uncompensated);
        let _ = writeln!(
            text,
            "{}: max tool position error {:.2e} m compensated vs {:.2e} m uncompensated, final {:.2e} m; orientation {:.2}° vs {:.2}°; admissible: {}",
            self.name,
            c.max_position,
            un.max_position,
            c.final_position,
            c.max_orientation_deg,
            un.max_orientation_deg,
            summary.admissible
        );
        if let Some(r) = summary.refined {
            let _ = writeln!(
                text,
                "{}: refined (exact + {} Gauss–Newton corrections): max {:.2e} m, final {:.2e} m; orientation {:.2}°",
                self.name,
                self.refine.unwrap_or(0),
                r.max_position,
                r.final_position,
                r.max_orientation_deg
            );
        }
        let spans: Vec<String> = summary
            .saturations
            .iter()
            .map(|s| {
                format!(
                    "{} {} samples {}–{} ({} ticks)",
                    joints.get(s.joint - 1).map_or("?", |j| j.name.as_str()),
                    s.kind,
                    s.first_sample,
                    s.last_sample,
                    s.samples
                )
            })
            .collect();
        let _ = writeln!(
            text,
            "{}: saturations: {}",
            self.name,
            if spans.is_empty() {
                "none".into()
            } else {
                spans.join("; ")
            }
        );
        Ok(ScenarioReport {
            table: run.table(),
            #[cfg(feature = "figures")]
            figures: {
                let (lo, hi): (Vec<f64>, Vec<f64>) = joints.iter().map(|j| (j.lower, j.upper)).unzip();
                crate::figures::pose_figures(&run, &crate::figures::Labels::new(&compensation, "m"), Some((&lo, &hi)))
            },
            summary: Summary::Pose(PoseSummaryFile {
                scenario: self.name.clone(),
                plant: "urdf".into(),
                base_link: u.chain.base_link().to_string(),
                tip_link: u.chain.tip_link().to_string(),
                joints: joints.iter().map(|j| j.name.clone()).collect(),
                summary,
            }),
            text,
        })
    }

    /// Run the scenario and write `<name>.csv`, its figures (unless `with_figures` is false),
    /// `summary.json` and `summary.md` into `out`; returns the lines to print.
    pub fn run(&self, out: &Path, with_figures: bool) -> Result<String, RunError> {
        self.execute()?.write(&self.name, out, with_figures)
    }
}

impl Scenario {
    /// Plain clipping, the paper's scheme, the exact allocator and the PX4-style baseline on the
    /// same run and limits; each weighed like the compensated case. Returns the reports and each
    /// allocator's outputs per tick.
    #[allow(clippy::type_complexity)]
    pub(super) fn compare_allocators(
        &self,
        plant: &LinearPlant<Dyn, Dyn>,
        kind: PlantKind,
        w: &Weights<Dyn, Dyn>,
        limiters: &[Box<dyn Prototype<Dyn>>],
        path: &[DVector<f64>],
        run: &windup_sim::linear::LinearRun,
    ) -> Result<(Vec<AllocatorReport>, Vec<(&'static str, Vec<DVector<f64>>)>), windup_core::TickError> {
        use windup_core::{ActiveSetWls, ControlAllocator, ForwardMap, WindupFeedback};
        use windup_sim::multirotor::{geometry, Px4Desaturation, Px4Settings, ThrustTorques};
        let settings = windup_sim::SimSettings {
            dt: self.dt,
            linearization: Linearization::Ideal,
        };
        let run_with = |mut a: Box<dyn ControlAllocator<Dyn, Dyn>>| {
            windup_sim::simulate(plant, &mut fresh(limiters), &mut a, &path[0], path, settings)
        };
        // The rows of roll, pitch, yaw torque and thrust: the hexacopter's (thrust, τx, τy, τz),
        // the multirotors' PX4 order (roll, pitch, yaw, x, y, z).
        let (healthy, axes) = if kind == PlantKind::Hexacopter {
            (geometry::px4_rows_from_thrust_torques(plant.matrix()), [1, 2, 3, 0])
        } else {
            (plant.matrix().clone(), [0, 1, 2, 5])
        };
        let px4 = Px4Desaturation::new(
            &healthy,
            self.limits.lower.clone(),
            self.limits.upper.clone(),
            Px4Settings::default(),
        )
        .map_err(|e| windup_core::TickError::SolverFailed {
            allocator: "px4-desaturation",
            reason: e.to_string(),
        })?;
        let mut runs = vec![
            ("clip", run.uncompensated.clone()),
            (
                "windup",
                run_with(Box::new(WindupFeedback::new(
                    w.clone(),
                    WindupSettings::default().with_order(self.order),
                )))?,
            ),
            (
                "active-set",
                run_with(Box::new(ActiveSetWls::new(w.clone(), ActiveSetSettings::default())))?,
            ),
            (
                "px4-desaturation",
                if kind == PlantKind::Hexacopter {
                    run_with(Box::new(ThrustTorques::new(px4)))?
                } else {
                    run_with(Box::new(px4))?
                },
            ),
        ];
        if let Some(levels) = self.levels {
            let solver = levels.allocator(w.clone(), windup_core::PrioritizedSettings::default())?;
            runs.push(("prioritized", run_with(Box::new(solver))?));
        }
        let sq = run.output_weights.map(f64::sqrt);
        let m = run.output_weights.len();
        let mut reports = Vec::new();
        let mut outputs = Vec::new();
        for (name, recs) in runs {
            let ys: Vec<DVector<f64>> = recs.iter().map(|r| plant.forward(&r.command)).collect();
            let errs: Vec<DVector<f64>> = ys.iter().zip(&run.outputs[0]).map(|(y, yi)| yi - y).collect();
            let mut scratch = DVector::zeros(m);
            let weighted: Vec<f64> = ys
                .iter()
                .zip(&run.outputs[0])
                .map(|(y, yi)| windup_sim::metrics::weighted_output_error(plant, &sq, yi, y, &mut scratch))
                .collect();
            let per_output: Vec<f64> = (0..m)
                .map(|i| errs.iter().map(|e| e[i].abs()).fold(0.0, f64::max))
                .collect();
            let unmet = ["roll", "pitch", "yaw", "thrust"]
                .into_iter()
                .zip(axes)
                .map(|(axis, row)| AxisUnmet {
                    axis,
                    unit: if axis == "thrust" { "N" } else { "N·m" },
                    max: per_output[row],
                    last: errs.last().map_or(0.0, |e| e[row].abs()),
                })
                .collect();
            reports.push(AllocatorReport {
                allocator: name,
                unmet,
                max_output_error: weighted.iter().copied().fold(0.0, f64::max),
                final_output_error: weighted.last().copied().unwrap_or(0.0),
                max_abs_error_per_output: per_output,
                admissible: self.audit(&recs),
            });
            outputs.push((name, ys));
        }
        Ok((reports, outputs))
    }
}

/// The receding-horizon case of an arm run as the figures draw it, one entry per tick: joint
/// commands in degrees, the gripper position and its errors against the ideal pose.
#[cfg(feature = "figures")]
fn horizon_case(
    arm: &windup_arm::SerialArm<6>,
    horizon: HorizonLength,
    records: &[windup_sim::TickRecord<U6>],
) -> crate::figures::ExtraCase {
    use windup_sim::paper::{approach_error_deg, position_error};
    let name = match horizon {
        HorizonLength::All => "receding horizon (the rest of the move)".to_string(),
        other => format!("receding horizon ({} ticks)", other.ticks(records.len())),
    };
    let mut case = crate::figures::ExtraCase {
        name,
        q_deg: Vec::new(),
        xyz: Vec::new(),
        position_error: Vec::new(),
        approach_error_deg: Vec::new(),
    };
    for r in records {
        let (ideal, pose) = (arm.forward_kinematics(&r.ideal), arm.forward_kinematics(&r.command));
        case.q_deg.push(std::array::from_fn(|j| r.command[j].to_degrees()));
        let p = windup_arm::position(&pose);
        case.xyz.push([p[0], p[1], p[2]]);
        case.position_error.push(position_error(&ideal, &pose));
        case.approach_error_deg.push(approach_error_deg(&ideal, &pose));
    }
    case
}

/// A magnitude in four significant digits, a round-off zero as `0`.
fn short(v: f64) -> String {
    if v < 1e-12 {
        "0".into()
    } else if (1e-3..1e4).contains(&v) {
        format!("{v:.4}")
    } else {
        format!("{v:.3e}")
    }
}

/// The horizon case's columns beside a run's table: `{prefix}{i}` for its `n` commands (each
/// through `unit`), then its error as `error_column`.
fn horizon_columns<N: nalgebra::Dim>(
    table: &mut windup_sim::Table,
    run: &CustomRun<N>,
    (prefix, n): (&str, usize),
    error_column: &str,
    unit: impl Fn(f64) -> f64,
) where
    nalgebra::DefaultAllocator: nalgebra::allocator::Allocator<N>,
{
    table.columns.extend((1..=n).map(|i| format!("{prefix}{i}")));
    table.columns.push(error_column.into());
    for ((row, rec), e) in table.rows.iter_mut().zip(&run.records).zip(&run.errors) {
        row.extend(rec.command.iter().map(|v| unit(*v)));
        row.push(*e);
    }
}
