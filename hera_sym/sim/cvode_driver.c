/* CVODE (SUNDIALS 7) driving hera's compiled closed loop: the ODE and its Jacobian are the
 * CasADi-generated C functions of the simulator's library, called through pointers with no
 * wrapper in between (hera_sym.sim.cvode loads this file's library and hands it them). The
 * second half drives the tuner's phases with their adjoint (hera_phase_*).
 *
 * One driver per simulator: BDF with Newton iterations on a dense LU of I - gamma J, J from
 * the generated Jacobian (CasADi's CCS pattern scattered into the dense matrix), scalar
 * tolerances. hera_cvode_run integrates the ODE in normalized time from tau = 0 to the last
 * point of a grid, stopping exactly there, and writes the state at every grid point;
 * hera_cvode_scan also evaluates the compiled outputs there and stops the integration at the
 * first point where the run fails or the phase ends.
 *
 * The SUNDIALS declarations below are the stable C API of SUNDIALS 7 (sunrealtype double,
 * sunindextype int, as the bundled build of scikit-sundae is configured); the library is
 * linked against that build by its file names.
 */
#include <math.h>
#include <signal.h>
#include <stdlib.h>
#include <string.h>

typedef double sunrealtype;
typedef int sunindextype;
typedef long long int casadi_int;
typedef struct _N_Vector *N_Vector;
typedef struct _SUNMatrix *SUNMatrix;
typedef struct _SUNLinearSolver *SUNLinearSolver;
typedef struct _SUNContext *SUNContext;
typedef int (*CVRhsFn)(sunrealtype, N_Vector, N_Vector, void *);
typedef int (*CVLsJacFn)(sunrealtype, N_Vector, N_Vector, SUNMatrix, void *, N_Vector,
                         N_Vector, N_Vector);

int SUNContext_Create(int comm, SUNContext *ctx);
int SUNContext_Free(SUNContext *ctx);
int SUNContext_ClearErrHandlers(SUNContext ctx);
N_Vector N_VNew_Serial(sunindextype n, SUNContext ctx);
void N_VDestroy(N_Vector v);
sunrealtype *N_VGetArrayPointer(N_Vector v);
SUNMatrix SUNDenseMatrix(sunindextype m, sunindextype n, SUNContext ctx);
sunrealtype **SUNDenseMatrix_Cols(SUNMatrix a);
void SUNMatDestroy(SUNMatrix a);
SUNLinearSolver SUNLinSol_Dense(N_Vector y, SUNMatrix a, SUNContext ctx);
int SUNLinSolFree(SUNLinearSolver ls);
void *CVodeCreate(int lmm, SUNContext ctx);
int CVodeInit(void *mem, CVRhsFn f, sunrealtype t0, N_Vector y0);
int CVodeReInit(void *mem, sunrealtype t0, N_Vector y0);
int CVodeSStolerances(void *mem, sunrealtype rtol, sunrealtype atol);
int CVodeSetUserData(void *mem, void *data);
int CVodeSetMaxNumSteps(void *mem, long mxsteps);
int CVodeSetStopTime(void *mem, sunrealtype tstop);
int CVodeSetLinearSolver(void *mem, SUNLinearSolver ls, SUNMatrix a);
int CVodeSetJacFn(void *mem, CVLsJacFn jac);
int CVode(void *mem, sunrealtype tout, N_Vector yout, sunrealtype *tret, int itask);
int CVodeGetDky(void *mem, sunrealtype t, int k, N_Vector dky);
int CVodeGetNumSteps(void *mem, long *n);
int CVodeGetNumRhsEvals(void *mem, long *n);
int CVodeGetNumJacEvals(void *mem, long *n);
char *CVodeGetReturnFlagName(long flag);
void CVodeFree(void **mem);

#define CV_BDF 2
#define CV_NORMAL 1
#define CV_ONE_STEP 2
#define HERA_INTERRUPTED (-1000) /* a run stopped by SIGINT or SIGTERM */
#define HERA_NO_MEMORY (-1001)   /* no memory left for a phase's trajectory */
#define HERA_POINT_FAILED (-1002) /* the outputs function returned an error */
#define HERA_CHECK_FAILED 1 /* scan_stop: a run's check failed (cvode.CHECK_FAILED) */
#define HERA_PHASE_ENDED 2  /* scan_stop: the phase ended (cvode.PHASE_ENDED) */
#define CV_RHSFUNC_FAIL (-8)
#define CV_TOO_MUCH_WORK (-1)

/* Interrupts. While a run called from the main thread integrates, SIGINT and SIGTERM go
 * through hera_on_signal, which notes them and calls the handler they had (Python's, which
 * notes them for the interpreter): the ODE and the Jacobian then fail at once, CVODE returns,
 * and Python raises the interrupt as soon as the call is back (instead of after the chunk). */
static volatile sig_atomic_t hera_signalled = 0;
static const int hera_signals[2] = {SIGINT, SIGTERM};
static struct sigaction hera_previous[2];
static int hera_installed[2];

static void hera_on_signal(int sig) {
  int i;
  hera_signalled = 1;
  for (i = 0; i < 2; ++i)
    if (hera_installed[i] && hera_signals[i] == sig) hera_previous[i].sa_handler(sig);
}

/* chain in front of a handler that is a plain function (not the default, not ignored) */
static void hera_watch(void) {
  int i;
  struct sigaction sa;
  hera_signalled = 0;
  for (i = 0; i < 2; ++i) {
    hera_installed[i] = 0;
    if (sigaction(hera_signals[i], 0, &hera_previous[i])) continue;
    if (hera_previous[i].sa_flags & SA_SIGINFO) continue;
    if (hera_previous[i].sa_handler == SIG_DFL || hera_previous[i].sa_handler == SIG_IGN)
      continue;
    sa = hera_previous[i];
    sa.sa_handler = hera_on_signal;
    hera_installed[i] = 1;
    if (sigaction(hera_signals[i], &sa, 0)) hera_installed[i] = 0;
  }
}

static void hera_unwatch(void) {
  int i;
  for (i = 0; i < 2; ++i)
    if (hera_installed[i]) {
      sigaction(hera_signals[i], &hera_previous[i], 0);
      hera_installed[i] = 0;
    }
}

/* The end of a run of the CVODE memory ``mem``: its counts (steps, right-hand sides,
 * Jacobians) into counts, the signal watch undone, and the run's flag: 0, HERA_INTERRUPTED
 * when a watched signal stopped it, else CVODE's (negative) flag. */
static int run_end(void *mem, long *counts, int watch, int flag) {
  CVodeGetNumSteps(mem, counts);
  CVodeGetNumRhsEvals(mem, counts + 1);
  CVodeGetNumJacEvals(mem, counts + 2);
  if (watch) {
    hera_unwatch();
    if (flag < 0 && hera_signalled) flag = HERA_INTERRUPTED;
    hera_signalled = 0;
  }
  return flag < 0 ? flag : 0;
}

/* a CasADi-generated function: (arg, res, iw, w, mem) -> 0 on success */
typedef int (*casadi_fn)(const double **, double **, casadi_int *, double *, int);

typedef struct {
  int nx, np;
  casadi_fn ode, jac;
  const casadi_int *pattern; /* d(ode)/dx in CCS: nrow, ncol, colind[ncol + 1], row[nnz] */
  const double **arg;        /* the functions' work, sized for the larger of the two */
  double **res;
  casadi_int *iw;
  double *w, *nz, *p;
  double t;
  int watch; /* this run watches SIGINT and SIGTERM (only its evaluations stop on them) */
  SUNContext ctx;
  void *mem;
  N_Vector y;
  SUNMatrix a;
  SUNLinearSolver ls;
  /* the outputs at the grid points (hera_cvode_set_point): sim_y (x, r, c, p) -> (y) at
   * every point, sim_q (x, r, c, p) -> (q) where the table queries are tested */
  casadi_fn point_y, point_q;
  int nr, nc, npl, ny, nq;
  const double **parg;
  double **pres;
  casadi_int *piw;
  double *pw, *lo, *hi; /* lo, hi: the queries' data range */
  double *py, *pq;      /* one point's outputs and queries, before they go into their rows */
  int iy[5];            /* y's h, V, V_c_eff, fuel_kerosene, fuel_h2 */
} hera_cvode;

/* the inputs both functions share: t, x, z (none), p, u (none) */
static void set_inputs(hera_cvode *d, sunrealtype t, N_Vector y, int n_arg, int n_res) {
  memset(d->arg, 0, n_arg * sizeof(double *));
  memset(d->res, 0, n_res * sizeof(double *));
  d->t = t;
  d->arg[0] = &d->t;
  d->arg[1] = N_VGetArrayPointer(y);
  d->arg[3] = d->p;
}

static int rhs(sunrealtype t, N_Vector y, N_Vector ydot, void *user) {
  hera_cvode *d = (hera_cvode *)user;
  if (d->watch && hera_signalled) return -1; /* unrecoverable: CVODE stops */
  set_inputs(d, t, y, 5, 4); /* cl_dae: (t, x, z, p, u) -> (ode, alg, quad, zero) */
  d->res[0] = N_VGetArrayPointer(ydot);
  return d->ode(d->arg, d->res, d->iw, d->w, 0) ? -1 : 0;
}

static int jacobian(sunrealtype t, N_Vector y, N_Vector fy, SUNMatrix a, void *user,
                    N_Vector tmp1, N_Vector tmp2, N_Vector tmp3) {
  hera_cvode *d = (hera_cvode *)user;
  const casadi_int *colind = d->pattern + 2, *row = d->pattern + 3 + d->nx;
  sunrealtype **cols = SUNDenseMatrix_Cols(a);
  int i, k;
  (void)fy, (void)tmp1, (void)tmp2, (void)tmp3;
  if (d->watch && hera_signalled) return -1;
  /* jac_cl_dae: (t, x, z, p, u, out_ode, out_alg, out_quad, out_zero) -> 20 blocks, the
   * second of which is d(ode)/dx */
  set_inputs(d, t, y, 9, 20);
  d->res[1] = d->nz;
  if (d->jac(d->arg, d->res, d->iw, d->w, 0)) return -1;
  for (i = 0; i < d->nx; ++i) {
    memset(cols[i], 0, d->nx * sizeof(double));
    for (k = (int)colind[i]; k < colind[i + 1]; ++k) cols[i][row[k]] = d->nz[k];
  }
  return 0;
}

void hera_cvode_free(hera_cvode *d) {
  if (!d) return;
  if (d->mem) CVodeFree(&d->mem);
  if (d->ls) SUNLinSolFree(d->ls);
  if (d->a) SUNMatDestroy(d->a);
  if (d->y) N_VDestroy(d->y);
  if (d->ctx) SUNContext_Free(&d->ctx);
  free(d->arg), free(d->res), free(d->iw), free(d->w), free(d->nz), free(d->p);
  free(d->parg), free(d->pres), free(d->piw), free(d->pw), free(d->lo), free(d->hi);
  free(d->py), free(d->pq);
  free(d);
}

/* A driver of the ODE ``ode`` (nx states, np parameters) and its Jacobian ``jac`` with the
 * CCS ``pattern``; sz_*: the larger of the two functions' work sizes. NULL on failure. */
hera_cvode *hera_cvode_new(int nx, int np, casadi_fn ode, casadi_fn jac,
                           const casadi_int *pattern, int sz_arg, int sz_res, int sz_iw,
                           int sz_w, double rtol, double atol, long max_steps) {
  hera_cvode *d = calloc(1, sizeof(hera_cvode));
  if (!d) return 0;
  d->nx = nx, d->np = np, d->ode = ode, d->jac = jac, d->pattern = pattern;
  d->arg = calloc(sz_arg < 9 ? 9 : sz_arg, sizeof(double *));
  d->res = calloc(sz_res < 20 ? 20 : sz_res, sizeof(double *));
  d->iw = calloc(sz_iw + 1, sizeof(casadi_int));
  d->w = calloc(sz_w + 1, sizeof(double));
  d->nz = calloc(pattern[2 + nx] + 1, sizeof(double));
  d->p = calloc(np + 1, sizeof(double));
  if (!d->arg || !d->res || !d->iw || !d->w || !d->nz || !d->p ||
      SUNContext_Create(0, &d->ctx)) {
    hera_cvode_free(d);
    return 0;
  }
  SUNContext_ClearErrHandlers(d->ctx); /* nothing printed: a failure is a return flag */
  d->y = N_VNew_Serial(nx, d->ctx);
  d->a = d->y ? SUNDenseMatrix(nx, nx, d->ctx) : 0;
  d->ls = d->a ? SUNLinSol_Dense(d->y, d->a, d->ctx) : 0;
  d->mem = d->ls ? CVodeCreate(CV_BDF, d->ctx) : 0;
  if (!d->mem || CVodeInit(d->mem, rhs, 0.0, d->y) || CVodeSStolerances(d->mem, rtol, atol) ||
      CVodeSetUserData(d->mem, d) || CVodeSetMaxNumSteps(d->mem, max_steps) ||
      CVodeSetLinearSolver(d->mem, d->ls, d->a) || CVodeSetJacFn(d->mem, jacobian)) {
    hera_cvode_free(d);
    return 0;
  }
  return d;
}

/* Integrate from x0 at tau = 0 with the parameters p to the n grid points (increasing, the
 * last one the stop); xout: n states of nx, one after another; counts: steps, right-hand
 * sides, Jacobians of this call. 0 on success, HERA_INTERRUPTED when SIGINT or SIGTERM
 * arrived (watched only with ``watch``: a call from the main thread), else CVODE's flag (the
 * states up to the failure are written, the rest left as they were). */
int hera_cvode_run(hera_cvode *d, const double *x0, const double *p, int n,
                   const double *grid, double *xout, long *counts, int watch) {
  int i, flag;
  double t;
  d->watch = watch;
  if (watch) hera_watch();
  memcpy(d->p, p, d->np * sizeof(double));
  memcpy(N_VGetArrayPointer(d->y), x0, d->nx * sizeof(double));
  flag = CVodeReInit(d->mem, 0.0, d->y); /* the counters start again from zero too */
  if (!flag) flag = CVodeSetStopTime(d->mem, grid[n - 1]);
  for (i = 0; i < n && flag >= 0; ++i) {
    flag = CVode(d->mem, grid[i], d->y, &t, CV_NORMAL);
    if (flag >= 0)
      memcpy(xout + (size_t)i * d->nx, N_VGetArrayPointer(d->y), d->nx * sizeof(double));
  }
  return run_end(d->mem, counts, watch, flag);
}

/* The outputs functions of the scans: ``point_y`` (x [nx], r [nr], c [nc], p [npl]) -> (y
 * [ny]) and ``point_q`` (the same arguments) -> (q [nq]), the closed loop's outputs and its
 * table queries, dense, with the larger of their work sizes; lo, hi: the data range of the
 * nq queries; iy: the positions in y of h, V, V_c_eff, fuel_kerosene and fuel_h2. 0 on
 * success, HERA_NO_MEMORY. */
int hera_cvode_set_point(hera_cvode *d, casadi_fn point_y, casadi_fn point_q, int sz_arg,
                         int sz_res, int sz_iw, int sz_w, int nr, int nc, int npl, int ny,
                         int nq, const double *lo, const double *hi, const int *iy) {
  free(d->parg), free(d->pres), free(d->piw), free(d->pw), free(d->lo), free(d->hi);
  free(d->py), free(d->pq);
  d->point_y = point_y, d->point_q = point_q;
  d->nr = nr, d->nc = nc, d->npl = npl, d->ny = ny, d->nq = nq;
  d->parg = calloc(sz_arg < 4 ? 4 : sz_arg, sizeof(double *));
  d->pres = calloc(sz_res < 1 ? 1 : sz_res, sizeof(double *));
  d->piw = calloc(sz_iw + 1, sizeof(casadi_int));
  d->pw = calloc(sz_w + 1, sizeof(double));
  d->lo = calloc(nq + 1, sizeof(double));
  d->hi = calloc(nq + 1, sizeof(double));
  d->py = calloc(ny + 1, sizeof(double));
  d->pq = calloc(nq + 1, sizeof(double));
  if (!d->parg || !d->pres || !d->piw || !d->pw || !d->lo || !d->hi || !d->py || !d->pq) {
    d->point_y = d->point_q = 0;
    return HERA_NO_MEMORY;
  }
  memcpy(d->lo, lo, nq * sizeof(double));
  memcpy(d->hi, hi, nq * sizeof(double));
  memcpy(d->iy, iy, 5 * sizeof(int));
  return 0;
}

/* 1 when a query q (nq) lies outside the data range. */
static int queries_failed(const hera_cvode *d, const double *q) {
  int k;
  for (k = 0; k < d->nq; ++k)
    if (q[k] < d->lo[k] || q[k] > d->hi[k]) return 1;
  return 0;
}

/* A run's checks at a point: a state not finite, a tank empty (its fuel output below zero)
 * or, where q is given, a query outside the data. 1: failed. */
static int check_failed(const hera_cvode *d, const double *x, const double *y,
                        const double *q) {
  int k;
  for (k = 0; k < d->nx; ++k)
    if (!isfinite(x[k])) return 1;
  if (y[d->iy[3]] < 0.0 || y[d->iy[4]] < 0.0) return 1;
  return q ? queries_failed(d, q) : 0;
}

/* Where a scan stops: HERA_CHECK_FAILED at a point where check_failed says so (the queries
 * tested where q is given); HERA_PHASE_ENDED where the phase's end test holds; 0: go on.
 * end: {targets test (1) or the time limit alone (0), h target [m], its tolerance [m], the
 * speed tolerance [m/s], hold [s], the phase's time limit [s] (inf: none)}; *reached: since
 * when the targets have been met without a break [s] (NaN: not met at the last point),
 * carried from call to call (a second test at the same point leaves it as the first did).
 * The same tests, in the same arithmetic, as the simulator's scan of the points
 * (hera_sym.sim.simulator), which decides what the points mean: this one only stops the
 * integration there. */
static int scan_stop(const hera_cvode *d, const double *x, const double *y, const double *q,
                     double t, const double *end, double *reached) {
  if (check_failed(d, x, y, q)) return HERA_CHECK_FAILED;
  if (end[0] == 0.0) /* a timed phase: its limit only */
    return t >= end[5] - 1e-9 ? HERA_PHASE_ENDED : 0;
  if (!(fabs(y[d->iy[0]] - end[1]) <= end[2] && fabs(y[d->iy[1]] - y[d->iy[2]]) <= end[3]))
    *reached = NAN; /* outside the bands: held only while met */
  else if (isnan(*reached))
    *reached = t;
  if (!isnan(*reached) && t >= *reached + end[4] - 1e-9) return HERA_PHASE_ENDED;
  return t >= end[5] - 1e-9 ? HERA_PHASE_ENDED : 0;
}

/* One function of the scan's outputs (point_y or point_q) at a point (state x, setpoints r,
 * controller c, plant parameters pl) into out (d->py or d->pq), then into the i-th column of
 * rows (ny or nq rows of n: each output and query a row of its own over the n points, as a
 * run's results hold them, so that a caller reading one reads contiguous memory and nothing
 * is copied). 0 on success. */
static int eval_at(hera_cvode *d, casadi_fn f, const double *x, const double *r,
                   const double *c, const double *pl, double *out, int m, int n, int i,
                   double *rows) {
  int k;
  d->parg[0] = x;
  d->parg[1] = r;
  d->parg[2] = c;
  d->parg[3] = pl;
  d->pres[0] = out;
  if (f(d->parg, d->pres, d->piw, d->pw, 0)) return 1;
  for (k = 0; k < m; ++k) rows[(size_t)k * n + i] = out[k];
  return 0;
}

/* The setpoints of scan point i: one column for every point (r_cols 1) or one each */
#define SCAN_R(i) (r + (r_cols > 1 ? (size_t)(i) * d->nr : 0))
#define SCAN_Y(i) eval_at(d, d->point_y, xout + (size_t)(i) * d->nx, SCAN_R(i), c, pl, d->py, \
                          d->ny, n, i, yout)
#define SCAN_Q(i) eval_at(d, d->point_q, xout + (size_t)(i) * d->nx, SCAN_R(i), c, pl, d->pq, \
                          d->nq, n, i, qout)

/* The first of the scan's points from..to-1 (states in xout, their other checks passed)
 * whose queries fail, their queries written into qout; ``to`` when none does, -1 when the
 * queries' function failed. *checked counts the points tested. */
static int first_failing(hera_cvode *d, int from, int to, const double *r, int r_cols,
                         const double *c, const double *pl, int n, const double *xout,
                         double *qout, int *checked) {
  int j;
  for (j = from; j < to; ++j) {
    if (SCAN_Q(j)) return -1;
    ++*checked;
    if (queries_failed(d, d->pq)) return j;
  }
  return to;
}

/* As hera_cvode_run, and at every grid point the outputs (hera_cvode_set_point) at the state
 * with the setpoints r (nr a point: the same for every point when r_cols is 1, else one
 * column per point), the controller c and the plant parameters pl into yout and qout (ny and
 * nq rows of n, an output's or a query's values at the points in a row), stopping after the
 * point where scan_stop says so; tt: the points' times [s].
 *
 * The outputs and the checks on states and fuels are evaluated at every point; the table
 * queries at the first point reached after each of CVODE's steps (at every point where the
 * steps are shorter than the grid's) and, where the scan stops (a failed check, a phase's
 * end, an integration failure) or its call ends, at that point and at every point since
 * the last one tested, and the scan stops at the first that fails: a run stops where a
 * test of every point stops it, unless it leaves the data and comes back between two
 * tested points before a later one that passes. qout holds NaN where the queries were not
 * evaluated.
 * *done: the points written (states, outputs, queries), those before a failure included;
 * *stopped: why it stopped at its last point (scan_stop's answer), 0 when it did not;
 * *checked: the points whose queries were evaluated. */
int hera_cvode_scan(hera_cvode *d, const double *x0, const double *p, int n,
                    const double *grid, const double *tt, const double *r, int r_cols,
                    const double *c, const double *pl, const double *end, double *reached,
                    double *xout, double *yout, double *qout, int *done, int *stopped,
                    int *checked, long *counts, int watch) {
  int i, k, flag, stop = 0, from = 0, tested;
  long steps = 0, seen = -1;
  double t, *x;
  *done = 0;
  *stopped = 0;
  *checked = 0;
  if (!d->point_y || !d->point_q) return HERA_POINT_FAILED;
  d->watch = watch;
  if (watch) hera_watch();
  memcpy(d->p, p, d->np * sizeof(double));
  memcpy(N_VGetArrayPointer(d->y), x0, d->nx * sizeof(double));
  flag = CVodeReInit(d->mem, 0.0, d->y);
  if (!flag) flag = CVodeSetStopTime(d->mem, grid[n - 1]);
  for (i = 0; i < n && flag >= 0 && !stop; ++i) {
    flag = CVode(d->mem, grid[i], d->y, &t, CV_NORMAL);
    if (flag < 0) break;
    x = xout + (size_t)i * d->nx;
    memcpy(x, N_VGetArrayPointer(d->y), d->nx * sizeof(double));
    CVodeGetNumSteps(d->mem, &steps);
    tested = steps != seen; /* a step since the queries were last evaluated */
    if (SCAN_Y(i) || (tested && SCAN_Q(i))) {
      flag = HERA_POINT_FAILED;
      break;
    }
    if (!tested)
      for (k = 0; k < d->nq; ++k) qout[(size_t)k * n + i] = NAN;
    *done = i + 1;
    stop = scan_stop(d, x, d->py, tested ? d->pq : 0, tt[i], end, reached);
    if (!tested && (stop || i == n - 1)) { /* the scan stops here: its queries too */
      tested = 1;
      if (SCAN_Q(i)) {
        flag = HERA_POINT_FAILED;
        break;
      }
      stop = scan_stop(d, x, d->py, d->pq, tt[i], end, reached);
    }
    if (tested) {
      ++*checked;
      seen = steps;
      if (stop || i == n - 1) { /* the points since the last test are tested too */
        k = first_failing(d, from, i, r, r_cols, c, pl, n, xout, qout, checked);
        if (k < 0) {
          flag = HERA_POINT_FAILED;
          break;
        }
        if (k < i) {
          *done = k + 1;
          stop = HERA_CHECK_FAILED;
        }
      }
      from = i + 1;
    }
    *stopped = stop;
  }
  if (flag < 0 && !(watch && hera_signalled) && *done > from) {
    /* the integration or an outputs function failed: the run stops at the last point
     * written, which is tested as every stop, with the points since the last test (their
     * states and fuels were) */
    k = first_failing(d, from, *done, r, r_cols, c, pl, n, xout, qout, checked);
    if (k < 0) {
      flag = HERA_POINT_FAILED;
    } else if (k < *done) { /* a check failed there or before: the run stops there */
      *done = k + 1;
      *stopped = HERA_CHECK_FAILED;
      flag = 0;
    }
  }
  return run_end(d->mem, counts, watch, flag);
}

/* CVODE's name of a return flag (e.g. "CV_TOO_MUCH_WORK") into buf. */
void hera_cvode_flag_name(int flag, char *buf, int size) {
  char *name = CVodeGetReturnFlagName(flag);
  buf[0] = 0;
  if (name) {
    strncpy(buf, name, size - 1);
    buf[size - 1] = 0;
    free(name);
  }
}


/* ---- The tuner's phases: the cost's quadratures and its adjoint --------------------------
 *
 * A phase is the closed loop with the cost integrands on tau in [0, 1] (the tuner's library:
 * tuning_dae (t, x, z, p, u) -> (ode, alg, quad, zero), its Jacobian jac_tuning_dae and its
 * reverse derivative adj1_tuning_dae). hera_phase_forward integrates y = [x; q] (the
 * quadratures as states, in the error test as CVODES' quad_err_con) and keeps every step's
 * x and dx/dtau; hera_phase_backward integrates the adjoint on the way back, in s = 1 - tau:
 *
 *   d lambda / ds = adj_x (x(tau), seeds lambda, mu) = (d ode/dx)^T lambda + (d quad/dx)^T mu
 *   d nu / ds     = adj_p[sens] (the same call)
 *
 * from lambda = adj_xf, nu = 0; mu = adj_qf is constant (the quadratures feed nothing back).
 * Then adj_x0 = lambda(s = 1) and the gradient in the sensitive parameters is nu(s = 1). x(tau)
 * between two steps is the cubic Hermite interpolant of their states and derivatives (as
 * CVODES' adjoint interpolates); the backward Newton iteration's Jacobian is d ode/dx
 * transposed (nu's rows of it are left out: nu feeds nothing back, so the iteration converges
 * as lambda's does). One evaluation of the reverse derivative per backward right-hand side,
 * and the forward steps are never recomputed. */

typedef struct {
  int nx, nq, np, ns;
  int *sens; /* the sensitive parameters: indices into p */
  casadi_fn dae, jac, adj;
  const casadi_int *pat_x, *pat_q; /* d(ode)/dx, d(quad)/dx in CCS */
  int slot_x, slot_q;              /* their outputs of jac */
  const double **arg;
  double **res;
  casadi_int *iw;
  double *w, *nz_x, *nz_q, *p, *adj_p, *mu, *xi;
  double t;
  /* the trajectory of the last forward run: n points of tau, x, dx/dtau */
  int n, cap, cursor;
  long max_steps; /* of a forward run (CV_ONE_STEP: CVODE's limit is per call); < 0: none */
  int watch;      /* as hera_cvode's */
  double *tau, *xs, *fs;
  SUNContext ctx;
  void *fmem, *bmem;
  N_Vector y, z, dky;
  SUNMatrix fa, ba;
  SUNLinearSolver fls, bls;
} hera_phase;

static void phase_inputs(hera_phase *d, sunrealtype t, const double *x, int n_arg, int n_res) {
  memset(d->arg, 0, n_arg * sizeof(double *));
  memset(d->res, 0, n_res * sizeof(double *));
  d->t = t;
  d->arg[0] = &d->t;
  d->arg[1] = x;
  d->arg[3] = d->p;
}

static int phase_rhs(sunrealtype t, N_Vector y, N_Vector ydot, void *user) {
  hera_phase *d = (hera_phase *)user;
  double *yd = N_VGetArrayPointer(ydot);
  if (d->watch && hera_signalled) return -1;
  phase_inputs(d, t, N_VGetArrayPointer(y), 5, 4);
  d->res[0] = yd;
  d->res[2] = yd + d->nx;
  return d->dae(d->arg, d->res, d->iw, d->w, 0) ? -1 : 0;
}

/* scatter a CCS block (rows r0.., the pattern's columns) into dense columns, transposed or
 * not */
static void scatter(sunrealtype **cols, const casadi_int *pat, const double *nz, int r0,
                    int transposed) {
  casadi_int ncol = pat[1], c, k;
  const casadi_int *colind = pat + 2, *row = pat + 3 + ncol;
  for (c = 0; c < ncol; ++c)
    for (k = colind[c]; k < colind[c + 1]; ++k) {
      if (transposed)
        cols[row[k]][c] = nz[k];
      else
        cols[c][r0 + row[k]] = nz[k];
    }
}

static int phase_jac_at(hera_phase *d, sunrealtype t, const double *x) {
  phase_inputs(d, t, x, 9, 20);
  d->res[d->slot_x] = d->nz_x;
  d->res[d->slot_q] = d->nz_q;
  return d->jac(d->arg, d->res, d->iw, d->w, 0) ? -1 : 0;
}

static int phase_jacobian(sunrealtype t, N_Vector y, N_Vector fy, SUNMatrix a, void *user,
                          N_Vector tmp1, N_Vector tmp2, N_Vector tmp3) {
  hera_phase *d = (hera_phase *)user;
  sunrealtype **cols = SUNDenseMatrix_Cols(a);
  int i, n = d->nx + d->nq;
  (void)fy, (void)tmp1, (void)tmp2, (void)tmp3;
  if ((d->watch && hera_signalled) || phase_jac_at(d, t, N_VGetArrayPointer(y))) return -1;
  for (i = 0; i < n; ++i) memset(cols[i], 0, n * sizeof(double));
  scatter(cols, d->pat_x, d->nz_x, 0, 0);
  scatter(cols, d->pat_q, d->nz_q, d->nx, 0);
  return 0;
}

/* x at tau (cubic Hermite between the two stored steps around it) into d->xi */
static void phase_state(hera_phase *d, double tau) {
  int i = d->cursor, k, nx = d->nx;
  double h, s, h00, h10, h01, h11;
  const double *x0, *x1, *f0, *f1;
  while (i > 0 && d->tau[i] > tau) --i;
  while (i < d->n - 2 && d->tau[i + 1] < tau) ++i;
  d->cursor = i;
  h = d->tau[i + 1] - d->tau[i];
  s = h > 0 ? (tau - d->tau[i]) / h : 0.0;
  h00 = (1 + 2 * s) * (1 - s) * (1 - s), h10 = s * (1 - s) * (1 - s);
  h01 = s * s * (3 - 2 * s), h11 = s * s * (s - 1);
  x0 = d->xs + (size_t)i * nx, x1 = x0 + nx;
  f0 = d->fs + (size_t)i * nx, f1 = f0 + nx;
  for (k = 0; k < nx; ++k)
    d->xi[k] = h00 * x0[k] + h * h10 * f0[k] + h01 * x1[k] + h * h11 * f1[k];
}

static int phase_adjoint_rhs(sunrealtype s, N_Vector z, N_Vector zdot, void *user) {
  hera_phase *d = (hera_phase *)user;
  double *zd = N_VGetArrayPointer(zdot);
  int k;
  if (d->watch && hera_signalled) return -1;
  phase_state(d, 1.0 - s);
  /* adj1_tuning_dae: (t, x, z, p, u, out_ode, out_alg, out_quad, out_zero, adj_ode, adj_alg,
   * adj_quad, adj_zero) -> (adj_t, adj_x, adj_z, adj_p, adj_u); the nominal outputs unused */
  phase_inputs(d, 1.0 - s, d->xi, 13, 5);
  d->arg[9] = N_VGetArrayPointer(z);
  d->arg[11] = d->mu;
  d->res[1] = zd;
  d->res[3] = d->adj_p;
  if (d->adj(d->arg, d->res, d->iw, d->w, 0)) return -1;
  for (k = 0; k < d->ns; ++k) zd[d->nx + k] = d->adj_p[d->sens[k]];
  return 0;
}

static int phase_adjoint_jacobian(sunrealtype s, N_Vector z, N_Vector fz, SUNMatrix a,
                                  void *user, N_Vector tmp1, N_Vector tmp2, N_Vector tmp3) {
  hera_phase *d = (hera_phase *)user;
  sunrealtype **cols = SUNDenseMatrix_Cols(a);
  int i, n = d->nx + d->ns;
  (void)z, (void)fz, (void)tmp1, (void)tmp2, (void)tmp3;
  if (d->watch && hera_signalled) return -1;
  phase_state(d, 1.0 - s);
  if (phase_jac_at(d, 1.0 - s, d->xi)) return -1;
  for (i = 0; i < n; ++i) memset(cols[i], 0, n * sizeof(double));
  scatter(cols, d->pat_x, d->nz_x, 0, 1);
  return 0;
}

void hera_phase_free(hera_phase *d) {
  if (!d) return;
  if (d->fmem) CVodeFree(&d->fmem);
  if (d->bmem) CVodeFree(&d->bmem);
  if (d->fls) SUNLinSolFree(d->fls);
  if (d->bls) SUNLinSolFree(d->bls);
  if (d->fa) SUNMatDestroy(d->fa);
  if (d->ba) SUNMatDestroy(d->ba);
  if (d->y) N_VDestroy(d->y);
  if (d->z) N_VDestroy(d->z);
  if (d->dky) N_VDestroy(d->dky);
  if (d->ctx) SUNContext_Free(&d->ctx);
  free(d->arg), free(d->res), free(d->iw), free(d->w), free(d->nz_x), free(d->nz_q);
  free(d->p), free(d->adj_p), free(d->mu), free(d->xi), free(d->sens);
  free(d->tau), free(d->xs), free(d->fs);
  free(d);
}

static int phase_solver(hera_phase *d, int n, CVRhsFn f, CVLsJacFn jac, N_Vector v,
                        SUNMatrix *a, SUNLinearSolver *ls, void **mem, double rtol,
                        double atol, long max_steps) {
  *a = SUNDenseMatrix(n, n, d->ctx);
  *ls = *a ? SUNLinSol_Dense(v, *a, d->ctx) : 0;
  *mem = *ls ? CVodeCreate(CV_BDF, d->ctx) : 0;
  return !*mem || CVodeInit(*mem, f, 0.0, v) || CVodeSStolerances(*mem, rtol, atol) ||
         CVodeSetUserData(*mem, d) || CVodeSetMaxNumSteps(*mem, max_steps) ||
         CVodeSetLinearSolver(*mem, *ls, *a) || CVodeSetJacFn(*mem, jac);
}

/* A phase driver: nx states, nq quadratures, np parameters of which the ns ``sens`` are
 * differentiated; the functions dae, jac (d(ode)/dx in output slot_x with pattern pat_x,
 * d(quad)/dx in slot_q with pat_q) and adj; sz_*: the largest work sizes. NULL on failure. */
hera_phase *hera_phase_new(int nx, int nq, int np, int ns, const int *sens, casadi_fn dae,
                           casadi_fn jac, casadi_fn adj, const casadi_int *pat_x,
                           const casadi_int *pat_q, int slot_x, int slot_q, int sz_arg,
                           int sz_res, int sz_iw, int sz_w, double rtol, double atol,
                           long max_steps) {
  hera_phase *d = calloc(1, sizeof(hera_phase));
  if (!d) return 0;
  d->nx = nx, d->nq = nq, d->np = np, d->ns = ns;
  d->dae = dae, d->jac = jac, d->adj = adj, d->pat_x = pat_x, d->pat_q = pat_q;
  d->slot_x = slot_x, d->slot_q = slot_q;
  d->max_steps = max_steps ? max_steps : 500; /* CVODE's reading of 0: its default */
  d->arg = calloc(sz_arg < 13 ? 13 : sz_arg, sizeof(double *));
  d->res = calloc(sz_res < 20 ? 20 : sz_res, sizeof(double *));
  d->iw = calloc(sz_iw + 1, sizeof(casadi_int));
  d->w = calloc(sz_w + 1, sizeof(double));
  d->nz_x = calloc(pat_x[2 + pat_x[1]] + 1, sizeof(double));
  d->nz_q = calloc(pat_q[2 + pat_q[1]] + 1, sizeof(double));
  d->p = calloc(np + 1, sizeof(double));
  d->adj_p = calloc(np + 1, sizeof(double));
  d->mu = calloc(nq + 1, sizeof(double));
  d->xi = calloc(nx + 1, sizeof(double));
  d->sens = calloc(ns + 1, sizeof(int));
  if (!d->arg || !d->res || !d->iw || !d->w || !d->nz_x || !d->nz_q || !d->p || !d->adj_p ||
      !d->mu || !d->xi || !d->sens || SUNContext_Create(0, &d->ctx)) {
    hera_phase_free(d);
    return 0;
  }
  memcpy(d->sens, sens, ns * sizeof(int));
  SUNContext_ClearErrHandlers(d->ctx);
  d->y = N_VNew_Serial(nx + nq, d->ctx);
  d->z = N_VNew_Serial(nx + ns, d->ctx);
  d->dky = N_VNew_Serial(nx + nq, d->ctx);
  if (!d->y || !d->z || !d->dky ||
      phase_solver(d, nx + nq, phase_rhs, phase_jacobian, d->y, &d->fa, &d->fls, &d->fmem,
                   rtol, atol, max_steps) ||
      phase_solver(d, nx + ns, phase_adjoint_rhs, phase_adjoint_jacobian, d->z, &d->ba,
                   &d->bls, &d->bmem, rtol, atol, max_steps)) {
    hera_phase_free(d);
    return 0;
  }
  return d;
}

/* keep tau and the first nx entries of y and ydot as the trajectory's next point */
static int phase_keep(hera_phase *d, double tau, const double *y, const double *ydot) {
  int nx = d->nx;
  if (d->n == d->cap) {
    int cap = d->cap ? 2 * d->cap : 256;
    double *t = realloc(d->tau, cap * sizeof(double));
    double *x = t ? realloc(d->xs, (size_t)cap * nx * sizeof(double)) : 0;
    double *f = x ? realloc(d->fs, (size_t)cap * nx * sizeof(double)) : 0;
    if (t) d->tau = t;
    if (x) d->xs = x;
    if (f) d->fs = f;
    if (!f) return HERA_NO_MEMORY;
    d->cap = cap;
  }
  d->tau[d->n] = tau;
  memcpy(d->xs + (size_t)d->n * nx, y, nx * sizeof(double));
  memcpy(d->fs + (size_t)d->n * nx, ydot, nx * sizeof(double));
  ++d->n;
  return 0;
}

/* Integrate the phase from x0 with the parameters p over tau in [0, 1], keeping its
 * trajectory; xf, qf: the final state and the quadratures; counts: steps, right-hand sides,
 * Jacobians. 0, HERA_INTERRUPTED, HERA_NO_MEMORY or CVODE's flag. */
int hera_phase_forward(hera_phase *d, const double *x0, const double *p, double *xf,
                       double *qf, long *counts, int watch) {
  int flag;
  double t = 0.0, *y = N_VGetArrayPointer(d->y);
  d->watch = watch;
  if (watch) hera_watch();
  memcpy(d->p, p, d->np * sizeof(double));
  memcpy(y, x0, d->nx * sizeof(double));
  memset(y + d->nx, 0, d->nq * sizeof(double));
  d->n = 0, d->cursor = 0;
  flag = CVodeReInit(d->fmem, 0.0, d->y);
  if (!flag) flag = CVodeSetStopTime(d->fmem, 1.0);
  if (!flag) flag = phase_rhs(0.0, d->y, d->dky, d) ? CV_RHSFUNC_FAIL : 0;
  if (!flag) flag = phase_keep(d, 0.0, y, N_VGetArrayPointer(d->dky));
  while (!flag && t < 1.0) {
    if (d->max_steps > 0 && d->n > d->max_steps) {
      flag = CV_TOO_MUCH_WORK;
      break;
    }
    flag = CVode(d->fmem, 1.0, d->y, &t, CV_ONE_STEP);
    if (flag >= 0) flag = CVodeGetDky(d->fmem, t, 1, d->dky);
    if (flag >= 0) flag = phase_keep(d, t, y, N_VGetArrayPointer(d->dky));
  }
  if (flag >= 0) {
    memcpy(xf, y, d->nx * sizeof(double));
    memcpy(qf, y + d->nx, d->nq * sizeof(double));
  } else {
    d->n = 0; /* no trajectory to go back along */
  }
  return run_end(d->fmem, counts, watch, flag);
}

/* The adjoint of the last forward run: the seeds adj_xf (nx) and adj_qf (nq) of its outputs
 * give adj_x0 (nx) and adj_ps (ns: the sensitive parameters'); counts as forward's. 1 when
 * there is no trajectory, else as hera_phase_forward. */
int hera_phase_backward(hera_phase *d, const double *adj_xf, const double *adj_qf,
                        double *adj_x0, double *adj_ps, long *counts, int watch) {
  int flag;
  double s = 0.0, *z = N_VGetArrayPointer(d->z);
  if (d->n < 2) return 1;
  d->watch = watch;
  if (watch) hera_watch();
  memcpy(d->mu, adj_qf, d->nq * sizeof(double));
  memcpy(z, adj_xf, d->nx * sizeof(double));
  memset(z + d->nx, 0, d->ns * sizeof(double));
  d->cursor = d->n - 2;
  flag = CVodeReInit(d->bmem, 0.0, d->z);
  if (!flag) flag = CVodeSetStopTime(d->bmem, 1.0);
  if (!flag) flag = CVode(d->bmem, 1.0, d->z, &s, CV_NORMAL);
  if (flag >= 0) {
    memcpy(adj_x0, z, d->nx * sizeof(double));
    memcpy(adj_ps, z + d->nx, d->ns * sizeof(double));
  }
  return run_end(d->bmem, counts, watch, flag);
}
