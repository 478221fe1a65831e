/* ehsvctl EHA real-time model: the documented API of eha.h over the
 * CasADi-generated functions in eha_model.c.  No allocation, no globals:
 * every call works in the caller's eha_work.  p == NULL means EHA_P_DEFAULT. */
#include <math.h>
#include <string.h>

#include "eha.h"
#include "eha_model.h"

typedef int (*eha_fn)(const casadi_real**, casadi_real**, casadi_int*, casadi_real*, int);

static int eha_call(eha_fn f, const double** arg, double** res, eha_work* wk) {
  return f(arg, res, wk->iw, wk->w, 0);
}

static const double* eha_p(const double* p) { return p ? p : EHA_P_DEFAULT; }

int eha_initial_state(double x[EHA_NX], double x0, double load0, double psr0,
                      const double* p, eha_work* wk) {
  const double* arg[4] = {&x0, &load0, &psr0, eha_p(p)};
  double* res[1] = {x};
  if (!(psr0 > 0.0)) return -1;
  return eha_call(eha_init, arg, res, wk);
}

int eha_step_fixed(double x[EHA_NX], const double u[EHA_NU], const double* p, double h,
                   eha_work* wk, double* resid) {
  double xn[EHA_NX], r = 0.0;
  const double* arg[4] = {x, u, eha_p(p), &h};
  double* res[2] = {xn, &r};
  int k, flag = eha_call(eha_step, arg, res, wk);
  if (flag) return flag;
  for (k = 0; k < EHA_NX; ++k) {
    if (!isfinite(xn[k])) return -2;
  }
  memcpy(x, xn, sizeof xn);
  if (resid) *resid = r;
  return 0;
}

int eha_outputs(const double x[EHA_NX], const double u[EHA_NU], const double* p,
                eha_work* wk, double y[EHA_NY]) {
  const double* arg[3] = {x, u, eha_p(p)};
  double* res[1] = {y};
  return eha_call(eha_out, arg, res, wk);
}

int eha_derivatives(const double x[EHA_NX], const double u[EHA_NU], const double* p,
                    eha_work* wk, double xdot[EHA_NX]) {
  const double* arg[3] = {x, u, eha_p(p)};
  double* res[1] = {xdot};
  return eha_call(eha_ode, arg, res, wk);
}
