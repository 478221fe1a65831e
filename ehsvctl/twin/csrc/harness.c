/* Replay a scenario CSV through the exported EHA, one fixed step per row of
 * the output grid, and print the trajectory as CSV (SI units).
 *
 *   harness SCENARIO.csv [--h SECONDS] [--x0 METRES] [--p NAME=VALUE]... [--repeat N]
 *
 * --p sets a model parameter by its name in eha.h (SI units), e.g. --p mass=450.
 *
 * SCENARIO.csv has a header naming at least t, com, load, psr (any order,
 * other columns ignored).  Between rows the inputs are linear in t; a time
 * given twice is a step (the later row holds from that time on).  Each step
 * holds the inputs at its start.  --repeat N integrates the scenario N more
 * times and reports the cost of eha_step_fixed plus eha_outputs per frame.  A JSON
 * line on stderr always ends the run: {"h", "steps", "repeat", "max_resid",
 * "us_per_step" (wall clock) and "cpu_us_per_step" (this process's CPU time: what a
 * dedicated core would take on a shared machine), both null without --repeat}. */
#define _POSIX_C_SOURCE 200809L
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "eha.h"

#define USAGE "usage: harness SCENARIO.csv [--h S] [--x0 M] [--p NAME=VALUE]... [--repeat N]"

typedef struct { double *t, *u[3]; int n, cap; } table;

static int fail(const char* msg, const char* what) {
  fprintf(stderr, "harness: %s%s\n", msg, what ? what : "");
  return 2;
}

static int read_csv(const char* path, table* tab) {
  static const char* names[4] = {"t", "com", "load", "psr"};
  int col[4] = {-1, -1, -1, -1}, ncol = 0, k, row = 1;
  char line[4096];
  FILE* fp = fopen(path, "r");
  if (!fp) return fail("cannot open ", path);
  if (!fgets(line, sizeof line, fp)) { fclose(fp); return fail("empty file ", path); }
  for (char* tok = strtok(line, ",\r\n"); tok; tok = strtok(NULL, ",\r\n"), ++ncol) {
    while (*tok == ' ') ++tok;
    for (k = 0; k < 4; ++k) if (!strcmp(tok, names[k])) col[k] = ncol;
  }
  for (k = 0; k < 4; ++k) if (col[k] < 0) { fclose(fp); return fail("missing column ", names[k]); }
  tab->n = 0; tab->cap = 0; tab->t = NULL;
  for (k = 0; k < 3; ++k) tab->u[k] = NULL;
  while (fgets(line, sizeof line, fp)) {
    double v[64]; int c = 0;
    ++row;
    if (line[0] == '\n' || line[0] == '\r') continue;
    for (char* tok = strtok(line, ",\r\n"); tok && c < 64; tok = strtok(NULL, ",\r\n")) {
      char* end; v[c] = strtod(tok, &end);
      if (end == tok) { fclose(fp); return fail("non-numeric value in ", path); }
      ++c;
    }
    if (c < ncol) { fclose(fp); return fail("short row in ", path); }
    if (tab->n == tab->cap) {
      tab->cap = tab->cap ? 2 * tab->cap : 256;
      tab->t = realloc(tab->t, tab->cap * sizeof(double));
      for (k = 0; k < 3; ++k) tab->u[k] = realloc(tab->u[k], tab->cap * sizeof(double));
    }
    tab->t[tab->n] = v[col[0]];
    for (k = 0; k < 3; ++k) tab->u[k][tab->n] = v[col[k + 1]];
    if (tab->n > 0 && tab->t[tab->n] < tab->t[tab->n - 1]) {
      fclose(fp); return fail("time decreases in ", path);
    }
    tab->n++;
  }
  fclose(fp);
  if (tab->n < 1) return fail("no data rows in ", path);
  return 0;
}

/* inputs at time t: right-continuous, linear between distinct times */
static void inputs_at(const table* tab, double t, double u[3]) {
  int i = 0, k;
  while (i + 1 < tab->n && tab->t[i + 1] <= t + 1e-12) ++i;
  for (k = 0; k < 3; ++k) {
    double a = tab->u[k][i];
    if (i + 1 < tab->n && tab->t[i + 1] > tab->t[i]) {
      double s = (t - tab->t[i]) / (tab->t[i + 1] - tab->t[i]);
      if (s > 0.0) a += s * (tab->u[k][i + 1] - a);
    }
    u[k] = a;
  }
}

/* --p NAME=VALUE: set one parameter by its name in EHA_P_NAMES */
static int set_param(double* P, const char* text) {
  const char* eq = strchr(text, '=');
  char* end;
  int k;
  if (!eq) return 1;
  for (k = 0; k < EHA_NP; ++k) {
    if (strlen(EHA_P_NAMES[k]) == (size_t)(eq - text) &&
        !strncmp(EHA_P_NAMES[k], text, (size_t)(eq - text))) {
      P[k] = strtod(eq + 1, &end);
      return end == eq + 1 || *end != '\0';
    }
  }
  return 1;
}

static int run(double h, double x0, int n, const double* U, const double* P, double* Y,
               double* max_resid, eha_work* wk) {
  double x[EHA_NX], r;
  int k, flag;
  if (eha_initial_state(x, x0, U[1], U[2], P, wk)) return -1;
  *max_resid = 0.0;
  for (k = 0; k <= n; ++k) {
    if (eha_outputs(x, U + 3 * k, P, wk, Y + EHA_NY * k)) return -1;
    if (k == n) break;
    flag = eha_step_fixed(x, U + 3 * k, P, h, wk, &r);
    if (flag) return k + 1;
    if (r > *max_resid) *max_resid = r;
  }
  return 0;
}

int main(int argc, char** argv) {
  double h = EHA_H_DOC, x0 = 0.0, max_resid = 0.0;
  int repeat = 0, a, k, n, flag;
  table tab = {0};
  eha_work wk;
  const char* path = NULL;
  double P[EHA_NP > 0 ? EHA_NP : 1];
  for (k = 0; k < EHA_NP; ++k) P[k] = EHA_P_DEFAULT[k];
  for (a = 1; a < argc; ++a) {
    if (!strcmp(argv[a], "--p") && a + 1 < argc) {
      if (set_param(P, argv[++a])) return fail("unknown parameter or bad value in --p ", argv[a]);
    } else if (!strcmp(argv[a], "--h") && a + 1 < argc) h = atof(argv[++a]);
    else if (!strcmp(argv[a], "--x0") && a + 1 < argc) x0 = atof(argv[++a]);
    else if (!strcmp(argv[a], "--repeat") && a + 1 < argc) repeat = atoi(argv[++a]);
    else if (argv[a][0] != '-' && !path) path = argv[a];
    else return fail(USAGE, NULL);
  }
  if (!path) return fail(USAGE, NULL);
  if (!(h > 0.0)) return fail("--h must be > 0", NULL);
  if (read_csv(path, &tab)) return 2;
  n = (int)(tab.t[tab.n - 1] / h + 0.5);
  if (n < 1) return fail("scenario shorter than one step", NULL);
  double* U = malloc(3 * (size_t)(n + 1) * sizeof(double));
  double* Y = malloc(EHA_NY * (size_t)(n + 1) * sizeof(double));
  for (k = 0; k <= n; ++k) inputs_at(&tab, k * h, U + 3 * k);
  flag = run(h, x0, n, U, P, Y, &max_resid, &wk);
  if (flag) {
    fprintf(stderr, "harness: step %d failed (non-finite state)\n", flag);
    return 1;
  }
  printf("t,com,load,psr");
  for (k = 0; k < EHA_NY; ++k) printf(",%s", EHA_OUTPUT_NAMES[k]);
  printf("\n");
  for (k = 0; k <= n; ++k) {
    int j;
    printf("%.9g,%.17g,%.17g,%.17g", k * h, U[3 * k], U[3 * k + 1], U[3 * k + 2]);
    for (j = 0; j < EHA_NY; ++j) printf(",%.17g", Y[EHA_NY * k + j]);
    printf("\n");
  }
  double us = -1.0, cpu = -1.0;
  if (repeat > 0) {
    struct timespec t0, t1, c0, c1;
    double mr;
    clock_gettime(CLOCK_MONOTONIC, &t0);
    clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &c0);
    for (a = 0; a < repeat; ++a) run(h, x0, n, U, P, Y, &mr, &wk);
    clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &c1);
    clock_gettime(CLOCK_MONOTONIC, &t1);
    us = ((t1.tv_sec - t0.tv_sec) * 1e6 + (t1.tv_nsec - t0.tv_nsec) * 1e-3) / ((double)repeat * n);
    cpu = ((c1.tv_sec - c0.tv_sec) * 1e6 + (c1.tv_nsec - c0.tv_nsec) * 1e-3) / ((double)repeat * n);
  }
  fprintf(stderr, "{\"h\": %.9g, \"steps\": %d, \"repeat\": %d, \"max_resid\": %.6g, ", h, n,
          repeat, max_resid);
  if (us >= 0.0) fprintf(stderr, "\"us_per_step\": %.6g, \"cpu_us_per_step\": %.6g}\n", us, cpu);
  else fprintf(stderr, "\"us_per_step\": null, \"cpu_us_per_step\": null}\n");
  free(U); free(Y);
  return 0;
}
