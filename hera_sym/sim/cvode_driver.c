/* CVODE (SUNDIALS 7) driving hera's compiled closed loop: the ODE and its Jacobian are the
 * CasADi-generated C functions of the simulator's library, called through pointers with no
 * wrapper in between (hera_sym.sim.cvode loads this file's library and hands it them).
 *
 * One driver per simulator: BDF with Newton iterations on a dense LU of I - gamma J, J from
 * the generated Jacobian (CasADi's CCS pattern scattered into the dense matrix), scalar
 * tolerances. hera_cvode_run integrates the ODE in normalized time from tau = 0 to the last
 * point of a grid, stopping exactly there, and writes the state at every grid point.
 *
 * The SUNDIALS declarations below are the stable C API of SUNDIALS 7 (sunrealtype double,
 * sunindextype int, as the bundled build of scikit-sundae is configured); the library is
 * linked against that build by its file names.
 */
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
int CVodeGetNumSteps(void *mem, long *n);
int CVodeGetNumRhsEvals(void *mem, long *n);
int CVodeGetNumJacEvals(void *mem, long *n);
char *CVodeGetReturnFlagName(long flag);
void CVodeFree(void **mem);

#define CV_BDF 2
#define CV_NORMAL 1
#define HERA_INTERRUPTED (-1000) /* a run stopped by SIGINT or SIGTERM */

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
  SUNContext ctx;
  void *mem;
  N_Vector y;
  SUNMatrix a;
  SUNLinearSolver ls;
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
  if (hera_signalled) return -1; /* unrecoverable: CVODE stops */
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
  if (hera_signalled) return -1;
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
  CVodeGetNumSteps(d->mem, counts);
  CVodeGetNumRhsEvals(d->mem, counts + 1);
  CVodeGetNumJacEvals(d->mem, counts + 2);
  if (watch) {
    hera_unwatch();
    if (flag < 0 && hera_signalled) flag = HERA_INTERRUPTED;
    hera_signalled = 0;
  }
  return flag < 0 ? flag : 0;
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
