/* A small FMI 3.0 Model Exchange importer, the way the FMI reference importer
 * drives an FMU: it reads every declared variable (time included) at its first
 * sample, sets inputs at events, and probes undeclared value references, then
 * integrates with fixed-step classical Runge-Kutta (RK4).  Written for
 * ehsvctl's tests and `export --check`; it uses only the FMI 3 headers.
 *
 *   fmi3_importer LIB.so TOKEN SCENARIO.csv --h S --dt S --time-vr VR
 *       --vrs VR,VR,...   every declared Float64 value reference but time
 *       --in NAME=VR ...  inputs, read from the CSV columns of that name
 *       --out NAME=VR ... outputs, printed as CSV columns
 *       [--p VR=VALUE ...] parameters set in Initialization Mode
 *
 * SCENARIO.csv: header with t and the inputs' names; linear between distinct
 * times, a time given twice is a step (taken at an event).  stdout: CSV
 * t,<outputs> every --dt.  stderr ends with one JSON line of the probes. */
#define _POSIX_C_SOURCE 200809L
#include <dlfcn.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi3FunctionTypes.h"

#define MAXV 1024
#define MAXIO 16

typedef struct { const char* name; fmi3ValueReference vr; int col; } io_t;

static int fail(const char* msg, const char* what) {
  fprintf(stderr, "fmi3_importer: %s%s\n", msg, what ? what : "");
  return 2;
}

static void logger(fmi3InstanceEnvironment env, fmi3Status status, fmi3String category,
                   fmi3String message) {
  (void)env;
  fprintf(stderr, "fmi3_importer: FMU log [%d] %s: %s\n", (int)status, category, message);
}

/* --- the scenario table ---------------------------------------------------------------- */
typedef struct { double* t; double* u[MAXIO]; int n, cap, nu; } table;

static int read_csv(const char* path, table* tab, io_t* in, int n_in) {
  char line[8192];
  int col_t = -1, ncol = 0, k;
  FILE* fp = fopen(path, "r");
  if (!fp) return fail("cannot open ", path);
  if (!fgets(line, sizeof line, fp)) { fclose(fp); return fail("empty file ", path); }
  for (char* tok = strtok(line, ",\r\n"); tok; tok = strtok(NULL, ",\r\n"), ++ncol) {
    if (!strcmp(tok, "t")) col_t = ncol;
    for (k = 0; k < n_in; ++k) if (!strcmp(tok, in[k].name)) in[k].col = ncol;
  }
  if (col_t < 0) { fclose(fp); return fail("missing column t in ", path); }
  for (k = 0; k < n_in; ++k)
    if (in[k].col < 0) { fclose(fp); return fail("missing input column ", in[k].name); }
  memset(tab, 0, sizeof *tab);
  tab->nu = n_in;
  while (fgets(line, sizeof line, fp)) {
    double v[64];
    int c = 0;
    for (char* tok = strtok(line, ",\r\n"); tok && c < 64; tok = strtok(NULL, ",\r\n")) {
      char* end;
      v[c] = strtod(tok, &end);
      if (end == tok) { fclose(fp); return fail("non-numeric value in ", path); }
      ++c;
    }
    if (c == 0) continue;
    if (c < ncol) { fclose(fp); return fail("short row in ", path); }
    if (tab->n == tab->cap) {
      tab->cap = tab->cap ? 2 * tab->cap : 256;
      tab->t = realloc(tab->t, tab->cap * sizeof(double));
      for (k = 0; k < n_in; ++k) tab->u[k] = realloc(tab->u[k], tab->cap * sizeof(double));
    }
    tab->t[tab->n] = v[col_t];
    for (k = 0; k < n_in; ++k) tab->u[k][tab->n] = v[in[k].col];
    if (tab->n > 0 && tab->t[tab->n] < tab->t[tab->n - 1]) {
      fclose(fp); return fail("time decreases in ", path);
    }
    tab->n++;
  }
  fclose(fp);
  return tab->n < 1 ? fail("no data rows in ", path) : 0;
}

/* inputs at t; right = 1: right-continuous (after a step at t), 0: the left limit */
static void inputs_at(const table* tab, double t, int right, double* u) {
  int i = 0, k;
  if (right) while (i + 1 < tab->n && tab->t[i + 1] <= t) ++i;
  else while (i + 1 < tab->n && tab->t[i + 1] < t) ++i;
  for (k = 0; k < tab->nu; ++k) {
    double a = tab->u[k][i];
    if (i + 1 < tab->n && tab->t[i + 1] > tab->t[i] && t > tab->t[i]) {
      double s = (t - tab->t[i]) / (tab->t[i + 1] - tab->t[i]);
      a += (s > 1.0 ? 1.0 : s) * (tab->u[k][i + 1] - a);
    }
    u[k] = a;
  }
}

/* is t a step time of the table (a time given twice)? */
static int is_step(const table* tab, double t) {
  for (int i = 0; i + 1 < tab->n; ++i) if (tab->t[i] == t && tab->t[i + 1] == t) return 1;
  return 0;
}

/* --- the FMU ------------------------------------------------------------------------------ */
typedef struct {
  fmi3InstantiateModelExchangeTYPE* instantiate;
  fmi3FreeInstanceTYPE* free_instance;
  fmi3EnterInitializationModeTYPE* enter_init;
  fmi3ExitInitializationModeTYPE* exit_init;
  fmi3EnterEventModeTYPE* enter_event;
  fmi3UpdateDiscreteStatesTYPE* update_discrete;
  fmi3EnterContinuousTimeModeTYPE* enter_ct;
  fmi3SetTimeTYPE* set_time;
  fmi3SetContinuousStatesTYPE* set_x;
  fmi3GetContinuousStatesTYPE* get_x;
  fmi3GetContinuousStateDerivativesTYPE* get_dx;
  fmi3GetNumberOfContinuousStatesTYPE* get_nx;
  fmi3GetNumberOfEventIndicatorsTYPE* get_nz;
  fmi3GetEventIndicatorsTYPE* get_z;
  fmi3CompletedIntegratorStepTYPE* completed;
  fmi3GetFloat64TYPE* get;
  fmi3SetFloat64TYPE* set;
  fmi3TerminateTYPE* terminate;
} api_t;

#define LOAD(field, name)                                       \
  do {                                                          \
    *(void**)(&api->field) = dlsym(lib, name);                  \
    if (!api->field) return fail("missing FMI function ", name); \
  } while (0)

static int load_api(void* lib, api_t* api) {
  LOAD(instantiate, "fmi3InstantiateModelExchange");
  LOAD(free_instance, "fmi3FreeInstance");
  LOAD(enter_init, "fmi3EnterInitializationMode");
  LOAD(exit_init, "fmi3ExitInitializationMode");
  LOAD(enter_event, "fmi3EnterEventMode");
  LOAD(update_discrete, "fmi3UpdateDiscreteStates");
  LOAD(enter_ct, "fmi3EnterContinuousTimeMode");
  LOAD(set_time, "fmi3SetTime");
  LOAD(set_x, "fmi3SetContinuousStates");
  LOAD(get_x, "fmi3GetContinuousStates");
  LOAD(get_dx, "fmi3GetContinuousStateDerivatives");
  LOAD(get_nx, "fmi3GetNumberOfContinuousStates");
  LOAD(get_nz, "fmi3GetNumberOfEventIndicators");
  LOAD(get_z, "fmi3GetEventIndicators");
  LOAD(completed, "fmi3CompletedIntegratorStep");
  LOAD(get, "fmi3GetFloat64");
  LOAD(set, "fmi3SetFloat64");
  LOAD(terminate, "fmi3Terminate");
  return 0;
}

static int event_iteration(const api_t* api, fmi3Instance fmu) {
  fmi3Boolean need = fmi3True, term, nom, val, defined;
  fmi3Float64 next;
  int k;
  for (k = 0; need && k < 100; ++k)
    if (api->update_discrete(fmu, &need, &term, &nom, &val, &defined, &next) > fmi3Warning)
      return 1;
  return need ? 1 : 0;
}

static int set_inputs(const api_t* api, fmi3Instance fmu, const io_t* in, int n_in,
                      const double* u) {
  fmi3ValueReference vr[MAXIO];
  for (int k = 0; k < n_in; ++k) vr[k] = in[k].vr;
  return api->set(fmu, vr, (size_t)n_in, u, (size_t)n_in) > fmi3Warning;
}

/* derivatives at (t, x) with the inputs u */
static int deriv(const api_t* api, fmi3Instance fmu, const io_t* in, int n_in, double t,
                 const double* u, const double* x, double* dx, size_t nx) {
  if (api->set_time(fmu, t) > fmi3Warning) return 1;
  if (set_inputs(api, fmu, in, n_in, u)) return 1;
  if (api->set_x(fmu, x, nx) > fmi3Warning) return 1;
  return api->get_dx(fmu, dx, nx) > fmi3Warning;
}

static int parse_io(const char* text, io_t* io) {
  const char* eq = strchr(text, '=');
  char* end;
  if (!eq || eq == text) return 1;
  io->name = strndup(text, (size_t)(eq - text));
  io->vr = (fmi3ValueReference)strtoul(eq + 1, &end, 10);
  io->col = -1;
  return end == eq + 1 || *end != '\0';
}

int main(int argc, char** argv) {
  io_t in[MAXIO], out[MAXIO];
  fmi3ValueReference vrs[MAXV], pvr[MAXV], time_vr = 0;
  double pval[MAXV], h = 0.0, dt = 0.0;
  int n_in = 0, n_out = 0, n_vr = 0, n_p = 0, a, k, have_time = 0;
  const char *so, *token, *csv;
  if (argc < 4) return fail("usage: fmi3_importer LIB.so TOKEN SCENARIO.csv [options]", NULL);
  so = argv[1]; token = argv[2]; csv = argv[3];
  for (a = 4; a < argc; ++a) {
    const char* opt = argv[a];
    if (a + 1 >= argc) return fail("missing value after ", opt);
    const char* val = argv[++a];
    if (!strcmp(opt, "--h")) h = atof(val);
    else if (!strcmp(opt, "--dt")) dt = atof(val);
    else if (!strcmp(opt, "--time-vr")) { time_vr = (fmi3ValueReference)strtoul(val, NULL, 10); have_time = 1; }
    else if (!strcmp(opt, "--in") && n_in < MAXIO) { if (parse_io(val, &in[n_in++])) return fail("bad --in ", val); }
    else if (!strcmp(opt, "--out") && n_out < MAXIO) { if (parse_io(val, &out[n_out++])) return fail("bad --out ", val); }
    else if (!strcmp(opt, "--p") && n_p < MAXV) {
      char* end;
      pvr[n_p] = (fmi3ValueReference)strtoul(val, &end, 10);
      if (*end != '=') return fail("bad --p ", val);
      pval[n_p++] = atof(end + 1);
    } else if (!strcmp(opt, "--vrs")) {
      char* copy = strdup(val);
      for (char* tok = strtok(copy, ","); tok && n_vr < MAXV; tok = strtok(NULL, ","))
        vrs[n_vr++] = (fmi3ValueReference)strtoul(tok, NULL, 10);
      free(copy);
    } else return fail("unknown option ", opt);
  }
  if (!(h > 0.0) || !(dt >= h) || !have_time || !n_vr || !n_out)
    return fail("need --h > 0, --dt >= h, --time-vr, --vrs and --out", NULL);
  table tab;
  if (read_csv(csv, &tab, in, n_in)) return 2;
  void* lib = dlopen(so, RTLD_NOW | RTLD_LOCAL);
  if (!lib) return fail("dlopen failed: ", dlerror());
  api_t api;
  if (load_api(lib, &api)) return 2;

  fmi3Instance fmu = api.instantiate("importer", token, NULL, fmi3False, fmi3False, NULL, logger);
  if (!fmu) return fail("fmi3InstantiateModelExchange returned NULL", NULL);
  double t_end = tab.t[tab.n - 1], u[MAXIO];
  if (api.enter_init(fmu, fmi3False, 0.0, 0.0, fmi3True, t_end) > fmi3Warning)
    return fail("fmi3EnterInitializationMode failed", NULL);
  for (k = 0; k < n_p; ++k)
    if (api.set(fmu, &pvr[k], 1, &pval[k], 1) > fmi3Warning) return fail("setting a parameter failed", NULL);
  inputs_at(&tab, 0.0, 1, u);
  if (set_inputs(&api, fmu, in, n_in, u)) return fail("setting the inputs failed", NULL);
  if (api.exit_init(fmu) > fmi3Warning) return fail("fmi3ExitInitializationMode failed", NULL);
  if (event_iteration(&api, fmu)) return fail("event iteration after initialization failed", NULL);

  /* the reference importer's first sample: every declared variable, time included */
  int get_each_ok = 1, get_all_ok;
  double value, all[MAXV + 1], t0_read = NAN;
  for (k = 0; k < n_vr; ++k) {
    if (api.get(fmu, &vrs[k], 1, &value, 1) != fmi3OK || !isfinite(value)) {
      get_each_ok = 0;
      fprintf(stderr, "fmi3_importer: fmi3GetFloat64 of value reference %u failed\n", vrs[k]);
    }
  }
  vrs[n_vr] = time_vr;
  get_all_ok = api.get(fmu, vrs, (size_t)n_vr + 1, all, (size_t)n_vr + 1) == fmi3OK;
  int time_ok = api.get(fmu, &time_vr, 1, &t0_read, 1) == fmi3OK;
  /* undeclared references: one past the largest declared, one below time, and time + a
   * short value array; each must be refused with fmi3Error, not crash */
  fmi3ValueReference bad[3] = {0, time_vr - 1u, 4000000000u};
  for (k = 0; k < n_vr; ++k) if (vrs[k] >= bad[0]) bad[0] = vrs[k] + 1u;
  int bad_get[3], bad_set[3];
  for (k = 0; k < 3; ++k) {
    bad_get[k] = (int)api.get(fmu, &bad[k], 1, &value, 1);
    value = 1.0;
    bad_set[k] = (int)api.set(fmu, &bad[k], 1, &value, 1);
  }
  int set_time_status = (int)api.set(fmu, &time_vr, 1, &value, 1);
  int short_get = (int)api.get(fmu, vrs, 2, all, 1);

  size_t nx = 0, nz = 0;
  api.get_nx(fmu, &nx);
  api.get_nz(fmu, &nz);
  int z_status = (int)api.get_z(fmu, all, nz);
  if (nx < 1 || nx > MAXV) return fail("unexpected number of continuous states", NULL);
  if (api.enter_ct(fmu) > fmi3Warning) return fail("fmi3EnterContinuousTimeMode failed", NULL);
  double *x = malloc(5 * nx * sizeof(double)), *k1 = x + nx, *k2 = k1 + nx, *k3 = k2 + nx,
         *xs = k3 + nx, k4;
  if (api.get_x(fmu, x, nx) > fmi3Warning) return fail("fmi3GetContinuousStates failed", NULL);

  fmi3ValueReference ovr[MAXIO];
  for (k = 0; k < n_out; ++k) ovr[k] = out[k].vr;
  printf("t");
  for (k = 0; k < n_out; ++k) printf(",%s", out[k].name);
  printf("\n");
  long n_samples = (long)floor(t_end / dt + 0.5), steps = 0, j;
  int time_mismatch = 0, ti = 0;
  double t = 0.0, y[MAXIO], tr;
  for (j = 0; j <= n_samples; ++j) {
    double tj = j * dt;
    while (t < tj) {  /* integrate to tj, stopping at every table time */
      double stop = tj;
      while (ti < tab.n && tab.t[ti] <= t) ++ti;
      if (ti < tab.n && tab.t[ti] < stop) stop = tab.t[ti];
      long n_sub = (long)ceil((stop - t) / h - 1e-9);
      double hh = (stop - t) / (double)(n_sub > 0 ? n_sub : 1);
      for (long s = 0; s < n_sub; ++s) {
        double ta = t + s * hh, tb = (s + 1 == n_sub) ? stop : ta + hh, tm = 0.5 * (ta + tb);
        double um[MAXIO], ub[MAXIO];
        size_t i;
        inputs_at(&tab, ta, 1, u);
        inputs_at(&tab, tm, 1, um);
        inputs_at(&tab, tb, 0, ub);  /* the left limit at the interval's end */
        if (deriv(&api, fmu, in, n_in, ta, u, x, k1, nx)) return fail("derivatives failed", NULL);
        for (i = 0; i < nx; ++i) xs[i] = x[i] + 0.5 * hh * k1[i];
        if (deriv(&api, fmu, in, n_in, tm, um, xs, k2, nx)) return fail("derivatives failed", NULL);
        for (i = 0; i < nx; ++i) xs[i] = x[i] + 0.5 * hh * k2[i];
        if (deriv(&api, fmu, in, n_in, tm, um, xs, k3, nx)) return fail("derivatives failed", NULL);
        for (i = 0; i < nx; ++i) xs[i] = x[i] + hh * k3[i];
        if (deriv(&api, fmu, in, n_in, tb, ub, xs, xs, nx)) return fail("derivatives failed", NULL);
        for (i = 0; i < nx; ++i) {
          k4 = xs[i];
          x[i] += hh / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4);
          if (!isfinite(x[i])) { fprintf(stderr, "fmi3_importer: state %zu non-finite at t = %g\n", i, tb); return 1; }
        }
        fmi3Boolean enter_event = fmi3False, terminate = fmi3False;
        api.completed(fmu, fmi3True, &enter_event, &terminate);
        ++steps;
      }
      t = stop;
      if (api.set_time(fmu, t) > fmi3Warning || api.set_x(fmu, x, nx) > fmi3Warning)
        return fail("setting time or states failed", NULL);
      if (is_step(&tab, t)) {  /* an input step: set it at an event, as fmusim does */
        if (api.enter_event(fmu) > fmi3Warning) return fail("fmi3EnterEventMode failed", NULL);
        inputs_at(&tab, t, 1, u);
        if (set_inputs(&api, fmu, in, n_in, u)) return fail("setting the inputs failed", NULL);
        if (event_iteration(&api, fmu)) return fail("event iteration failed", NULL);
        if (api.enter_ct(fmu) > fmi3Warning) return fail("fmi3EnterContinuousTimeMode failed", NULL);
      }
    }
    inputs_at(&tab, tj, 1, u);
    if (api.set_time(fmu, tj) > fmi3Warning || set_inputs(&api, fmu, in, n_in, u) ||
        api.set_x(fmu, x, nx) > fmi3Warning)
      return fail("setting time, inputs or states failed", NULL);
    if (api.get(fmu, ovr, (size_t)n_out, y, (size_t)n_out) != fmi3OK) return fail("reading the outputs failed", NULL);
    if (api.get(fmu, &time_vr, 1, &tr, 1) != fmi3OK || tr != tj) time_mismatch++;
    printf("%.17g", tj);
    for (k = 0; k < n_out; ++k) printf(",%.17g", y[k]);
    printf("\n");
  }
  api.terminate(fmu);
  api.free_instance(fmu);
  fprintf(stderr,
          "{\"declared\": %d, \"get_each_ok\": %s, \"get_all_ok\": %s, \"time_ok\": %s, "
          "\"time_at_start\": %.17g, \"bad_vrs\": [%u, %u, %u], \"bad_get\": [%d, %d, %d], "
          "\"bad_set\": [%d, %d, %d], \"set_time\": %d, \"short_get\": %d, "
          "\"n_states\": %zu, \"n_event_indicators\": %zu, \"event_indicators\": %d, "
          "\"steps\": %ld, \"time_mismatch\": %d}\n",
          n_vr, get_each_ok ? "true" : "false", get_all_ok ? "true" : "false",
          time_ok ? "true" : "false", t0_read, bad[0], bad[1], bad[2], bad_get[0], bad_get[1],
          bad_get[2], bad_set[0], bad_set[1], bad_set[2], set_time_status, short_get, nx, nz,
          z_status, steps, time_mismatch);
  return 0;
}
