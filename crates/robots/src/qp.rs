//! Dense convex quadratic programming for the retargeting loop.
//!
//! This module owns the small QP solver that the retargeting step calls once or
//! a few times per motion frame:
//!
//! ```text
//! minimise   ½ xᵀ H x + cᵀ x
//! subject to lower ≤ x ≤ upper        (entries may be ±∞: no bound)
//!            G x ≤ b                  (dense rows; a row with b = +∞ is ignored)
//! ```
//!
//! with `H` symmetric positive definite. Sizes in mind: n = 14..40 variables, up
//! to ~60 rows, bounds on every variable.
//!
//! The method is the dual active-set method of Goldfarb and Idnani (1983). It
//! starts at the unconstrained minimiser `x = -H⁻¹c`, which is dual feasible,
//! and adds violated constraints one at a time, dropping active ones whose
//! multiplier would turn negative, until the iterate is primal feasible. The
//! working matrices are `J = L⁻ᵀ Q` (with `H = L Lᵀ`) and the upper triangular
//! `R` of `L⁻¹ N = Q [R; 0]`, `N` being the active normals. Adding a
//! constraint updates them with one Householder reflection, dropping one with
//! Givens rotations; either way an iteration costs O(n²), plus the rows'
//! products with x to find the next violated constraint. A simple bound
//! enters as a unit row: its product with a vector is one entry, not a
//! length-n loop.
//!
//! Accuracy: x ends feasible to [`FEAS_TOL`] relative to the sizes involved,
//! and carries round-off of about ε times the largest iterate, which is at
//! least the free minimiser; a free minimiser far larger than the solution
//! (an H with tiny eigenvalues and a large c) costs digits accordingly.
//!
//! [`Qp`] holds the problem, [`Solver`] holds reusable workspace (no allocation
//! per solve once it has seen the sizes), [`Stats`] and [`QpError`] report.

use thiserror::Error;

/// Relative tolerance under which a constraint counts as satisfied.
///
/// A row is violated when `g·x − b > FEAS_TOL · (‖g‖₂ ‖x‖₂ + |b|) + DRIFT_TOL ·
/// ‖g‖₂ X`, a bound likewise with ‖g‖₂ = 1; X is the largest ‖x‖₂ of the
/// iterates so far. The first term bounds the size of the terms in `g·x − b`
/// (Cauchy–Schwarz), so the test is invariant to scaling a row and to scaling
/// the problem, and it sits far above the round-off of the sum (about
/// n·ε ≈ 1e-14 of it). Too tight a value lets round-off re-admit a constraint
/// that was just dropped, which can make degenerate problems cycle; 1e-10 is
/// still far below what the retargeting loop can tell apart.
pub const FEAS_TOL: f64 = 1e-10;

/// Round-off that x carries from the way it came, relative to the largest
/// iterate X (see [`FEAS_TOL`]).
///
/// The iterates start at the free minimiser, which may be far from a small
/// solution; x then holds errors of about ε·X (measured: active constraints
/// off by ≤ 2e-16 · ‖a‖ X on the tests' random problems), which relative to a
/// small x can exceed [`FEAS_TOL`]. Read as violations they would re-add
/// constraints already satisfied, and a fixed variable's second bound would
/// be "dependent and violated", i.e. reported infeasible. 1e-13 leaves a
/// margin of ~500 over that round-off; where X is about ‖x‖ (the usual case)
/// it is 1000 times below the FEAS_TOL term.
pub const DRIFT_TOL: f64 = 1e-13;

/// Relative size under which a new constraint counts as linearly dependent on
/// the active ones.
///
/// With `d = Jᵀa` for the new normal `a`, `‖d‖² = aᵀH⁻¹a`, and the part `d₂` of
/// `d` outside the span of the active normals (in the H⁻¹ metric) is what the
/// primal step uses. When `‖d₂‖ ≤ DEP_TOL · ‖d‖` the normal is taken to lie in
/// that span: the primal direction is treated as zero and the algorithm takes
/// a dual-only step that drops an active constraint (or, when no multiplier
/// can drop, reports infeasibility), instead of a huge, meaningless primal
/// step along a direction that is pure round-off.
pub const DEP_TOL: f64 = 1e-10;

/// Relative size of a Cholesky pivot (against the largest diagonal entry of H)
/// under which H is reported as not positive definite.
///
/// A pivot that small means H has a condition number beyond ~1e12, where the
/// solution has few correct digits left; the caller is meant to damp H.
pub const PIVOT_TOL: f64 = 1e-12;

/// The iteration cap is `ITER_FACTOR · (n + constraints)`, counting rows that
/// are used and finite bound sides. Each iteration either adds or drops one
/// constraint; G–I normally needs about one per active constraint at the
/// optimum, so hitting the cap means cycling or a badly conditioned problem.
pub const ITER_FACTOR: usize = 10;

/// A dense convex QP: minimise `½ xᵀ H x + cᵀ x` subject to
/// `lower ≤ x ≤ upper` and `G x ≤ b`.
///
/// Shapes: `H` is n×n row-major, `c`, `lower`, `upper` have length n, `G` is
/// m×n row-major and `b` has length m. Buffers are kept across
/// [`reset`](Qp::reset), so refilling a problem of the same size does not
/// allocate (rows reuse their capacity as well).
#[derive(Debug, Clone)]
pub struct Qp {
    n: usize,
    h: Vec<f64>,
    c: Vec<f64>,
    lower: Vec<f64>,
    upper: Vec<f64>,
    g: Vec<f64>,
    b: Vec<f64>,
}

impl Qp {
    /// An n-variable problem with `H = 0`, `c = 0`, no bounds (±∞) and no rows.
    /// `H` must be filled (see [`h_mut`](Qp::h_mut)) before solving.
    pub fn new(n: usize) -> Qp {
        let mut qp = Qp {
            n: 0,
            h: Vec::new(),
            c: Vec::new(),
            lower: Vec::new(),
            upper: Vec::new(),
            g: Vec::new(),
            b: Vec::new(),
        };
        qp.reset(n);
        qp
    }

    /// Back to the state of [`Qp::new`]`(n)`, reusing the buffers: nothing is
    /// reallocated when n is not larger than before and the rows pushed next
    /// are not more than before.
    pub fn reset(&mut self, n: usize) {
        self.n = n;
        self.h.clear();
        self.h.resize(n * n, 0.0);
        self.c.clear();
        self.c.resize(n, 0.0);
        self.lower.clear();
        self.lower.resize(n, f64::NEG_INFINITY);
        self.upper.clear();
        self.upper.resize(n, f64::INFINITY);
        self.g.clear();
        self.b.clear();
    }

    /// Number of variables n.
    pub fn n(&self) -> usize {
        self.n
    }

    /// Number of general rows m pushed so far (bounds are not rows).
    pub fn rows(&self) -> usize {
        self.b.len()
    }

    /// H, n×n row-major (`h[i * n + j]`). Fill it fully and symmetrically; the
    /// solver factors the lower triangle and checks every entry is finite.
    pub fn h_mut(&mut self) -> &mut [f64] {
        &mut self.h
    }

    /// H, n×n row-major.
    pub fn h(&self) -> &[f64] {
        &self.h
    }

    /// The linear term c, length n.
    pub fn c_mut(&mut self) -> &mut [f64] {
        &mut self.c
    }

    /// The linear term c, length n.
    pub fn c(&self) -> &[f64] {
        &self.c
    }

    /// Sets `lower ≤ x[i] ≤ upper`; use `f64::NEG_INFINITY` / `f64::INFINITY`
    /// for a missing side and `lower == upper` to fix the variable. Whether
    /// `lower ≤ upper` is checked by [`Solver::solve`], which reports
    /// [`QpError::Infeasible`] otherwise.
    ///
    /// # Panics
    /// If `i >= n`.
    pub fn set_bounds(&mut self, i: usize, lower: f64, upper: f64) {
        self.lower[i] = lower;
        self.upper[i] = upper;
    }

    /// Lower bounds, length n (−∞ where none).
    pub fn lower(&self) -> &[f64] {
        &self.lower
    }

    /// Upper bounds, length n (+∞ where none).
    pub fn upper(&self) -> &[f64] {
        &self.upper
    }

    /// Adds the row constraint `row · x ≤ bound`. A row with `bound = +∞` is
    /// kept (so row indices stay stable) but ignored by the solver.
    ///
    /// # Panics
    /// If `row.len() != n`.
    pub fn push_row(&mut self, row: &[f64], bound: f64) {
        assert_eq!(
            row.len(),
            self.n,
            "QP row has length {} but n = {}",
            row.len(),
            self.n
        );
        self.g.extend_from_slice(row);
        self.b.push(bound);
    }

    /// G, m×n row-major: row r is `g()[r * n..(r + 1) * n]`.
    pub fn g(&self) -> &[f64] {
        &self.g
    }

    /// The row bounds b, length m.
    pub fn b(&self) -> &[f64] {
        &self.b
    }

    fn row(&self, r: usize) -> &[f64] {
        &self.g[r * self.n..(r + 1) * self.n]
    }
}

/// Why a solve failed. The solver's previous solution (see [`Solver::x`]) is
/// left as it was.
#[derive(Debug, Error)]
pub enum QpError {
    /// The Cholesky factorisation of H met a pivot (the Schur complement's
    /// diagonal entry, before its square root) that is not positive, or below
    /// [`PIVOT_TOL`] times the largest diagonal entry of H. `pivot` is the
    /// 0-based variable index.
    #[error("H is not positive definite: Cholesky pivot {pivot} is {value:e}")]
    NotPositiveDefinite {
        /// 0-based index of the failing pivot.
        pivot: usize,
        /// Value of the pivot before its square root.
        value: f64,
    },
    /// No x satisfies the constraints. `constraint` names the one that could
    /// not be added to the active set (or is contradictory by itself): e.g.
    /// `"row 7"`, `"bound 3 (lower 0.5 > upper 0.1)"`.
    #[error("QP is infeasible: {constraint}")]
    Infeasible {
        /// Which constraint, as described above.
        constraint: String,
    },
    /// The iteration cap ([`ITER_FACTOR`] · (n + constraints), or the one set
    /// by [`Solver::set_iteration_limit`]) was reached.
    #[error("QP solver stopped after {iterations} iterations")]
    IterationLimit {
        /// Iterations done.
        iterations: usize,
    },
    /// H, c, G or b holds a NaN or an infinity (infinity is only allowed in
    /// the bounds and as `b = +∞`), or a bound is NaN. `what` says where, e.g.
    /// `"c[3]"`.
    #[error("QP data is not finite: {what}")]
    NonFinite {
        /// Which entry, e.g. `"H[2, 5]"`, `"c[3]"`, `"G[7, 1]"`, `"b[7]"`.
        what: String,
    },
}

/// What a successful solve did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Stats {
    /// Add and drop steps taken; 0 when the unconstrained minimiser is feasible.
    pub iterations: usize,
    /// How many of those steps dropped a constraint.
    pub drops: usize,
    /// Rows in the final active set.
    pub active_rows: usize,
    /// Bound sides in the final active set.
    pub active_bounds: usize,
    /// `½ xᵀ H x + cᵀ x` at the solution.
    pub objective: f64,
}

/// Lagrange multipliers of the last successful solve, in the sign convention
/// `H x + c + Gᵀ rows + bounds = 0`.
#[derive(Debug, Clone, Copy)]
pub struct Multipliers<'a> {
    /// One per row of G, length m: `≥ 0`, and 0 for inactive or ignored rows.
    pub rows: &'a [f64],
    /// One per variable, length n: `> 0` when the upper bound holds the
    /// variable, `< 0` when the lower bound does, 0 otherwise.
    pub bounds: &'a [f64],
}

/// A constraint in `a · x ≤ β` form, indexed as: `0..m` rows, `m..m+n` lower
/// bounds (`a = −e_i`, `β = −lower_i`), `m+n..m+2n` upper bounds (`a = e_i`,
/// `β = upper_i`).
#[derive(Clone, Copy, Debug, PartialEq)]
enum Con {
    Row(usize),
    Lower(usize),
    Upper(usize),
}

impl Con {
    fn id(self, m: usize, n: usize) -> usize {
        match self {
            Con::Row(r) => r,
            Con::Lower(i) => m + i,
            Con::Upper(i) => m + n + i,
        }
    }

    fn describe(self) -> String {
        match self {
            Con::Row(r) => format!("row {r}"),
            Con::Lower(i) => format!("bound {i} (lower)"),
            Con::Upper(i) => format!("bound {i} (upper)"),
        }
    }
}

/// Reusable Goldfarb–Idnani workspace. Buffers grow to the largest sizes seen
/// and are reused, so [`solve`](Solver::solve) does not allocate once it has
/// seen a problem of the same size (only an error's message allocates).
#[derive(Debug, Clone, Default)]
pub struct Solver {
    n: usize,
    m: usize,
    /// Cholesky factor of H, lower triangle, n×n row-major.
    l: Vec<f64>,
    /// Jᵀ, n×n row-major: row j is column j of J. Columns `0..q` of J span the
    /// active normals, columns `q..n` their H-orthogonal complement.
    jt: Vec<f64>,
    /// R, upper triangular q×q, stored column-major with stride n: entry
    /// (i, j) at `r[j * n + i]`.
    r: Vec<f64>,
    /// 1 / R[j][j]: the back substitution multiplies instead of dividing
    /// (divisions on its dependency chain dominated its cost).
    rinv: Vec<f64>,
    /// Current iterate.
    xk: Vec<f64>,
    /// Largest ‖x‖₂ of this solve (see [`DRIFT_TOL`]).
    x_scale: f64,
    /// `Jᵀ a` for the constraint being added (rotated in place when added).
    d: Vec<f64>,
    /// Primal step direction.
    z: Vec<f64>,
    /// Change of the active multipliers per unit step (`R⁻¹ d₁`).
    rv: Vec<f64>,
    /// Multipliers of the active constraints, in `act` order.
    u: Vec<f64>,
    /// Active constraints, `q` of them.
    act: Vec<Con>,
    q: usize,
    /// Per constraint id: is it active?
    active: Vec<bool>,
    /// Row indices that take part (finite bound, nonzero row).
    live_rows: Vec<usize>,
    /// Constraints the last full scan found violated (see `next_violated`).
    candidates: Vec<Con>,
    /// ‖g_r‖₂ of each row.
    norm2: Vec<f64>,
    /// Results of the last successful solve.
    x_out: Vec<f64>,
    rows_out: Vec<f64>,
    bounds_out: Vec<f64>,
    iteration_limit: Option<usize>,
}

impl Solver {
    /// An empty solver; buffers are sized on the first solve.
    pub fn new() -> Solver {
        Solver::default()
    }

    /// Overrides the iteration cap (`None`: the default
    /// `ITER_FACTOR · (n + constraints)`).
    pub fn set_iteration_limit(&mut self, limit: Option<usize>) {
        self.iteration_limit = limit;
    }

    /// Solution x (length n) of the last successful solve; empty before one.
    pub fn x(&self) -> &[f64] {
        &self.x_out
    }

    /// Lagrange multipliers of the last successful solve.
    pub fn multipliers(&self) -> Multipliers<'_> {
        Multipliers {
            rows: &self.rows_out,
            bounds: &self.bounds_out,
        }
    }

    /// Solves `qp`. On success the solution is in [`x`](Solver::x) and the
    /// multipliers in [`multipliers`](Solver::multipliers).
    ///
    /// # Errors
    /// [`QpError::NonFinite`] for NaN/∞ data, [`QpError::NotPositiveDefinite`]
    /// when H fails to factor, [`QpError::Infeasible`] when no x satisfies the
    /// constraints (including a bound with lower > upper and a zero row with
    /// b < 0), [`QpError::IterationLimit`] when the cap is hit.
    pub fn solve(&mut self, qp: &Qp) -> Result<Stats, QpError> {
        self.prepare(qp.n, qp.rows());
        self.check(qp)?;
        self.factor(qp)?;
        self.unconstrained_minimum(qp);
        let limit = self
            .iteration_limit
            .unwrap_or_else(|| ITER_FACTOR * (self.n + self.constraint_count(qp)));
        let mut stats = Stats {
            iterations: 0,
            drops: 0,
            active_rows: 0,
            active_bounds: 0,
            objective: 0.0,
        };
        while let Some(p) = self.next_violated(qp) {
            self.enforce(qp, p, limit, &mut stats)?;
        }
        self.publish(qp, &mut stats);
        Ok(stats)
    }

    /// Sizes the workspace for n variables and m rows, reusing capacity.
    fn prepare(&mut self, n: usize, m: usize) {
        self.n = n;
        self.m = m;
        // Not cleared: every entry of these is written before it is read.
        for v in [&mut self.l, &mut self.jt, &mut self.r] {
            v.resize(n * n, 0.0);
        }
        for v in [
            &mut self.xk,
            &mut self.d,
            &mut self.z,
            &mut self.rv,
            &mut self.u,
            &mut self.rinv,
        ] {
            v.clear();
            v.resize(n, 0.0);
        }
        self.norm2.clear();
        self.norm2.resize(m, 0.0);
        self.act.clear();
        self.act.resize(n, Con::Row(0));
        self.q = 0;
        self.x_scale = 0.0;
        self.active.clear();
        self.active.resize(m + 2 * n, false);
        self.live_rows.clear();
        self.candidates.clear();
        self.candidates.reserve(m + 2 * n);
    }

    /// Rejects non-finite data and contradictory single constraints; records
    /// row norms and which rows take part.
    fn check(&mut self, qp: &Qp) -> Result<(), QpError> {
        let n = self.n;
        if !all_finite(&qp.h) {
            let k = qp.h.iter().position(|v| !v.is_finite()).unwrap_or(0);
            return Err(non_finite(format!("H[{}, {}]", k / n, k % n)));
        }
        if !all_finite(&qp.c) {
            let i = qp.c.iter().position(|v| !v.is_finite()).unwrap_or(0);
            return Err(non_finite(format!("c[{i}]")));
        }
        for i in 0..n {
            check_bound(i, qp.lower[i], qp.upper[i])?;
        }
        for r in 0..self.m {
            let row = qp.row(r);
            // One pass gives the norm and, through it, finiteness: a NaN or
            // ±∞ entry makes ‖g‖² non-finite (so can overflow, told apart below).
            let norm2 = dot(row, row);
            if !norm2.is_finite() {
                return Err(match row.iter().position(|v| !v.is_finite()) {
                    Some(j) => non_finite(format!("G[{r}, {j}]")),
                    None => non_finite(format!("G row {r} (norm overflows)")),
                });
            }
            let b = qp.b[r];
            if b.is_nan() {
                return Err(non_finite(format!("b[{r}]")));
            }
            if b == f64::INFINITY {
                continue;
            }
            if b == f64::NEG_INFINITY {
                return Err(infeasible(format!("row {r} (bound is -inf)")));
            }
            if norm2 == 0.0 {
                // 0·x ≤ b holds for every x or for none.
                if b < 0.0 {
                    return Err(infeasible(format!("row {r} (zero row with bound {b} < 0)")));
                }
                continue;
            }
            self.norm2[r] = norm2.sqrt();
            self.live_rows.push(r);
        }
        Ok(())
    }

    fn constraint_count(&self, qp: &Qp) -> usize {
        let finite = |v: &&f64| v.is_finite();
        self.live_rows.len()
            + qp.lower.iter().filter(finite).count()
            + qp.upper.iter().filter(finite).count()
    }

    /// H = L Lᵀ, then Jᵀ = L⁻¹ (so J = L⁻ᵀ and J Jᵀ = H⁻¹: the start with no
    /// active constraint, Q = I).
    fn factor(&mut self, qp: &Qp) -> Result<(), QpError> {
        let n = self.n;
        let hmax = (0..n).map(|i| qp.h[i * n + i]).fold(0.0, f64::max);
        let floor = PIVOT_TOL * hmax;
        for j in 0..n {
            let lj = &self.l[j * n..j * n + j];
            let pivot = qp.h[j * n + j] - dot(lj, lj);
            // A NaN pivot (overflow in H) fails too.
            if pivot.is_nan() || pivot <= floor {
                return Err(QpError::NotPositiveDefinite {
                    pivot: j,
                    value: pivot,
                });
            }
            let ljj = pivot.sqrt();
            let inv = 1.0 / ljj;
            self.l[j * n + j] = ljj;
            // Column j below the diagonal: L[i][j] = (H[i][j] − L[i][..j]·L[j][..j]) / L[j][j].
            for i in j + 1..n {
                let (above, below) = self.l.split_at_mut(i * n);
                let s = dot(&below[..j], &above[j * n..j * n + j]);
                below[j] = (qp.h[i * n + j] - s) * inv;
            }
        }
        self.invert_l();
        Ok(())
    }

    /// Jᵀ = L⁻¹, row by row: row i = (e_i − Σ_{k<i} L[i][k] · row k) / L[i][i].
    fn invert_l(&mut self) {
        let n = self.n;
        for i in 0..n {
            let (done, rest) = self.jt.split_at_mut(i * n);
            let xi = &mut rest[..n];
            xi.fill(0.0);
            let li = &self.l[i * n..i * n + n];
            // Rows k < i of L⁻¹ are zero past column k, so their first i
            // entries are all that matter.
            sub_rows(&mut xi[..i], done, n, &li[..i]);
            xi[i] = 1.0;
            let inv = 1.0 / li[i];
            xi[..i + 1].iter_mut().for_each(|v| *v *= inv);
        }
    }

    /// x = −H⁻¹ c = −Jt ᵀ (Jt c), using that Jt = L⁻¹ is lower triangular.
    fn unconstrained_minimum(&mut self, qp: &Qp) {
        let n = self.n;
        let w = &mut self.rv;
        for (i, wi) in w.iter_mut().enumerate() {
            *wi = dot(&self.jt[i * n..i * n + i + 1], &qp.c[..i + 1]);
        }
        self.xk.fill(0.0);
        sub_rows(&mut self.xk, &self.jt, n, w);
    }

    /// The next constraint to enforce, or None when x is feasible to the
    /// tolerance ([`FEAS_TOL`], [`DRIFT_TOL`]).
    ///
    /// Any violated constraint keeps G–I correct; the most violated one per
    /// unit normal (the farthest hyperplane) usually needs the fewest steps.
    /// A full pass over the rows costs m·n, as much as the rest of an
    /// iteration, so the choice is made among the constraints that the last
    /// full pass found violated, re-evaluated at the current x, and a new full
    /// pass is made only when none of them is violated any more. That pass is
    /// also what ends the solve, so no violated constraint is missed.
    fn next_violated(&mut self, qp: &Qp) -> Option<Con> {
        let unit = self.tolerance_unit();
        let mut best: Option<(f64, Con)> = None;
        let mut keep = 0;
        for k in 0..self.candidates.len() {
            let con = self.candidates[k];
            if let Some(score) = self.excess(qp, con, unit) {
                self.candidates[keep] = con;
                keep += 1;
                best = better(best, score, con);
            }
        }
        self.candidates.truncate(keep);
        if best.is_none() {
            best = self.full_scan(qp, unit);
        }
        best.map(|(_, con)| con)
    }

    /// Puts every inactive violated constraint in `candidates` and returns
    /// the most violated. Written out per kind of constraint (rather than
    /// through [`excess`](Solver::excess)) because this is the inner loop.
    fn full_scan(&mut self, qp: &Qp, unit: f64) -> Option<(f64, Con)> {
        let Solver {
            xk: x,
            active,
            live_rows,
            norm2,
            candidates,
            m,
            n,
            ..
        } = self;
        candidates.clear();
        let mut best = None;
        let mut found = |score: f64, con: Con| {
            candidates.push(con);
            best = better(best, score, con);
        };
        for &r in live_rows.iter() {
            let b = qp.b[r];
            let v = dot(qp.row(r), x) - b;
            if v > norm2[r] * unit + FEAS_TOL * b.abs() && !active[r] {
                found(v / norm2[r], Con::Row(r));
            }
        }
        for (i, &xi) in x.iter().enumerate() {
            let (lo, up) = (qp.lower[i], qp.upper[i]);
            if lo - xi > unit + FEAS_TOL * lo.abs() && !active[*m + i] {
                found(lo - xi, Con::Lower(i));
            }
            if xi - up > unit + FEAS_TOL * up.abs() && !active[*m + *n + i] {
                found(xi - up, Con::Upper(i));
            }
        }
        best
    }

    /// The feasibility tolerance per unit norm of a constraint's normal at
    /// the current x, `FEAS_TOL · ‖x‖₂ + DRIFT_TOL · X` (see [`FEAS_TOL`] and
    /// [`DRIFT_TOL`]); updates X, the largest ‖x‖₂ seen. The same for bounds
    /// as for rows: x_i is updated with all of x.
    fn tolerance_unit(&mut self) -> f64 {
        let norm = dot(&self.xk, &self.xk).sqrt();
        self.x_scale = self.x_scale.max(norm);
        FEAS_TOL * norm + DRIFT_TOL * self.x_scale
    }

    /// The violation per unit normal when `con` is inactive and violated
    /// beyond the tolerance (`unit` per unit normal, plus `FEAS_TOL · |β|`),
    /// else None. Infinite bounds are never violated.
    #[inline]
    fn excess(&self, qp: &Qp, con: Con, unit: f64) -> Option<f64> {
        if self.active[con.id(self.m, self.n)] {
            return None;
        }
        let (v, tol, norm) = match con {
            Con::Row(r) => {
                let b = qp.b[r];
                let norm = self.norm2[r];
                (
                    dot(qp.row(r), &self.xk) - b,
                    norm * unit + FEAS_TOL * b.abs(),
                    norm,
                )
            }
            Con::Lower(i) => {
                let lo = qp.lower[i];
                (lo - self.xk[i], unit + FEAS_TOL * lo.abs(), 1.0)
            }
            Con::Upper(i) => {
                let up = qp.upper[i];
                (self.xk[i] - up, unit + FEAS_TOL * up.abs(), 1.0)
            }
        };
        (v > tol).then(|| v / norm)
    }

    /// `a · x − β` for a constraint: positive when violated.
    fn violation(&self, qp: &Qp, con: Con) -> f64 {
        match con {
            Con::Row(r) => dot(qp.row(r), &self.xk) - qp.b[r],
            Con::Lower(i) => qp.lower[i] - self.xk[i],
            Con::Upper(i) => self.xk[i] - qp.upper[i],
        }
    }

    /// d = Jᵀ a. For a bound, a = ±e_i and d is ± column i of Jᵀ: n reads.
    fn compute_d(&mut self, qp: &Qp, con: Con) {
        let n = self.n;
        match con {
            Con::Row(r) => {
                let row = qp.row(r);
                for (dj, jrow) in self.d.iter_mut().zip(self.jt.chunks_exact(n)) {
                    *dj = dot(jrow, row);
                }
            }
            Con::Lower(i) => self
                .d
                .iter_mut()
                .enumerate()
                .for_each(|(j, dj)| *dj = -self.jt[j * n + i]),
            Con::Upper(i) => self
                .d
                .iter_mut()
                .enumerate()
                .for_each(|(j, dj)| *dj = self.jt[j * n + i]),
        }
    }

    /// Brings constraint `p` into the active set: repeated steps along the
    /// primal direction z = −J₂ d₂ and dual direction r = R⁻¹ d₁, each ending
    /// either with `p` added (full step) or with an active constraint dropped
    /// because its multiplier reached zero (partial step).
    fn enforce(&mut self, qp: &Qp, p: Con, limit: usize, stats: &mut Stats) -> Result<(), QpError> {
        let mut u_p = 0.0;
        loop {
            if stats.iterations >= limit {
                return Err(QpError::IterationLimit {
                    iterations: stats.iterations,
                });
            }
            stats.iterations += 1;
            let q = self.q;
            self.compute_d(qp, p);
            let d2: f64 = dot(&self.d[q..], &self.d[q..]);
            let dall = d2 + dot(&self.d[..q], &self.d[..q]);
            let dependent = d2 <= DEP_TOL * DEP_TOL * dall;
            self.dual_direction();
            // Partial step: the first active multiplier to reach zero.
            let (t1, k) = self.blocking_multiplier();
            // Full step: makes a·x = β. After a partial step the violation is
            // still positive in exact arithmetic; clamp round-off.
            let t2 = if dependent {
                f64::INFINITY
            } else {
                self.violation(qp, p).max(0.0) / d2
            };
            if t1.is_infinite() && t2.is_infinite() {
                return Err(infeasible(p.describe()));
            }
            let t = t1.min(t2);
            if !dependent {
                self.primal_direction();
                axpy(t, &self.z, &mut self.xk);
            }
            for (uj, rj) in self.u[..q].iter_mut().zip(&self.rv[..q]) {
                *uj = (*uj - t * rj).max(0.0);
            }
            u_p += t;
            if t2 <= t1 {
                self.add(p, u_p, d2);
                return Ok(());
            }
            self.drop_active(k);
            stats.drops += 1;
        }
    }

    /// z = −J₂ d₂ = −Σ_{j≥q} d_j · (row j of Jᵀ).
    fn primal_direction(&mut self) {
        let n = self.n;
        self.z.fill(0.0);
        sub_rows(&mut self.z, &self.jt[self.q * n..], n, &self.d[self.q..]);
    }

    /// rv = R⁻¹ d₁ by back substitution over the columns of R.
    fn dual_direction(&mut self) {
        let (n, q) = (self.n, self.q);
        self.rv[..q].copy_from_slice(&self.d[..q]);
        for k in (0..q).rev() {
            let col = &self.r[k * n..k * n + k + 1];
            self.rv[k] *= self.rinv[k];
            let rk = self.rv[k];
            axpy(-rk, &col[..k], &mut self.rv[..k]);
        }
    }

    /// min over active j with rv_j > 0 of u_j / rv_j, and its position.
    /// Candidates are compared as u_j·r_best < u_best·r_j (both r > 0), so
    /// that only the winner costs a division.
    fn blocking_multiplier(&self) -> (f64, usize) {
        let (mut best_u, mut best_r, mut best_k) = (1.0, 0.0, 0);
        for (j, (&uj, &rj)) in self.u[..self.q].iter().zip(&self.rv[..self.q]).enumerate() {
            if rj > 0.0 && uj * best_r < best_u * rj {
                (best_u, best_r, best_k) = (uj, rj, j);
            }
        }
        if best_r > 0.0 {
            (best_u / best_r, best_k)
        } else {
            (f64::INFINITY, 0)
        }
    }

    /// Appends `p` to the active set. An orthogonal P with P d₂ = β e₁ turns
    /// J₂ into J₂ P, so that columns q+1.. of J are orthogonal to the new normal
    /// and (d₁, β) becomes column q of R.
    ///
    /// P is one Householder reflection I − 2vvᵀ/vᵀv (v = d₂ − β e₁), not the
    /// chain of n−q−1 Givens rotations of the textbook update: J₂ v, which the
    /// reflection needs, is −z − β·(column q of J) with the z of the step just
    /// taken, so the update is a single rank-1 change of J₂, n(n−q)
    /// multiply-adds instead of ~6n(n−q) flops plus n−q square roots. Both are
    /// orthogonal, hence equally stable. `d2` is ‖d₂‖², `z` must be −J₂d₂.
    fn add(&mut self, p: Con, u_p: f64, d2: f64) {
        let (n, q) = (self.n, self.q);
        let norm = d2.sqrt();
        let dq = self.d[q];
        // β takes the sign opposite to d_q so that v_q = d_q − β does not cancel.
        let beta = if dq >= 0.0 { -norm } else { norm };
        self.d[q] = dq - beta;
        let vtv = 2.0 * norm * (norm + dq.abs());
        // w = J₂ v, kept in z.
        let (jq, z) = (&self.jt[q * n..q * n + n], &mut self.z);
        z.iter_mut()
            .zip(jq)
            .for_each(|(zi, ji)| *zi = -*zi - beta * ji);
        for j in q..n {
            let f = -2.0 * self.d[j] / vtv;
            axpy(f, &self.z, &mut self.jt[j * n..j * n + n]);
        }
        self.d[q] = beta;
        self.r[q * n..q * n + q + 1].copy_from_slice(&self.d[..q + 1]);
        self.rinv[q] = 1.0 / beta;
        self.act[q] = p;
        self.u[q] = u_p;
        self.active[p.id(self.m, n)] = true;
        self.q = q + 1;
    }

    /// Removes the active constraint at position k: its column leaves R, which
    /// becomes upper Hessenberg from column k on; rotations of rows (k, k+1),
    /// (k+1, k+2), … restore the triangle and are applied to the same columns
    /// of J so that L⁻¹ N = Q R still holds.
    fn drop_active(&mut self, k: usize) {
        let (n, q) = (self.n, self.q);
        self.active[self.act[k].id(self.m, n)] = false;
        for j in k..q - 1 {
            self.r.copy_within((j + 1) * n..(j + 1) * n + j + 2, j * n);
            self.act[j] = self.act[j + 1];
            self.u[j] = self.u[j + 1];
        }
        for j in k..q - 1 {
            let (a, b) = (self.r[j * n + j], self.r[j * n + j + 1]);
            self.r[j * n + j + 1] = 0.0;
            if b == 0.0 {
                continue;
            }
            // sqrt rather than hypot: R's entries are O(‖a‖ / √λmin(H)), far
            // from overflow, and hypot is several times slower.
            let h = (a * a + b * b).sqrt();
            let (c, s) = (a / h, b / h);
            self.r[j * n + j] = h;
            for col in j + 1..q - 1 {
                let (x, y) = (self.r[col * n + j], self.r[col * n + j + 1]);
                self.r[col * n + j] = c * x + s * y;
                self.r[col * n + j + 1] = c * y - s * x;
            }
            let (top, bottom) = self.jt.split_at_mut((j + 1) * n);
            rotate(&mut top[j * n..], &mut bottom[..n], c, s);
        }
        for j in k..q - 1 {
            self.rinv[j] = 1.0 / self.r[j * n + j];
        }
        self.q = q - 1;
    }

    /// Copies x and the multipliers out and fills in the statistics.
    fn publish(&mut self, qp: &Qp, stats: &mut Stats) {
        let (n, m) = (self.n, self.m);
        self.x_out.clear();
        self.x_out.extend_from_slice(&self.xk);
        self.rows_out.clear();
        self.rows_out.resize(m, 0.0);
        self.bounds_out.clear();
        self.bounds_out.resize(n, 0.0);
        for (&con, &u) in self.act[..self.q].iter().zip(&self.u[..self.q]) {
            match con {
                Con::Row(r) => {
                    self.rows_out[r] = u;
                    stats.active_rows += 1;
                }
                Con::Lower(i) => {
                    self.bounds_out[i] -= u;
                    stats.active_bounds += 1;
                }
                Con::Upper(i) => {
                    self.bounds_out[i] += u;
                    stats.active_bounds += 1;
                }
            }
        }
        stats.objective = objective(qp, &self.xk);
    }
}

/// Keeps the higher-scoring of `best` and (score, con); ties keep `best`,
/// so the lowest index wins.
fn better(best: Option<(f64, Con)>, score: f64, con: Con) -> Option<(f64, Con)> {
    match best {
        Some((s, _)) if s >= score => best,
        _ => Some((score, con)),
    }
}

/// ½ xᵀ H x + cᵀ x from the lower triangle of H.
fn objective(qp: &Qp, x: &[f64]) -> f64 {
    let n = qp.n;
    let mut quad = 0.0;
    for i in 0..n {
        let row = &qp.h[i * n..i * n + i];
        quad += x[i] * (0.5 * qp.h[i * n + i] * x[i] + dot(row, &x[..i]));
    }
    quad + dot(&qp.c, x)
}

fn check_bound(i: usize, lo: f64, up: f64) -> Result<(), QpError> {
    if lo.is_nan() {
        return Err(non_finite(format!("lower[{i}]")));
    }
    if up.is_nan() {
        return Err(non_finite(format!("upper[{i}]")));
    }
    if lo > up {
        return Err(infeasible(format!("bound {i} (lower {lo} > upper {up})")));
    }
    if lo == f64::INFINITY || up == f64::NEG_INFINITY {
        return Err(infeasible(format!("bound {i} (lower {lo}, upper {up})")));
    }
    Ok(())
}

fn non_finite(what: String) -> QpError {
    QpError::NonFinite { what }
}

fn infeasible(constraint: String) -> QpError {
    QpError::Infeasible { constraint }
}

/// Dot product with eight accumulators, so that the compiler can vectorise
/// it and the additions do not wait on each other (a single running sum fixes
/// the order of additions and makes a length-26 product latency-bound).
fn dot(a: &[f64], b: &[f64]) -> f64 {
    let len = a.len().min(b.len());
    let (a, b) = (&a[..len], &b[..len]);
    let mut acc = [0.0; 8];
    let (ac, bc) = (a.chunks_exact(8), b.chunks_exact(8));
    let (ar, br) = (ac.remainder(), bc.remainder());
    for (x, y) in ac.zip(bc) {
        for k in 0..8 {
            acc[k] += x[k] * y[k];
        }
    }
    for (k, (x, y)) in ar.iter().zip(br).enumerate() {
        acc[k] += x * y;
    }
    ((acc[0] + acc[4]) + (acc[1] + acc[5])) + ((acc[2] + acc[6]) + (acc[3] + acc[7]))
}

/// Whether every entry is finite: `v · 0` is 0 for finite v and NaN for NaN
/// or ±∞, and the sum of those is NaN exactly when one is (no overflow).
fn all_finite(a: &[f64]) -> bool {
    let mut acc = [0.0; 8];
    let chunks = a.chunks_exact(8);
    let tail: f64 = chunks.remainder().iter().map(|v| v * 0.0).sum();
    for x in chunks {
        for k in 0..8 {
            acc[k] += x[k] * 0.0;
        }
    }
    (acc.iter().sum::<f64>() + tail).is_finite()
}

/// y += alpha · x.
fn axpy(alpha: f64, x: &[f64], y: &mut [f64]) {
    for (yi, xi) in y.iter_mut().zip(x) {
        *yi += alpha * xi;
    }
}

/// y −= Σ_k coef[k] · row k, row k being `mat[k * stride..][..y.len()]`.
/// Four rows a pass, so y is loaded and stored once per four rows rather
/// than once per row as a chain of axpys would.
fn sub_rows(y: &mut [f64], mat: &[f64], stride: usize, coef: &[f64]) {
    let len = y.len();
    let row = |k: usize| &mat[k * stride..k * stride + len];
    let blocks = coef.len() / 4 * 4;
    for k in (0..blocks).step_by(4) {
        let (c0, c1, c2, c3) = (coef[k], coef[k + 1], coef[k + 2], coef[k + 3]);
        let rows = row(k)
            .iter()
            .zip(row(k + 1))
            .zip(row(k + 2))
            .zip(row(k + 3));
        for (yi, (((a, b), c), d)) in y.iter_mut().zip(rows) {
            *yi -= (c0 * a + c1 * b) + (c2 * c + c3 * d);
        }
    }
    for (k, &c) in coef.iter().enumerate().skip(blocks) {
        axpy(-c, row(k), y);
    }
}

/// (x, y) ← (c x + s y, c y − s x) over the first n entries (rows of Jᵀ,
/// i.e. columns of J).
fn rotate(x: &mut [f64], y: &mut [f64], c: f64, s: f64) {
    for (xi, yi) in x.iter_mut().zip(y.iter_mut()) {
        let (a, b) = (*xi, *yi);
        *xi = c * a + s * b;
        *yi = c * b - s * a;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const INF: f64 = f64::INFINITY;

    /// splitmix64: a tiny seeded generator, enough for test data.
    struct Rng(u64);

    impl Rng {
        fn next_u64(&mut self) -> u64 {
            self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
            let mut z = self.0;
            z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            z ^ (z >> 31)
        }
        /// Uniform in [0, 1).
        fn unit(&mut self) -> f64 {
            (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
        }
        fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
            lo + (hi - lo) * self.unit()
        }
        /// Uniform integer in lo..=hi.
        fn int(&mut self, lo: usize, hi: usize) -> usize {
            lo + (self.next_u64() % (hi - lo + 1) as u64) as usize
        }
        /// Roughly standard normal (sum of 4 uniforms, rescaled).
        fn normal(&mut self) -> f64 {
            (0..4)
                .map(|_| self.unit())
                .sum::<f64>()
                .mul_add(3f64.sqrt(), -2.0 * 3f64.sqrt())
        }
    }

    /// H = AᵀA + δI with A k×n, k random (so AᵀA may be singular).
    fn fill_spd(qp: &mut Qp, rng: &mut Rng, delta: f64) {
        let n = qp.n();
        let k = rng.int(1, n.max(1));
        let a: Vec<f64> = (0..k * n).map(|_| rng.normal()).collect();
        let h = qp.h_mut();
        for i in 0..n {
            for j in 0..n {
                let aij: f64 = (0..k).map(|r| a[r * n + i] * a[r * n + j]).sum();
                h[i * n + j] = aij + if i == j { delta } else { 0.0 };
            }
        }
    }

    fn h_times(qp: &Qp, x: &[f64]) -> Vec<f64> {
        let n = qp.n();
        (0..n)
            .map(|i| dot(&qp.h()[i * n..(i + 1) * n], x))
            .collect()
    }

    /// A random problem feasible by construction (a point `xf` satisfies every
    /// constraint), whose unconstrained minimiser lies outside, with some
    /// infinite bounds, fixed variables, rows through `xf` (degenerate),
    /// duplicated and rescaled rows, ignored (+∞) rows, and rows that are
    /// positive combinations of two earlier ones but tighter than the two
    /// imply (violated where both are active, and linearly dependent on them).
    fn random_problem(rng: &mut Rng, n: usize, m: usize) -> Qp {
        let mut qp = Qp::new(n);
        let delta = 10f64.powf(rng.uniform(-3.0, 0.0));
        fill_spd(&mut qp, rng, delta);
        let xf: Vec<f64> = (0..n).map(|_| rng.uniform(-1.0, 1.0)).collect();
        let xt: Vec<f64> = (0..n).map(|_| rng.uniform(-3.0, 3.0)).collect();
        let c: Vec<f64> = h_times(&qp, &xt)
            .iter()
            .map(|v| -v + 0.1 * rng.normal())
            .collect();
        qp.c_mut().copy_from_slice(&c);
        for (i, &xi) in xf.iter().enumerate() {
            if rng.unit() < 0.04 {
                qp.set_bounds(i, xi, xi);
                continue;
            }
            let lo = if rng.unit() < 0.3 {
                -INF
            } else {
                xi - rng.uniform(0.0, 1.5)
            };
            let up = if rng.unit() < 0.3 {
                INF
            } else {
                xi + rng.uniform(0.0, 1.5)
            };
            qp.set_bounds(i, lo, up);
        }
        let mut rows: Vec<(Vec<f64>, f64)> = Vec::new();
        for _ in 0..m {
            let pick = rng.unit();
            let (g, b) = match rows.last() {
                Some((g, b)) if pick < 0.05 => (g.clone(), *b),
                Some((g, b)) if pick < 0.10 => {
                    let s = 10f64.powf(rng.uniform(-3.0, 3.0));
                    (g.iter().map(|v| v * s).collect(), b * s)
                }
                Some(_) if pick < 0.18 && rows.len() >= 2 => {
                    let (i, j) = (rng.int(0, rows.len() - 1), rng.int(0, rows.len() - 1));
                    let (a, c) = (rng.uniform(0.2, 2.0), rng.uniform(0.2, 2.0));
                    let g: Vec<f64> = rows[i]
                        .0
                        .iter()
                        .zip(&rows[j].0)
                        .map(|(u, v)| a * u + c * v)
                        .collect();
                    let implied = a * (rows[i].1 - dot(&rows[i].0, &xf))
                        + c * (rows[j].1 - dot(&rows[j].0, &xf));
                    let b = dot(&g, &xf) + rng.unit() * implied.min(2.0);
                    (g, b)
                }
                _ => {
                    let g: Vec<f64> = (0..n).map(|_| rng.normal()).collect();
                    let slack = if rng.unit() < 0.1 {
                        0.0
                    } else {
                        rng.uniform(0.0, 2.0)
                    };
                    let b = dot(&g, &xf) + slack;
                    (g, b)
                }
            };
            if rng.unit() < 0.03 {
                qp.push_row(&g, INF);
            } else {
                qp.push_row(&g, b);
                rows.push((g, b));
            }
        }
        qp
    }

    /// Checks the KKT conditions of `x` with multipliers `mult`, each to `tol`
    /// relative to the size of the terms involved.
    fn assert_kkt(qp: &Qp, x: &[f64], mult: Multipliers, tol: f64, ctx: &str) {
        assert_kkt_from(qp, x, mult, tol, 0.0, ctx);
    }

    /// [`assert_kkt`] with every condition measured against an x of size
    /// `max(‖x‖∞, xref)`: for problems whose free minimiser, of size `xref`,
    /// lies far from the solution, x holds round-off of ~ε·xref.
    fn assert_kkt_from(qp: &Qp, x: &[f64], mult: Multipliers, tol: f64, xref: f64, ctx: &str) {
        let (n, m) = (qp.n(), qp.rows());
        let xmax = x.iter().fold(xref, |a, v| a.max(v.abs()));
        let mut res: Vec<f64> = h_times(qp, x)
            .iter()
            .zip(qp.c())
            .map(|(a, b)| a + b)
            .collect();
        let mut scale: Vec<f64> = (0..n)
            .map(|i| {
                let hx: f64 = (0..n).map(|j| (qp.h()[i * n + j] * x[j]).abs()).sum();
                let href: f64 = (0..n).map(|j| qp.h()[i * n + j].abs() * xref).sum();
                hx.max(href) + qp.c()[i].abs()
            })
            .collect();
        for r in 0..m {
            let g = &qp.g()[r * n..(r + 1) * n];
            let (b, lam) = (qp.b()[r], mult.rows[r]);
            assert!(lam >= 0.0, "{ctx}: row {r} multiplier {lam} < 0");
            if b == INF {
                assert_eq!(lam, 0.0, "{ctx}: ignored row {r} has a multiplier");
                continue;
            }
            let size = 1.0 + g.iter().map(|v| v.abs()).sum::<f64>() * xmax + b.abs();
            let slack = b - dot(g, x);
            assert!(
                slack >= -tol * size,
                "{ctx}: row {r} violated by {}",
                -slack
            );
            assert!(
                lam * slack.abs() <= tol * size * (1.0 + lam),
                "{ctx}: row {r} complementarity {lam} * {slack}"
            );
            for i in 0..n {
                res[i] += g[i] * lam;
                scale[i] += (g[i] * lam).abs();
            }
        }
        for i in 0..n {
            let (lo, up, mu) = (qp.lower()[i], qp.upper()[i], mult.bounds[i]);
            assert!(
                x[i] >= lo - tol * (1.0 + lo.abs() + xmax),
                "{ctx}: x[{i}] = {} < lower {lo}",
                x[i]
            );
            assert!(
                x[i] <= up + tol * (1.0 + up.abs() + xmax),
                "{ctx}: x[{i}] = {} > upper {up}",
                x[i]
            );
            if mu > 0.0 {
                assert!(
                    up.is_finite(),
                    "{ctx}: bound {i} has upper multiplier {mu} but no upper bound"
                );
                let gap = (up - x[i]).abs();
                assert!(
                    mu * gap <= tol * (1.0 + mu) * (1.0 + up.abs() + xmax),
                    "{ctx}: bound {i} complementarity"
                );
            }
            if mu < 0.0 {
                assert!(
                    lo.is_finite(),
                    "{ctx}: bound {i} has lower multiplier {mu} but no lower bound"
                );
                let gap = (x[i] - lo).abs();
                assert!(
                    -mu * gap <= tol * (1.0 - mu) * (1.0 + lo.abs() + xmax),
                    "{ctx}: bound {i} complementarity"
                );
            }
            res[i] += mu;
            scale[i] += mu.abs();
        }
        for i in 0..n {
            assert!(
                res[i].abs() <= tol * (1.0 + scale[i]),
                "{ctx}: stationarity residual {} at {i}",
                res[i]
            );
        }
    }

    fn solve_ok(qp: &Qp) -> (Solver, Stats) {
        let mut s = Solver::new();
        let stats = s.solve(qp).unwrap_or_else(|e| panic!("solve failed: {e}"));
        assert_kkt(qp, s.x(), s.multipliers(), 1e-8, "solve_ok");
        (s, stats)
    }

    fn assert_close(a: &[f64], b: &[f64], tol: f64) {
        assert_eq!(a.len(), b.len());
        for (i, (x, y)) in a.iter().zip(b).enumerate() {
            assert!(
                (x - y).abs() <= tol * (1.0 + y.abs()),
                "entry {i}: {x} vs {y} ({a:?} vs {b:?})"
            );
        }
    }

    fn identity(qp: &mut Qp) {
        let n = qp.n();
        qp.h_mut()
            .iter_mut()
            .enumerate()
            .for_each(|(k, v)| *v = if k % (n + 1) == 0 { 1.0 } else { 0.0 });
    }

    // ---- exact small cases -------------------------------------------------

    /// min ½‖x‖² − 2x₁ − 2x₂ s.t. x₁ + x₂ ≤ 2. The free minimiser (2, 2) breaks
    /// the row; its projection on x₁ + x₂ = 2 is (1, 1). Stationarity
    /// x − (2, 2) + λ(1, 1) = 0 gives λ = 1; objective ½·2 − 4 = −3.
    #[test]
    fn single_active_row_2d() {
        let mut qp = Qp::new(2);
        identity(&mut qp);
        qp.c_mut().copy_from_slice(&[-2.0, -2.0]);
        qp.push_row(&[1.0, 1.0], 2.0);
        let (s, st) = solve_ok(&qp);
        assert_close(s.x(), &[1.0, 1.0], 1e-14);
        assert_close(s.multipliers().rows, &[1.0], 1e-14);
        assert!((st.objective + 3.0).abs() < 1e-14);
        assert_eq!((st.iterations, st.active_rows, st.active_bounds), (1, 1, 0));
    }

    /// min ½(x − 3)² s.t. x ≤ 1: x = 1, and x − 3 + μ = 0 gives μ = 2 (upper,
    /// so positive); objective ½ − 3 = −2.5.
    #[test]
    fn single_upper_bound_1d() {
        let mut qp = Qp::new(1);
        qp.h_mut()[0] = 1.0;
        qp.c_mut()[0] = -3.0;
        qp.set_bounds(0, -INF, 1.0);
        let (s, st) = solve_ok(&qp);
        assert_close(s.x(), &[1.0], 1e-15);
        assert_close(s.multipliers().bounds, &[2.0], 1e-15);
        assert!((st.objective + 2.5).abs() < 1e-15);
        assert_eq!((st.active_rows, st.active_bounds), (0, 1));
    }

    /// H = [[2, 1], [1, 2]], c = (−1, −1), x₁ ≤ 0. Free minimiser (1/3, 1/3).
    /// With x₁ = 0: ∂/∂x₂ = x₁ + 2x₂ − 1 = 0 gives x₂ = ½; the first row of
    /// stationarity, 2·0 + ½ − 1 + μ = 0, gives μ = ½. Objective ½·(2·¼) − ½ = −¼.
    #[test]
    fn coupled_hessian_bound() {
        let mut qp = Qp::new(2);
        qp.h_mut().copy_from_slice(&[2.0, 1.0, 1.0, 2.0]);
        qp.c_mut().copy_from_slice(&[-1.0, -1.0]);
        qp.set_bounds(0, -INF, 0.0);
        let (s, st) = solve_ok(&qp);
        assert_close(s.x(), &[0.0, 0.5], 1e-15);
        assert_close(s.multipliers().bounds, &[0.5, 0.0], 1e-15);
        assert!((st.objective + 0.25).abs() < 1e-15);
    }

    /// H = diag(100, 1), c = 0 (free minimiser 0), x₂ ≥ 1 and x₁ + x₂ ≥ 1.2
    /// (pushed as −x₁ − x₂ ≤ −1.2). The bound is the most violated (1 against
    /// 1.2/√2) and enters first, giving (0, 1); the row is then violated. On
    /// the row alone, 100x₁ = λ, x₂ = λ, x₁ + x₂ = 1.2 give λ = 120/101,
    /// x = (1.2/101, 120/101), which satisfies x₂ ≥ 1: the bound's multiplier
    /// must reach zero on the way, so the bound is dropped.
    #[test]
    fn drop_step_when_first_constraint_becomes_inactive() {
        let mut qp = Qp::new(2);
        qp.h_mut().copy_from_slice(&[100.0, 0.0, 0.0, 1.0]);
        qp.set_bounds(1, 1.0, INF);
        qp.push_row(&[-1.0, -1.0], -1.2);
        let (s, st) = solve_ok(&qp);
        assert_close(s.x(), &[1.2 / 101.0, 120.0 / 101.0], 1e-14);
        assert_close(s.multipliers().rows, &[120.0 / 101.0], 1e-14);
        assert_close(s.multipliers().bounds, &[0.0, 0.0], 1e-14);
        assert!(st.drops >= 1, "{st:?}");
        assert_eq!((st.active_rows, st.active_bounds), (1, 0));
        assert!((st.objective - 7272.0 / 10201.0).abs() < 1e-14);
    }

    /// H = I, c = 0, x₁ ≥ 1.1, x₂ ≥ 1, −0.6x₁ + 0.8x₂ ≥ 0.3 (pushed as
    /// 0.6x₁ − 0.8x₂ ≤ −0.3). From 0 the violations are 1.1, 1 and 0.3, so the
    /// two bounds enter first, reaching the vertex (1.1, 1) where the row is
    /// still violated (0.14 < 0.3) and, with n = 2 active, linearly dependent
    /// on them: the dual-only step drops x₂ ≥ 1. Optimum: x₁ = 1.1 and the
    /// row active, x₂ = (0.3 + 0.66)/0.8 = 1.2; stationarity
    /// x + λ(0.6, −0.8) + μ = 0 gives λ = 1.5, μ = (−2, 0). Objective 1.325.
    #[test]
    fn dependent_constraint_takes_dual_step() {
        let mut qp = Qp::new(2);
        identity(&mut qp);
        qp.set_bounds(0, 1.1, INF);
        qp.set_bounds(1, 1.0, INF);
        qp.push_row(&[0.6, -0.8], -0.3);
        let (s, st) = solve_ok(&qp);
        assert_close(s.x(), &[1.1, 1.2], 1e-14);
        assert_close(s.multipliers().rows, &[1.5], 1e-14);
        assert_close(s.multipliers().bounds, &[-2.0, 0.0], 1e-14);
        assert!((st.objective - 1.325).abs() < 1e-14);
        assert!(st.drops >= 1, "{st:?}");
        assert_eq!((st.active_rows, st.active_bounds), (1, 1));
    }

    /// H = [[2, 1], [1, 2]], c = (−1, −1): x = −H⁻¹c = (1/3, 1/3), inside the
    /// bounds and the row, so no iteration at all.
    #[test]
    fn unconstrained_optimum_already_feasible() {
        let mut qp = Qp::new(2);
        qp.h_mut().copy_from_slice(&[2.0, 1.0, 1.0, 2.0]);
        qp.c_mut().copy_from_slice(&[-1.0, -1.0]);
        qp.set_bounds(0, -1.0, 1.0);
        qp.set_bounds(1, 0.0, 1.0);
        qp.push_row(&[1.0, 1.0], 1.0);
        let (s, st) = solve_ok(&qp);
        assert_close(s.x(), &[1.0 / 3.0, 1.0 / 3.0], 1e-15);
        assert_eq!((st.iterations, st.active_rows, st.active_bounds), (0, 0, 0));
        assert!((st.objective + 1.0 / 3.0).abs() < 1e-15);
    }

    #[test]
    fn no_constraints_and_empty_problem() {
        let mut rng = Rng(7);
        let mut qp = Qp::new(12);
        fill_spd(&mut qp, &mut rng, 0.5);
        let c: Vec<f64> = (0..12).map(|_| rng.normal()).collect();
        qp.c_mut().copy_from_slice(&c);
        let (s, st) = solve_ok(&qp);
        assert_eq!(st.iterations, 0);
        let hx = h_times(&qp, s.x());
        assert_close(&hx, &c.iter().map(|v| -v).collect::<Vec<_>>(), 1e-10);

        let mut empty = Qp::new(0);
        empty.push_row(&[], 1.0);
        let (s, st) = solve_ok(&empty);
        assert!(s.x().is_empty());
        assert_eq!(st.objective, 0.0);
    }

    // ---- degenerate constraints ------------------------------------------

    /// The row of `single_active_row_2d` three times and doubled once: the
    /// copies are satisfied (to tolerance) once one is active, so x = (1, 1)
    /// and the multipliers, weighted by the row scale, still sum to 1.
    #[test]
    fn duplicate_rows() {
        let mut qp = Qp::new(2);
        identity(&mut qp);
        qp.c_mut().copy_from_slice(&[-2.0, -2.0]);
        for _ in 0..3 {
            qp.push_row(&[1.0, 1.0], 2.0);
        }
        qp.push_row(&[2.0, 2.0], 4.0);
        let (s, _) = solve_ok(&qp);
        assert_close(s.x(), &[1.0, 1.0], 1e-14);
        let l = s.multipliers().rows;
        assert!(
            (l[0] + l[1] + l[2] + 2.0 * l[3] - 1.0).abs() < 1e-14,
            "{l:?}"
        );
    }

    /// x₁ + x₂ ≤ 1 and −x₁ − x₂ ≤ −1 make the equality x₁ + x₂ = 1. With
    /// H = I the answer is the projection of the free minimiser −c on that
    /// line: from (2, 0) it is (1.5, −0.5), from (−2, 0) it is (−0.5, 1.5).
    /// The net multiplier λ₀ − λ₁ solves x + c + (λ₀ − λ₁)(1, 1) = 0: 0.5 in the
    /// first case, −1.5 in the second.
    #[test]
    fn row_and_its_negation_form_an_equality() {
        for (c0, want, net) in [(-2.0, [1.5, -0.5], 0.5), (2.0, [-0.5, 1.5], -1.5)] {
            let mut qp = Qp::new(2);
            identity(&mut qp);
            qp.c_mut().copy_from_slice(&[c0, 0.0]);
            qp.push_row(&[1.0, 1.0], 1.0);
            qp.push_row(&[-1.0, -1.0], -1.0);
            let (s, _) = solve_ok(&qp);
            assert_close(s.x(), &want, 1e-14);
            let l = s.multipliers().rows;
            assert!((l[0] - l[1] - net).abs() < 1e-14, "{l:?}");
        }
    }

    /// lower == upper fixes a variable; the other is then free: H = I,
    /// c = (−1, −1), x₁ fixed at 0.25 gives x = (0.25, 1), μ₁ = 0.75.
    #[test]
    fn fixed_variable() {
        let mut qp = Qp::new(2);
        identity(&mut qp);
        qp.c_mut().copy_from_slice(&[-1.0, -1.0]);
        qp.set_bounds(0, 0.25, 0.25);
        let (s, _) = solve_ok(&qp);
        assert_close(s.x(), &[0.25, 1.0], 1e-15);
        assert_close(s.multipliers().bounds, &[0.75, 0.0], 1e-15);
    }

    #[test]
    fn zero_rows_and_ignored_rows() {
        let mut qp = Qp::new(2);
        identity(&mut qp);
        qp.c_mut().copy_from_slice(&[-2.0, -2.0]);
        qp.push_row(&[0.0, 0.0], 0.0);
        qp.push_row(&[0.0, 0.0], 3.0);
        qp.push_row(&[1.0, 0.0], INF); // ignored: would force x₁ ≤ −∞ otherwise
        qp.push_row(&[1.0, 1.0], 2.0);
        let (s, _) = solve_ok(&qp);
        assert_close(s.x(), &[1.0, 1.0], 1e-14);
        assert_close(s.multipliers().rows, &[0.0, 0.0, 0.0, 1.0], 1e-14);

        qp.push_row(&[0.0, 0.0], -1e-3);
        match Solver::new().solve(&qp) {
            Err(QpError::Infeasible { constraint }) => {
                assert!(constraint.starts_with("row 4"), "{constraint}")
            }
            other => panic!("expected Infeasible, got {other:?}"),
        }
    }

    // ---- errors ------------------------------------------------------------

    fn expect_infeasible(qp: &Qp, prefix: &str) {
        match Solver::new().solve(qp) {
            Err(QpError::Infeasible { constraint }) => {
                assert!(
                    constraint.starts_with(prefix),
                    "{constraint:?} should start with {prefix:?}"
                )
            }
            other => panic!("expected Infeasible, got {other:?}"),
        }
    }

    /// x ≤ 0 and −x ≤ −1: from x = 0 the second row enters, moving x to 1;
    /// the first is then violated and is minus the active normal, so the dual
    /// step cannot drop anything: infeasible, naming row 0.
    #[test]
    fn infeasible_pair_of_rows() {
        let mut qp = Qp::new(1);
        qp.h_mut()[0] = 1.0;
        qp.push_row(&[1.0], 0.0);
        qp.push_row(&[-1.0], -1.0);
        expect_infeasible(&qp, "row 0");
    }

    /// x₁ + x₂ ≤ 0 and x₁ − x₂ ≤ 0 give x₁ ≤ 0, against −2x₁ ≤ −1. The last
    /// row is minus the sum of the first two: once both are active it is
    /// violated and dependent on them with negative weights, the certificate
    /// of infeasibility. A third, coupled variable makes the part of its
    /// normal outside their span round-off rather than exactly zero, which
    /// DEP_TOL must still call dependent (a primal step along it would be
    /// ~1e16 long).
    #[test]
    fn infeasible_through_a_dependent_row() {
        let mut qp = Qp::new(3);
        qp.h_mut()
            .copy_from_slice(&[2.0, 0.3, 0.5, 0.3, 1.0, 0.2, 0.5, 0.2, 1.5]);
        qp.c_mut().copy_from_slice(&[-3.0, -0.3, 0.7]);
        qp.push_row(&[1.0, 1.0, 0.0], 0.0);
        qp.push_row(&[1.0, -1.0, 0.0], 0.0);
        qp.push_row(&[-2.0, 0.0, 0.0], -1.0);
        let mut s = Solver::new();
        match s.solve(&qp) {
            Err(QpError::Infeasible { constraint }) => assert_eq!(constraint, "row 2"),
            other => panic!(
                "expected Infeasible at row 2, got {other:?} (x = {:?})",
                s.x()
            ),
        }
    }

    /// The row x₁ + x₂ ≥ 3 against the box [0, 1]²: infeasible once both
    /// upper bounds are active, whichever constraint is named.
    #[test]
    fn infeasible_row_against_bounds() {
        let mut qp = Qp::new(2);
        identity(&mut qp);
        qp.set_bounds(0, 0.0, 1.0);
        qp.set_bounds(1, 0.0, 1.0);
        qp.push_row(&[-1.0, -1.0], -3.0);
        match Solver::new().solve(&qp) {
            Err(QpError::Infeasible { .. }) => {}
            other => panic!("expected Infeasible, got {other:?}"),
        }
    }

    #[test]
    fn lower_above_upper() {
        let mut qp = Qp::new(4);
        identity(&mut qp);
        qp.set_bounds(3, 0.5, 0.1);
        expect_infeasible(&qp, "bound 3 (lower 0.5 > upper 0.1)");
        qp.set_bounds(3, INF, INF);
        expect_infeasible(&qp, "bound 3");
        qp.set_bounds(3, 0.0, 1.0);
        qp.push_row(&[1.0, 0.0, 0.0, 0.0], -INF);
        expect_infeasible(&qp, "row 0");
    }

    #[test]
    fn non_finite_data() {
        let base = {
            let mut qp = Qp::new(3);
            identity(&mut qp);
            qp.push_row(&[1.0, 2.0, 3.0], 1.0);
            qp
        };
        type Spoil = fn(&mut Qp);
        let cases: [(&str, Spoil); 6] = [
            ("c[1]", |qp| qp.c_mut()[1] = f64::NAN),
            ("H[0, 2]", |qp| qp.h_mut()[2] = INF),
            ("G[0, 1]", |qp| qp.g[1] = f64::NAN),
            ("G[1, 0]", |qp| qp.push_row(&[-INF, 0.0, 0.0], 1.0)),
            ("b[0]", |qp| qp.b[0] = f64::NAN),
            ("lower[2]", |qp| qp.set_bounds(2, f64::NAN, 1.0)),
        ];
        for (want, spoil) in cases {
            let mut qp = base.clone();
            spoil(&mut qp);
            match Solver::new().solve(&qp) {
                Err(QpError::NonFinite { what }) => assert_eq!(what, want),
                other => panic!("{want}: expected NonFinite, got {other:?}"),
            }
        }
    }

    /// [[1, 2], [2, 1]] has eigenvalues 3 and −1; the second pivot is
    /// 1 − 2²/1 = −3. H = 0 fails at the first pivot, and a PSD rank-1 H at
    /// the second (pivot 0 up to round-off, under PIVOT_TOL).
    #[test]
    fn not_positive_definite() {
        let cases: [([f64; 4], usize); 3] = [
            ([1.0, 2.0, 2.0, 1.0], 1),
            ([0.0; 4], 0),
            ([1.0, 1.0, 1.0, 1.0], 1),
        ];
        for (h, want) in cases {
            let mut qp = Qp::new(2);
            qp.h_mut().copy_from_slice(&h);
            match Solver::new().solve(&qp) {
                Err(QpError::NotPositiveDefinite { pivot, value }) => {
                    assert_eq!(pivot, want, "{h:?}");
                    if want == 1 && h[1] == 2.0 {
                        assert!((value + 3.0).abs() < 1e-15);
                    }
                }
                other => panic!("{h:?}: expected NotPositiveDefinite, got {other:?}"),
            }
        }
    }

    /// H = v vᵀ + 1e-14·I is positive definite in exact arithmetic but its
    /// second pivot is ~1e-14, under PIVOT_TOL (1e-12) of the largest
    /// diagonal entry: refused rather than solved with ~2 correct digits.
    #[test]
    fn nearly_singular_hessian_is_refused() {
        let v = [1.0, 1.0 / 3.0, 0.7];
        let mut qp = Qp::new(3);
        for i in 0..3 {
            for j in 0..3 {
                qp.h_mut()[i * 3 + j] = v[i] * v[j] + if i == j { 1e-14 } else { 0.0 };
            }
        }
        match Solver::new().solve(&qp) {
            Err(QpError::NotPositiveDefinite { pivot: 1, value }) => {
                assert!(value.abs() < 1e-13, "{value}")
            }
            other => panic!("expected NotPositiveDefinite at pivot 1, got {other:?}"),
        }
    }

    /// min ½(x − 1)²: a bound 1e-12 (relative) below the free minimiser is
    /// within FEAS_TOL, so nothing is added and x = 1 comes back; 1e-9 below
    /// is a violation and the bound becomes active.
    #[test]
    fn feasibility_tolerance_is_relative() {
        for (scale, gap, iterations) in [
            (1.0, 1e-12, 0),
            (1.0, 1e-9, 1),
            (1e6, 1e-12, 0),
            (1e-6, 1e-9, 1),
        ] {
            let mut qp = Qp::new(1);
            qp.h_mut()[0] = 1.0;
            qp.c_mut()[0] = -scale;
            let up = scale * (1.0 - gap);
            qp.set_bounds(0, -INF, up);
            let (s, st) = solve_ok(&qp);
            assert_eq!(st.iterations, iterations, "scale {scale}, gap {gap}");
            let want = if iterations == 0 { scale } else { up };
            assert_eq!(s.x()[0], want, "scale {scale}, gap {gap}");
        }
    }

    #[test]
    fn iteration_limit() {
        let mut qp = Qp::new(2);
        qp.h_mut().copy_from_slice(&[100.0, 0.0, 0.0, 1.0]);
        qp.set_bounds(1, 1.0, INF);
        qp.push_row(&[-1.0, -1.0], -1.2);
        let mut s = Solver::new();
        s.set_iteration_limit(Some(1));
        match s.solve(&qp) {
            Err(QpError::IterationLimit { iterations }) => assert_eq!(iterations, 1),
            other => panic!("expected IterationLimit, got {other:?}"),
        }
        assert!(s.x().is_empty(), "a failed solve must not publish x");
        s.set_iteration_limit(None);
        assert!(s.solve(&qp).is_ok());
    }

    // ---- random problems ---------------------------------------------------

    /// Many seeded random problems, n = 2..30, m = 0..60: the KKT conditions
    /// hold to 1e-8 relative. Also checks that the suite goes through drops.
    #[test]
    fn random_problems_satisfy_kkt() {
        let mut rng = Rng(0x5eed);
        let mut solver = Solver::new();
        let (mut drops, mut active) = (0, 0);
        for case in 0..1500 {
            let n = rng.int(2, 30);
            let m = rng.int(0, 60);
            let qp = random_problem(&mut rng, n, m);
            let st = solver
                .solve(&qp)
                .unwrap_or_else(|e| panic!("case {case} (n {n}, m {m}): {e}"));
            assert_kkt(
                &qp,
                solver.x(),
                solver.multipliers(),
                1e-8,
                &format!("case {case} (n {n}, m {m})"),
            );
            drops += st.drops;
            active += st.active_rows + st.active_bounds;
        }
        assert!(
            drops > 50 && active > 5000,
            "random suite too easy: {drops} drops, {active} active"
        );
    }

    /// The free minimiser far away (‖c‖ up to 1e6) and the solution near 0,
    /// with fixed variables at exactly 0: round-off from the long way in must
    /// not read as a violated bound (which, against its fixed twin, would be
    /// reported infeasible).
    #[test]
    fn far_start_small_solution() {
        let mut rng = Rng(77);
        for case in 0..300 {
            let n = rng.int(2, 20);
            let m = rng.int(0, 20);
            let mut qp = Qp::new(n);
            let delta = rng.uniform(0.01, 1.0);
            fill_spd(&mut qp, &mut rng, delta);
            let scale = 10f64.powf(rng.uniform(0.0, 6.0));
            let c: Vec<f64> = (0..n).map(|_| scale * rng.normal()).collect();
            qp.c_mut().copy_from_slice(&c);
            for i in 0..n {
                match rng.int(0, 2) {
                    0 => qp.set_bounds(i, 0.0, 0.0),
                    1 => qp.set_bounds(i, -1e-3, 1e-3),
                    _ => qp.set_bounds(i, -1.0, INF),
                }
            }
            for _ in 0..m {
                let g: Vec<f64> = (0..n).map(|_| rng.normal()).collect();
                qp.push_row(&g, rng.uniform(0.0, 1e-3));
            }
            let mut s = Solver::new();
            s.solve(&qp).unwrap_or_else(|e| panic!("case {case}: {e}"));
            assert_kkt(
                &qp,
                s.x(),
                s.multipliers(),
                1e-8,
                &format!("far case {case}"),
            );
        }
    }

    /// H = AᵀA + δI with rank-deficient A and δ down to 1e-9 (condition
    /// numbers up to ~1e12, where PIVOT_TOL starts refusing): still KKT to
    /// 1e-8, with feasibility measured against the size of the free
    /// minimiser, which is up to ~1e10 here and whose ε-level round-off x
    /// keeps.
    #[test]
    fn ill_conditioned_hessian() {
        let mut rng = Rng(31);
        let mut solved = 0;
        for case in 0..300 {
            let (n, m) = (rng.int(2, 30), rng.int(0, 60));
            let mut qp = random_problem(&mut rng, n, m);
            let delta = 10f64.powf(rng.uniform(-9.0, -5.0));
            fill_spd(&mut qp, &mut rng, delta);
            let mut free = Qp::new(n);
            free.h_mut().copy_from_slice(qp.h());
            free.c_mut().copy_from_slice(qp.c());
            let mut s = Solver::new();
            let xref = match s.solve(&free) {
                Ok(_) => s.x().iter().fold(0.0f64, |a, v| a.max(v.abs())),
                Err(QpError::NotPositiveDefinite { .. }) => continue,
                Err(e) => panic!("ill case {case}: {e}"),
            };
            match s.solve(&qp) {
                Ok(_) => {
                    assert_kkt_from(
                        &qp,
                        s.x(),
                        s.multipliers(),
                        1e-8,
                        xref,
                        &format!("ill case {case}"),
                    );
                    solved += 1;
                }
                Err(QpError::NotPositiveDefinite { .. }) => {}
                Err(e) => panic!("ill case {case} (n {n}, m {m}): {e}"),
            }
        }
        assert!(
            solved > 200,
            "only {solved} of 300 ill-conditioned cases factored"
        );
    }

    /// Rows rescaled by 1e-6..1e6 leave x unchanged (the tolerances are
    /// relative to the row norm). Multipliers are not compared: the random
    /// problems have duplicate rows, whose split of a multiplier is not unique.
    #[test]
    fn row_scaling_invariance() {
        let mut rng = Rng(99);
        for _ in 0..200 {
            let (n, m) = (rng.int(2, 20), rng.int(1, 30));
            let qp = random_problem(&mut rng, n, m);
            let (base, _) = solve_ok(&qp);
            let mut scaled = qp.clone();
            let scales: Vec<f64> = (0..m).map(|_| 10f64.powf(rng.uniform(-6.0, 6.0))).collect();
            for (r, s) in scales.iter().enumerate() {
                scaled.g[r * n..(r + 1) * n]
                    .iter_mut()
                    .for_each(|v| *v *= s);
                scaled.b[r] *= s;
            }
            let (other, _) = solve_ok(&scaled);
            assert_close(other.x(), base.x(), 1e-8);
        }
    }

    /// Solves `H x + Aᵀν = −c, A x = β` by Gaussian elimination with partial
    /// pivoting; None when singular (dependent normals).
    fn equality_qp(h: &[f64], c: &[f64], a: &[(Vec<f64>, f64)], n: usize) -> Option<Vec<f64>> {
        let k = n + a.len();
        let mut mat = vec![0.0; k * (k + 1)];
        let w = k + 1;
        for i in 0..n {
            mat[i * w..i * w + n].copy_from_slice(&h[i * n..(i + 1) * n]);
            mat[i * w + k] = -c[i];
        }
        for (s, (row, beta)) in a.iter().enumerate() {
            for i in 0..n {
                mat[(n + s) * w + i] = row[i];
                mat[i * w + n + s] = row[i];
            }
            mat[(n + s) * w + k] = *beta;
        }
        let size = mat.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        for col in 0..k {
            let piv = (col..k)
                .max_by(|&i, &j| mat[i * w + col].abs().total_cmp(&mat[j * w + col].abs()))?;
            if mat[piv * w + col].abs() < 1e-9 * size {
                return None;
            }
            for j in 0..w {
                mat.swap(col * w + j, piv * w + j);
            }
            for i in 0..k {
                if i != col {
                    let f = mat[i * w + col] / mat[col * w + col];
                    for j in col..w {
                        mat[i * w + j] -= f * mat[col * w + j];
                    }
                }
            }
        }
        Some((0..n).map(|i| mat[i * w + k] / mat[i * w + i]).collect())
    }

    /// The oracle: every subset of at most n constraints taken as equalities;
    /// among the feasible solutions, the lowest objective is the optimum (for a
    /// strictly convex QP the optimum solves the equality problem of an
    /// independent subset of its active constraints). None: infeasible.
    fn brute_force(qp: &Qp) -> Option<Vec<f64>> {
        let n = qp.n();
        let mut cons: Vec<(Vec<f64>, f64)> = Vec::new();
        for r in 0..qp.rows() {
            cons.push((qp.g()[r * n..(r + 1) * n].to_vec(), qp.b()[r]));
        }
        for i in 0..n {
            let mut e = vec![0.0; n];
            if qp.upper()[i].is_finite() {
                e[i] = 1.0;
                cons.push((e.clone(), qp.upper()[i]));
            }
            if qp.lower()[i].is_finite() {
                e[i] = -1.0;
                cons.push((e, -qp.lower()[i]));
            }
        }
        let feasible = |x: &[f64]| {
            cons.iter()
                .all(|(a, b)| dot(a, x) - b <= 1e-9 * (1.0 + b.abs()))
        };
        let mut best: Option<(f64, Vec<f64>)> = None;
        for mask in 0u32..(1 << cons.len()) {
            if mask.count_ones() as usize > n {
                continue;
            }
            let subset: Vec<_> = (0..cons.len())
                .filter(|j| mask >> j & 1 == 1)
                .map(|j| cons[j].clone())
                .collect();
            let Some(x) = equality_qp(qp.h(), qp.c(), &subset, n) else {
                continue;
            };
            if feasible(&x) {
                let f = objective(qp, &x);
                if best.as_ref().is_none_or(|(bf, _)| f < *bf) {
                    best = Some((f, x));
                }
            }
        }
        best.map(|(_, x)| x)
    }

    /// Small random problems (n ≤ 4, at most 7 constraints counting bound
    /// sides), some infeasible: the solver agrees with the oracle on x to 1e-8
    /// and on infeasibility.
    #[test]
    fn agrees_with_brute_force_oracle() {
        let mut rng = Rng(2024);
        let (mut solved, mut infeasible_cases) = (0, 0);
        for case in 0..3000 {
            let n = rng.int(1, 4);
            let mut qp = Qp::new(n);
            let delta = rng.uniform(0.05, 1.0);
            fill_spd(&mut qp, &mut rng, delta);
            let c: Vec<f64> = (0..n).map(|_| 3.0 * rng.normal()).collect();
            qp.c_mut().copy_from_slice(&c);
            let mut left = rng.int(0, 7);
            for i in 0..n {
                let mid = rng.normal();
                let lo = if left > 0 && rng.unit() < 0.4 {
                    left -= 1;
                    mid - rng.uniform(0.0, 1.0)
                } else {
                    -INF
                };
                let up = if left > 0 && rng.unit() < 0.4 {
                    left -= 1;
                    mid + rng.uniform(0.0, 1.0)
                } else {
                    INF
                };
                qp.set_bounds(i, lo, up);
            }
            for r in 0..left {
                if r >= 2 && rng.unit() < 0.25 {
                    // Tighter than a positive combination of two earlier rows.
                    let (i, j) = (rng.int(0, r - 1), rng.int(0, r - 1));
                    let (a, c) = (rng.uniform(0.2, 2.0), rng.uniform(0.2, 2.0));
                    let g: Vec<f64> = (0..n)
                        .map(|k| a * qp.g()[i * n + k] + c * qp.g()[j * n + k])
                        .collect();
                    let b = a * qp.b()[i] + c * qp.b()[j] - rng.uniform(0.0, 0.5);
                    qp.push_row(&g, b);
                } else {
                    let g: Vec<f64> = (0..n).map(|_| rng.normal()).collect();
                    qp.push_row(&g, rng.uniform(-1.0, 1.5));
                }
            }
            let oracle = brute_force(&qp);
            let mut s = Solver::new();
            match (s.solve(&qp), oracle) {
                (Ok(_), Some(x)) => {
                    assert_close(s.x(), &x, 1e-8);
                    assert_kkt(
                        &qp,
                        s.x(),
                        s.multipliers(),
                        1e-8,
                        &format!("oracle case {case}"),
                    );
                    solved += 1;
                }
                (Err(QpError::Infeasible { .. }), None) => infeasible_cases += 1,
                (got, want) => panic!("case {case}: solver {got:?}, oracle {want:?}, qp {qp:?}"),
            }
        }
        assert!(
            solved > 1000 && infeasible_cases > 100,
            "{solved} solved, {infeasible_cases} infeasible"
        );
    }

    // ---- reuse -------------------------------------------------------------

    /// One solver over problems of different sizes gives bit-identical results
    /// to a fresh solver for each.
    #[test]
    fn reuse_matches_fresh_solver() {
        let mut rng = Rng(3);
        let problems: Vec<Qp> = [(10, 20), (26, 40), (5, 0), (26, 40), (10, 20)]
            .iter()
            .map(|&(n, m)| random_problem(&mut rng, n, m))
            .collect();
        let mut shared = Solver::new();
        for (k, qp) in problems.iter().enumerate() {
            let a = shared.solve(qp).unwrap();
            let mut fresh = Solver::new();
            let b = fresh.solve(qp).unwrap();
            assert_eq!(a, b, "problem {k}");
            assert_eq!(shared.x(), fresh.x(), "problem {k}");
            assert_eq!(shared.multipliers().rows, fresh.multipliers().rows);
            assert_eq!(shared.multipliers().bounds, fresh.multipliers().bounds);
        }
    }

    /// After a first solve, solving another problem of the same size moves no
    /// buffer (same pointer and capacity): a proxy for "does not allocate".
    /// Qp::reset keeps its buffers too.
    #[test]
    fn warm_solve_does_not_reallocate() {
        fn buffers(s: &Solver) -> Vec<(usize, usize)> {
            let f = |v: &Vec<f64>| (v.as_ptr() as usize, v.capacity());
            let mut out: Vec<_> = [&s.l, &s.jt, &s.r, &s.xk, &s.d, &s.z, &s.rv, &s.u, &s.norm2]
                .into_iter()
                .chain([&s.x_out, &s.rows_out, &s.bounds_out])
                .map(f)
                .collect();
            out.push((s.act.as_ptr() as usize, s.act.capacity()));
            out.push((s.active.as_ptr() as usize, s.active.capacity()));
            out.push((s.live_rows.as_ptr() as usize, s.live_rows.capacity()));
            out.push((s.candidates.as_ptr() as usize, s.candidates.capacity()));
            out
        }
        let mut rng = Rng(11);
        let mut s = Solver::new();
        let mut qp = random_problem(&mut rng, 26, 40);
        s.solve(&qp).unwrap();
        let before = buffers(&s);
        let qp_ptrs = (qp.h.as_ptr(), qp.g.as_ptr(), qp.g.capacity());
        for _ in 0..20 {
            let fresh = random_problem(&mut rng, 26, 40);
            qp.reset(26);
            qp.h_mut().copy_from_slice(fresh.h());
            qp.c_mut().copy_from_slice(fresh.c());
            for i in 0..26 {
                qp.set_bounds(i, fresh.lower()[i], fresh.upper()[i]);
            }
            for r in 0..40 {
                qp.push_row(&fresh.g()[r * 26..(r + 1) * 26], fresh.b()[r]);
            }
            s.solve(&qp).unwrap();
            assert_eq!(buffers(&s), before);
        }
        assert_eq!((qp.h.as_ptr(), qp.g.as_ptr(), qp.g.capacity()), qp_ptrs);
    }
}
