/* One control step's arithmetic (step.c), shared with the loops that drive it (loop.c). */
#ifndef TM_STEP_H
#define TM_STEP_H
#include <mujoco/mujoco.h>

#include "run.h"

typedef struct {
  double H_b[9], H_a[9], C_b[3], C_a[3], J_a[9], J_a_dot[9], J_g[9], J_g_dot[9], F[3], F_dot[3];
} terms_t;

typedef struct {  /* one control step's values */
  terms_t plant;
  double F_meas[3], e[3], ed[3], u[3], react[3], a_ff[3], tau_b[3], tau_a[3], det;
  int sat_b, sat_a;
} step_t;

void mv(const double A[9], const double x[3], double y[3]);
double norm3(const double x[3]);
double nanmax_abs3(const double x[3]);
void solve_arm(const mjModel* m, mjData* d, int v0, const double y[3], double x[3]);
void control(const mjModel* m, mjData* d, tm_run* r, int k, step_t* s);
int check(const mjModel* m, const mjData* d, tm_run* r, const step_t* s);
#endif
