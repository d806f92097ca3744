//! The clarabel second-order cone programs of the wrench test: the load factor and the balance
//! residual, kept per contact count in a workspace and refilled in place between pairs.

use std::cell::RefCell;

use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettings, DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus,
    SupportedConeT::{self, NonnegativeConeT, SecondOrderConeT, ZeroConeT},
};
use nalgebra::DMatrix;

use super::formulation::Prepared;
use super::LOG_TARGET;

/// Runs `f` on this thread's workspace (solvers kept between calls).
pub(super) fn with_thread_workspace<R>(f: impl FnOnce(&mut WrenchWorkspace) -> R) -> R {
    thread_local! {
        static WORKSPACE: RefCell<WrenchWorkspace> = RefCell::new(WrenchWorkspace::new());
    }
    WORKSPACE.with(|ws| match ws.try_borrow_mut() {
        Ok(mut ws) => f(&mut ws),
        // Only reachable by re-entrance (e.g. from a tracing subscriber); stay correct.
        Err(_) => f(&mut WrenchWorkspace::new()),
    })
}

/// Reusable solver state of [`WrenchTest::evaluate_with`](super::WrenchTest::evaluate_with):
/// the grasp matrix buffer and, for the last contact count seen, the two clarabel problems whose
/// data is overwritten in place.
pub struct WrenchWorkspace {
    pub(super) grasp: DMatrix<f64>,
    pub(super) problems: Vec<ConePrograms>,
}

impl Default for WrenchWorkspace {
    fn default() -> Self {
        Self::new()
    }
}

impl std::fmt::Debug for WrenchWorkspace {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("WrenchWorkspace")
            .field(
                "programs",
                &self
                    .problems
                    .iter()
                    .map(|p| (p.contacts, p.carried))
                    .collect::<Vec<_>>(),
            )
            .finish()
    }
}

impl WrenchWorkspace {
    /// An empty workspace; solvers are built on first use.
    pub fn new() -> Self {
        Self {
            grasp: DMatrix::zeros(6, 0),
            problems: Vec::new(),
        }
    }
}

/// The cached programs for `contacts` contacts and these carry bounds, built on first use. A
/// plan asks for a handful of shapes (with and without the arms' carry bounds), so each keeps
/// its solvers rather than refactorising on every switch.
pub(super) fn problems_for(
    slot: &mut Vec<ConePrograms>,
    contacts: usize,
    carried: [bool; 2],
) -> &mut ConePrograms {
    let at = match slot
        .iter()
        .position(|p| p.contacts == contacts && p.carried == carried)
    {
        Some(at) => at,
        None => {
            slot.push(ConePrograms::new(contacts, carried));
            slot.len() - 1
        }
    };
    &mut slot[at]
}

/// The load-factor and residual SOCPs for a fixed number of contacts.
///
/// Variables, both problems: `u = f / scale` (3n, contact frames `(t1, t2, n)`) and one
/// scalar (`s` or `t`). Shared cone rows: per contact the friction cone
/// `(mu u_n, u_t1, u_t2) in SOC(3)`, then per contact the force ball `(r_i, u) in SOC(4)` (`r_i`
/// its bound over the scale), then per carried hand `h` the bound on its contacts' net force
/// `(c_h, R_a u_a + R_b u_b) in SOC(4)` (world frame).
/// Load factor: minimise `-s` with `G u + s w = 0` (zero cone, 6 rows) and `s >= 0`.
/// Residual: minimise `t` with `(t, G u + w) in SOC(7)`.
pub(super) struct ConePrograms {
    contacts: usize,
    /// Which hands' carry bounds the programs hold (only with four contacts).
    carried: [bool; 2],
    /// Built on first solve, from real data, so that its equilibration fits the problem.
    load_factor: Option<DefaultSolver<f64>>,
    /// Likewise.
    residual: Option<DefaultSolver<f64>>,
    nz: Vec<f64>,
    b: Vec<f64>,
}

/// Which of the two SOCPs a matrix or vector is for.
#[derive(Clone, Copy, PartialEq)]
enum Program {
    LoadFactor,
    Residual,
}

impl ConePrograms {
    fn new(contacts: usize, carried: [bool; 2]) -> Self {
        Self {
            contacts,
            carried,
            load_factor: None,
            residual: None,
            nz: Vec::new(),
            b: Vec::new(),
        }
    }

    /// Settings of the fast pass (`refine = false`) and of the retry after a not fully solved one.
    fn settings(refine: bool) -> DefaultSettings<f64> {
        DefaultSettingsBuilder::default()
            .verbose(false)
            // Data updates need the problem structure untouched.
            .presolve_enable(false)
            .input_sparse_dropzeros(false)
            // A reused solver keeps the equilibration of the data it was built with, so its
            // answers would depend on which pair a thread met first, and plans on how the pairs
            // were shared between threads. The forces are scaled to O(1) already: without
            // equilibration an answer depends on its own data only.
            .equilibrate_enable(false)
            // Iterative refinement of the KKT solves costs a third of the time on these tiny
            // systems and rarely matters; `solve` retries with it when the fast pass stops short
            // (typically at a cone apex, f = 0, where the optimum is degenerate).
            .iterative_refinement_enable(refine)
            .build()
            .expect("clarabel accepts these settings")
    }

    /// Rows before the friction cones: the balance block.
    fn head_rows(program: Program) -> usize {
        match program {
            Program::LoadFactor => 6,
            Program::Residual => 7,
        }
    }

    fn rows(&self, program: Program) -> usize {
        Self::head_rows(program)
            + 7 * self.contacts
            + 4 * self.hands()
            + usize::from(program == Program::LoadFactor)
    }

    /// How many carry cones the programs hold.
    fn hands(&self) -> usize {
        self.carried.iter().filter(|&&c| c).count()
    }

    /// The carry cone of contact `i`'s hand, counted among the carried hands.
    fn hand_slot(&self, i: usize) -> Option<usize> {
        let h = i / 2;
        (self.contacts == 4 && self.carried[h]).then(|| usize::from(h == 1 && self.carried[0]))
    }

    /// The constraint matrix in column order; `rowval`/`colptr` are only pushed when given.
    fn fill_matrix(
        &mut self,
        program: Program,
        grasp: &DMatrix<f64>,
        ready: &Prepared,
        mut pattern: Option<(&mut Vec<usize>, &mut Vec<usize>)>,
    ) {
        let (mu, w) = (ready.mu, &ready.scaled_weight);
        let n = self.contacts;
        let head = Self::head_rows(program);
        let friction_base = head;
        let ball_base = head + 3 * n;
        let hand_base = ball_base + 4 * n;
        let slots: Vec<Option<usize>> = (0..n).map(|i| self.hand_slot(i)).collect();
        let hands = self.hands();
        self.nz.clear();
        let mut push = |nz: &mut Vec<f64>, row: usize, value: f64| {
            nz.push(value);
            if let Some((rowval, _)) = pattern.as_mut() {
                rowval.push(row);
            }
        };
        let mut colptr = Vec::new();
        for (i, slot) in slots.iter().enumerate() {
            for k in 0..3 {
                colptr.push(self.nz.len());
                let col = 3 * i + k;
                for r in 0..6 {
                    match program {
                        Program::LoadFactor => push(&mut self.nz, r, grasp[(r, col)]),
                        Program::Residual => push(&mut self.nz, r + 1, -grasp[(r, col)]),
                    }
                }
                // Friction cone rows (mu u_n, u_t1, u_t2): u_n -> row 0, u_t1 -> 1, u_t2 -> 2.
                let (row, value) = match k {
                    0 => (1, -1.0),
                    1 => (2, -1.0),
                    _ => (0, -mu),
                };
                push(&mut self.nz, friction_base + 3 * i + row, value);
                // Ball rows (r_i, u_t1, u_t2, u_n).
                push(&mut self.nz, ball_base + 4 * i + 1 + k, -1.0);
                // Carry rows (c_h, net force): this column's axis in the world frame.
                if let Some(slot) = *slot {
                    for r in 0..3 {
                        push(&mut self.nz, hand_base + 4 * slot + 1 + r, -grasp[(r, col)]);
                    }
                }
            }
        }
        colptr.push(self.nz.len());
        match program {
            Program::LoadFactor => {
                for r in 0..6 {
                    push(&mut self.nz, r, w[r]);
                }
                // s >= 0: -s + z = 0, z >= 0.
                push(&mut self.nz, hand_base + 4 * hands, -1.0);
            }
            Program::Residual => push(&mut self.nz, 0, -1.0),
        }
        colptr.push(self.nz.len());
        if let Some((_, cp)) = pattern {
            *cp = colptr;
        }
    }

    fn fill_rhs(&mut self, program: Program, ready: &Prepared) {
        let rows = self.rows(program);
        let n = self.contacts;
        let head = Self::head_rows(program);
        self.b.clear();
        self.b.resize(rows, 0.0);
        if program == Program::Residual {
            for r in 0..6 {
                self.b[1 + r] = ready.scaled_weight[r];
            }
        }
        for i in 0..n {
            self.b[head + 3 * n + 4 * i] = ready.radii[i];
        }
        let hand_base = head + 7 * n;
        for h in 0..2 {
            if let Some(slot) = self.hand_slot(2 * h) {
                let carry = ready.carry.and_then(|c| c[h]);
                self.b[hand_base + 4 * slot] = carry.expect("a carried hand has a finite bound");
            }
        }
    }

    fn cones(&self, program: Program) -> Vec<SupportedConeT<f64>> {
        let n = self.contacts;
        let mut cones = Vec::with_capacity(2 * n + 2);
        match program {
            Program::LoadFactor => cones.push(ZeroConeT(6)),
            Program::Residual => cones.push(SecondOrderConeT(7)),
        }
        cones.extend(std::iter::repeat_n(SecondOrderConeT(3), n));
        cones.extend(std::iter::repeat_n(SecondOrderConeT(4), n + self.hands()));
        if program == Program::LoadFactor {
            cones.push(NonnegativeConeT(1));
        }
        cones
    }

    /// Load the data into the program's solver (building it the first time) and solve.
    /// Returns the primal solution when clarabel reached optimality at full accuracy.
    fn solve(&mut self, program: Program, grasp: &DMatrix<f64>, ready: &Prepared) -> Option<Vec<f64>> {
        let vars = 3 * self.contacts + 1;
        let built = match program {
            Program::LoadFactor => self.load_factor.is_some(),
            Program::Residual => self.residual.is_some(),
        };
        if built {
            self.fill_matrix(program, grasp, ready, None);
            self.fill_rhs(program, ready);
            let slot = match program {
                Program::LoadFactor => self.load_factor.as_mut(),
                Program::Residual => self.residual.as_mut(),
            };
            let solver = slot.expect("built above");
            solver
                .update_A(&self.nz)
                .and_then(|()| solver.update_b(&self.b))
                .expect("the problem structure is fixed per contact count");
        } else {
            let (mut rowval, mut colptr) = (Vec::new(), Vec::new());
            self.fill_matrix(program, grasp, ready, Some((&mut rowval, &mut colptr)));
            self.fill_rhs(program, ready);
            let a = CscMatrix::new(self.rows(program), vars, colptr, rowval, self.nz.clone());
            let p = CscMatrix::zeros((vars, vars));
            let mut q = vec![0.0; vars];
            q[vars - 1] = match program {
                Program::LoadFactor => -1.0,
                Program::Residual => 1.0,
            };
            let cones = self.cones(program);
            let solver = DefaultSolver::new(&p, &q, &a, &self.b, &cones, Self::settings(false))
                .expect("the SOCP data is well formed by construction");
            let slot = match program {
                Program::LoadFactor => &mut self.load_factor,
                Program::Residual => &mut self.residual,
            };
            *slot = Some(solver);
        }
        let solver = match program {
            Program::LoadFactor => self.load_factor.as_mut(),
            Program::Residual => self.residual.as_mut(),
        }
        .expect("built above");
        solver.solve();
        if solver.solution.status != SolverStatus::Solved {
            let retry = solver
                .update_settings(Self::settings(true))
                .map(|()| solver.solve());
            solver
                .update_settings(Self::settings(false))
                .expect("switching refinement back off is a valid update");
            if retry.is_err() {
                tracing::warn!(target: LOG_TARGET, "clarabel refused the refinement setting; keeping the first pass");
            }
        }
        match solver.solution.status {
            // AlmostSolved means clarabel's reduced tolerances (5e-5), too loose for DG16M's
            // 1e-5 threshold: treat it as not converged.
            SolverStatus::Solved => Some(solver.solution.x.clone()),
            status => {
                tracing::warn!(target: LOG_TARGET, ?status, "wrench test SOCP did not converge; using safe bounds");
                None
            }
        }
    }

    /// `(s, u)`: the load factor and the scaled forces reaching it.
    pub(super) fn solve_load_factor(
        &mut self,
        grasp: &DMatrix<f64>,
        ready: &Prepared,
    ) -> Option<(f64, Vec<f64>)> {
        let mut x = self.solve(Program::LoadFactor, grasp, ready)?;
        let s = x.pop().expect("the load factor is the last variable");
        Some((s, x))
    }

    /// The scaled forces minimising the balance error.
    pub(super) fn solve_residual(&mut self, grasp: &DMatrix<f64>, ready: &Prepared) -> Option<Vec<f64>> {
        let mut x = self.solve(Program::Residual, grasp, ready)?;
        x.pop();
        Some(x)
    }
}
