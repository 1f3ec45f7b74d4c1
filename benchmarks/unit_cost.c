/* The benchmarks' timing loop for one CasADi-generated C function, called as the CVODE
 * driver calls it (hera_sym/sim/cvode_driver.c): straight from C, through its pointer, with
 * no CasADi call or map in between. Timing a function through casadi's map instead adds its
 * per-column dispatch (about 0.25 us a call on this machine), which the driver never pays. */
#include <stddef.h>
#include <time.h>

typedef long long int casadi_int;
typedef int (*casadi_fn)(const double **arg, double **res, casadi_int *iw, double *w,
                         int mem);

/* Mean wall time [s] of one call of f over n_cols argument sets, each set called in turn,
 * the whole round repeat times. args: n_cols blocks of n_arg pointers (f's sz_arg: the
 * slots past its inputs are its scratch); res: f's sz_res pointers, shared by every call;
 * iw, w: its work arrays. *failed: increased by the calls that returned non-zero. */
double hera_time_calls(casadi_fn f, const double **args, int n_arg, double **res,
                       casadi_int *iw, double *w, int n_cols, int repeat, int *failed) {
  struct timespec a, b;
  int i, k, bad = 0;
  clock_gettime(CLOCK_MONOTONIC, &a);
  for (i = 0; i < repeat; ++i)
    for (k = 0; k < n_cols; ++k)
      bad += f(args + (size_t)k * n_arg, res, iw, w, 0) != 0;
  clock_gettime(CLOCK_MONOTONIC, &b);
  *failed += bad;
  return ((double)(b.tv_sec - a.tv_sec) + 1e-9 * (double)(b.tv_nsec - a.tv_nsec))
         / ((double)repeat * n_cols);
}
