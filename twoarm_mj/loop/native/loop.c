/* The fast path of the built-in laws: twoarm_mj's reference loop in C, driven per run or per batch.
 *
 * step.c computes one control step (terms, laws, checks); this file runs steps: the split of
 * mj_step around the laws, the single run's trace rows, MuJoCo's warnings, and the batched
 * runs' streamed aggregates (twoarm_mj/analysis/metrics.py, and the quadratic forms of
 * stability.py). tm_run, the codes and the column groups are declared in layout.py (run.h is
 * generated from it). tests/test_native.py holds this loop to the reference to about 1e-11 (C
 * and numpy round sums differently); the inputs (desired motion, disturbances, sensor noise)
 * come from Python in windows.
 *
 * Each control step starts with the position and velocity stages at the current state; the
 * laws read them; then step_from_vel() finishes mj_step from there (forward dynamics from the
 * acceleration stage, the checks, the integrator), so no stage is computed twice. With RK4 that
 * is mj_step with the torques held over its stages (a zero-order hold, as in the reference).
 */
#include <math.h>
#include <string.h>

#include <mujoco/mjbatch.h>

#include "step.h"

/* the loader's field-by-field check of tm_run against layout.py's ctypes side */
int tm_nfield(void) { return (int)(sizeof(TM_FIELDS) / sizeof(TM_FIELDS[0])); }
const char* tm_field(int i, int* offset, int* size, int* kind) {
  *offset = (int)TM_FIELDS[i].offset;
  *size = (int)TM_FIELDS[i].size;
  *kind = TM_FIELDS[i].kind;
  return TM_FIELDS[i].name;
}

/* the position and velocity stages at the current state, as mj_step's mj_forward does them */
static void stages_pos_vel(const mjModel* m, mjData* d) {
  mj_checkPos(m, d);
  mj_checkVel(m, d);
  mj_fwdPosition(m, d);
  mj_sensorPos(m, d);
  if (m->opt.enableflags & mjENBL_ENERGY) mj_energyPos(m, d);
  mj_fwdVelocity(m, d);
  mj_sensorVel(m, d);
  if (m->opt.enableflags & mjENBL_ENERGY) mj_energyVel(m, d);
}

/* the rest of mj_step after stages_pos_vel */
static void step_from_vel(const mjModel* m, mjData* d) {
  mj_forwardSkip(m, d, mjSTAGE_VEL, 0);
  mj_checkAcc(m, d);
  if (m->opt.enableflags & mjENBL_FWDINV) mj_compareFwdInv(m, d);
  switch (m->opt.integrator) {
    case mjINT_EULER: mj_Euler(m, d); break;
    case mjINT_RK4: mj_RungeKutta(m, d, 4); break;
    default: mj_implicit(m, d); break;
  }
}

/* exposed for the test that step_from_vel after stages_pos_vel is mj_step, bit for bit */
void tm_split_step(const mjModel* m, mjData* d) {
  stages_pos_vel(m, d);
  step_from_vel(m, d);
}

static void put3(double* row, int c, const double* x) { row[c] = x[0]; row[c + 1] = x[1]; row[c + 2] = x[2]; }

/* one row of the single run's trace; leader_pose_des and dist_* come from the window */
static void write_row(const mjData* d, const tm_run* r, const step_t* s, int k) {
  const tm_params* P = &r->par;
  double* row = r->inp.rows + (size_t)(k - r->inp.k0) * TM_NCOL;
  const mjtNum* p_o = d->site_xpos + 3*P->site_o;
  double x_b[3] = {p_o[0], p_o[1], P->yaw_b + (d->qpos[P->qb] + d->qpos[P->qb + 1] + d->qpos[P->qb + 2])};
  row[TM_COL_TIME] = r->inp.times[k - r->inp.k0];
  put3(row, TM_COL_FORCE, s->plant.F);
  put3(row, TM_COL_FORCE_DOT, s->plant.F_dot);
  put3(row, TM_COL_ERROR, s->e);
  put3(row, TM_COL_ERROR_DOT, s->ed);
  put3(row, TM_COL_LEADER_POSE, x_b);
  put3(row, TM_COL_TAU_LEADER, s->tau_b);
  put3(row, TM_COL_TAU_FOLLOWER, s->tau_a);
  put3(row, TM_COL_LEADER_Q, d->qpos + P->qb);
  put3(row, TM_COL_LEADER_QD, d->qvel + P->vb);
  put3(row, TM_COL_FOLLOWER_Q, d->qpos + P->qa);
  put3(row, TM_COL_FOLLOWER_QD, d->qvel + P->va);
  row[TM_COL_FOLLOWER_DET] = s->det;
  put3(row, TM_COL_FORCE_MEAS, s->F_meas);
  row[TM_COL_SAT_LEADER] = s->sat_b;
  row[TM_COL_SAT_FOLLOWER] = s->sat_a;
}

static void warning_counts(const mjData* d, int out[TM_NWARN]) {
  for (int i = 0; i < TM_NWARN; i++) out[i] = d->warning[TM_WARNINGS[i]].number;
}

/* record the warnings MuJoCo raised since the counts in before; 1 if any */
static int watch_warnings(const mjData* d, tm_run* r, const int before[TM_NWARN]) {
  int any = 0;
  for (int i = 0; i < TM_NWARN; i++) {
    if (d->warning[TM_WARNINGS[i]].number > before[i]) {
      r->res.warned[i] = 1;
      r->res.warn_info[i] = d->warning[TM_WARNINGS[i]].lastinfo;
      any = 1;
    }
  }
  return any;
}

/* after row k is recorded: the checks, the physics step, MuJoCo's warnings; the divergence code */
static int finish_step(const mjModel* m, mjData* d, tm_run* r, const step_t* s, int k, const int before[TM_NWARN]) {
  const tm_params* P = &r->par;
  int w = k - r->inp.k0;
  r->st.k = k + 1;
  if (!r->st.det0_set) { r->st.det0 = s->det; r->st.det0_set = 1; }
  if (check(m, d, r, s)) return r->res.code;
  for (int i = 0; i < 3; i++) {
    d->ctrl[P->ctrl_b[i]] = s->tau_b[i] + (r->inp.dist_b ? r->inp.dist_b[3*w + i] : 0.0);
    d->ctrl[P->ctrl_a[i]] = s->tau_a[i] + (r->inp.dist_a ? r->inp.dist_a[3*w + i] : 0.0);
  }
  step_from_vel(m, d);
  for (int j = 1; j < P->nsub; j++) mj_step(m, d);
  if (watch_warnings(d, r, before)) return r->res.code = TM_MUJOCO_WARNING;  /* e.g. a zeroed bad ctrl */
  return 0;
}

/* Single run: control steps up to k1 (the window's end) or a divergence, rows into r->inp.rows.
 * Returns the divergence code (0: none); r->res.done counts the rows written. */
int tm_run_steps(const mjModel* m, mjData* d, tm_run* r, int k1) {
  int before[TM_NWARN];
  warning_counts(d, before);
  for (int k = r->st.k; k < k1; k++) {
    step_t s;
    stages_pos_vel(m, d);
    control(m, d, r, k, &s);
    write_row(d, r, &s, k);
    r->res.done = k + 1;
    if (finish_step(m, d, r, &s, k, before)) return r->res.code;
  }
  return 0;
}

/* z^T W z for z = [E; F; E'; F'] (12) and W (12, 12) row-major */
static double quad12(const double W[144], const double z[12]) {
  double v = 0.0;
  for (int i = 0; i < 12; i++) {
    double row = 0.0;
    for (int j = 0; j < 12; j++) row += W[12*i + j] * z[j];
    v += z[i] * row;
  }
  return v;
}

/* metrics.summarize, streamed: the aggregates of row k */
static void aggregate(const mjModel* m, mjData* d, tm_run* r, const step_t* s, int k) {
  const tm_params* P = &r->par;
  const double* q = r->inp.q_des + 3*(k - r->inp.k0);
  double f_norm = norm3(s->plant.F);
  double a1 = P->yaw_b + q[0], a2 = a1 + q[1], a3 = a2 + q[2];  /* kinematics.leader_object_pose */
  const double* l = P->lengths;
  double tip_x = P->origin_b[0] + l[0]*cos(a1) + l[1]*cos(a2) + l[2]*cos(a3);
  double tip_y = P->origin_b[1] + l[0]*sin(a1) + l[1]*sin(a2) + l[2]*sin(a3);
  const mjtNum* p_o = d->site_xpos + 3*P->site_o;
  double ex = p_o[0] - (tip_x + P->half_object*cos(a3));
  double ey = p_o[1] - (tip_y + P->half_object*sin(a3));
  double track = sqrt(ex*ex + ey*ey);
  tm_results* R = &r->res;
  R->max_f = fmax(R->max_f, f_norm);
  R->max_track = fmax(R->max_track, track);
  R->max_joint = fmax(R->max_joint, nanmax_abs3(s->e));
  if (!(f_norm <= P->force_band)) R->last_f = k;
  if (!(track <= P->position_band)) R->last_p = k;
  R->final_f = f_norm;
  R->final_track = track;
  if (r->inp.kept && k % P->trace_every == 0) {
    double* row = r->inp.kept + 8*(size_t)(k / P->trace_every);
    row[0] = k;
    put3(row, 1, s->plant.F);
    put3(row, 4, s->e);
    row[7] = track;
  }
  if (P->level_on) {  /* stability.py: the SDP certificate's V and the paper test's tail norm */
    double z[12];
    for (int i = 0; i < 3; i++) {
      z[i] = s->e[i]; z[3 + i] = s->plant.F[i]; z[6 + i] = s->ed[i]; z[9 + i] = s->plant.F_dot[i];
    }
    R->max_level = fmax(R->max_level, quad12(P->level_form, z));
    if (k >= P->tail_start) R->tail_max = fmax(R->tail_max, quad12(P->tail_form, z));
  }
  R->done = k + 1;
}

typedef struct {
  tm_run* runs;
  int k1;
} chunk_arg;

/* mjfBatchFunc: simulation sim's control steps up to k1, or to its divergence */
static void run_chunk(const mjModel* m, mjData* d, int sim, void* arg) {
  chunk_arg* a = (chunk_arg*)arg;
  tm_run* r = a->runs + sim;
  if (!r->st.alive) return;
  if (!r->st.started) {  /* LoopParams.initial_data */
    for (int i = 0; i < 3; i++) {
      d->qpos[r->par.qb + i] = r->par.q_start[i];
      d->qpos[r->par.qa + i] = r->par.q_init_a[i];
    }
    memset(d->qvel, 0, m->nv*sizeof(mjtNum));
    r->st.started = 1;
  }
  int before[TM_NWARN], k1 = a->k1 < r->par.steps ? a->k1 : r->par.steps;
  warning_counts(d, before);
  for (int k = r->st.k; k < k1; k++) {
    step_t s;
    stages_pos_vel(m, d);
    control(m, d, r, k, &s);
    if (s.sat_b || s.sat_a) r->res.saturated++;
    aggregate(m, d, r, &s, k);
    if (finish_step(m, d, r, &s, k, before)) { r->st.alive = 0; break; }
  }
  if (r->st.k >= r->par.steps) r->st.alive = 0;
}

/* Batched runs: every live simulation's control steps up to k1, on the batch's threads. */
int tm_batch_steps(mjBatch* b, tm_run* runs, int k1) {
  chunk_arg a = {runs, k1};
  return mjb_apply(b, NULL, 0, run_chunk, &a, 1);
}
